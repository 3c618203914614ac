"""explored_fraction: the share of a world's free floor within the IR's reach of the true path
so far, one figure per run and a time series (docs/exploration.md).

The floor is sampled on a lattice (`SPACING`, 0.1 m, cell centres over the world's bounds).
A lattice point is free when the ground truth has no wall, rubble or person there; it counts
in the world's area when some place the robot's centre can reach from the entrance
(`GroundTruth.reachable_mask`, a robot of the world's radius) sees it within `reach`; the
robot has explored it by time t when a point of its true path before t does. "Sees": the
straight segment from the path point to the lattice point crosses no occupied cell of the
ground truth's raster (0.02 m). `reach` is the IR's from the robot's centre: the body's
radius plus the beams' maximum range (0.1 + 0.4 m for the sim robot, sim_bridge.sensors).
The disc is an upper bound of what the four forward beams saw: a robot that turns on the
spot sweeps it, one that drives straight sees a 90-degree fan of it; it measures where the
robot went, not how well it looked.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from sim_bridge.ground_truth import GroundTruth

if TYPE_CHECKING:  # annotations only
    from sim_bridge.world_spec import WorldSpec

__all__ = ['SERIES_STEP_S', 'SPACING', 'ExploredArea', 'SightRaster', 'explored_series',
           'first_seen', 'mean_series']

#: m between the lattice's points
SPACING: Final = 0.1
#: m between the path points looked from (a finer path only repeats what its neighbours saw)
PATH_STEP: Final = 0.05
#: s between two values of the time series in results.json
SERIES_STEP_S: Final = 10.0


class SightRaster:
    """An occupancy raster ([iy, ix], True = occupied) and the straight sight lines over it."""

    def __init__(self, occupied: np.ndarray, origin: tuple[float, float],
                 resolution: float) -> None:
        if occupied.ndim != 2 or resolution <= 0.0:
            raise ValueError('a sight raster needs a 2-D grid and a resolution > 0')
        self.occupied = np.asarray(occupied, dtype=bool)
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)

    def cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (iy, ix) of each point (k x 2), clipped to the raster."""
        h, w = self.occupied.shape
        ix = np.clip(((points[..., 0] - self.origin[0]) / self.resolution).astype(np.int64),
                     0, w - 1)
        iy = np.clip(((points[..., 1] - self.origin[1]) / self.resolution).astype(np.int64),
                     0, h - 1)
        return iy, ix

    def occupied_at(self, points: np.ndarray) -> np.ndarray:
        """Whether each point (k x 2) is in an occupied cell."""
        iy, ix = self.cells(points)
        return self.occupied[iy, ix]

    def visible(self, origin: Sequence[float], targets: np.ndarray, reach: float) -> np.ndarray:
        """Whether each target (k x 2) is seen from `origin`: the segment, sampled every half
        cell, crosses no occupied cell (the targets' own cells included)."""
        if len(targets) == 0:
            return np.zeros(0, dtype=bool)
        steps = max(2, math.ceil(2.0 * reach / self.resolution) + 1)
        s = np.linspace(0.0, 1.0, steps)[None, :, None]
        o = np.asarray(origin, dtype=float)[None, None, :2]
        samples = o + s * (targets[:, None, :] - o)
        blocked: np.ndarray = np.asarray(self.occupied_at(samples).any(axis=1), dtype=bool)
        return ~blocked


class ExploredArea:
    """A world's free floor lattice (`points`, the module docstring's area) and what a path
    saw of it."""

    def __init__(self, world: WorldSpec, *, reach: float, spacing: float = SPACING,
                 gt: GroundTruth | None = None) -> None:
        if not (reach > 0.0 and spacing > 0.0):
            raise ValueError('explored_fraction needs reach and spacing > 0')
        gt = GroundTruth(world) if gt is None else gt
        self.reach = float(reach)
        self.raster = SightRaster(gt.occupancy, gt.origin, gt.resolution)
        xmin, ymin, xmax, ymax = world.bounds
        xs = xmin + (np.arange(max(1, round((xmax - xmin) / spacing))) + 0.5) * spacing
        ys = ymin + (np.arange(max(1, round((ymax - ymin) / spacing))) + 0.5) * spacing
        gx, gy = np.meshgrid(xs, ys)
        lattice = np.column_stack([gx.ravel(), gy.ravel()])
        free = lattice[~self.raster.occupied_at(lattice)]
        iy, ix = self.raster.cells(lattice)
        centres = lattice[gt.reachable_mask(world.entrance)[iy, ix]]
        seen = _first_seen(free, centres, np.zeros(len(centres)), self.raster, self.reach)
        #: the free lattice points some reachable place sees (n x 2): the world's area
        self.points = free[np.isfinite(seen)]

    def first_seen(self, path: ArrayLike, times: ArrayLike) -> np.ndarray:
        """Per point of `points`, the first time the path saw it (inf: never)."""
        return first_seen(self.points, path, times, self.raster, self.reach)


def first_seen(points: np.ndarray, path: ArrayLike, times: ArrayLike, raster: SightRaster,
               reach: float) -> np.ndarray:
    """Per point (k x 2), the first of `times` at which a point of `path` (n x 2, in time
    order) within `reach` sees it over `raster`; inf when none does. The path is thinned to
    points PATH_STEP apart first (each kept with its own time)."""
    xy = np.asarray(path, dtype=float).reshape(-1, 2)
    t = np.asarray(times, dtype=float).reshape(-1)
    if len(xy) != len(t):
        raise ValueError('explored_fraction needs one time per path point')
    keep: list[int] = []
    for k in range(len(xy)):
        if not keep or math.dist(xy[k], xy[keep[-1]]) >= PATH_STEP:
            keep.append(k)
    if keep and keep[-1] != len(xy) - 1:
        keep.append(len(xy) - 1)
    return _first_seen(np.asarray(points, dtype=float).reshape(-1, 2), xy[keep], t[keep],
                       raster, reach)


def _first_seen(points: np.ndarray, origins: np.ndarray, times: np.ndarray,
                raster: SightRaster, reach: float) -> np.ndarray:
    """`first_seen` over origins already thinned."""
    seen = np.full(len(points), math.inf)
    if len(points) == 0 or len(origins) == 0:
        return seen
    near = cKDTree(points).query_ball_point(origins, reach)
    for origin, t, candidates in zip(origins, times, near, strict=True):
        if not candidates:
            continue
        index = np.asarray(candidates, dtype=np.int64)
        index = index[~np.isfinite(seen[index])]
        if len(index):
            seen[index[raster.visible(origin, points[index], reach)]] = t
    return seen


def explored_series(seen: np.ndarray, until: float, *,
                    step: float = SERIES_STEP_S) -> tuple[list[float], list[float]]:
    """(times, explored_fraction at each): every `step` s from 0, then `until`; the fraction
    at t is the share of `seen` (first_seen's times) at or before t (0 with no point)."""
    times = [k * step for k in range(math.floor(until / step) + 1)]
    if not times or times[-1] < until:
        times.append(float(until))
    n = len(seen)
    ordered = np.sort(seen)
    fractions = [float(np.searchsorted(ordered, t, side='right')) / n if n else 0.0
                 for t in times]
    return times, fractions


def mean_series(runs: Sequence[Mapping[str, Any]]) -> tuple[list[float], dict[str, list[float]]]:
    """The figure's lines from the runs' info['explored_fraction'] (`t_s` and a series per
    method): the times, and per method the mean over the runs; methods of one run (every
    CSOM method maps the same drive) share a line, named 'a, b'. Empty without a series."""
    found = [r['explored_fraction'] for r in runs if 'explored_fraction' in r]
    if not found or any(f['t_s'] != found[0]['t_s'] for f in found):
        return [], {}
    names = [m for m in found[0] if m != 't_s' and all(m in f for f in found)]
    lines: dict[tuple[float, ...], list[str]] = {}
    for name in names:
        mean = tuple(float(v) for v in np.mean([f[name] for f in found], axis=0))
        per_run = tuple(tuple(f[name]) for f in found)
        key = (*mean, *[v for run in per_run for v in run])
        lines.setdefault(key, []).append(name)
    width = len(found[0]['t_s'])
    return list(found[0]['t_s']), {', '.join(group): list(key[:width])
                                   for key, group in lines.items()}
