"""The PyBullet side of a world: one DIRECT client per instance, the static bodies (walls,
rubble, victims, decoys), the robot's collision body, ray casts and TinyRenderer images.

Every call passes this instance's `physicsClientId`, so several worlds live in one
process without interfering. The robot is kinematic: nothing ever calls stepSimulation;
collisions are queried with getClosestPoints on demand.
"""

from __future__ import annotations

import contextlib
import math
from types import TracebackType
from typing import Any, Final

import numpy as np

from sim_bridge.errors import SIMULATOR_MISSING, SimError
from sim_bridge.world_spec import Box, Decoy, WorldSpec

try:
    import pybullet as pb
except ModuleNotFoundError:  # the simulator is the `sim` extra: a robot that only maps needs none
    raise ModuleNotFoundError(SIMULATOR_MISSING, name='pybullet') from None

# Indices into PyBullet's result tuples.
RAY_OBJECT_UID: Final = 0
RAY_HIT_FRACTION: Final = 2
CONTACT_BODY_B: Final = 2
CONTACT_DISTANCE: Final = 8
IMAGE_RGB: Final = 2
IMAGE_DEPTH: Final = 3

# Colours (RGBA): victims light grey (the paper), and decoys in the same grey, so the
# detector cannot tell them apart; everything else clearly not grey.
VICTIM_RGBA: Final = (0.8, 0.8, 0.8, 1.0)
DECOY_RGBA: Final = VICTIM_RGBA
WALL_RGBA: Final = (0.62, 0.32, 0.18, 1.0)
RUBBLE_RGBA: Final = (0.55, 0.45, 0.12, 1.0)
FLOOR_RGBA: Final = (0.30, 0.42, 0.22, 1.0)

#: PyBullet's limit on the shapes of one compound (MAX_COMPOUND_COLLISION_SHAPES).
MAX_COMPOUND_SHAPES: Final = 16
#: The robot's collision body is taller than every obstacle, so a 3-D contact query is the
#: same as the 2-D footprint test that the ground truth uses.
ROBOT_COLLISION_HEIGHT: Final = 2.0
#: Where the collision probe waits while the camera renders: 1 km below the floor, far
#: beyond the camera's far clip plane (8 m by default; see `PhysicsWorld.render`).
PROBE_PARKED: Final = (0.0, 0.0, -1000.0)
#: A team's robot bodies (sim_bridge.team): blue, so no detector takes one for a person, and
#: 0.1 m tall, a Khepera III-sized body with its camera mount (0.08 m) under its top.
TEAM_ROBOT_RGBA: Final = (0.15, 0.3, 0.75, 1.0)
TEAM_ROBOT_HEIGHT: Final = 0.1
#: Where a team robot's body waits before it enters the world: 2 km below the floor, apart.
TEAM_ROBOT_PARKED_Z: Final = -2000.0


def _quat(b: Box | Decoy) -> list[float]:
    return list(pb.getQuaternionFromEuler([b.tilt, 0.0, b.yaw]))


def _decoy_shape(d: Decoy) -> dict[str, Any]:
    """One compound shape of a decoy: a box, or an upright cylinder."""
    if d.shape == 'cylinder':
        return {'type': pb.GEOM_CYLINDER, 'radius': d.radius, 'length': d.height,
                'position': list(d.center)}
    return {'type': pb.GEOM_BOX, 'half_extents': list(d.half_extents),
            'position': list(d.center), 'orientation': _quat(d)}


class PhysicsWorld:
    """Static world bodies plus a cylindrical robot collision body in a private DIRECT client."""

    def __init__(self, world: WorldSpec, *, robot_radius: float | None = None,
                 park_after_query: bool = False) -> None:
        """`park_after_query`: the clearance probe is parked after every query, so no IR ray
        meets it (a frontier run, whose robot turns back often; `park_probe`)."""
        self.world = world
        self.park_after_query = park_after_query
        self.client = pb.connect(pb.DIRECT)
        if self.client < 0:
            raise SimError('could not connect a PyBullet DIRECT client')
        try:
            self._build(robot_radius if robot_radius is not None else world.robot_radius)
        except Exception:
            self.close()
            raise

    def _compound(self, shapes: list[dict[str, Any]], rgba: tuple[float, ...]) -> list[int]:
        """Static multibodies of up to MAX_COMPOUND_SHAPES shapes each (fewer bodies: cheaper
        queries and renders). Each shape: type, position, orientation and its sizes."""
        cid = self.client
        bodies = []
        for k in range(0, len(shapes), MAX_COMPOUND_SHAPES):
            chunk = shapes[k:k + MAX_COMPOUND_SHAPES]
            n = len(chunk)
            kw: dict[str, Any] = {
                'shapeTypes': [c['type'] for c in chunk],
                'halfExtents': [c.get('half_extents', [0.0, 0.0, 0.0]) for c in chunk],
                'radii': [c.get('radius', 0.0) for c in chunk],
            }
            lengths = [c.get('length', 0.0) for c in chunk]
            pos = [c['position'] for c in chunk]
            orn = [c.get('orientation', [0.0, 0.0, 0.0, 1.0]) for c in chunk]
            col = pb.createCollisionShapeArray(
                **kw, lengths=lengths, collisionFramePositions=pos,
                collisionFrameOrientations=orn, physicsClientId=cid)
            vis = pb.createVisualShapeArray(
                **kw, lengths=lengths, visualFramePositions=pos, visualFrameOrientations=orn,
                physicsClientId=cid)
            if col < 0 or vis < 0:
                raise SimError(f'PyBullet refused a compound of {n} shapes')
            body = pb.createMultiBody(0, col, vis, [0, 0, 0], physicsClientId=cid)
            pb.changeVisualShape(body, -1, rgbaColor=list(rgba), physicsClientId=cid)
            bodies.append(body)
        return bodies

    def _build(self, robot_radius: float) -> None:
        cid = self.client
        xmin, ymin, xmax, ymax = self.world.bounds
        floor = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=[(xmax - xmin) / 2 + 2, (ymax - ymin) / 2 + 2, 0.01],
            rgbaColor=list(FLOOR_RGBA), physicsClientId=cid)
        pb.createMultiBody(0, -1, floor, [(xmin + xmax) / 2, (ymin + ymax) / 2, -0.01],
                           physicsClientId=cid)
        self.obstacle_bodies: list[int] = []
        self.body_kind: dict[int, str] = {}

        def boxes(bs: tuple[Box, ...]) -> list[dict[str, Any]]:
            return [{'type': pb.GEOM_BOX, 'half_extents': list(b.half_extents),
                     'position': list(b.center), 'orientation': _quat(b)} for b in bs]

        victims = [{'type': pb.GEOM_CYLINDER, 'radius': v.radius, 'length': v.height,
                    'position': [v.x, v.y, v.height / 2]} for v in self.world.victims]
        decoys = [_decoy_shape(d) for d in self.world.decoys]
        # Decoys come last, so a world without them builds the very bodies it did before.
        for kind, shapes, rgba in (('wall', boxes(self.world.walls), WALL_RGBA),
                                   ('rubble', boxes(self.world.rubble), RUBBLE_RGBA),
                                   ('victim', victims, VICTIM_RGBA),
                                   ('decoy', decoys, DECOY_RGBA)):
            for body in self._compound(shapes, rgba):
                self.obstacle_bodies.append(body)
                self.body_kind[body] = kind
        col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=robot_radius,
                                      height=ROBOT_COLLISION_HEIGHT, physicsClientId=cid)
        # No visual shape: the camera sits in front of the body and must not see it.
        self.robot = pb.createMultiBody(0, col, -1, [0, 0, ROBOT_COLLISION_HEIGHT / 2],
                                        physicsClientId=cid)
        self.robot_radius = robot_radius

    def add_team_robots(self, n: int) -> list[int]:
        """Bodies for a team's n robots (sim_bridge.team), parked until `place_team_robot`:
        each a cylinder of the robot's radius with a visual shape, so the other robots' IR rays
        and cameras meet it. They are not obstacles of the clearance probe: the team checks
        robot against robot as discs. A run of one robot never calls this."""
        cid = self.client
        r, h = self.robot_radius, TEAM_ROBOT_HEIGHT
        self.team_bodies: list[int] = []
        for k in range(n):
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=h,
                                          physicsClientId=cid)
            vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=r, length=h,
                                       rgbaColor=list(TEAM_ROBOT_RGBA), physicsClientId=cid)
            if col < 0 or vis < 0:
                raise SimError('PyBullet refused a team robot body')
            body = pb.createMultiBody(0, col, vis, self._team_parked(k), physicsClientId=cid)
            self.team_bodies.append(body)
            self.body_kind[body] = 'robot'
        return self.team_bodies

    @staticmethod
    def _team_parked(k: int) -> list[float]:
        """Where team robot k's body waits before it enters: far below, 10 m from the next."""
        return [10.0 * k, 0.0, TEAM_ROBOT_PARKED_Z]

    def place_team_robot(self, k: int, x: float, y: float) -> None:
        """Team robot k's body at (x, y) on the floor."""
        pb.resetBasePositionAndOrientation(self.team_bodies[k], [x, y, TEAM_ROBOT_HEIGHT / 2],
                                           [0, 0, 0, 1], physicsClientId=self.client)

    def park_probe(self) -> None:
        """The clearance probe out of sight and out of every ray's way (a team parks it
        after each query, so that no robot's IR meets another's probe)."""
        pb.resetBasePositionAndOrientation(self.robot, PROBE_PARKED, [0, 0, 0, 1],
                                           physicsClientId=self.client)

    # ------------------------------------------------------------------ queries

    def robot_clearance(self, x: float, y: float, *, horizon: float = 0.5) -> float:
        """Distance (m) from the robot's body at (x, y) to the nearest obstacle, capped at
        `horizon`; negative when penetrating. One getClosestPoints query per body."""
        cid = self.client
        pb.resetBasePositionAndOrientation(self.robot, [x, y, ROBOT_COLLISION_HEIGHT / 2],
                                           [0, 0, 0, 1], physicsClientId=cid)
        best = horizon
        for body in self.obstacle_bodies:
            for p in pb.getClosestPoints(self.robot, body, horizon, physicsClientId=cid):
                if p[CONTACT_DISTANCE] < best:
                    best = p[CONTACT_DISTANCE]
        if self.park_after_query:
            self.park_probe()
        return best

    def robot_collides(self, x: float, y: float, *, margin: float = 0.0) -> bool:
        """True when the robot at (x, y) would come closer than `margin` to any obstacle."""
        return self.robot_clearance(x, y, horizon=margin) < margin

    def cast_rays(self, starts: list[list[float]],
                  ends: list[list[float]]) -> list[tuple[int, float]]:
        """(hit body id or -1, hit fraction) of each ray; rays start inside the robot body,
        which Bullet does not report (a ray starting inside a convex shape misses it)."""
        res = pb.rayTestBatch(starts, ends, physicsClientId=self.client)
        return [(r[RAY_OBJECT_UID], r[RAY_HIT_FRACTION]) for r in res]

    def render(self, eye: list[float], target: list[float], *, width: int, height: int,
               vfov_deg: float, near: float, far: float,
               hide: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """RGB (h, w, 3) uint8 and linear depth (h, w) metres from a TinyRenderer image;
        `hide` is a body parked while it renders (a team robot's own, behind its camera)."""
        cid = self.client
        view = pb.computeViewMatrix(eye, target, [0, 0, 1], physicsClientId=cid)
        proj = pb.computeProjectionMatrixFOV(vfov_deg, width / height, near, far,
                                             physicsClientId=cid)
        # The collision probe (`self.robot`) stays where the last clearance query put it,
        # which the robot's free-disc shortcut leaves up to 0.3 m behind the robot; having
        # no visual shape, the TinyRenderer draws its collision cylinder in white, which it
        # shades to the victims' grey: a robot turning back saw a 2 m "person" at the near
        # clip plane (decoys world seed 0: 7 frames, one of them revived a decoy's node).
        # So it waits out of sight while the camera renders, and goes back where it was, so
        # that the IR rays meet it as if nothing had rendered (test_sim_odometry pins them).
        probe, orientation = pb.getBasePositionAndOrientation(self.robot, physicsClientId=cid)
        pb.resetBasePositionAndOrientation(self.robot, PROBE_PARKED, orientation,
                                           physicsClientId=cid)
        hidden = None
        if hide is not None:
            hidden = pb.getBasePositionAndOrientation(hide, physicsClientId=cid)
            pb.resetBasePositionAndOrientation(hide, [0.0, 0.0, TEAM_ROBOT_PARKED_Z - 100.0],
                                               hidden[1], physicsClientId=cid)
        try:
            img = pb.getCameraImage(width, height, view, proj, shadow=0,
                                    renderer=pb.ER_TINY_RENDERER,
                                    flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=cid)
        finally:
            pb.resetBasePositionAndOrientation(self.robot, probe, orientation,
                                               physicsClientId=cid)
            if hide is not None and hidden is not None:
                pb.resetBasePositionAndOrientation(hide, hidden[0], hidden[1],
                                                   physicsClientId=cid)
        rgb = np.asarray(img[IMAGE_RGB], dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
        d = np.asarray(img[IMAGE_DEPTH], dtype=np.float64).reshape(height, width)
        depth = far * near / (far - (far - near) * d)
        return rgb, depth

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Disconnect this client (idempotent)."""
        if getattr(self, 'client', -1) >= 0:
            with contextlib.suppress(pb.error):
                pb.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> PhysicsWorld:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()


def hfov_to_vfov(hfov_deg: float, width: int, height: int) -> float:
    """Vertical field of view (deg) of a pinhole camera with the given horizontal one."""
    return math.degrees(2 * math.atan(math.tan(math.radians(hfov_deg) / 2) * height / width))
