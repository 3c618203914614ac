"""Cluttered worlds: mazes whose persons stand where a detector sees them badly before well.

Each person stands in a straight corridor at least `MIN_RUN` cells long, in one of four
settings taken in turn (`SETTINGS`): against a side wall, in a corner at the corridor's end,
half behind a low piece of rubble on the side the corridor runs on, or opposite rubble that
narrows the corridor. Driving down the corridor to it, the robot's camera sees the person far
away and obliquely first, then face on: the tour ends its way to each person with a leg
straight at them, from 0.8 m to its approach point 0.45 m away (`world.plan_tour` with
`face=FACE_LENGTH`; arriving at the approach point on the heading of the way there, two
persons in ten worlds were never in the camera's view). Decoys are placed as in every world
with decoys (`world._place_decoys`), and the tour views them twice.

The generator (`generate_cluttered_world`) draws from default_rng([seed, CLUTTERED_STREAM])
only, so a seed gives the same world bit for bit, and the other generated worlds, made by
`world.generate_world`, never see it. Plain geometry on the ground truth; no PyBullet here.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Final

import numpy as np

from sim_bridge.decoys import FACE_LENGTH
from sim_bridge.errors import WorldError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.world import (
    _all_cells_reachable,
    _approach_point,
    _box_distance,
    _carve_maze,
    _open_sides,
    _pair,
    _place_decoys,
    _wall_boxes,
    plan_tour,
    random_rubble_piece,
    validate_world,
)
from sim_bridge.world_spec import Box, Decoy, Victim, WorldSpec

__all__ = ['CLUTTERED_STREAM', 'MIN_RUN', 'PERSON_GAP', 'PERSON_SIZE', 'SETTINGS',
           'generate_cluttered_world', 'larger_than_a_person', 'person_settings']

#: The generator of a cluttered world is default_rng([seed, CLUTTERED_STREAM]).
CLUTTERED_STREAM: Final = 2
#: Person k stands in SETTINGS[k % 4].
SETTINGS: Final = ('wall', 'corner', 'rubble', 'narrow')
#: A person's corridor: at least this many cells in a straight line through its cell.
MIN_RUN: Final = 3
#: Persons keep this far apart (m, centre to centre), beyond the reach of one victim node: the
#: map makes one node of the detections within victim_insertion_distance (1 m,
#: csom_mapper/core/params.py) of it, and a detection lies on its person's near surface
#: (0.1 m from the centre) scattered by the pose's error (a person's detections spread
#: 0.05-0.13 m, docs/decisions.md); at 1.01 m apart two persons against one wall made one node
#: (cluttered-large seed 1). 1.5 m also keeps one match radius (1 m) to one person.
PERSON_GAP: Final = 1.5
#: A person's surface stands this far (m) from its wall: drawn in [lo, hi).
WALL_GAP: Final = (0.01, 0.04)
_AXES: Final = ((1, 0), (0, 1))
#: The largest a person may measure to the person model (m, span and top): its defaults'
#: person (0.2 m x 0.25 m, msg_defs/person.py) plus their size tolerance (0.05 m).
PERSON_SIZE: Final = (0.25, 0.30)
#: The tour's approach distance and clearance margin (`world.plan_tour`'s defaults).
_APPROACH, _MARGIN = 0.45, 0.06


def _run(i: int, j: int, axis: tuple[int, int], size: tuple[int, int],
         open_pairs: set[tuple[int, int, int, int]]) -> tuple[int, int]:
    """How many cells the corridor through (i, j) runs on along +axis and along -axis."""
    nx, ny = size
    out = []
    for sign in (1, -1):
        n, (a, b) = 0, (i, j)
        while True:
            c, d = a + sign * axis[0], b + sign * axis[1]
            if not (0 <= c < nx and 0 <= d < ny) or _pair(a, b, c, d) not in open_pairs:
                break
            n, (a, b) = n + 1, (c, d)
        out.append(n)
    return out[0], out[1]


def _box(center: tuple[float, float], along: float, across: float, hz: float,
         axis: tuple[int, int]) -> Box:
    """An axis-aligned box on the floor: `along` the corridor's axis, `across` it (half sizes)."""
    hx, hy = (along, across) if axis == (1, 0) else (across, along)
    return Box((round(center[0], 4), round(center[1], 4), round(hz, 4)),
               (round(hx, 4), round(hy, 4), round(hz, 4)))


def _place(rng: np.random.Generator, setting: str, cell: tuple[int, int],
           axis: tuple[int, int], side: tuple[int, int], runs: tuple[int, int],
           cs: float, wall_thickness: float,
           vr: float) -> tuple[Victim, tuple[Box, ...]] | None:
    """A person in `setting` against the closed `side` of a corridor cell, and its rubble.

    None when the cell does not offer the setting (a corner needs the corridor to end at the
    cell). The rubble of 'rubble' and 'narrow' lies towards the longer run, where the robot
    most likely comes from.
    """
    face = cs / 2 - wall_thickness / 2  # cell centre to a wall's face
    off = face - vr - float(rng.uniform(*WALL_GAP))
    cx, cy = cell[0] * cs, cell[1] * cs
    toward = 1 if runs[0] >= runs[1] else -1  # along +axis or -axis
    if setting == 'corner':
        if min(runs) > 0:
            return None
        end = 1 if runs[0] == 0 else -1  # the corridor ends on this side of the cell
        along = end * (face - vr - float(rng.uniform(*WALL_GAP)))
    else:
        along = float(rng.uniform(-0.2, 0.2)) * cs
    px = cx + side[0] * off + axis[0] * along
    py = cy + side[1] * off + axis[1] * along
    person = Victim(round(px, 4), round(py, 4), vr, 0.25)
    if setting in ('wall', 'corner'):
        return person, ()
    if setting == 'rubble':  # low, beside the person, between it and the corridor's far end
        half_along = float(rng.uniform(0.08, 0.14))
        half_across = float(rng.uniform(0.09, 0.13))
        hz = float(rng.uniform(0.06, 0.11))
        shift = vr + float(rng.uniform(0.02, 0.05)) + half_along
    else:  # 'narrow': against the opposite wall, just before the person
        half_along = float(rng.uniform(0.2, 0.3))
        half_across = float(rng.uniform(0.14, 0.19))
        hz = float(rng.uniform(0.08, 0.15))
        shift = vr + 0.15 + half_along + float(rng.uniform(0.0, 0.1))
        side = (-side[0], -side[1])
    lateral = face - half_across - 0.005
    bx = cx + side[0] * lateral + axis[0] * (along + toward * shift)
    by = cy + side[1] * lateral + axis[1] * (along + toward * shift)
    return person, (_box((bx, by), half_along, half_across, hz, axis),)


def generate_cluttered_world(seed: int, size: tuple[int, int] = (10, 10), *,
                             n_victims: int = 5, n_decoys: int = 5, cell_size: float = 1.0,
                             loop_fraction: float = 0.1, wall_thickness: float = 0.1,
                             wall_height: float = 0.4, robot_radius: float = 0.1,
                             rubble_margin: float = 0.08,
                             name: str | None = None) -> WorldSpec:
    """A seeded maze of `size` cells whose persons stand in SETTINGS, with decoys and rubble.

    The maze is carved as `world.generate_world` carves it; each person is tried in the
    corridor cells of its setting, longest corridors first, and kept when it overlaps nothing,
    keeps PERSON_GAP from the others and the tour can face it from 0.45 m with every cell
    still reachable. Then free rubble as in every generated world, the decoys, the tour.
    WorldError when a setting finds no place (a world too small).
    """
    nx, ny = int(size[0]), int(size[1])
    if nx < 3 or ny < 3:
        raise WorldError(f'a cluttered world needs at least 3 x 3 cells, got {nx} x {ny}')
    rng = np.random.default_rng([seed, CLUTTERED_STREAM])
    cs = float(cell_size)
    open_pairs = _carve_maze(nx, ny, rng)
    closed_internal = [p for p in
                       [_pair(i, j, i + 1, j) for i in range(nx - 1) for j in range(ny)]
                       + [_pair(i, j, i, j + 1) for i in range(nx) for j in range(ny - 1)]
                       if p not in open_pairs]
    for k in rng.permutation(len(closed_internal))[:round(loop_fraction * len(closed_internal))]:
        open_pairs.add(closed_internal[int(k)])
    settings = [SETTINGS[k % len(SETTINGS)] for k in range(n_victims)]
    spec = WorldSpec(name=name or f'cluttered_{seed}',
                     bounds=(-cs / 2, -cs / 2, (nx - 0.5) * cs, (ny - 0.5) * cs),
                     cell_size=cs, entrance=(0.0, 0.0),
                     walls=tuple(_wall_boxes(nx, ny, cs, open_pairs, wall_thickness,
                                             wall_height)),
                     robot_radius=robot_radius, seed=int(seed),
                     description=f'generate_cluttered_world(seed={seed}, size=({nx}, {ny}), '
                                 f'n_decoys={n_decoys}); persons: {", ".join(settings)}')
    clearance = robot_radius + rubble_margin
    inflate = robot_radius + _MARGIN

    # corridor cells: (cell, axis, closed side across the axis, runs along +axis and -axis)
    corridors = []
    for i in range(nx):
        for j in range(ny):
            if (i, j) in ((0, 0), (1, 0), (0, 1)):
                continue
            sides = _open_sides(i, j, nx, ny, open_pairs)
            for axis in _AXES:
                runs = _run(i, j, axis, (nx, ny), open_pairs)
                if 1 + sum(runs) < MIN_RUN:
                    continue
                for side in ((axis[1], axis[0]), (-axis[1], -axis[0])):
                    if side not in sides:
                        corridors.append(((i, j), axis, side, runs))
    order = [corridors[int(k)] for k in rng.permutation(len(corridors))]
    order.sort(key=lambda c: -min(1 + sum(c[3]), 5))  # stable: longer corridors first
    used: set[tuple[int, int]] = set()
    victims: list[Victim] = []
    rubble: list[Box] = []
    for setting in settings:
        for cell, axis, side, runs in order:
            if cell in used:
                continue
            if setting == 'narrow' and (-side[0], -side[1]) in _open_sides(
                    *cell, nx, ny, open_pairs):
                continue
            placed = _place(rng, setting, cell, axis, side, runs, cs, wall_thickness, 0.1)
            if placed is None:
                continue
            person, boxes = placed
            if any(math.hypot(person.x - v.x, person.y - v.y) < PERSON_GAP for v in victims):
                continue
            trial = replace(spec, victims=(*victims, person), rubble=(*rubble, *boxes))
            gt = GroundTruth(trial, resolution=0.04)
            _, dist = gt.nearest_obstacle(person.x, person.y, victims=False)
            if dist < person.radius + 0.005:
                continue
            if _approach_point(gt, person, _APPROACH, inflate) == (person.x, person.y):
                continue
            if not _all_cells_reachable(gt, nx, ny, cs, clearance):
                continue
            victims.append(person)
            rubble.extend(boxes)
            used.add(cell)
            break
        else:
            raise WorldError(f'no corridor of this {nx} x {ny} world holds a person '
                             f'in the {setting!r} setting; ask for fewer persons')
    spec = replace(spec, victims=tuple(victims), rubble=tuple(rubble))

    # free rubble, as in every generated world, away from the persons
    free: list[Box] = []
    for _ in range((nx * ny) // 3):
        piece = random_rubble_piece(rng, nx, ny, cs)
        if any(_box_distance(piece, v.x, v.y) < v.radius + 2 * clearance for v in victims):
            continue
        trial = replace(spec, rubble=(*spec.rubble, *free, piece))
        gt = GroundTruth(trial, resolution=0.04)
        if gt.clearance(*spec.entrance) < clearance + 0.1:
            continue
        if _all_cells_reachable(gt, nx, ny, cs, clearance):
            free.append(piece)
    spec = replace(spec, rubble=(*spec.rubble, *free))
    if n_decoys:
        cells = [(round(v.x / cs), round(v.y / cs)) for v in victims]
        spec = _place_decoys(spec, n_decoys, cells, open_pairs, wall_thickness, clearance,
                             (nx, ny), keep=larger_than_a_person)
    spec = replace(spec, path=tuple(plan_tour(spec, face=FACE_LENGTH)))
    validate_world(spec)
    return spec


def larger_than_a_person(decoy: Decoy) -> bool:
    """True when some view of the decoy shows more than a person: its widest horizontal
    extent (a box's footprint diagonal, a drum's diameter) or its top beyond PERSON_SIZE.

    The generator's boxes may be as small as 0.12 m x 0.12 m x 0.1 m, smaller than a
    person in every view: a person to any size gate, however it is seen (a 0.14 m x 0.19 m
    x 0.19 m box, 0.24 m across its diagonal, measured 0.21-0.23 m from every side and stayed
    reported in cluttered-large seed 1). The cluttered worlds test telling persons from
    debris, so their decoys are debris a person's size cannot be.
    """
    hx, hy = decoy.footprint_half_extents()
    widest = 2.0 * (decoy.radius if decoy.shape == 'cylinder' else math.hypot(hx, hy))
    return widest > PERSON_SIZE[0] or 2.0 * decoy.center[2] > PERSON_SIZE[1]


def person_settings(spec: WorldSpec) -> list[str]:
    """The setting of each person of a cluttered world, from its description ([] otherwise)."""
    head, sep, tail = spec.description.partition('; persons: ')
    if not sep or not head.startswith('generate_cluttered_world('):
        return []
    return [s.strip() for s in tail.split(',') if s.strip()]
