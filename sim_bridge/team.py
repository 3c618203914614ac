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
  tour goes to robot 1, who enters first, the next longest to robot 2, and so on. Then,
  where the world's goals split into the robots' shares in at most MAX_SPLITS ways, every
  split is tried, each share driven in its best order (`best_split`): the team's planned
  time is the latest end of a tour, robot k's starting (k - 1) * start_delay s late, and a
  split that ends it more than SPLIT_MARGIN_M of route sooner than the runs replaces them
  (the greedy order can put two persons who lie on opposite sides of the entrance next to
  each other, and a run then crosses the entrance between them). Every
  goal is visited by exactly one robot, every robot has at least one. A team of one keeps
  the world's own path (`world.plan_tour`, or the path a world file holds). In a cluttered
  world each person's goal is the leg straight at them its one-robot tour has (`tour_face`).
- **Controllers of their own** (`controllers`, one per robot: csom_mapper's frontier
  explorers, csom_mapper/evaluation/team.py). Each robot drives by its own; there are no
  tours and no way home. A robot waits outside while the entrance is not clear.
- **No avoidance.** The path controller drives its route and knows nothing of the others:
  where two robots meet, the drive slides one along the other where there is room (x only,
  y only, as along a wall) or holds it until the other has passed; two that meet head on in
  a corridor too narrow for both hold each other until the run's duration ends.
- **The way home** (`return_home`, off by default). Each tour ends with the way back to
  the entrance, the shortest path made as the legs to the goals are, after the split (the
  split weighs the tours without it). It is what a team over a radio that drops does: a
  robot brings what it found back into range of the base (a SubT robot returned to its
  comms node, or dropped one). A team of one refuses it: its tour is the world's own path.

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

from sim_bridge.controllers import Controller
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
    'best_split',
    'check_robots',
    'plan_team_tours',
    'robot_name',
    'robot_streams',
    'stirling2',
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
#: The most splits of the goals `plan_team_tours` tries one by one (any split into the
#: robots' shares); beyond it only the greedy order's runs (a 10 x 10 world's five persons
#: among four robots make 10 splits, a 14 x 14 world's eight 1,701, fifteen goals 42 million).
MAX_SPLITS: Final = 100_000
#: A split other than the greedy order's runs is taken only when it shortens the team's
#: planned time by more than this (m of route): beyond the difference between a grid path's
#: length and the simplified route a robot drives (some tenths of a metre).
SPLIT_MARGIN_M: Final = 1.0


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


def stirling2(n: int, k: int) -> int:
    """How many ways n goals split into k non-empty shares (a Stirling number of the second
    kind)."""
    row = [1] + [0] * k
    for _ in range(n):
        row = [0] + [j * row[j] + row[j - 1] for j in range(1, k + 1)]
    return row[k]


def best_split(start: Sequence[float], gap: Sequence[Sequence[float]], own: Sequence[float],
                robots: int, offset: float) -> tuple[float, list[list[int]]]:
    """The split of goals 0..g-1 into `robots` shares, each driven in its best order, with
    the least team time: the longest of k * offset + share k's route from the entrance, the
    shares longest first (robot 1 enters first). `start[a]` is the route from the entrance to
    goal a, `gap[a][b]` from a's end to b's start, `own[a]` a's own leg. Returns that time
    (m) and each share's goals in order, longest share first; ties keep the first found."""
    g = len(start)
    full = 1 << g
    inf = math.inf
    # route[mask][last]: the shortest route from the entrance through the goals of mask
    # ending at goal last (Held-Karp), back[mask][last] the goal before last
    route = [[inf] * g for _ in range(full)]
    back = [[-1] * g for _ in range(full)]
    for a in range(g):
        route[1 << a][a] = start[a] + own[a]
    for mask in range(1, full):
        row = route[mask]
        for last in range(g):
            here = row[last]
            if here == inf:
                continue
            for b in range(g):
                if not mask >> b & 1:
                    c = here + gap[last][b] + own[b]
                    if c < route[mask | 1 << b][b]:
                        route[mask | 1 << b][b] = c
                        back[mask | 1 << b][b] = last
    cost = [min(route[m]) if m else inf for m in range(full)]
    best_time, best_masks = inf, [full - 1]
    labels = [0] * g  # each goal's share: goal 0 in share 0, then a used share or the next

    def split(i: int, used: int) -> None:
        nonlocal best_time, best_masks
        if i == g:
            masks = [0] * robots
            for a, r in enumerate(labels):
                masks[r] |= 1 << a
            masks.sort(key=lambda m: -cost[m])
            team = max(cost[m] + k * offset for k, m in enumerate(masks))
            if team < best_time:
                best_time, best_masks = team, masks
            return
        for r in range(min(used + 1, robots)):
            if g - i - 1 >= robots - max(used, r + 1):  # enough goals left for every share
                labels[i] = r
                split(i + 1, max(used, r + 1))

    split(1, 1)
    shares = []
    for mask in best_masks:
        last = min(range(g), key=lambda a: route[mask][a])
        share: list[int] = []
        while mask:
            share.append(last)
            last, mask = back[mask][last], mask & ~(1 << last)
        shares.append(share[::-1])
    return best_time, shares


def plan_team_tours(spec: WorldSpec, robots: int, *, approach: float = 0.45,
                    clearance_margin: float = 0.06, resolution: float = 0.02,
                    face: float = 0.0, start_delay: float = START_DELAY_S,
                    speed: float = 0.3, return_home: bool = False) -> list[TeamTour]:
    """The world's goals split among `robots` tours by the rule of the module docstring
    (plan_tour's order cut into runs, or a better split of any shares), each leg as
    `plan_tour` makes it (a shortest path shortened by line of sight); the team's planned
    time counts robot k's entry delay, (k - 1) * `start_delay` s, at the path controller's
    `speed` (m/s). With `return_home` each route ends back at the entrance (the split is
    the same).

    WorldError when a goal cannot be reached or there are fewer goals than robots (a robot
    would have nothing to visit).
    """
    gt = GroundTruth(spec, resolution=resolution)
    inflate = spec.robot_radius + clearance_margin
    goals, names = tour_goals(gt, approach, face, inflate)
    if len(goals) < robots:
        raise WorldError(f'world {spec.name!r} has {len(goals)} goal(s) for {robots} robots: '
                         'a robot would have nothing to visit; ask for fewer robots')
    known: dict[tuple[Vec2, Vec2], float] = {}

    def length(a: Vec2, b: Vec2) -> float:
        """The shortest route from a to b, each searched once."""
        if (a, b) not in known:
            known[(a, b)] = gt.shortest_path_length(a, b, inflate=inflate)
        return known[(a, b)]

    # plan_tour's order: the nearest goal from the entrance, then from each goal's end
    order: list[int] = []
    gaps: list[float] = []  # path length to order[i] from the end of order[i - 1]
    here = spec.entrance
    todo = list(range(len(goals)))
    while todo:
        lengths = [length(here, goals[k][0]) for k in todo]
        j = int(np.argmin(lengths))
        order.append(todo.pop(j))
        gaps.append(lengths[j])
        here = goals[order[-1]][-1]
    start = [gaps[0], *(length(spec.entrance, goals[k][0]) for k in order[1:])]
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
    shares = [order[i:j] for i, j in runs]
    offset = start_delay * speed
    if robots > 1 and stirling2(g, robots) <= MAX_SPLITS:
        # any split of the goals, each share in its best order, against the runs' time
        runs_time = max(run_cost(*r) + k * offset for k, r in enumerate(runs))
        gap = [[0.0 if a == b else length(goals[order[a]][-1], goals[order[b]][0])
                for b in range(g)] for a in range(g)]
        split_time, split = best_split(start, gap, own, robots, offset)
        if split_time < runs_time - SPLIT_MARGIN_M:
            shares = [[order[i] for i in share] for share in split]
    out = []
    for share in shares:
        rounded = tuple(tour_route(gt, [goals[k] for k in share], [names[k] for k in share],
                                   inflate=inflate,
                                   simplify=spec.robot_radius + clearance_margin / 2,
                                   home=return_home))
        out.append(TeamTour(rounded, tuple(names[k] for k in share), _polyline_length(rounded)))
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
                 tours: Sequence[TeamTour] | None = None, return_home: bool = False,
                 controller: Controller | None = None,
                 controllers: Sequence[Controller] | None = None) -> None:
        self.world = world
        self.config = config = config or SimConfig()
        self.seed = int(seed)
        self.n = n = check_robots(robots)
        if not (math.isfinite(start_delay) and start_delay >= 0.0):
            raise SimConfigError(f'start_delay must be a number >= 0 (s), got {start_delay!r}')
        if return_home and n == 1:
            raise SimConfigError('return_home ends the tours of a team: give robots > 1 (one '
                                 "robot's tour is the world's own path)")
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
        if controller is not None and n > 1:
            raise SimConfigError('a controller given drives one robot: give robots 1, or '
                                 'one controller per robot (controllers)')
        if controllers is not None:
            if controller is not None or n == 1 or len(controllers) != n:
                raise SimConfigError(f'controllers: one per robot of a team ({n} robots, '
                                     f'{len(controllers)} controllers); one robot takes '
                                     'controller')
            if return_home or tours is not None:
                raise SimConfigError('controllers drive the team: no tours, no way home')
        if n == 1:
            # a controller given (the frontier explorer, csom_mapper/ros/live_goals.py) turns back
            # at its looks: the clearance probe is parked after each query, as
            # csom_mapper/pipeline/exploring.py's loop parks it
            physics = None if controller is None else PhysicsWorld(
                world, robot_radius=config.robot.radius, park_after_query=True)
            self.members.append(Simulation(world, config, seed, controller=controller,
                                           physics=physics))
            self.entered_ns[0] = 0
            return
        if config.controller == 'path' and controllers is None:
            self.tours = list(tours) if tours is not None else plan_team_tours(
                world, n, face=tour_face(world), start_delay=start_delay, speed=config.speed,
                return_home=return_home)
            if len(self.tours) != n:
                raise SimConfigError(f'{len(self.tours)} tours for {n} robots')
        # explorers turn back at their looks: the clearance probe parked after each query
        self.physics = physics = PhysicsWorld(world, robot_radius=config.robot.radius,
                                              park_after_query=controllers is not None)
        try:
            physics.add_team_robots(n)
            for k in range(n):
                view = RobotView(physics, k)
                path = None if self.tours is None else self.tours[k].route
                sim = Simulation(world, config, seed, streams=robot_streams(seed, k + 1),
                                 physics=view, path=path,  # type: ignore[arg-type]  # duck
                                 controller=None if controllers is None else controllers[k])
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
