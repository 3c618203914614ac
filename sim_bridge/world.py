"""Debris worlds: the spec (walls, rubble, victims, decoys, entrance, scripted path), a seeded
maze generator, and the YAML world file with an exact save/load round trip and validation.

Coordinates are metres in the map frame (x east, y north, z up); the entrance is at the
origin. The values themselves live in `world_spec` (plain data: PyBullet bodies are built from them
in `physics`, the evaluation's ground truth in `ground_truth`); this module makes, checks,
saves and loads them.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Final, Literal, overload

import numpy as np
import yaml

from csom_mapper.core.checks import MAX_COORDINATE, is_coordinate
from csom_mapper.formats.io import write_text_atomic
from sim_bridge.decoys import decoy_problem, decoy_views, random_decoy
from sim_bridge.errors import WorldError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.world_spec import DECOY_SHAPES, Box, Decoy, Vec2, Victim, WorldSpec

WORLD_FORMAT: Final = 'csom_world'
WORLD_VERSION: Final = 1
WORLDS_DIR: Final = Path(__file__).resolve().parents[1] / 'config' / 'worlds'
#: The ground truth's raster (m per cell) when a world is validated.
VALIDATION_RESOLUTION: Final = 0.02
#: The most cells of that raster a world may have: a 40 m x 40 m world, whose check takes
#: about 1 GB and 6 s here (the generated 'large' world is 14 m x 14 m). Bounds of 1e6 m
#: asked numpy for 373 GiB.
MAX_WORLD_CELLS: Final = 4_000_000

#: The decoys' own generator is default_rng([seed, DECOY_STREAM]): the maze, victims and
#: rubble of a seed stay what they were without decoys.
DECOY_STREAM: Final = 1
#: Generated decoys keep this far (m, centre to centre) from every victim and other decoy,
#: so the evaluation's 1 m match radius never has to choose between a person and a decoy.
DECOY_GAP: Final = 1.0

# --------------------------------------------------------------------------- generation


def _carve_maze(nx: int, ny: int, rng: np.random.Generator) -> set[tuple[int, int, int, int]]:
    """Randomised depth-first search from cell (0, 0); returns the set of open cell pairs.

    A spanning tree of the grid, so every cell is reachable from the entrance cell.
    """
    visited = np.zeros((nx, ny), dtype=bool)
    visited[0, 0] = True
    stack = [(0, 0)]
    open_pairs: set[tuple[int, int, int, int]] = set()
    while stack:
        i, j = stack[-1]
        nbrs = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if 0 <= i + di < nx and 0 <= j + dj < ny and not visited[i + di, j + dj]]
        if not nbrs:
            stack.pop()
            continue
        ni, nj = nbrs[int(rng.integers(len(nbrs)))]
        visited[ni, nj] = True
        open_pairs.add(_pair(i, j, ni, nj))
        stack.append((ni, nj))
    return open_pairs


def _pair(i: int, j: int, k: int, m: int) -> tuple[int, int, int, int]:
    """Canonical (sorted) key of the passage between two neighbouring cells."""
    return (i, j, k, m) if (i, j) <= (k, m) else (k, m, i, j)


def _wall_boxes(nx: int, ny: int, cs: float, open_pairs: set[tuple[int, int, int, int]],
                thickness: float, height: float) -> list[Box]:
    """Outer walls plus every closed internal cell edge, merged into collinear runs."""
    t2, h2 = thickness / 2, height / 2
    x0, y0 = -cs / 2, -cs / 2
    x1, y1 = (nx - 0.5) * cs, (ny - 0.5) * cs
    boxes = [
        Box(((x0 + x1) / 2, y0 + t2, h2), ((x1 - x0) / 2, t2, h2)),
        Box(((x0 + x1) / 2, y1 - t2, h2), ((x1 - x0) / 2, t2, h2)),
        Box((x0 + t2, (y0 + y1) / 2, h2), (t2, (y1 - y0) / 2 - thickness, h2)),
        Box((x1 - t2, (y0 + y1) / 2, h2), (t2, (y1 - y0) / 2 - thickness, h2)),
    ]

    def runs(closed: list[bool]) -> list[tuple[int, int]]:
        out, start = [], None
        for k, c in enumerate([*closed, False]):
            if c and start is None:
                start = k
            elif not c and start is not None:
                out.append((start, k - 1))
                start = None
        return out

    for i in range(nx - 1):  # vertical walls between (i, j) and (i + 1, j)
        closed = [_pair(i, j, i + 1, j) not in open_pairs for j in range(ny)]
        for a, b in runs(closed):
            yc = (a + b) / 2 * cs
            boxes.append(Box(((i + 0.5) * cs, yc, h2), (t2, (b - a + 1) * cs / 2 + t2, h2)))
    for j in range(ny - 1):  # horizontal walls between (i, j) and (i, j + 1)
        closed = [_pair(i, j, i, j + 1) not in open_pairs for i in range(nx)]
        for a, b in runs(closed):
            xc = (a + b) / 2 * cs
            boxes.append(Box((xc, (j + 0.5) * cs, h2), ((b - a + 1) * cs / 2 + t2, t2, h2)))
    return boxes


def _open_sides(i: int, j: int, nx: int, ny: int,
                open_pairs: set[tuple[int, int, int, int]]) -> list[tuple[int, int]]:
    """Directions (di, dj) in which cell (i, j) has a passage."""
    return [(di, dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < nx and 0 <= j + dj < ny
            and _pair(i, j, i + di, j + dj) in open_pairs]


def generate_world(seed: int, size: tuple[int, int] = (8, 8), *, n_victims: int = 5,
                   cell_size: float = 1.0, n_rubble: int | None = None,
                   loop_fraction: float = 0.1, wall_thickness: float = 0.1,
                   wall_height: float = 0.4, robot_radius: float = 0.1,
                   rubble_margin: float = 0.08, with_path: bool = True,
                   name: str | None = None, n_decoys: int = 0) -> WorldSpec:
    """A seeded maze-like debris field of `size` = (nx, ny) cells of `cell_size` metres.

    Passages are carved by randomised DFS (every cell reachable from the entrance cell at
    the origin), then `loop_fraction` of the remaining internal walls are removed for
    loops. Victims go into dead ends first, against a closed side. Rubble (boxes and tilted
    slabs) is kept only if every cell and victim stays reachable with clearance
    `robot_radius + rubble_margin`, so no passage closes below the robot's width.
    `n_decoys` person-coloured pieces of debris (sim_bridge.decoys) are placed last, from
    their own generator, so with 0 the world is the one it always was. With `with_path`, a
    scripted tour past every victim, and twice past every decoy, is planned on the ground truth.
    """
    nx, ny = int(size[0]), int(size[1])
    if nx < 2 or ny < 2:
        raise WorldError(f'world size must be at least 2 x 2 cells, got {nx} x {ny}')
    if n_victims > nx * ny - 1:
        raise WorldError(f'{n_victims} victims do not fit in {nx * ny - 1} non-entrance cells')
    if n_decoys < 0 or n_decoys + n_victims > nx * ny - 3:
        raise WorldError(f'{n_decoys} decoys do not fit beside {n_victims} victims in '
                         f'{nx * ny - 3} cells away from the entrance')
    rng = np.random.default_rng(seed)
    cs = float(cell_size)
    open_pairs = _carve_maze(nx, ny, rng)
    closed_internal = [p for p in
                       [_pair(i, j, i + 1, j) for i in range(nx - 1) for j in range(ny)]
                       + [_pair(i, j, i, j + 1) for i in range(nx) for j in range(ny - 1)]
                       if p not in open_pairs]
    n_loops = round(loop_fraction * len(closed_internal))
    for k in rng.permutation(len(closed_internal))[:n_loops]:
        open_pairs.add(closed_internal[int(k)])
    walls = _wall_boxes(nx, ny, cs, open_pairs, wall_thickness, wall_height)

    # Victims: dead ends first (far from the entrance cell), against a closed side.
    cells = [(i, j) for i in range(nx) for j in range(ny) if (i, j) not in ((0, 0), (1, 0), (0, 1))]
    shuffled = [cells[int(k)] for k in rng.permutation(len(cells))]
    dead = [c for c in shuffled if len(_open_sides(*c, nx, ny, open_pairs)) == 1]
    other = [c for c in shuffled if c not in dead]
    victims: list[Victim] = []
    victim_cells: list[tuple[int, int]] = []
    vr = 0.1
    offset = cs / 2 - wall_thickness / 2 - vr - 0.05
    for i, j in (dead + other)[:n_victims]:
        sides = _open_sides(i, j, nx, ny, open_pairs)
        closed = [d for d in ((1, 0), (-1, 0), (0, 1), (0, -1)) if d not in sides]
        if len(sides) == 1 and (-sides[0][0], -sides[0][1]) in closed:
            d = (-sides[0][0], -sides[0][1])
        else:
            d = closed[int(rng.integers(len(closed)))] if closed else (0, 0)
        victims.append(Victim(i * cs + d[0] * offset, j * cs + d[1] * offset, vr, 0.25))
        victim_cells.append((i, j))

    spec = WorldSpec(name=name or f'generated_{seed}',
                     bounds=(-cs / 2, -cs / 2, (nx - 0.5) * cs, (ny - 0.5) * cs),
                     cell_size=cs, entrance=(0.0, 0.0), walls=tuple(walls),
                     victims=tuple(victims), robot_radius=robot_radius, seed=int(seed),
                     description=f'generate_world(seed={seed}, size=({nx}, {ny})'
                                 + (f', n_decoys={n_decoys})' if n_decoys else ')'))

    # Rubble: try pieces one by one, keep those that leave everything reachable.
    n_try = (nx * ny) // 3 if n_rubble is None else n_rubble
    rubble: list[Box] = []
    clearance = robot_radius + rubble_margin
    for _ in range(n_try):
        piece = random_rubble_piece(rng, nx, ny, cs)
        trial = replace(spec, rubble=(*rubble, piece))
        gt = GroundTruth(trial, resolution=0.04)
        if gt.clearance(*spec.entrance) < clearance + 0.1:
            continue
        if any(_box_distance(piece, v.x, v.y) < v.radius + 2 * clearance
               for v in spec.victims):
            continue
        if _all_cells_reachable(gt, nx, ny, cs, clearance):
            rubble.append(piece)
    spec = replace(spec, rubble=tuple(rubble))
    if n_decoys:
        spec = _place_decoys(spec, n_decoys, victim_cells, open_pairs, wall_thickness,
                             clearance, (nx, ny))
    if with_path:
        spec = replace(spec, path=tuple(plan_tour(spec)))
    validate_world(spec)
    return spec


def random_rubble_piece(rng: np.random.Generator, nx: int, ny: int, cs: float) -> Box:
    """One piece of free rubble near a random cell's centre: a tilted slab or a low box, half
    and half (the draws, in this order, are what every generated world's digest rests on)."""
    i, j = int(rng.integers(nx)), int(rng.integers(ny))
    slab = bool(rng.random() < 0.5)
    cx = i * cs + float(rng.uniform(-0.3, 0.3)) * cs
    cy = j * cs + float(rng.uniform(-0.3, 0.3)) * cs
    yaw = float(rng.uniform(-math.pi, math.pi))
    if slab:
        hx, hy, hz = float(rng.uniform(0.12, 0.28)), float(rng.uniform(0.1, 0.2)), 0.02
        tilt = float(rng.uniform(0.25, 0.6))
        cz = hy * math.sin(tilt) + hz * math.cos(tilt)
    else:
        hx, hy = float(rng.uniform(0.06, 0.18)), float(rng.uniform(0.06, 0.18))
        hz = float(rng.uniform(0.04, 0.12))
        tilt, cz = 0.0, hz
    return Box((round(cx, 4), round(cy, 4), round(cz, 4)),
               (round(hx, 4), round(hy, 4), round(hz, 4)), round(yaw, 4), round(tilt, 4))


def _place_decoys(spec: WorldSpec, n_decoys: int, victim_cells: list[tuple[int, int]],
                  open_pairs: set[tuple[int, int, int, int]], wall_thickness: float,
                  clearance: float, size: tuple[int, int],
                  keep: Callable[[Decoy], bool] | None = None) -> WorldSpec:
    """`spec` with n_decoys decoys against closed sides of cells without a victim.

    A candidate is kept when `keep` (if given) takes it, it overlaps nothing, keeps DECOY_GAP
    from victims and decoys, leaves every cell and victim reachable with `clearance`, and can
    be viewed from two reachable places (`decoy_views`); WorldError when too few pass.
    """
    if spec.seed is None:
        raise WorldError('decoys are generated from the world seed, which is missing')
    nx, ny = size
    rng = np.random.default_rng([spec.seed, DECOY_STREAM])
    cs = spec.cell_size
    cells = [(i, j) for i in range(nx) for j in range(ny)
             if (i, j) not in ((0, 0), (1, 0), (0, 1)) and (i, j) not in victim_cells]
    decoys: list[Decoy] = []
    for k in rng.permutation(len(cells)):
        if len(decoys) == n_decoys:
            break
        i, j = cells[int(k)]
        sides = _open_sides(i, j, nx, ny, open_pairs)
        closed = [d for d in ((1, 0), (-1, 0), (0, 1), (0, -1)) if d not in sides]
        if not closed:
            continue
        side = closed[int(rng.integers(len(closed)))]
        decoy = random_decoy(rng, (i * cs, j * cs), side, cs, wall_thickness)
        if keep is not None and not keep(decoy):
            continue
        x, y = decoy.center[0], decoy.center[1]
        if any(math.hypot(x - o.x, y - o.y) < DECOY_GAP for o in spec.victims) or any(
                math.hypot(x - o.center[0], y - o.center[1]) < DECOY_GAP for o in decoys):
            continue
        trial = replace(spec, decoys=(*decoys, decoy))
        gt = GroundTruth(trial, resolution=0.04)
        if decoy_problem(trial, gt, len(decoys)) is not None:
            continue
        if gt.clearance(*spec.entrance) < clearance + 0.1:
            continue
        if not _all_cells_reachable(gt, nx, ny, cs, clearance):
            continue
        reach = gt.reachable_mask(spec.entrance, inflate=clearance)
        views = decoy_views(gt, decoy, spec.robot_radius + 0.06)
        if len(views) == 2 and all(reach[gt.cell_of(*start)] for start, _ in views):
            decoys.append(decoy)
    if len(decoys) < n_decoys:
        raise WorldError(f'only {len(decoys)} of {n_decoys} decoys found a place in this '
                         f'{nx} x {ny} world; ask for fewer')
    return replace(spec, decoys=tuple(decoys))


def _box_distance(b: Box, x: float, y: float) -> float:
    """Distance from a point to a box's floor footprint (0 inside)."""
    hx, hy = b.footprint_half_extents()
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    dx, dy = x - b.center[0], y - b.center[1]
    qx, qy = abs(c * dx + s * dy) - hx, abs(-s * dx + c * dy) - hy
    return math.hypot(max(qx, 0.0), max(qy, 0.0))


def _all_cells_reachable(gt: GroundTruth, nx: int, ny: int, cs: float, clearance: float) -> bool:
    """True when every maze cell, and every victim's surroundings, is reachable."""
    reach = gt.reachable_mask(gt.world.entrance, inflate=clearance)
    for i in range(nx):
        for j in range(ny):
            if not gt.region_reachable(reach, (i - 0.4) * cs, (j - 0.4) * cs,
                                       (i + 0.4) * cs, (j + 0.4) * cs):
                return False
    return all(gt.victim_reachable(reach, v, clearance) for v in gt.world.victims)


def plan_tour(spec: WorldSpec, *, approach: float = 0.45, clearance_margin: float = 0.06,
              resolution: float = 0.02, face: float = 0.0) -> list[Vec2]:
    """A scripted route from the entrance that comes within `approach` metres of every
    victim and looks at every decoy from two places.

    Greedy nearest-goal order by true path length; each leg is the ground-truth shortest
    path with clearance `robot_radius + clearance_margin`, shortened by line of sight. The
    goal in front of a victim lies towards the free side (`_approach_point`); the robot
    arrives there on the heading of the leg it came by, which need not point at the victim.
    With `face` > 0 each victim's goal is a leg of that length straight at it, ending
    `approach` m from it (`victim_view`; the plain approach point where no such leg fits),
    so the camera is on the victim as the robot closes in, as a decoy's two views
    (`decoy_views`) are goals of their own, each followed by its short leg straight at it.
    """
    gt = GroundTruth(spec, resolution=resolution)
    inflate = spec.robot_radius + clearance_margin
    goals, names = tour_goals(gt, approach, face, inflate)
    order: list[int] = []
    here = spec.entrance
    todo = list(range(len(goals)))
    while todo:
        lengths = [gt.shortest_path_length(here, goals[k][0], inflate=inflate) for k in todo]
        order.append(todo.pop(int(np.argmin(lengths))))
        here = goals[order[-1]][-1]
    return tour_route(gt, [goals[k] for k in order], [names[k] for k in order],
                      inflate=inflate, simplify=spec.robot_radius + clearance_margin / 2)


def tour_route(gt: GroundTruth, goals: Sequence[tuple[Vec2, ...]], names: Sequence[str], *,
               inflate: float, simplify: float, home: bool = False) -> list[Vec2]:
    """The route from the entrance through `goals` in their order: to each goal's first point
    the shortest path with `inflate` clearance, shortened by line of sight with `simplify`,
    then the goal's own leg; with `home`, the way back to the entrance after the last, made
    the same way; rounded to the millimetre. WorldError naming a goal that cannot be
    approached."""
    entrance = gt.world.entrance
    route: list[Vec2] = [entrance]
    here = entrance
    stops = [*zip(goals, names, strict=True), *([((entrance,), 'the entrance')] if home else [])]
    for goal, name in stops:
        leg = gt.shortest_path(here, goal[0], inflate=inflate)
        if not leg:
            raise WorldError(f'{name} cannot be approached with robot clearance')
        route.extend(gt.simplify_path(leg, inflate=simplify)[1:])
        route.extend(goal[1:])
        here = goal[-1]
    return [(round(x, 3), round(y, 3)) for x, y in route]


def tour_goals(gt: GroundTruth, approach: float, face: float,
                inflate: float) -> tuple[list[tuple[Vec2, ...]], list[str]]:
    """`plan_tour`'s goals (each a point, or a short leg to drive in order) and their names:
    a place in front of every victim, then two views of every decoy."""
    spec = gt.world
    goals: list[tuple[Vec2, ...]] = [
        (victim_view(gt, v, approach, face, inflate) if face > 0.0 else None)
        or (_approach_point(gt, v, approach, inflate),) for v in spec.victims]
    names = [f'victim {k} at ({v.x:.2f}, {v.y:.2f})' for k, v in enumerate(spec.victims)]
    for k, d in enumerate(spec.decoys):
        views = decoy_views(gt, d, inflate)
        where = f'decoy {k} at ({d.center[0]:.2f}, {d.center[1]:.2f})'
        if len(views) < 2:
            raise WorldError(f'{where} cannot be viewed from two places with robot clearance')
        goals.extend(views)
        names.extend(f'{where} (view {n})' for n in range(len(views)))
    return goals, names


def victim_view(gt: GroundTruth, v: Victim, approach: float, length: float,
                inflate: float) -> tuple[Vec2, Vec2] | None:
    """A leg (start, end) straight at victim `v`: it starts `approach + length` m from the
    victim and ends `approach` m from it, both ends and the leg with `inflate` clearance and
    a line of sight to the victim past every wall and rubble; of the 72 directions the one
    with the most room. None when no direction has one."""
    best: tuple[Vec2, Vec2] | None = None
    best_c = -1.0
    far = approach + length
    for a in np.linspace(-math.pi, math.pi, 72, endpoint=False):
        ux, uy = math.cos(a), math.sin(a)
        start = (v.x + far * ux, v.y + far * uy)
        end = (v.x + approach * ux, v.y + approach * uy)
        room = min(gt.clearance(*start), gt.clearance(*end))
        if room <= inflate or room <= best_c:
            continue
        if gt.segment_obstacle(start, end, inflate=inflate, victims=True) is not None:
            continue
        if any(gt.segment_crosses_obstacle(p, (v.x, v.y)) for p in (start, end)):
            continue
        best, best_c = (start, end), room
    return best


def _approach_point(gt: GroundTruth, v: Victim, approach: float, inflate: float) -> Vec2:
    """The free point at `approach` m from the victim with the most clearance, facing it."""
    best, best_c = (v.x, v.y), -1.0
    for a in np.linspace(-math.pi, math.pi, 72, endpoint=False):
        px, py = v.x + approach * math.cos(a), v.y + approach * math.sin(a)
        c = gt.clearance(px, py)
        if c > inflate and not gt.segment_crosses_obstacle((px, py), (v.x, v.y)) and c > best_c:
            best, best_c = (px, py), c
    return best


# --------------------------------------------------------------------------- validation


def validate_world(spec: WorldSpec) -> None:
    """Raise WorldError naming the first problem: overlap, buried/unreachable victim, a decoy
    off the floor or overlapping something, bad path."""
    xmin, ymin, xmax, ymax = spec.bounds
    if not (xmax > xmin and ymax > ymin):
        raise WorldError(f'bounds {spec.bounds} are empty')
    cells = (xmax - xmin) * (ymax - ymin) / VALIDATION_RESOLUTION ** 2
    if not cells <= MAX_WORLD_CELLS:
        raise WorldError(f'bounds {spec.bounds} are too large: at most {MAX_WORLD_CELLS:,} cells '
                         f'of {VALIDATION_RESOLUTION} m (a 40 m x 40 m world), got {cells:.3g}')
    if spec.cell_size <= 0 or spec.robot_radius <= 0:
        raise WorldError('cell_size and robot_radius must be positive')
    for kind, boxes in (('wall', spec.walls), ('rubble', spec.rubble)):
        for k, box in enumerate(boxes):
            if min(box.half_extents) <= 0:
                raise WorldError(f'{kind} {k} has non-positive half extents {box.half_extents}')
    for k, v in enumerate(spec.victims):
        if v.radius <= 0 or v.height <= 0:
            raise WorldError(f'victim {k} has non-positive radius or height')
        if not (xmin < v.x < xmax and ymin < v.y < ymax):
            raise WorldError(f'victim {k} at ({v.x}, {v.y}) is outside the bounds {spec.bounds}')
    gt = GroundTruth(spec, resolution=VALIDATION_RESOLUTION)
    for k in range(len(spec.decoys)):
        problem = decoy_problem(spec, gt, k)
        if problem is not None:
            raise WorldError(problem)
    ex, ey = spec.entrance
    name, dist = gt.nearest_obstacle(ex, ey, victims=True)
    if dist < spec.robot_radius:
        raise WorldError(f'entrance ({ex}, {ey}) overlaps {name}: clearance {max(dist, 0):.3f} m '
                         f'< robot radius {spec.robot_radius} m')
    for k, v in enumerate(spec.victims):
        name, dist = gt.nearest_obstacle(v.x, v.y, victims=False)
        if dist < v.radius - 1e-9:  # touching is allowed (generated victims touch outer walls)
            raise WorldError(f'victim {k} at ({v.x}, {v.y}) is inside {name}')
    reach = gt.reachable_mask(spec.entrance, inflate=spec.robot_radius)
    for k, v in enumerate(spec.victims):
        if not gt.victim_reachable(reach, v, spec.robot_radius):
            raise WorldError(f'victim {k} at ({v.x}, {v.y}) is unreachable from the entrance')
    for k, (a, b) in enumerate(zip(spec.path, spec.path[1:], strict=False)):
        hit = gt.segment_obstacle(a, b, inflate=spec.robot_radius, victims=True)
        if hit is not None:
            raise WorldError(f'path segment {k} from {a} to {b} comes closer than the robot '
                             f'radius to {hit}')


# --------------------------------------------------------------------------- world files


def world_to_dict(spec: WorldSpec) -> dict[str, Any]:
    """The world file's mapping (plain lists and floats, so YAML round trips exactly)."""
    def box(b: Box) -> dict[str, Any]:
        return {'center': list(b.center), 'half_extents': list(b.half_extents),
                'yaw': b.yaw, 'tilt': b.tilt}

    out = {
        'format': WORLD_FORMAT, 'version': WORLD_VERSION, 'name': spec.name,
        'description': spec.description, 'seed': spec.seed,
        'bounds': list(spec.bounds), 'cell_size': spec.cell_size,
        'robot_radius': spec.robot_radius, 'entrance': list(spec.entrance),
        'walls': [box(b) for b in spec.walls], 'rubble': [box(b) for b in spec.rubble],
        'victims': [{'x': v.x, 'y': v.y, 'radius': v.radius, 'height': v.height}
                    for v in spec.victims],
    }
    if spec.decoys:  # only then, so a world without decoys writes the file it always wrote
        out['decoys'] = [_decoy_to_dict(d) for d in spec.decoys]
    out['path'] = [list(p) for p in spec.path]
    return out


#: The fields of a decoy entry in a world file, by shape (yaw and tilt may be left out).
DECOY_FIELDS: Final = {'box': ('shape', 'center', 'half_extents', 'yaw', 'tilt'),
                       'cylinder': ('shape', 'center', 'radius', 'height')}


def _decoy_to_dict(d: Decoy) -> dict[str, Any]:
    """A decoy's world-file entry: a box with its half extents, a cylinder with radius, height."""
    if d.shape == 'cylinder':
        return {'shape': d.shape, 'center': list(d.center), 'radius': d.radius,
                'height': d.height}
    return {'shape': d.shape, 'center': list(d.center), 'half_extents': list(d.half_extents),
            'yaw': d.yaw, 'tilt': d.tilt}


def _decoy_from_dict(d: Any, where: str) -> Decoy:
    """Parse one decoy entry; WorldError on an unknown shape, a missing or unknown field."""
    shape = _get(d, 'shape', where)
    if shape not in DECOY_SHAPES:
        raise WorldError(f'{where}.shape must be one of {", ".join(DECOY_SHAPES)}, '
                         f'got {shape!r}')
    allowed = DECOY_FIELDS[shape]
    unknown = [str(k) for k in d if k not in allowed]
    if unknown:
        raise WorldError(f'{where}: unknown field {unknown[0]!r} for a {shape} decoy '
                         f'(its fields: {", ".join(allowed)})')
    center = _vec(_get(d, 'center', where), 3, f'{where}.center')
    if shape == 'cylinder':
        radius = _num(_get(d, 'radius', where), f'{where}.radius')
        height = _num(_get(d, 'height', where), f'{where}.height')
        return Decoy('cylinder', center, (radius, radius, height / 2))
    return Decoy('box', center, _vec(_get(d, 'half_extents', where), 3, f'{where}.half_extents'),
                 _num(d.get('yaw', 0.0), f'{where}.yaw'), _num(d.get('tilt', 0.0), f'{where}.tilt'))


def _get(d: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(d, Mapping):
        raise WorldError(f'{where} must be a mapping, got {type(d).__name__}')
    if key not in d:
        raise WorldError(f'{where}: missing field {key!r}')
    return d[key]


def _num(value: Any, where: str) -> float:
    if not is_coordinate(value):  # finite, within MAX_COORDINATE: 10**400 is no float
        raise WorldError(f'{where} must be a finite number within {MAX_COORDINATE:g} of 0, '
                         f'got {value!r}')
    return float(value)


@overload
def _vec(value: Any, n: Literal[2], where: str) -> tuple[float, float]: ...
@overload
def _vec(value: Any, n: Literal[3], where: str) -> tuple[float, float, float]: ...
@overload
def _vec(value: Any, n: Literal[4], where: str) -> tuple[float, float, float, float]: ...
def _vec(value: Any, n: int, where: str) -> tuple[float, ...]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
        raise WorldError(f'{where} must be a list of {n} numbers, got {value!r}')
    return tuple(_num(v, f'{where}[{k}]') for k, v in enumerate(value))


def _list(value: Any, where: str) -> list[Any]:
    if value is None:
        return []
    if not isinstance(value, list):
        raise WorldError(f'{where} must be a list, got {type(value).__name__}')
    return value


def world_from_dict(d: Mapping[str, Any], *, validate: bool = True) -> WorldSpec:
    """Parse and (by default) validate a world file's mapping; WorldError names the problem."""
    where = 'world'
    fmt = _get(d, 'format', where)
    if fmt != WORLD_FORMAT:
        raise WorldError(f'not a world file: format is {fmt!r}, expected {WORLD_FORMAT!r}')
    version = _get(d, 'version', where)
    if version != WORLD_VERSION:
        raise WorldError(f'unsupported world file version {version!r} (expected {WORLD_VERSION})')

    def box(b: Any, w: str) -> Box:
        return Box(_vec(_get(b, 'center', w), 3, f'{w}.center'),
                   _vec(_get(b, 'half_extents', w), 3, f'{w}.half_extents'),
                   _num(b.get('yaw', 0.0), f'{w}.yaw'), _num(b.get('tilt', 0.0), f'{w}.tilt'))

    seed = d.get('seed')
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise WorldError(f'seed must be an integer or null, got {seed!r}')
    spec = WorldSpec(
        name=str(_get(d, 'name', where)),
        bounds=_vec(_get(d, 'bounds', where), 4, 'bounds'),
        cell_size=_num(_get(d, 'cell_size', where), 'cell_size'),
        entrance=_vec(_get(d, 'entrance', where), 2, 'entrance'),
        walls=tuple(box(b, f'walls[{k}]')
                    for k, b in enumerate(_list(_get(d, 'walls', where), 'walls'))),
        rubble=tuple(box(b, f'rubble[{k}]')
                     for k, b in enumerate(_list(d.get('rubble', []), 'rubble'))),
        victims=tuple(
            Victim(_num(_get(v, 'x', f'victims[{k}]'), f'victims[{k}].x'),
                   _num(_get(v, 'y', f'victims[{k}]'), f'victims[{k}].y'),
                   _num(_get(v, 'radius', f'victims[{k}]'), f'victims[{k}].radius'),
                   _num(_get(v, 'height', f'victims[{k}]'), f'victims[{k}].height'))
            for k, v in enumerate(_list(_get(d, 'victims', where), 'victims'))),
        path=tuple(_vec(p, 2, f'path[{k}]')
                   for k, p in enumerate(_list(d.get('path', []), 'path'))),
        robot_radius=_num(_get(d, 'robot_radius', where), 'robot_radius'),
        seed=seed,
        description=str(d.get('description', '') or ''),
        decoys=tuple(_decoy_from_dict(v, f'decoys[{k}]')
                     for k, v in enumerate(_list(d.get('decoys', []), 'decoys'))),
    )
    if validate:
        validate_world(spec)
    return spec


def save_world(spec: WorldSpec, path: str | Path) -> Path:
    """Write `spec` as a YAML world file; `load_world` gives back an equal spec."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(world_to_dict(spec), sort_keys=False, default_flow_style=None,
                          width=100)
    return write_text_atomic(
        path, '# csom_mapper debris world (sim_bridge.world); metres, radians\n' + text)


def resolve_world(name_or_path: str | Path) -> Path:
    """A world file path from a path or a bare name in config/worlds (e.g. 'paper')."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    for base in (WORLDS_DIR, Path(sys.prefix) / 'share' / 'csom_mapper' / 'config' / 'worlds'):
        for cand in (base / p.name, base / f'{p.name}.yaml'):
            if cand.is_file():
                return cand
    raise WorldError(f'world {str(name_or_path)!r} not found (neither a file nor in {WORLDS_DIR})')


def load_world(path: str | Path, *, validate: bool = True) -> WorldSpec:
    """Read a YAML world file (a path or a name in config/worlds) and validate it."""
    p = resolve_world(path)
    try:
        text = p.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldError(f'cannot read world file {p}: {exc}') from None
    try:
        data = yaml.safe_load(text)  # plain data only: no python/* tags, nothing runs
    except yaml.YAMLError as exc:
        raise WorldError(f'world file {p} is not valid YAML: {exc}') from None
    except RecursionError:
        raise WorldError(f'world file {p} is nested too deeply') from None
    if not isinstance(data, Mapping):
        raise WorldError(f'world file {p} must hold a mapping, got {type(data).__name__}')
    try:
        return world_from_dict(data, validate=validate)
    except WorldError as exc:
        raise WorldError(f'world file {p}: {exc}') from None


def main(argv: list[str] | None = None) -> None:
    """Generate a world file: `python -m sim_bridge.world --seed 3 --out config/worlds/x.yaml`."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--size', type=int, nargs=2, default=(8, 8))
    ap.add_argument('--victims', type=int, default=5)
    ap.add_argument('--decoys', type=int, default=0, help='person-coloured debris to place')
    ap.add_argument('--name', default=None)
    ap.add_argument('--out', required=True)
    a = ap.parse_args(argv)
    spec = generate_world(a.seed, tuple(a.size), n_victims=a.victims, name=a.name,
                          n_decoys=a.decoys)
    save_world(spec, a.out)
    length = sum(math.dist(p, q) for p, q in zip(spec.path, spec.path[1:], strict=False))
    print(f'{a.out}: {len(spec.walls)} walls, {len(spec.rubble)} rubble, '
          f'{len(spec.victims)} victims, {len(spec.decoys)} decoys, path {len(spec.path)} '
          f'points {length:.1f} m')


if __name__ == '__main__':
    main()
