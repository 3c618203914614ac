"""Several robots in one world: one PyBullet client, a `Simulation` per robot, stepped in turn.

Robot 1 of a team is the run of one robot: its generators spawn from `SeedSequence(seed)`
as `Simulation`'s do, and a team of one is that `Simulation` itself, so `robots=1` gives
today's frames to the bit. Robot k > 1 spawns the same eleven streams from
`SeedSequence(seed, spawn_key=(TEAM_SPAWN_KEY, k))`: its own GPS, IMU, IR, camera,
odometry and fault noise, independent of robot 1's and of each other's, the same for a seed.

How they share the world (`robots` > 1):

- **Bodies.** Each robot has a blue cylinder body (physics.TEAM_ROBOT_HEIGHT, the robot's
  radius) at its pose, so another robot's IR rays stop on it and another's camera sees it
  (and not what it hides; blue is no person's grey). A robot's own rays start inside its own
  body, which Bullet does not report, and its body is parked while its own camera renders.
  The drive's collision check also refuses a move that brings two bodies closer than
  twice the radius plus `collision_margin` (discs, checked exactly each step); the shared
  clearance probe is parked after every query so no robot's rays meet it.
- **Turns.** In every 10 ms step the robots sense and move in order, robot 1 first: robot
  k sees robots 1..k-1 where this step's moves put them.
- **Entry.** Every robot starts at the entrance. Robot k enters no earlier than
  `(k - 1) * start_delay` s (START_DELAY_S, 5 s, by default: at the path controller's 0.3
  m/s the one before is some 1.5 m in), and only when the entrance is clear of every body
  already in (`ENTRANCE_CLEARANCE`); until then it is nowhere: parked, no frames. Its
  odometry starts at its entry.
- **Tours.** With the path controller the world's goals (a place in front of every victim,
  two views of every decoy: `world.tour_goals`) are shared out by `plan_team_tours`, route
  first, split second: the goals in `plan_tour`'s order (the nearest goal from the entrance,
  then the nearest from there, by true path length) are cut into one run of consecutive
  goals per robot, the cuts chosen (exhaustively, by dynamic programming) so that the
  longest tour, from the entrance through its run, is as short as it can be; the longest
  tour goes to robot 1, who enters first, the next longest to robot 2, and so on. Every
  goal is visited by exactly one robot, every robot has at least one. A team of one keeps
  the world's own path (`world.plan_tour`, or the path a world file holds). In a cluttered
  world each person's goal is the leg straight at them its one-robot tour has (`tour_face`).
- **No avoidance.** The path controller drives its route and knows nothing of the others:
  where two robots meet, the drive slides one along the other where there is room (x only,
  y only, as along a wall) or holds it until the other has passed; two that meet head on in
  a corridor too narrow for both hold each other until the run's duration ends.

Robots never talk here: no radio, no shared map. Those are csom_mapper's (docs/team.md).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Final

import numpy as np

from sim_bridge.decoys import FACE_LENGTH
from sim_bridge.errors import SimConfigError, WorldError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.physics import PhysicsWorld
from sim_bridge.robot import Pose2D
from sim_bridge.sim import NS_PER_S, SensorFrame, SimConfig, Simulation
from sim_bridge.world import tour_goals, tour_route
from sim_bridge.world_spec import Vec2, WorldSpec

__all__ = [
    'ENTRANCE_CLEARANCE',
    'MAX_ROBOTS',
    'START_DELAY_S',
    'TEAM_SPAWN_KEY',
    'WALL_THICKNESS_M',
    'RobotView',
    'TeamSimulation',
    'TeamTour',
    'check_robots',
    'plan_team_tours',
    'robot_name',
    'robot_streams',
    'tour_face',
    'wall_counter',
]

#: The most robots one world takes: each renders its own camera every frame, so the run
#: slows in proportion; eight already share a 10 x 10 world's five victims out thinly.
MAX_ROBOTS: Final = 8
#: Robot k enters no earlier than (k - 1) times this (s).
START_DELAY_S: Final = 5.0
#: A robot enters only when every body already in is this far (m) beyond touching its own.
ENTRANCE_CLEARANCE: Final = 0.05
#: The first spawn-key element of robot k > 1's seed root (beyond Simulation's 11 streams).
TEAM_SPAWN_KEY: Final = 1000


def robot_name(k: int) -> str:
    """The namespace and TF prefix of robot k (1-based): 'robot_1', 'robot_2', ..."""
    return f'robot_{k}'


def check_robots(robots: object) -> int:
    """The number of robots as an int in 1..MAX_ROBOTS, else SimConfigError saying why."""
    if isinstance(robots, bool) or not isinstance(robots, (int, np.integer)):
        raise SimConfigError(f'robots must be a whole number from 1 to {MAX_ROBOTS}, '
                             f'got {robots!r}')
    n = int(robots)
    if not 1 <= n <= MAX_ROBOTS:
        raise SimConfigError(f'robots must be from 1 to {MAX_ROBOTS} (one world takes at most '
                             f'{MAX_ROBOTS}), got {n}')
    return n


def tour_face(spec: WorldSpec) -> float:
    """`plan_tour`'s `face` for a world's team tours: the cluttered generator's tours end each
    person's way with a leg straight at them (sim_bridge.cluttered), the others have none."""
    return FACE_LENGTH if spec.description.startswith('generate_cluttered_world(') else 0.0


def robot_streams(seed: int, k: int) -> np.random.SeedSequence:
    """The seed root of robot k (1-based): the run's own for robot 1, a spawn of it beyond
    Simulation's streams for the others (module docstring)."""
    if k == 1:
        return np.random.SeedSequence(int(seed))
    return np.random.SeedSequence(int(seed), spawn_key=(TEAM_SPAWN_KEY, k))


@dataclass(frozen=True, slots=True)
class TeamTour:
    """One robot's share: its route from the entrance, the goals it visits (their names,
    in order) and the route's length (m)."""

    route: tuple[Vec2, ...]
    goals: tuple[str, ...]
    length: float


def _polyline_length(points: Sequence[Vec2]) -> float:
    return sum(math.hypot(bx - ax, by - ay)
               for (ax, ay), (bx, by) in itertools.pairwise(points))


def plan_team_tours(spec: WorldSpec, robots: int, *, approach: float = 0.45,
                    clearance_margin: float = 0.06, resolution: float = 0.02,
                    face: float = 0.0) -> list[TeamTour]:
    """The world's goals split among `robots` tours by the rule of the module docstring
    (plan_tour's order cut into runs), each leg as `plan_tour` makes it (a shortest path
    shortened by line of sight).

    WorldError when a goal cannot be reached or there are fewer goals than robots (a robot
    would have nothing to visit).
    """
    gt = GroundTruth(spec, resolution=resolution)
    inflate = spec.robot_radius + clearance_margin
    goals, names = tour_goals(gt, approach, face, inflate)
    if len(goals) < robots:
        raise WorldError(f'world {spec.name!r} has {len(goals)} goal(s) for {robots} robots: '
                         'a robot would have nothing to visit; ask for fewer robots')
    # plan_tour's order: the nearest goal from the entrance, then from each goal's end
    order: list[int] = []
    gaps: list[float] = []  # path length to order[i] from the end of order[i - 1]
    here = spec.entrance
    todo = list(range(len(goals)))
    while todo:
        lengths = [gt.shortest_path_length(here, goals[k][0], inflate=inflate) for k in todo]
        j = int(np.argmin(lengths))
        order.append(todo.pop(j))
        gaps.append(lengths[j])
        here = goals[order[-1]][-1]
    start = [gaps[0], *(gt.shortest_path_length(spec.entrance, goals[k][0], inflate=inflate)
                        for k in order[1:])]
    own = [_polyline_length(goals[k]) for k in order]

    def run_cost(i: int, j: int) -> float:
        """Length of a tour from the entrance through order[i:j]."""
        return start[i] + sum(own[i:j]) + sum(gaps[i + 1:j])

    g = len(order)
    # best[m][j]: the least longest tour of order[:j] cut into m runs; cut[m][j] its last cut
    best = [[math.inf] * (g + 1) for _ in range(robots + 1)]
    cut = [[0] * (g + 1) for _ in range(robots + 1)]
    best[0][0] = 0.0
    for m in range(1, robots + 1):
        for j in range(m, g + 1):
            for i in range(m - 1, j):
                c = max(best[m - 1][i], run_cost(i, j))
                if c < best[m][j]:
                    best[m][j], cut[m][j] = c, i
    runs: list[tuple[int, int]] = []
    j = g
    for m in range(robots, 0, -1):
        runs.append((cut[m][j], j))
        j = cut[m][j]
    runs.reverse()
    # the longest tour to the robot that enters first
    runs.sort(key=lambda r: -run_cost(*r))
    out = []
    for i, j in runs:
        rounded = tuple(tour_route(gt, [goals[k] for k in order[i:j]],
                                   [names[k] for k in order[i:j]], inflate=inflate,
                                   simplify=spec.robot_radius + clearance_margin / 2))
        out.append(TeamTour(rounded, tuple(names[k] for k in order[i:j]),
                            _polyline_length(rounded)))
    return out


class RobotView:
    """Team robot k's side of the shared PhysicsWorld, what its drive and sensors call: the
    clearance probe parked after each query, its own body hidden from its own camera."""

    def __init__(self, physics: PhysicsWorld, k: int) -> None:
        self.physics = physics
        self.world = physics.world
        self.robot_radius = physics.robot_radius
        self.body = physics.team_bodies[k]

    def robot_clearance(self, x: float, y: float, *, horizon: float = 0.5) -> float:
        """The static world's clearance at (x, y) (PhysicsWorld.robot_clearance)."""
        try:
            return self.physics.robot_clearance(x, y, horizon=horizon)
        finally:
            self.physics.park_probe()

    def robot_collides(self, x: float, y: float, *, margin: float = 0.0) -> bool:
        """True when the body at (x, y) would come closer than `margin` to an obstacle."""
        return self.robot_clearance(x, y, horizon=margin) < margin

    def cast_rays(self, starts: list[list[float]],
                  ends: list[list[float]]) -> list[tuple[int, float]]:
        """PhysicsWorld.cast_rays: walls, rubble, persons, decoys and the other robots."""
        return self.physics.cast_rays(starts, ends)

    def render(self, eye: list[float], target: list[float], *, width: int, height: int,
               vfov_deg: float, near: float, far: float) -> tuple[np.ndarray, np.ndarray]:
        """PhysicsWorld.render with this robot's own body out of the picture."""
        return self.physics.render(eye, target, width=width, height=height, vfov_deg=vfov_deg,
                                   near=near, far=far, hide=self.body)

    def close(self) -> None:
        """Nothing: the team closes the shared world."""


class TeamSimulation:
    """`robots` robots in one world (module docstring); `step()` returns each robot's frame
    (None while it waits to enter), `run(duration_s)` yields those lists."""

    def __init__(self, world: WorldSpec, config: SimConfig | None = None, seed: int = 0, *,
                 robots: int = 1, start_delay: float = START_DELAY_S,
                 tours: Sequence[TeamTour] | None = None) -> None:
        self.world = world
        self.config = config = config or SimConfig()
        self.seed = int(seed)
        self.n = n = check_robots(robots)
        if not (math.isfinite(start_delay) and start_delay >= 0.0):
            raise SimConfigError(f'start_delay must be a number >= 0 (s), got {start_delay!r}')
        self.dt_ns = config.dt_ns
        self.dt = config.dt_ns / NS_PER_S
        self.step_count = 0
        self.members: list[Simulation] = []
        self.tours: list[TeamTour] | None = None
        self.physics: PhysicsWorld | None = None
        delay_steps = round(start_delay * NS_PER_S / config.dt_ns)
        self.entry_step = [k * delay_steps for k in range(n)]
        self.entered_ns: list[int | None] = [None] * n
        self.done_ns: list[int | None] = [None] * n
        if n == 1:
            self.members.append(Simulation(world, config, seed))
            self.entered_ns[0] = 0
            return
        if config.controller == 'path':
            self.tours = list(tours) if tours is not None else plan_team_tours(
                world, n, face=tour_face(world))
            if len(self.tours) != n:
                raise SimConfigError(f'{len(self.tours)} tours for {n} robots')
        self.physics = physics = PhysicsWorld(world, robot_radius=config.robot.radius)
        try:
            physics.add_team_robots(n)
            for k in range(n):
                view = RobotView(physics, k)
                path = None if self.tours is None else self.tours[k].route
                sim = Simulation(world, config, seed, streams=robot_streams(seed, k + 1),
                                 physics=view, path=path)  # type: ignore[arg-type]  # duck
                sim.robot.blocked_by = self._blocker(k)
                self.members.append(sim)
        except Exception:
            physics.close()
            raise
        self._enter(0)

    def _others(self, k: int) -> list[Pose2D]:
        return [m.robot.pose for i, m in enumerate(self.members)
                if i != k and self.entered_ns[i] is not None]

    def _blocker(self, k: int) -> Callable[[float, float], bool]:
        """Robot k's `blocked_by`: its body at (x, y) would touch another's."""
        limit = 2.0 * self.config.robot.radius + self.config.robot.collision_margin

        def blocked(x: float, y: float) -> bool:
            return any(math.hypot(x - p.x, y - p.y) < limit for p in self._others(k))
        return blocked

    def _enter(self, k: int) -> None:
        m = self.members[k]
        m.step_count = self.step_count
        self.entered_ns[k] = self.step_count * self.dt_ns
        assert self.physics is not None
        p = m.robot.pose
        self.physics.place_team_robot(k, p.x, p.y)

    def _entrance_clear(self, k: int) -> bool:
        p = self.members[k].robot.pose
        limit = 2.0 * self.config.robot.radius + ENTRANCE_CLEARANCE
        return all(math.hypot(p.x - o.x, p.y - o.y) >= limit for o in self._others(k))

    @property
    def stamp_ns(self) -> int:
        """Sim time of the next step (ns)."""
        return self.step_count * self.dt_ns

    @property
    def done(self) -> bool:
        """True once every robot has entered and its controller is done."""
        return all(t is not None for t in self.done_ns)

    def step(self) -> list[SensorFrame | None]:
        """Every robot in turn: enter if due and clear, sense, move. Its frame or None."""
        if self.n == 1:
            m = self.members[0]
            frame = m.step()
            if m.done and self.done_ns[0] is None:
                self.done_ns[0] = m.stamp_ns
            self.step_count = m.step_count
            return [frame]
        assert self.physics is not None
        frames: list[SensorFrame | None] = []
        for k, m in enumerate(self.members):
            if self.entered_ns[k] is None:
                if self.step_count < self.entry_step[k] or not self._entrance_clear(k):
                    frames.append(None)
                    continue
                self._enter(k)
            frame = m.step()
            p = m.robot.pose
            self.physics.place_team_robot(k, p.x, p.y)
            if m.done and self.done_ns[k] is None:
                self.done_ns[k] = m.stamp_ns
            frames.append(frame)
        self.step_count += 1
        return frames

    def run(self, duration_s: float, *,
            stop_when_done: bool = False) -> Iterator[list[SensorFrame | None]]:
        """Yield each step's frames for the next `duration_s` s of sim time (whole steps)."""
        n = round(duration_s * NS_PER_S / self.dt_ns)
        for _ in range(n):
            if stop_when_done and self.done:
                return
            yield self.step()

    def close(self) -> None:
        """Release the PyBullet client(s)."""
        for m in self.members:
            m.close()
        if self.physics is not None:
            self.physics.close()

    def __enter__(self) -> TeamSimulation:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


#: the generated worlds' wall thickness (sim_bridge.world.generate_world): a segment's
#: length inside the footprints over it is the walls it crosses, for the radio's range model
WALL_THICKNESS_M: Final = 0.1


def wall_counter(gt: GroundTruth) -> Callable[[tuple[float, float, float],
                                               tuple[float, float, float]], float]:
    """The walls between two points of `gt`'s world (their segment's length inside the
    footprints over WALL_THICKNESS_M), the link model's wall count (core/team_radio.py)."""

    def walls(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
        return gt.segment_inside_length(a[:2], b[:2]) / WALL_THICKNESS_M

    return walls
