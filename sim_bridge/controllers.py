"""Who drives: pure pursuit along the world's scripted path (the paper's remotely guided
run; it stands in for the human operator and so may use the true pose), a reactive
explorer that uses only the robot's IR readings, a frontier explorer that drives to the
mapper's goals from the mapper's own pose estimate (`FrontierExplorer`, fed by a
`GoalSource`: csom_mapper/pipeline/exploring.py), and seeded random wheel commands (tests).

All controllers answer `command(pose, ir, t)` every sim step; `ir` is the latest IR
reading (None until the first one arrives); `done` tells the sim to stop early.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from sim_bridge.robot import Pose2D, RobotConfig, WheelCommand, wrap_angle
from sim_bridge.sensors import IrReading


class Controller(Protocol):
    """Anything that turns (pose, latest IR, time) into wheel speeds."""

    done: bool

    def command(self, pose: Pose2D, ir: Sequence[IrReading] | None, t: float) -> WheelCommand:
        """Wheel speeds for this step."""
        ...


def _wheels(v: float, w: float, robot: RobotConfig) -> WheelCommand:
    """Unicycle (v m/s, w rad/s) to wheel speeds, scaled down together to the speed limit."""
    half = w * robot.wheel_base / 2
    left, right = v - half, v + half
    peak = max(abs(left), abs(right))
    if peak > robot.max_wheel_speed:
        left, right = left * robot.max_wheel_speed / peak, right * robot.max_wheel_speed / peak
    return WheelCommand(left, right)


class Idle:
    """Stands still (sensor tests)."""

    done = False

    def command(self, pose: Pose2D, ir: Sequence[IrReading] | None, t: float) -> WheelCommand:
        """Zero wheel speeds."""
        return WheelCommand(0.0, 0.0)


class PurePursuit:
    """Pure pursuit through the waypoints; turns on the spot when the target is behind.

    The segment index only moves forward, so a path that doubles back (into a dead end to
    look at a victim, then out again) is followed leg by leg.
    """

    def __init__(self, path: Sequence[tuple[float, float]], robot: RobotConfig, *,
                 speed: float = 0.3, lookahead: float = 0.15, goal_tolerance: float = 0.08,
                 turn_in_place: float = math.radians(60)) -> None:
        self.path = [tuple(map(float, p)) for p in path]
        self.robot = robot
        self.speed = speed
        self.lookahead = lookahead
        self.goal_tolerance = goal_tolerance
        self.turn_in_place = turn_in_place
        self.segment = 0
        self.done = len(self.path) < 2

    def _target(self, x: float, y: float) -> tuple[float, float]:
        """Advance the segment index past reached corners; the lookahead point on the path."""
        p = self.path
        while self.segment < len(p) - 2:
            (ax, ay), (bx, by) = p[self.segment], p[self.segment + 1]
            if math.hypot(bx - x, by - y) < self.lookahead:
                self.segment += 1
                continue
            sx, sy = bx - ax, by - ay
            if ((x - ax) * sx + (y - ay) * sy) / max(sx * sx + sy * sy, 1e-12) >= 1.0:
                self.segment += 1
                continue
            break
        (ax, ay), (bx, by) = p[self.segment], p[self.segment + 1]
        sx, sy = bx - ax, by - ay
        ll = max(math.hypot(sx, sy), 1e-12)
        t = min(max(((x - ax) * sx + (y - ay) * sy) / (ll * ll), 0.0), 1.0)
        along = min(ll, t * ll + self.lookahead)
        return ax + sx / ll * along, ay + sy / ll * along

    def command(self, pose: Pose2D, ir: Sequence[IrReading] | None, t: float) -> WheelCommand:
        """Steer towards the lookahead point at cruise speed; stop at the last waypoint."""
        if self.done:
            return WheelCommand(0.0, 0.0)
        x, y, yaw = pose
        gx, gy = self.path[-1]
        if self.segment >= len(self.path) - 2 and math.hypot(gx - x, gy - y) < self.goal_tolerance:
            self.done = True
            return WheelCommand(0.0, 0.0)
        tx, ty = self._target(x, y)
        alpha = wrap_angle(math.atan2(ty - y, tx - x) - yaw)
        max_w = 2 * self.robot.max_wheel_speed / self.robot.wheel_base
        if abs(alpha) > self.turn_in_place:
            return _wheels(0.0, math.copysign(0.5 * max_w, alpha), self.robot)
        dist = max(math.hypot(tx - x, ty - y), 1e-6)
        v = self.speed * max(0.2, math.cos(alpha))
        if self.segment >= len(self.path) - 2:
            v = min(v, max(0.05, math.hypot(gx - x, gy - y)))
        w = v * 2 * math.sin(alpha) / dist
        return _wheels(v, w, self.robot)


class ReactiveExplorer:
    """Braitenberg-style wandering from the four front IR values only (no pose, no map).

    Drives forward, veers away from the side with the larger IR values, and when the front
    is blocked turns on the spot for a random while towards the freer side; a slow random
    drift of the heading keeps it from circling one loop forever. Stops at `time_limit`.
    """

    def __init__(self, robot: RobotConfig, rng: np.random.Generator, *, speed: float = 0.25,
                 time_limit: float = math.inf, blocked_value: float = 0.5) -> None:
        self.robot = robot
        self.rng = rng
        self.speed = speed
        self.time_limit = time_limit
        self.blocked_value = blocked_value
        self.done = False
        self._turn_until = -1.0
        self._turn_sign = 1.0
        self._bias = 0.0
        self._next_bias = 0.0

    def command(self, pose: Pose2D, ir: Sequence[IrReading] | None, t: float) -> WheelCommand:
        """Wheel speeds from the latest IR reading (pose is ignored)."""
        if t >= self.time_limit:
            self.done = True
            return WheelCommand(0.0, 0.0)
        max_w = 2 * self.robot.max_wheel_speed / self.robot.wheel_base
        if t >= self._next_bias:
            self._bias = float(self.rng.uniform(-0.6, 0.6))
            self._next_bias = t + float(self.rng.uniform(1.0, 4.0))
        if t < self._turn_until:
            return _wheels(0.0, self._turn_sign * 0.4 * max_w, self.robot)
        if not ir:
            return _wheels(self.speed, self._bias, self.robot)
        left = [r.value for r in ir if r.angle > 0]
        right = [r.value for r in ir if r.angle <= 0]
        front = [r.value for r in ir if abs(r.angle) < math.radians(30)]
        lv = max(left, default=0.0)
        rv = max(right, default=0.0)
        if max(front, default=0.0) > self.blocked_value:
            self._turn_sign = -1.0 if lv > rv else 1.0
            if abs(lv - rv) < 0.05:
                self._turn_sign = 1.0 if self.rng.random() < 0.5 else -1.0
            self._turn_until = t + float(self.rng.uniform(0.4, 1.2))
            return _wheels(0.0, self._turn_sign * 0.4 * max_w, self.robot)
        v = self.speed * (1.0 - 0.6 * max(lv, rv))
        w = 3.0 * (rv - lv) + self._bias
        return _wheels(v, w, self.robot)


class RandomWheels:
    """Random wheel speeds, redrawn every `hold` seconds (stress tests of the collision check)."""

    def __init__(self, robot: RobotConfig, rng: np.random.Generator, *, hold: float = 0.5) -> None:
        self.robot = robot
        self.rng = rng
        self.hold = hold
        self.done = False
        self._next = 0.0
        self._cmd = WheelCommand(0.0, 0.0)

    def command(self, pose: Pose2D, ir: Sequence[IrReading] | None, t: float) -> WheelCommand:
        """The current random command; a new one every `hold` seconds."""
        if t >= self._next:
            lim = self.robot.max_wheel_speed
            a, b = self.rng.uniform(-0.3 * lim, lim, 2)
            self._cmd = WheelCommand(float(a), float(b))
            self._next = t + self.hold
        return self._cmd


class GoalSource(Protocol):
    """The mapper's side of an exploring robot: where the robot believes it is, and the way to
    its next goal (csom_mapper.pipeline.exploring.MapGoals)."""

    finished: bool  # no goal is left: the map has no frontier

    def pose(self) -> tuple[float, float, float] | None:
        """The robot's pose (x, y, yaw) in the map's frame as the mapper estimates it; None
        before the estimate is a map position."""
        ...

    def plan(self, t: float) -> Sequence[tuple[float, float]] | None:
        """The way (points, from the robot) to the goal at sim time t; None: no goal."""
        ...

    def drop(self) -> None:
        """Give the goal up: the robot found it closed (an obstacle just before it)."""
        ...


#: The frontier explorer's stall watch (s): the window it must have moved in (0.05 m, with
#: 0.1 m commanded), then how long it backs off and turns.
STALL_WINDOW = 2.0
RECOVER_BACK = 0.8
RECOVER_TURN = 0.6
#: How near its goal (m) a frontier explorer facing an obstacle gives the goal up.
CLOSED_RANGE = 0.45
#: A frontier explorer farther than this (m) from every place it looked around at turns once
#: on the spot there: the four front IR reach 0.4 m past the body (0.5 m from the centre), so a
#: robot driving down the middle of a 0.9 m passage sees neither side wall (0.45 m away) until
#: it turns; one turn shows every side of the place at once (and the camera every way out of
#: it), where a goal per side would take a drive each. A turn sees a wall 0.45 m away along
#: 0.44 m of it, so turns 0.6 m apart leave gaps of 0.16 m between their hits, which the
#: frontier rule's rays (blocked within 0.1 m of a hit) do not pass.
LOOK_SPACING = 0.6
#: The look's turn rate, a fraction of the fastest: 0.6, 3.75 rad/s with the Khepera-like
#: drive, a full turn in 1.7 s. The four beams (45, 15, -15, -45 deg) read at 10 Hz while the
#: robot turns 21.5 deg a reading, so their hits interleave at most 8.5 deg apart, 0.07 m on
#: a wall 0.45 m away: closer than the frontier rule's rays pass between hits. (0.4 turns
#: 14.3 deg a reading and pairs the beams, 0.8 turns 28.6 deg and bunches them: 0.19 m gaps.)
LOOK_RATE = 0.6


def _same_way(follow: PurePursuit | None, path: Sequence[tuple[float, float]],
              tolerance: float = 0.1) -> bool:
    """Whether a follower under way already drives `path`: the same points after the first
    (the robot's position when asked), each within `tolerance` (the map's nodes move a
    little as it learns), so that a new ask does not start the way over."""
    if follow is None or follow.done or len(follow.path) != len(path):
        return False
    return all(math.dist(a, b) <= tolerance for a, b in zip(follow.path[1:], path[1:], strict=True))


class FrontierExplorer:
    """Drives to the mapper's goals: pure pursuit along each route the source gives, from the
    mapper's pose estimate (never the true pose), with local avoidance from the IR.

    A new route is asked for every `replan_every` s and as soon as a route's end is reached.
    Avoidance: a front IR value above `blocked_value` (the obstacle within about 0.17 m of
    the body) turns the robot on the spot to the freer side; otherwise it veers from the side
    whose IR is higher and slows down near obstacles. Facing an obstacle within CLOSED_RANGE
    of the goal, it gives the goal up (`GoalSource.drop`). Stalled (its pose estimate still over
    STALL_WINDOW s while commanded forward) it backs off and turns. Farther than LOOK_SPACING
    from every place it looked around at (the start included), it turns once on the spot
    (`look`, False: never; `look_first`: also before it asks for its first goal, for a goal
    source that knows nothing until it has looked). Done when the source has no goal left,
    or at `time_limit`.
    """

    def __init__(self, robot: RobotConfig, source: GoalSource, *, speed: float = 0.3,
                 replan_every: float = 1.0, time_limit: float = math.inf,
                 blocked_value: float = 0.6, look: bool = True,
                 look_first: bool = False) -> None:
        self.robot = robot
        self.look = look
        self.look_first = look_first  # turn once before the first ask (a grid's first view)
        self.looks: list[tuple[float, float]] = []  # where it turned once on the spot
        self._look_until = -math.inf
        self._first_until = -math.inf
        self.source = source
        self.speed = speed
        self.replan_every = replan_every
        self.time_limit = time_limit
        self.blocked_value = blocked_value
        self.done = False
        self.plans = 0  # routes asked for
        self._follow: PurePursuit | None = None
        self._next_plan = 0.0
        self._last_plan = -math.inf
        # stall watch: where the estimate was at the window's start, the forward travel
        # commanded since, the last call's time; a recovery under way until _recover_until
        self._watch: tuple[float, float, float] | None = None
        self._commanded = 0.0
        self._last_t = 0.0
        self._recover_until = -math.inf
        self._recover_sign = 1.0
        self.stalls = 0
        self.dropped = 0  # goals found closed

    def _replan(self, t: float) -> None:
        """Ask the source for the way to its goal; the follower of that way, or none."""
        self.plans += 1
        self._last_plan = t
        self._next_plan = t + self.replan_every
        path = self.source.plan(t)
        if self.source.finished:
            self.done = True
            self._follow = None
            return
        if path is None or len(path) < 2:
            self._follow = None
        elif not _same_way(self._follow, path):
            self._follow = PurePursuit(path, self.robot, speed=self.speed)

    def command(self, pose: Pose2D, ir: Sequence[IrReading] | None, t: float) -> WheelCommand:
        """Wheel speeds towards the goal from the mapper's pose (the true `pose` is unused)."""
        if self.done:
            return WheelCommand(0.0, 0.0)
        if t >= self.time_limit:
            self.done = True
            return WheelCommand(0.0, 0.0)
        estimate = self.source.pose()
        if estimate is None:
            return WheelCommand(0.0, 0.0)
        if self.look_first and not self.looks:
            self.looks.append((estimate[0], estimate[1]))
            max_w = 2 * self.robot.max_wheel_speed / self.robot.wheel_base
            self._first_until = t + 2 * math.pi / (LOOK_RATE * max_w)
        if t < self._first_until:  # the look before the first ask
            return self._turn(LOOK_RATE, 1.0)
        follow = self._follow
        if t >= self._next_plan or ((follow is None or follow.done)
                                    and t >= self._last_plan + 0.2):
            self._replan(t)
            follow = self._follow
        if self.done or follow is None or follow.done:
            return WheelCommand(0.0, 0.0)
        if t < self._look_until:
            return self._turn(LOOK_RATE, 1.0)
        if t < self._recover_until:
            return self._recover(t)
        if self.look and self._new_place(estimate):
            self.looks.append((estimate[0], estimate[1]))
            max_w = 2 * self.robot.max_wheel_speed / self.robot.wheel_base
            self._look_until = t + 2 * math.pi / (LOOK_RATE * max_w)
            self._watch = None  # a turn on the spot is no stall
            return self._turn(LOOK_RATE, 1.0)
        if self._stalled(estimate, t):
            return self._recover(t)
        if self._closed_ahead(follow, estimate, ir):
            self.source.drop()
            self.dropped += 1
            self._replan(t)
            follow = self._follow
            if self.done or follow is None:
                return WheelCommand(0.0, 0.0)
        cmd = self._avoid(follow.command(Pose2D(*estimate), ir, t), ir)
        self._commanded += max(0.0, (cmd.left + cmd.right) / 2) * (t - self._last_t)
        self._last_t = t
        return cmd

    def _new_place(self, estimate: tuple[float, float, float]) -> bool:
        """Whether the robot is farther than LOOK_SPACING from every place it looked at."""
        x, y, _ = estimate
        r2 = LOOK_SPACING ** 2
        return all((x - lx) ** 2 + (y - ly) ** 2 > r2 for lx, ly in self.looks)

    def _turn(self, rate: float, sign: float) -> WheelCommand:
        """On the spot, at `rate` of the fastest turn, left for a positive sign."""
        max_w = 2 * self.robot.max_wheel_speed / self.robot.wheel_base
        return _wheels(0.0, math.copysign(rate * max_w, sign), self.robot)

    def _closed_ahead(self, follow: PurePursuit, estimate: tuple[float, float, float],
                      ir: Sequence[IrReading] | None) -> bool:
        """Whether the goal is closed: the robot, within CLOSED_RANGE of it and facing it
        (within 30 degrees), has an obstacle just ahead (a front IR value above
        blocked_value)."""
        if not ir:
            return False
        x, y, yaw = estimate
        gx, gy = follow.path[-1]
        if math.hypot(gx - x, gy - y) > CLOSED_RANGE:
            return False
        if abs(wrap_angle(math.atan2(gy - y, gx - x) - yaw)) > math.radians(30):
            return False
        front = max((r.value for r in ir if abs(r.angle) < math.radians(30)), default=0.0)
        return front > self.blocked_value

    def _stalled(self, estimate: tuple[float, float, float], t: float) -> bool:
        """Whether the robot has not moved over the last `STALL_WINDOW` s while commanded
        forward (pushing against what its IR cannot see: a slab above the rays); it then
        backs off and turns (`_recover`), each time the other way."""
        x, y, _ = estimate
        watch = self._watch
        if watch is None or t - watch[0] >= STALL_WINDOW:
            moved = math.inf if watch is None else math.hypot(x - watch[1], y - watch[2])
            stalled = watch is not None and self._commanded > 0.1 and moved < 0.05
            self._watch = (t, x, y)
            self._commanded = 0.0
            self._last_t = t
            if stalled:
                self.stalls += 1
                self._recover_until = t + RECOVER_BACK + RECOVER_TURN
                self._recover_sign = -self._recover_sign
                return True
        return False

    def _recover(self, t: float) -> WheelCommand:
        """Back off for RECOVER_BACK s, then turn on the spot for RECOVER_TURN s."""
        self._last_t = t
        if t < self._recover_until - RECOVER_TURN:
            return _wheels(-0.5 * self.speed, 0.0, self.robot)
        max_w = 2 * self.robot.max_wheel_speed / self.robot.wheel_base
        return _wheels(0.0, self._recover_sign * 0.4 * max_w, self.robot)

    def _avoid(self, cmd: WheelCommand, ir: Sequence[IrReading] | None) -> WheelCommand:
        """The pursuit's command with the IR's local avoidance."""
        if not ir:
            return cmd
        left = max((r.value for r in ir if r.angle > 0), default=0.0)
        right = max((r.value for r in ir if r.angle <= 0), default=0.0)
        front = max((r.value for r in ir if abs(r.angle) < math.radians(30)), default=0.0)
        v = (cmd.left + cmd.right) / 2
        w = (cmd.right - cmd.left) / self.robot.wheel_base
        max_w = 2 * self.robot.max_wheel_speed / self.robot.wheel_base
        if front > self.blocked_value and v > 0:
            sign = right - left if abs(right - left) > 0.05 else (w or 1.0)
            return _wheels(0.0, math.copysign(0.4 * max_w, sign), self.robot)
        if v > 0:
            v *= 1.0 - 0.5 * max(left, right)
            w += 1.5 * (right - left)
        return _wheels(v, w, self.robot)
