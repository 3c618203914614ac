"""Decoys: person-coloured debris, how the generator shapes them and where the robot views them.

A decoy is drawn in the victims' light grey (`physics.DECOY_RGBA`), so the camera's detector,
which sees only colour and depth, reports it as a person; the ground truth knows better.
Three kinds are generated, each in a size no person has here (victims are 0.1 m x 0.25 m
cylinders): a box (a crate), a thin tilted box (a slab of plasterboard) and a wide drum.

The scripted tour looks at each decoy from two places (`decoy_views`): a view is a point
`VIEW_DISTANCES` from the decoy and a short leg of `FACE_LENGTH` straight at it, so pure
pursuit drives the robot towards it with the camera on it; the second view starts at least
`VIEW_SEPARATION` from the first. Plain geometry on the ground truth; no PyBullet here.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from sim_bridge.ground_truth import GroundTruth
from sim_bridge.world_spec import Decoy, Vec2, WorldSpec

__all__ = ['DECOY_KINDS', 'FACE_LENGTH', 'VIEW_DISTANCES', 'VIEW_SEPARATION', 'decoy_problem',
           'decoy_views', 'random_decoy']

DECOY_KINDS: Final = ('box', 'slab', 'drum')
#: Distances (m) from a decoy's centre at which a view may start, in order of preference.
VIEW_DISTANCES: Final = (1.0, 0.9, 1.2)
#: Length (m) of a view's leg straight at the decoy: longer than pure pursuit's lookahead
#: (0.15 m) and its corner slack, so the controller turns onto the leg, not past it.
FACE_LENGTH: Final = 0.35
#: The two views of a decoy start at least this far apart (m).
VIEW_SEPARATION: Final = 0.4
#: A decoy's lowest point must lie within this (m) of the floor.
FLOOR_TOLERANCE: Final = 0.01
_ANGLES: Final = 72


def random_decoy(rng: np.random.Generator, cell: Vec2, side: tuple[int, int],
                 cell_size: float, wall_thickness: float) -> Decoy:
    """A decoy of a random kind and size standing against the `side` (di, dj) of a cell.

    Sizes are rounded to 0.1 mm like the rubble's, so a world file round trips exactly.
    """
    kind = DECOY_KINDS[int(rng.integers(len(DECOY_KINDS)))]
    yaw = float(rng.uniform(-math.pi, math.pi))
    tilt = 0.0
    if kind == 'box':
        hx, hy = float(rng.uniform(0.06, 0.2)), float(rng.uniform(0.06, 0.2))
        hz = float(rng.uniform(0.05, 0.2))
        cz, reach = hz, math.hypot(hx, hy)
    elif kind == 'slab':
        hx, hy, hz = float(rng.uniform(0.15, 0.3)), float(rng.uniform(0.1, 0.2)), 0.02
        tilt = float(rng.uniform(0.25, 0.6))
        cz = hy * math.sin(tilt) + hz * math.cos(tilt)
        reach = math.hypot(hx, hy * math.cos(tilt) + hz * math.sin(tilt))
    else:
        r, h = float(rng.uniform(0.13, 0.2)), float(rng.uniform(0.1, 0.45))
        hx = hy = r
        hz, cz, reach, yaw = h / 2, h / 2, r, 0.0
    lateral = float(rng.uniform(-0.15, 0.15)) * cell_size
    offset = max(0.0, cell_size / 2 - wall_thickness / 2 - reach - 0.03)
    x = cell[0] + side[0] * offset + side[1] * lateral
    y = cell[1] + side[1] * offset + side[0] * lateral
    return Decoy('cylinder' if kind == 'drum' else 'box',
                 (round(x, 4), round(y, 4), round(cz, 4)),
                 (round(hx, 4), round(hy, 4), round(hz, 4)), round(yaw, 4), round(tilt, 4))


def decoy_views(gt: GroundTruth, decoy: Decoy, inflate: float) -> list[tuple[Vec2, Vec2]]:
    """Up to two views (start, end) of a decoy: the end lies FACE_LENGTH nearer the decoy.

    A view needs `inflate` clearance at both ends and along its leg, and a line of sight
    from both ends to the decoy's centre past every wall and rubble. The first view is the
    roomiest at the most preferred distance; the second the roomiest starting at least
    VIEW_SEPARATION from the first.
    """
    cx, cy = decoy.center[0], decoy.center[1]
    candidates: list[tuple[float, Vec2, Vec2]] = []
    for rank, dist in enumerate(VIEW_DISTANCES):
        for a in np.linspace(-math.pi, math.pi, _ANGLES, endpoint=False):
            ux, uy = math.cos(a), math.sin(a)
            start = (cx + dist * ux, cy + dist * uy)
            end = (cx + (dist - FACE_LENGTH) * ux, cy + (dist - FACE_LENGTH) * uy)
            if not (gt.is_free(*start, inflate=inflate) and gt.is_free(*end, inflate=inflate)):
                continue
            if gt.segment_obstacle(start, end, inflate=inflate, victims=True) is not None:
                continue
            if any(gt.segment_crosses_obstacle(p, (cx, cy)) for p in (start, end)):
                continue
            room = min(gt.clearance(*start), gt.clearance(*end))
            candidates.append((room - 0.01 * rank, start, end))
    candidates.sort(key=lambda c: -c[0])
    if not candidates:
        return []
    first = candidates[0]
    views = [(first[1], first[2])]
    for _, start, end in candidates[1:]:
        if math.dist(start, first[1]) >= VIEW_SEPARATION:
            views.append((start, end))
            break
    return views


def decoy_problem(spec: WorldSpec, gt: GroundTruth, k: int) -> str | None:
    """What is wrong with decoy k of a world (sizes, bounds, floor, overlaps), or None."""
    d = spec.decoys[k]
    where = f'decoy {k} at ({d.center[0]}, {d.center[1]})'
    if d.shape not in ('box', 'cylinder'):
        return f"decoy {k} has unknown shape {d.shape!r} (choose 'box' or 'cylinder')"
    if min(d.half_extents) <= 0:
        return f'decoy {k} has non-positive sizes {d.half_extents}'
    if d.shape == 'cylinder':
        if d.half_extents[0] != d.half_extents[1]:
            return f'decoy {k}: a cylinder has one radius, got {d.half_extents[:2]}'
        if d.tilt != 0.0:
            return f'decoy {k}: a cylinder decoy stands upright (tilt 0), got tilt {d.tilt}'
    xmin, ymin, xmax, ymax = spec.bounds
    if not (xmin < d.center[0] < xmax and ymin < d.center[1] < ymax):
        return f'{where} is outside the bounds {spec.bounds}'
    _, hy, hz = d.half_extents
    half_height = hy * abs(math.sin(d.tilt)) + hz * abs(math.cos(d.tilt))
    bottom = d.center[2] - half_height
    if abs(bottom) > FLOOR_TOLERANCE:
        return (f'{where} does not stand on the floor: its lowest point is at z = {bottom:.3f} m '
                f'(centre z should be {half_height:.4f})')
    other = gt.decoy_overlap(k)
    if other is not None:
        return f'{where} overlaps {other}'
    return None
