"""The grid-frontier baseline: explore_lite's rule on an occupancy grid built from the IR.

explore_lite (the m-explore package's frontier explorer, which sends Nav2 goals) is the
exploration method people use with ROS; the frontier explorer of csom_mapper.core.frontiers
is measured against this re-statement of its rule, driven by the same controller from the
same pose estimate and the same IR:

- Grid: cells of `resolution` (0.05 m), unknown until an IR ray passes: every cell a ray
  crosses up to its reading (the whole max_range for +inf, nothing beyond it) is free, the
  cell of a finite reading is occupied (for good: a later ray does not clear it); the
  robot's own disc is free where it stands (a costmap clears its footprint).
- Frontier cells: unknown cells with a free 4-neighbour, found by a breadth-first search over
  the free cells from the robot's cell (the free cell nearest it); a frontier is an
  8-connected group of them, its size the count of its cells, its distance the least
  straight-line distance (m) from the robot to one of them, its goal their centroid.
- Frontiers smaller than `min_frontier_size` (0.75 m: size x resolution) are left out;
  cost = potential_scale (3) x distance x resolution - gain_scale (1) x size x resolution,
  cheapest first: explore_lite's formula as it stands, where the distance (m) is scaled by
  the resolution too, so that the size in cells outweighs it.
- Goal: the cheapest frontier's centroid whose neighbourhood (`blacklist_radius`, 5 cells)
  is not blacklisted. A goal whose distance has not fallen for `progress_timeout` (30 s) is
  blacklisted; a goal changes whenever another frontier becomes the cheapest (explore_lite
  replans to the best frontier every time); no frontier left: finished.
- Route: the cheapest way over the cells at least `inflation` (0.15 m: the robot's radius
  and a margin) from every occupied cell, unknown cells allowed (Nav2's planner with
  allow_unknown), 8-connected, on a planning grid of `plan_cell` (0.1 m), from the robot to
  the goal; points every `path_spacing` cells.

Deterministic: no randomness; the searches visit cells in a fixed order.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ['GridFrontier', 'GridFrontierParams', 'GridFrontierPlanner', 'OccupancyGrid',
           'grid_frontiers']

Cell = tuple[int, int]
FREE, OCCUPIED = 0, 1
_N4 = ((1, 0), (-1, 0), (0, 1), (0, -1))
_N8 = (*_N4, (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True, slots=True)
class GridFrontierParams:
    """explore_lite's defaults (potential_scale, gain_scale, min_frontier_size m,
    progress_timeout s) and this grid's: cell sizes (m), inflation (m), the robot's radius
    (m), the blacklist's radius (cells), the route's point spacing (cells)."""

    resolution: float = 0.05
    potential_scale: float = 3.0
    gain_scale: float = 1.0
    min_frontier_size: float = 0.75
    progress_timeout: float = 30.0
    blacklist_radius: int = 5
    inflation: float = 0.15
    robot_radius: float = 0.1
    plan_cell: float = 0.1
    path_spacing: int = 3
    reached_radius: float = 0.2

    def __post_init__(self) -> None:
        for name in ('resolution', 'min_frontier_size', 'progress_timeout', 'plan_cell',
                     'reached_radius'):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f'{name} must be a positive number, got {value!r}')
        for name in ('potential_scale', 'gain_scale', 'inflation', 'robot_radius'):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ValueError(f'{name} must be >= 0, got {value!r}')
        if self.blacklist_radius < 0 or self.path_spacing < 1:
            raise ValueError('blacklist_radius must be >= 0 and path_spacing >= 1')


class OccupancyGrid:
    """Free and occupied cells from range rays; a cell not in it is unknown."""

    def __init__(self, resolution: float = 0.05) -> None:
        if not resolution > 0:
            raise ValueError(f'resolution must be > 0, got {resolution!r}')
        self.resolution = float(resolution)
        self.cells: dict[Cell, int] = {}

    def cell(self, x: float, y: float) -> Cell:
        """The cell holding point (x, y)."""
        r = self.resolution
        return math.floor(x / r), math.floor(y / r)

    def centre(self, c: Cell) -> tuple[float, float]:
        """The centre (x, y) of cell c."""
        r = self.resolution
        return (c[0] + 0.5) * r, (c[1] + 0.5) * r

    def add_ray(self, x: float, y: float, angle: float, reading: float,
                max_range: float) -> None:
        """A ray from (x, y) along `angle` (rad): free up to the reading (max_range for +inf,
        nothing for -inf or a reading below 0), the end cell occupied for a finite one."""
        if math.isnan(reading) or reading < 0 or reading == -math.inf:
            return
        hit = math.isfinite(reading) and reading <= max_range
        length = reading if hit else max_range
        c, s = math.cos(angle), math.sin(angle)
        step = self.resolution / 2
        cells = self.cells
        for k in range(int(length / step)):
            cell = self.cell(x + c * k * step, y + s * k * step)
            if cell not in cells:
                cells[cell] = FREE
        if hit:
            cells[self.cell(x + c * length, y + s * length)] = OCCUPIED

    def clear_disc(self, x: float, y: float, radius: float) -> None:
        """The robot's disc is free (what is not occupied: a hit stays)."""
        r = self.resolution
        n = math.ceil(radius / r)
        ci, cj = self.cell(x, y)
        cells = self.cells
        for i in range(ci - n, ci + n + 1):
            for j in range(cj - n, cj + n + 1):
                cx, cy = (i + 0.5) * r, (j + 0.5) * r
                if (cx - x) ** 2 + (cy - y) ** 2 <= radius ** 2 and (i, j) not in cells:
                    cells[(i, j)] = FREE


@dataclass(frozen=True, slots=True)
class GridFrontier:
    """A frontier: its goal (centroid, m), size (cells), distance (m), cost."""

    centroid: tuple[float, float]
    size: int
    distance: float
    cost: float


def grid_frontiers(grid: OccupancyGrid, position: Sequence[float],
                   params: GridFrontierParams | None = None) -> list[GridFrontier]:
    """Every frontier of the grid seen from a robot at `position`, cheapest first (the module
    docstring's rule)."""
    p = params or GridFrontierParams()
    cells = grid.cells
    free = [c for c, v in cells.items() if v == FREE]
    if not free:
        return []
    x0, y0 = float(position[0]), float(position[1])
    start = grid.cell(x0, y0)
    if cells.get(start) != FREE:  # the free cell nearest the robot
        start = min(free, key=lambda c: ((grid.centre(c)[0] - x0) ** 2
                                         + (grid.centre(c)[1] - y0) ** 2, c))
    seen = {start}
    queue = deque([start])
    frontier_of: set[Cell] = set()
    groups: list[list[Cell]] = []
    while queue:
        ci, cj = queue.popleft()
        for di, dj in _N4:
            n = (ci + di, cj + dj)
            state = cells.get(n)
            if state == FREE:
                if n not in seen:
                    seen.add(n)
                    queue.append(n)
            elif state is None and n not in frontier_of:
                groups.append(_grow(cells, n, frontier_of))
    res = grid.resolution
    out = []
    for group in groups:
        if len(group) * res < p.min_frontier_size:
            continue
        pts = np.array([grid.centre(c) for c in group])
        distance = float(np.min(np.hypot(pts[:, 0] - x0, pts[:, 1] - y0)))
        cx, cy = (float(v) for v in pts.mean(axis=0))
        cost = p.potential_scale * distance * res - p.gain_scale * len(group) * res
        out.append(GridFrontier((cx, cy), len(group), distance, cost))
    out.sort(key=lambda f: (f.cost, f.centroid))
    return out


def _is_frontier(cells: dict[Cell, int], c: Cell) -> bool:
    """An unknown cell with a free 4-neighbour."""
    return c not in cells and any(cells.get((c[0] + di, c[1] + dj)) == FREE for di, dj in _N4)


def _grow(cells: dict[Cell, int], first: Cell, taken: set[Cell]) -> list[Cell]:
    """The 8-connected group of frontier cells around `first` (marked in `taken`)."""
    taken.add(first)
    group = [first]
    queue = deque([first])
    while queue:
        ci, cj = queue.popleft()
        for di, dj in _N8:
            n = (ci + di, cj + dj)
            if n not in taken and _is_frontier(cells, n):
                taken.add(n)
                group.append(n)
                queue.append(n)
    return group


def plan_route(grid: OccupancyGrid, start: Sequence[float], goal: Sequence[float],
               params: GridFrontierParams | None = None) -> list[tuple[float, float]] | None:
    """The cheapest 8-connected way (module docstring) from start to goal: points from the
    start to the goal, or None when the goal's planning cell cannot be reached."""
    p = params or GridFrontierParams()
    occupied = [grid.centre(c) for c, v in grid.cells.items() if v == OCCUPIED]
    tree = cKDTree(np.array(occupied)) if occupied else None
    step = p.plan_cell
    known = [grid.centre(c) for c in grid.cells]
    xs = [q[0] for q in known] + [float(start[0]), float(goal[0])]
    ys = [q[1] for q in known] + [float(start[1]), float(goal[1])]
    i0, i1 = math.floor(min(xs) / step) - 2, math.floor(max(xs) / step) + 2
    j0, j1 = math.floor(min(ys) / step) - 2, math.floor(max(ys) / step) + 2
    ni, nj = i1 - i0 + 1, j1 - j0 + 1
    centres = np.stack(np.meshgrid((np.arange(ni) + i0 + 0.5) * step,
                                   (np.arange(nj) + j0 + 0.5) * step, indexing='ij'), axis=-1)
    if tree is None:
        blocked = np.zeros((ni, nj), dtype=bool)
    else:
        d, _ = tree.query(centres.reshape(-1, 2), k=1, distance_upper_bound=p.inflation)
        blocked = (d < p.inflation).reshape(ni, nj)

    def index(x: float, y: float) -> Cell:
        return math.floor(x / step) - i0, math.floor(y / step) - j0

    s, g = index(float(start[0]), float(start[1])), index(float(goal[0]), float(goal[1]))
    blocked[s] = False  # the robot stands where it stands
    if blocked[g]:
        return None
    dist = {s: 0.0}
    back: dict[Cell, Cell] = {}
    heap = [(0.0, s)]
    diagonal = math.sqrt(2)
    while heap:
        d0, c = heapq.heappop(heap)
        if c == g:
            break
        if d0 > dist[c]:
            continue
        for di, dj in _N8:
            n = (c[0] + di, c[1] + dj)
            if not (0 <= n[0] < ni and 0 <= n[1] < nj) or blocked[n]:
                continue
            nd = d0 + (diagonal if di and dj else 1.0)
            if nd < dist.get(n, math.inf):
                dist[n] = nd
                back[n] = c
                heapq.heappush(heap, (nd, n))
    if g not in dist:
        return None
    chain = [g]
    while chain[-1] != s:
        chain.append(back[chain[-1]])
    chain.reverse()
    kept = chain[::p.path_spacing]
    points = [(float(start[0]), float(start[1]))]
    points += [((c[0] + i0 + 0.5) * step, (c[1] + j0 + 0.5) * step) for c in kept[1:]]
    points.append((float(goal[0]), float(goal[1])))
    return points


class GridFrontierPlanner:
    """explore_lite's goal choice on an occupancy grid: the cheapest frontier not blacklisted,
    blacklisted after progress_timeout without getting closer; `finished` with none left."""

    def __init__(self, params: GridFrontierParams | None = None) -> None:
        self.params = params or GridFrontierParams()
        self.grid = OccupancyGrid(self.params.resolution)
        self.blacklist: list[tuple[float, float]] = []
        self.goal: GridFrontier | None = None
        self.finished = False
        self.goals = 0  # goals chosen
        self.timeouts = 0  # goals blacklisted for want of progress
        self._best = math.inf
        self._progress_t = 0.0

    def _blacklisted(self, f: GridFrontier) -> bool:
        tol = self.params.blacklist_radius * self.params.resolution
        return any(abs(f.centroid[0] - bx) < tol and abs(f.centroid[1] - by) < tol
                   for bx, by in self.blacklist)

    def next_goal(self, position: Sequence[float], t: float
                  ) -> tuple[GridFrontier, list[tuple[float, float]]] | None:
        """The goal and its route for a robot at `position` at time t (s); None when no
        frontier is left (`finished`) or none can be reached."""
        p = self.params
        x, y = float(position[0]), float(position[1])
        self.grid.clear_disc(x, y, p.robot_radius)
        frontiers = [f for f in grid_frontiers(self.grid, (x, y), p) if not self._blacklisted(f)]
        self.finished = not frontiers
        for f in frontiers:
            route = plan_route(self.grid, (x, y), f.centroid, p)
            if route is None:
                self.blacklist.append(f.centroid)  # explore_lite: a goal no plan reaches
                continue
            previous = self.goal
            if previous is None or previous.centroid != f.centroid:
                self.goals += 1
                self._best, self._progress_t = f.distance, t
            elif f.distance < self._best:
                self._best, self._progress_t = f.distance, t
            elif t - self._progress_t > p.progress_timeout:
                self.blacklist.append(f.centroid)
                self.timeouts += 1
                self.goal = None
                return self.next_goal(position, t)
            self.goal = f
            return f, route
        self.goal = None
        return None
