"""A Khepera-like differential-drive robot, integrated kinematically with a collision check
every step, so it never passes through an obstacle: a blocked move slides along the
obstacle (x only or y only) or stays put; turning on the spot is always allowed (the
body is a cylinder).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from sim_bridge.errors import SimConfigError
from sim_bridge.physics import PhysicsWorld


class Pose2D(NamedTuple):
    """Planar pose in the map frame: metres and radians (yaw from +x, counter-clockwise)."""

    x: float
    y: float
    yaw: float


class WheelCommand(NamedTuple):
    """Commanded linear wheel speeds (m/s), left and right."""

    left: float
    right: float


@dataclass(frozen=True, slots=True)
class RobotConfig:
    """Body and drive: radius (m), wheel separation (m), wheel speed limit (m/s),
    and the gap (m) the collision check keeps from obstacles."""

    radius: float = 0.1
    wheel_base: float = 0.16
    max_wheel_speed: float = 0.5
    collision_margin: float = 0.002

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.wheel_base <= 0 or self.max_wheel_speed <= 0:
            raise SimConfigError('robot radius, wheel_base and max_wheel_speed must be > 0')
        if self.collision_margin < 0:
            raise SimConfigError('robot collision_margin must be >= 0')


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class DiffDriveRobot:
    """Moves by wheel speeds; owns its true pose (for the sensors and the ground truth only)."""

    def __init__(self, physics: PhysicsWorld, config: RobotConfig, pose: Pose2D) -> None:
        self.physics = physics
        self.config = config
        self.pose = pose
        self.linear = 0.0
        self.angular = 0.0
        self.blocked = False
        self.commanded = 0.0  # the linear speed (m/s) of the last step's clipped command
        # A disc of centres known to be collision-free: (x, y, radius); see _free.
        self._safe = (pose.x, pose.y, -1.0)
        # In a team (sim_bridge.team): whether the body at (x, y) would touch another robot's.
        # Checked before the static disc above, which the other robots' moves would stale.
        self.blocked_by: Callable[[float, float], bool] | None = None

    def _free(self, x: float, y: float) -> bool:
        """Collision check of the body at (x, y), keeping `collision_margin` from obstacles.

        A getClosestPoints query at p that finds clearance c proves every centre within
        c - margin of p free (the body is a disc), so most steps need no query at all.
        """
        if self.blocked_by is not None and self.blocked_by(x, y):
            return False
        sx, sy, sr = self._safe
        if math.hypot(x - sx, y - sy) < sr:
            return True
        margin = self.config.collision_margin
        c = self.physics.robot_clearance(x, y, horizon=margin + 0.3)
        if c >= margin:
            self._safe = (x, y, c - margin)
            return True
        return False

    def step(self, cmd: WheelCommand, dt: float) -> Pose2D:
        """Advance by dt seconds at the commanded (clipped) wheel speeds; returns the new pose."""
        lim = self.config.max_wheel_speed
        vl = min(max(cmd.left, -lim), lim)
        vr = min(max(cmd.right, -lim), lim)
        v = (vl + vr) / 2
        w = (vr - vl) / self.config.wheel_base
        self.commanded = v
        x, y, yaw = self.pose
        mid = yaw + w * dt / 2
        dx, dy = v * math.cos(mid) * dt, v * math.sin(mid) * dt
        new_yaw = wrap_angle(yaw + w * dt)
        self.blocked = False
        if dx or dy:
            for cx, cy in ((x + dx, y + dy), (x + dx, y), (x, y + dy)):
                if self._free(cx, cy):
                    self.blocked = (cx, cy) != (x + dx, y + dy)
                    x, y = cx, cy
                    break
            else:
                self.blocked = True
        self.linear = v if not self.blocked else 0.0
        self.angular = w
        self.pose = Pose2D(x, y, new_yaw)
        return self.pose
