"""Frontier places from the map's evidence, and the next goal of a robot that explores.

The map keeps the cells the robot's body swept and the cells its IR hit
(csom_mapper.core.evidence_grid), not the IR's free rays, so the frontiers are found from
the waypoints: a waypoint whose neighbourhood in some direction was neither driven nor seen
blocked is a way into the unknown. The rule, with the defaults of `FrontierParams`:

- Probe: from the robot's position, from each waypoint with a trusted route from the
  robot's waypoint, and from points every `origin_spacing` (0.25 m) along each trusted edge
  between two waypoints (the driven way, where the nodes lie up to a metre apart), and from
  the swept band away from those (one swept cell per `origin_spacing` square, farther than
  that from them: the tip of a drive that turned back within the insertion distance of its
  last waypoint, the side of a wide sweep; reached from the origin within `probe_range`
  with the shortest route whose straight way to it stays in the band), a ray in each of
  `directions` (16) directions at equal angles from east, sampled every `probe_step`
  (0.1 m) out to `probe_range` (1.2 m).
- Frontier point: the ray's first sample farther than `explored_radius` (0.35 m) from the
  centre of every swept cell, if no sample up to it, nor on past it for `depth` (0.3 m),
  lies closer than `block_radius` (0.1 m, the robot's radius) to a seen obstacle (a hit cell
  the robot never swept), and the point itself is `point_clearance` (0.15 m) clear of them:
  a way between obstacles as narrow as 0.3 m stays open, a corner the robot's body cannot
  reach does not, nor does the strip of floor between the swept band and a wall seen just
  beyond it (the side of a passage wider than the band: nothing lies behind it).
- Gain: the unknown area (m^2) around p: the points of a square lattice of `gain_spacing`
  (0.1 m) within `gain_radius` (0.5 m) of p that are farther than `explored_radius` from
  every swept cell and farther than `block_radius` from every seen obstacle, times the area of
  one lattice cell. A point gaining less than `min_gain` (0.1 m^2) is no frontier.
- Route: from the robot straight to a waypoint it can drive to (its own, or one within the
  insertion distance whose straight way from it stays in the swept band: the one that
  makes the route shortest), then the trusted route to the ray's origin (an edge's point
  through the end nearer by route, a band's point through the origin it is reached from),
  plus the ray out to the point; from the robot itself, the ray alone. The goal's way is
  the route's points from the robot, without a leading one it is past (nearer to the next
  one than that one is, and the straight way there stays in the band).
- Cost = route length - `gain_weight` (2 m per m^2) x gain; the frontiers come lowest cost
  first (ties: the lower waypoint id, then the lower probe index). A frontier closer than
  `merge_radius` (0.3 m) to a cheaper one is that one.

`FrontierPlanner.next_goal` keeps its goal while the goal is still a frontier and the robot
gets closer to it: the way still to go (the goal's path from the robot, the straight line
once within `probe_range`) falls by `progress_step` (0.1 m) at least once every
`progress_timeout` (15 s). A goal without progress is paused: no frontier within
`merge_radius` of it is chosen for `retry_after` s while another is left (by default for
ever: a goal retried is most often one behind a wall that the robot cannot reach, and it
comes back again and again, taking the time the rest of the building needs). `drop` drops
the goal for good (the robot saw it closed). A goal reached (within `reached_radius`,
0.2 m) or no longer a frontier gives way to the cheapest frontier. With no frontier left the
planner is `finished`. In a team (csom_mapper/core/team_goals.py) no goal is chosen near
one another robot keeps (`avoid`), nor, while there is another, near where others drove
(`seen`); a goal held there is given up. explore_lite's rule is the same shape
(cost = potential_scale x distance - gain_scale x frontier size, a goal dropped after
progress_timeout 30 s); here the distance is a route over the map's trusted graph and the
gain an area.

With IR of 0.4 m a robot driving down the middle of a 1 m passage does not see the side
walls, so the sides of every passage look open until the robot turns to them: the
frontiers are confirmed or closed by looking, which the controller does on its way.

Deterministic: no randomness, no iteration over sets; scipy's k-d tree answers the distance
questions exactly.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from csom_mapper.core.evidence_grid import Grid
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM

__all__ = ['Frontier', 'FrontierParams', 'FrontierPlanner', 'find_frontiers']

_Points = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class FrontierParams:
    """The frontier rule's distances (m), gain (m^2), weight (m per m^2) and times (s); see
    the module docstring for each one's part and default."""

    probe_step: float = 0.1
    probe_range: float = 1.2
    depth: float = 0.3
    directions: int = 16
    origin_spacing: float = 0.25
    explored_radius: float = 0.35
    block_radius: float = 0.1
    point_clearance: float = 0.15
    gain_radius: float = 0.5
    gain_spacing: float = 0.1
    min_gain: float = 0.1
    merge_radius: float = 0.3
    gain_weight: float = 2.0
    progress_step: float = 0.1
    progress_timeout: float = 15.0
    retry_after: float = math.inf
    reached_radius: float = 0.2

    def __post_init__(self) -> None:
        for name in ('probe_step', 'probe_range', 'origin_spacing', 'explored_radius',
                     'gain_radius', 'gain_spacing', 'merge_radius', 'progress_step',
                     'progress_timeout', 'reached_radius'):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f'{name} must be a positive number, got {value!r}')
        if not self.retry_after > 0:  # inf: a goal without progress is dropped for good
            raise ValueError(f'retry_after must be > 0 s, got {self.retry_after!r}')
        for name in ('block_radius', 'point_clearance', 'min_gain', 'gain_weight', 'depth'):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ValueError(f'{name} must be >= 0, got {value!r}')
        if not (isinstance(self.directions, int) and 1 <= self.directions <= 64):
            raise ValueError(f'directions must be an integer in 1..64, got {self.directions!r}')


@dataclass(frozen=True, slots=True)
class Frontier:
    """A frontier place: its point, the waypoint its route ends at, its probe's index (origin
    x directions + direction), its gain (m^2), the route (node ids from the robot's waypoint
    to that waypoint), its length with the way on to the point (m), its cost, and the route
    as points from the robot's position to the frontier."""

    point: tuple[float, float]
    waypoint: int
    direction: int
    gain: float
    route: tuple[int, ...]
    route_length: float
    cost: float
    path: tuple[tuple[float, float], ...] = field(default=())


def _centres(cells: Sequence[Sequence[int]], size: float) -> _Points:
    """The centres (x, y) of grid cells (i, j, ...)."""
    if not cells:
        return np.zeros((0, 2))
    ij = np.array([(c[0], c[1]) for c in cells], dtype=float)
    out: _Points = (ij + 0.5) * size
    return out


def _far_from(tree: cKDTree | None, points: _Points, radius: float) -> npt.NDArray[np.bool_]:
    """Whether each point lies farther than `radius` from every point of the tree."""
    if tree is None or radius <= 0 or not len(points):
        return np.ones(len(points), dtype=bool)
    distances, _ = tree.query(points, k=1, distance_upper_bound=radius)
    return np.asarray(distances >= radius)


def _lattice(params: FrontierParams) -> _Points:
    """The gain lattice's offsets from a probe point (within gain_radius)."""
    s, r = params.gain_spacing, params.gain_radius
    n = math.floor(r / s)
    grid = np.arange(-n, n + 1, dtype=float) * s
    xs, ys = np.meshgrid(grid, grid, indexing='ij')
    offsets = np.column_stack([xs.ravel(), ys.ravel()])
    out: _Points = offsets[np.hypot(offsets[:, 0], offsets[:, 1]) <= r + 1e-9]
    return out


def start_waypoint(som: ConstructiveSOM, position: Sequence[float]) -> int:
    """The robot's waypoint: the map's last one (where the robot is) when it lies within the
    link radius of `position`, else the waypoint nearest to it."""
    x, y = float(position[0]), float(position[1])
    last = som.last_waypoint
    if last is not None:
        lx, ly, _ = som.node(last).position
        if math.hypot(lx - x, ly - y) <= som.params.link_radius:
            return last
    return som.nearest_waypoint_id((x, y, 0.0))


class _Routes:
    """Routes from a robot: over the trusted graph from the best of the waypoints it can drive
    to straight (its own, and those within the insertion distance whose straight way from it
    stays in the swept band), the straight way counted; per node its length and start."""

    def __init__(self, som: ConstructiveSOM, position: tuple[float, float], start: int) -> None:
        x, y = position
        grid = som.evidence
        reach2 = som.params.waypoint_insertion_distance ** 2
        starts = [start]
        for n in som.nodes:
            if n.kind is NodeClass.WAYPOINT and n.id != start:
                nx, ny, _ = n.position
                if (nx - x) ** 2 + (ny - y) ** 2 <= reach2 and grid.cell > 0 \
                        and not grid.blocked(x, y, nx, ny, swept=True):
                    starts.append(n.id)
        self.starts = starts
        self.predecessors: list[npt.NDArray[np.int32]] = []
        totals = []
        for node in starts:
            distances, predecessors = som.shortest_from(node)
            nx, ny, _ = som.node(node).position
            totals.append(np.asarray(distances, dtype=float) + math.hypot(nx - x, ny - y))
            self.predecessors.append(predecessors)
        stacked = np.vstack(totals)
        self.choice = np.argmin(stacked, axis=0)  # ties: the earlier start, the robot's own first
        self.distances: npt.NDArray[np.float64] = stacked[self.choice,
                                                          np.arange(stacked.shape[1])]

    def route(self, node: int) -> list[int]:
        """The node ids from the chosen start to `node` (which has a route)."""
        k = int(self.choice[node])
        start, predecessors = self.starts[k], self.predecessors[k]
        route = [node]
        while route[-1] != start:
            route.append(int(predecessors[route[-1]]))
        route.reverse()
        return route


def _origins(som: ConstructiveSOM, distances: npt.NDArray[np.float64],
             spacing: float) -> list[tuple[float, float, int, float]]:
    """Where probes start: (x, y, the node the route reaches it through, the length from that
    node): every waypoint with a route, then points every `spacing` m along each trusted edge
    between two waypoints, through the end with the shorter route (the lower id on a tie)."""
    nodes = som.nodes
    out = [(n.position[0], n.position[1], n.id, 0.0) for n in nodes
           if n.kind is NodeClass.WAYPOINT and math.isfinite(float(distances[n.id]))]
    for e in som.trusted_edges():
        a, b = nodes[e.a], nodes[e.b]
        if a.kind is not NodeClass.WAYPOINT or b.kind is not NodeClass.WAYPOINT:
            continue
        da, db = float(distances[e.a]), float(distances[e.b])
        if not (math.isfinite(da) or math.isfinite(db)):
            continue
        (ax, ay, _), (bx, by, _) = a.position, b.position
        length = math.hypot(bx - ax, by - ay)
        n = int(length // spacing)
        for k in range(1, n):
            t = k / n
            via_a, via_b = da + t * length, db + (1 - t) * length
            node, extra = (e.a, t * length) if via_a <= via_b else (e.b, (1 - t) * length)
            out.append((ax + t * (bx - ax), ay + t * (by - ay), node, extra))
    return out


def _band_origins(grid: Grid, swept: Sequence[tuple[int, int]],
                  routed: list[tuple[float, float, int, float]],
                  distances: npt.NDArray[np.float64], spacing: float, reach: float
                  ) -> list[tuple[float, float, int, float, tuple[float, float]]]:
    """Probe origins in the swept band away from the graph: one swept cell per square of
    `spacing` (the one nearest the square's centre) farther than `spacing` from every origin
    of `routed`, reached from the routed origin within `reach` with the shortest route whose
    straight way to it stays in the band; as (x, y, node, length from node, that origin)."""
    cell = float(grid.cell)
    if not swept or not routed:
        return []
    k = max(1, round(spacing / cell))
    ij = np.array([(c[0], c[1]) for c in swept], dtype=np.int64)
    squares = np.floor_divide(ij, k)
    offset = (ij - squares * k + 0.5) - 0.5 * k  # the cell centre from its square's, in cells
    d2 = offset[:, 0] ** 2 + offset[:, 1] ** 2
    order = np.lexsort((ij[:, 1], ij[:, 0], d2, squares[:, 1], squares[:, 0]))
    ranked = squares[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(ranked[1:] != ranked[:-1], axis=1)
    chosen = (ij[order[first]] + 0.5) * cell
    routed_xy = np.array([(o[0], o[1]) for o in routed], dtype=float)
    tree = cKDTree(routed_xy)
    chosen = chosen[_far_from(tree, chosen, spacing)]
    out: list[tuple[float, float, int, float, tuple[float, float]]] = []
    for bx, by in chosen:
        x, y = float(bx), float(by)
        ways = sorted((float(distances[routed[i][2]]) + routed[i][3]
                       + math.hypot(x - routed[i][0], y - routed[i][1]), i)
                      for i in tree.query_ball_point((x, y), reach))
        for length, index in ways:
            ox, oy, node, _ = routed[index]
            if not grid.blocked(ox, oy, x, y, swept=True):
                out.append((x, y, node, length - float(distances[node]), (ox, oy)))
                break
    return out


def find_frontiers(som: ConstructiveSOM, position: Sequence[float],
                   params: FrontierParams | None = None, *,
                   exclude: Sequence[tuple[float, float]] = ()) -> list[Frontier]:
    """Every frontier of the map seen from a robot at `position` (x, y; m, map frame), cheapest
    first (the module docstring's rule); none within merge_radius of a point of `exclude`."""
    p = params or FrontierParams()
    x0, y0 = float(position[0]), float(position[1])
    start = start_waypoint(som, (x0, y0))
    routes = _Routes(som, (x0, y0), start)
    distances = routes.distances
    grid = som.evidence
    cell = float(grid.cell)
    swept = grid.swept_cells()
    swept_set = set(swept)
    walls = [c for c in grid.obstacles() if (c[0], c[1]) not in swept_set] if cell > 0 else []
    swept_xy = _centres(swept, cell) if cell > 0 else np.zeros((0, 2))
    walls_xy = _centres(walls, cell)
    swept_tree = cKDTree(swept_xy) if len(swept_xy) else None
    walls_tree = cKDTree(walls_xy) if len(walls_xy) else None

    # the robot itself first: its probes need no route
    routed = _origins(som, distances, p.origin_spacing)
    band = _band_origins(grid, swept, routed, distances, p.origin_spacing, p.probe_range) \
        if cell > 0 else []
    origins = [(x0, y0, start, 0.0), *routed, *((b[0], b[1], b[2], b[3]) for b in band)]
    # each origin's way from its route's node: none (the robot), the origin, or the routed
    # origin a band origin is reached from and the origin
    ways: list[tuple[tuple[float, float], ...]] = [(), *(((o[0], o[1]),) for o in routed),
                                                   *((b[4], (b[0], b[1])) for b in band)]
    origin_xy = np.array([(o[0], o[1]) for o in origins], dtype=float)
    angles = 2 * math.pi * np.arange(p.directions) / p.directions
    unit = np.column_stack([np.cos(angles), np.sin(angles)])
    n_reach = math.floor(p.probe_range / p.probe_step + 1e-9)
    n_depth = round(p.depth / p.probe_step)
    steps = np.arange(1, n_reach + n_depth + 1) * p.probe_step
    n_probes, n_steps = len(origins) * p.directions, len(steps)
    # sample [probe, k]: origin probe // directions, direction probe % directions, step k
    samples = (origin_xy[:, None, None, :] + steps[None, None, :, None]
               * unit[None, :, None, :]).reshape(-1, 2)
    unexplored = _far_from(swept_tree, samples, p.explored_radius).reshape(n_probes, n_steps)
    unexplored[:, n_reach:] = False  # a frontier point lies within probe_range
    near_wall = ~_far_from(walls_tree, samples, p.block_radius).reshape(n_probes, n_steps)
    first = np.argmax(unexplored, axis=1)
    rows = np.arange(n_probes)
    # open up to the point and `depth` on past it: a way, not the strip before a seen wall
    clear_to = np.minimum(first + n_depth, n_steps - 1)
    reach = unexplored[rows, first] & ~np.cumsum(near_wall, axis=1).astype(bool)[rows, clear_to]
    points = samples.reshape(n_probes, n_steps, 2)[rows, first]
    reach &= _far_from(walls_tree, points, p.point_clearance)
    lattice = _lattice(p)
    area = p.gain_spacing ** 2
    found: list[Frontier] = []
    for index in np.nonzero(reach)[0]:
        k = int(index)
        o = k // p.directions
        w, to_origin = origins[o][2], origins[o][3]
        leg = float(steps[first[k]])
        px, py = (float(v) for v in samples[k * n_steps + int(first[k])])
        around = lattice + np.array([px, py])
        unknown = _far_from(swept_tree, around, p.explored_radius)
        unknown &= _far_from(walls_tree, around, p.block_radius)
        gain = float(np.count_nonzero(unknown)) * area
        if gain < p.min_gain:
            continue
        length = leg if o == 0 else float(distances[w]) + to_origin + leg
        found.append(Frontier((px, py), w, k, gain, (), length,
                              length - p.gain_weight * gain, ways[o]))
    found.sort(key=lambda f: (f.cost, f.waypoint, f.direction))
    kept: list[Frontier] = []
    r2 = p.merge_radius ** 2
    for f in found:
        fx, fy = f.point
        if any((fx - ex) ** 2 + (fy - ey) ** 2 < r2 for ex, ey in exclude):
            continue
        if any((fx - g.point[0]) ** 2 + (fy - g.point[1]) ** 2 < r2 for g in kept):
            continue
        kept.append(f)
    return [_with_route(som, f, start, routes, (x0, y0)) for f in kept]


def _with_route(som: ConstructiveSOM, f: Frontier, start: int, routes: _Routes,
                position: tuple[float, float]) -> Frontier:
    """The frontier with its route's node ids and points: the robot's position, the route's
    nodes but those the robot is past, the ray's origin, the point."""
    route = [start] if not f.path else routes.route(f.waypoint)
    if not f.path:  # probed from the robot itself
        points = [position, f.point]
    else:
        nodes = [som.node(i).position[:2] for i in route]
        for way in f.path:  # the ray's origin, after the routed origin a band origin is from
            if math.dist(way, nodes[-1]) > 1e-9:
                nodes.append(way)
        nodes.append(f.point)
        # a leading point the robot is past (it is nearer to the next one than that point is,
        # and its straight way there stays in the swept band, or for the frontier point
        # passes no seen obstacle) is left out: the robot does not turn back to the node it
        # is leaving, nor cut across a wall the route goes round
        grid = som.evidence
        x, y = position
        while len(nodes) > 1 and math.dist(position, nodes[1]) <= math.dist(nodes[0], nodes[1]) \
                and not (grid.cell > 0 and grid.blocked(x, y, nodes[1][0], nodes[1][1],
                                                         swept=len(nodes) > 2)):
            nodes.pop(0)
        points = [position, *nodes]
    path = tuple((float(a), float(b)) for a, b in points)
    return Frontier(f.point, f.waypoint, f.direction, f.gain, tuple(route), f.route_length,
                    f.cost, path)


class FrontierPlanner:
    """The goal of a robot that explores: the cheapest frontier, kept while it progresses (the
    module docstring's rule); `finished` once no frontier is left."""

    def __init__(self, params: FrontierParams | None = None) -> None:
        self.params = params or FrontierParams()
        self.goal: Frontier | None = None
        self.dropped: list[tuple[float, float]] = []  # found closed: never again
        self.paused: list[tuple[tuple[float, float], float]] = []  # (point, until): no progress
        self.timeouts = 0  # goals paused for want of progress
        self.finished = False
        self.goals = 0  # goals chosen
        self.yielded = 0  # goals given up to another robot that keeps them (a team)
        self._best = math.inf
        self._progress_t = 0.0

    def _near(self, f: Frontier, points: Sequence[tuple[float, float]]) -> bool:
        """Whether a frontier lies within merge_radius of one of the points."""
        r2 = self.params.merge_radius ** 2
        return any((f.point[0] - px) ** 2 + (f.point[1] - py) ** 2 < r2 for px, py in points)

    def next_goal(self, som: ConstructiveSOM, position: Sequence[float], t: float, *,
                  avoid: Sequence[tuple[float, float]] = (), avoid_radius: float = 1.0,
                  seen: Sequence[tuple[float, float]] = (),
                  seen_radius: float = 0.5) -> Frontier | None:
        """The goal for a robot at `position` (x, y) at time `t` (s): the current one while it
        holds, else the cheapest frontier neither dropped nor paused (a paused one when no
        other is left); None (and `finished`) when no frontier is left. In a team, no goal
        within `avoid_radius` (m) of a point of `avoid` (the goals other robots keep,
        csom_mapper/core/team_goals.py), and while there is another, none within
        `seen_radius` of a point of `seen` (where other robots drove): a goal held there is
        given up (`yielded`); with only frontiers others keep left the robot has no goal but
        is not `finished`."""
        p = self.params
        x, y = float(position[0]), float(position[1])
        frontiers = find_frontiers(som, (x, y), p, exclude=self.dropped)
        self.paused = [(q, until) for q, until in self.paused if t < until]
        a2, s2 = avoid_radius ** 2, seen_radius ** 2

        def kept(q: tuple[float, float]) -> bool:
            """Whether another robot keeps a goal near q."""
            return any((q[0] - ax) ** 2 + (q[1] - ay) ** 2 < a2 for ax, ay in avoid)

        def driven(q: tuple[float, float]) -> bool:
            """Whether another robot drove near q."""
            return any((q[0] - sx) ** 2 + (q[1] - sy) ** 2 < s2 for sx, sy in seen)

        open_ = frontiers
        fresh: list[Frontier] = []
        if avoid or seen:
            # the frontiers no other robot keeps, those it has not driven by first: a robot
            # whose every frontier lies where others drove goes on through there (its own
            # map knows no way beyond)
            open_ = [f for f in frontiers if not kept(f.point)]
            fresh = [f for f in open_ if not driven(f.point)]
            open_ = fresh or open_
        goal = self.goal
        if goal is not None and (avoid or seen) and (
                kept(goal.point) or (fresh and driven(goal.point))):
            self.yielded += 1
            goal = None
        if goal is not None:
            same = [f for f in open_ if self._near(f, [goal.point])]
            gx, gy = goal.point
            if math.hypot(gx - x, gy - y) <= p.reached_radius or not same:
                goal = None
            else:
                match = min(same, key=lambda f: ((f.point[0] - gx) ** 2
                                                 + (f.point[1] - gy) ** 2, f.cost))
                remaining = self._remaining(match, x, y)
                if remaining <= self._best - p.progress_step:
                    self._best, self._progress_t = remaining, t
                if t - self._progress_t > p.progress_timeout:
                    self.paused.append((goal.point, t + p.retry_after))
                    self.timeouts += 1
                    goal = None
                else:
                    goal = match
        if goal is None and open_:
            paused = [q for q, _ in self.paused]
            free = [f for f in open_ if not self._near(f, paused)]
            goal = (free or open_)[0]
            self._best, self._progress_t = self._remaining(goal, x, y), t
            self.goals += 1
        self.goal = goal
        self.finished = not frontiers
        return goal

    def drop(self) -> None:
        """Drop the goal for good (the robot saw it closed: an obstacle just before it)."""
        if self.goal is not None:
            self.dropped.append(self.goal.point)
            self.goal = None

    def _remaining(self, goal: Frontier, x: float, y: float) -> float:
        """How far the robot at (x, y) still is from the goal: the length of the goal's path
        (from the robot over the route), or once within probe_range the straight way."""
        gx, gy = goal.point
        straight = math.hypot(x - gx, y - gy)
        if straight <= self.params.probe_range:
            return straight
        return sum(math.dist(a, b) for a, b in itertools.pairwise(goal.path))
