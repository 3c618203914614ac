"""The walls the IR has seen, kept in `map`, and the position each new sighting of one of them
measures: a wall seen again says how far the robot is from where it was.

Why: the wall heading (core/wall_heading.py) holds the heading, but not the position, and a
GPS receiver's multipath bias (0.5 m, wandering over 30 s) moves the fused position across
a 1 m corridor, so waypoints mapped on a later pass land in or beyond the walls the first
pass saw, and the map's edges cross them. A wall is a landmark with one coordinate that
matters, its distance along its normal: seen again, its offset against where it was kept is
the position's error along that normal (a loop closure in one dimension, as line features
are used in EKF SLAM).

How:
- A wall (a `WallSighting` of the wall finder: a straight run of one beam's hits) is put in
  `map` by the fused pose now: its direction, its offset c = n . p (n its unit normal, p a
  point of it), its extent along itself, the side the robot saw it from, and the variance of
  c (the position's variance along n then, plus `flatness`^2: a real wall's face is no
  plane). Every wall is kept.
- A new wall matches a kept one when it is parallel within `max_angle`, on the same side (a
  wall's two faces are two walls), overlaps it along its length (within `overlap_margin`),
  lies within `max_offset` of it, and was kept at least `min_age` s before: a wall seen a
  moment ago carries the same GPS bias as the position now (its time constant is 30 s), so
  its agreement would prove nothing. Among matches the nearest one is taken.
- The match measures the position along n: the innovation is the kept offset less the new
  one, its variance the kept wall's plus the new one's (the kept wall's error and the
  position's are taken as independent: after `min_age` the bias has mostly moved on). The
  pose filter gates it (`PoseFilter.update_wall_offset`): a wrong match (another wall of the
  same direction nearby) is refused and counted, never believed by number.

No ROS here; deterministic (no randomness, no clock; walls in the order seen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from csom_mapper.core.param_spec import check_fields, param_field

__all__ = ['WallMap', 'WallMapParams', 'WallOffset']

_CELL = 2.0  # m: the kept walls are found by the cells their centres are in


@dataclass(frozen=True, slots=True)
class WallMapParams:
    """The wall map's tunables; a bad value raises ValueError with its range."""

    min_age: float = param_field(
        30.0, 'a wall seen again measures the position only against one kept this many '
        'seconds before or more (the GPS bias moves on; a recent wall shares its error)',
        low=0.0, high=1e6)
    max_angle: float = param_field(
        3.0, 'a new wall matches a kept one parallel within this (deg)', low=0.0, high=45.0,
        low_open=True)
    max_offset: float = param_field(
        0.5, 'a new wall matches a kept one within this (m) along its normal', low=0.0,
        high=10.0, low_open=True)
    flatness: float = param_field(
        0.02, "how far a wall's face strays from a plane (m, 1 sigma): plaster, a bowed "
        'panel, dust; added to every wall offset', low=0.0, high=1.0, low_open=True)
    overlap_margin: float = param_field(
        0.1, 'a new wall matches a kept one whose extent it overlaps within this (m)', low=0.0,
        high=10.0)

    def __post_init__(self) -> None:
        """Each value checked by its spec."""
        check_fields(self)


class WallOffset(NamedTuple):
    """A wall seen again: the position's error along the unit normal (cos a, sin a) of the
    kept wall (`innovation`, m: move the position by it along the normal) and its variance
    (m^2)."""

    normal: float
    innovation: float
    variance: float


class _Kept(NamedTuple):
    stamp: float
    direction: float  # rad in [0, pi)
    offset: float  # m: n . p, n = (-sin direction, cos direction)
    low: float  # m: its extent along u = (cos direction, sin direction)
    high: float
    side: float  # the sign of n . (robot - p) when it was seen
    variance: float  # of `offset`, m^2


class WallMap:
    """Walls kept in `map`, and the offsets new sightings of them measure (module
    docstring)."""

    def __init__(self, params: WallMapParams | None = None) -> None:
        self.params = params if params is not None else WallMapParams()
        self._cells: dict[tuple[int, int], list[_Kept]] = {}
        self.walls = 0  # walls kept
        self.matched = 0  # new walls that matched a kept one

    def observe(self, stamp: float, direction: float, centre: tuple[float, float],
                half_span: float, robot: tuple[float, float], variance: float
                ) -> WallOffset | None:
        """A wall seen now: its `direction` (rad, in `map`), its `centre` (m, in `map`, by the
        pose now), half its length (m), the robot's position (m) and the variance (m^2) of
        the wall's offset along its normal. Kept; the offset it measures against the
        nearest matching kept wall, or None."""
        direction %= math.pi
        nx, ny = -math.sin(direction), math.cos(direction)
        ux, uy = -ny, nx
        offset = nx * centre[0] + ny * centre[1]
        along = ux * centre[0] + uy * centre[1]
        side = math.copysign(1.0, nx * (robot[0] - centre[0]) + ny * (robot[1] - centre[1]))
        found = self._match(stamp, direction, centre, offset, along, half_span, side)
        variance += self.params.flatness ** 2
        wall = _Kept(stamp, direction, offset, along - half_span, along + half_span, side,
                     variance)
        self._cells.setdefault(self._cell(centre), []).append(wall)
        self.walls += 1
        if found is None:
            return None
        self.matched += 1
        kept = found
        # the kept wall's normal, oriented as the new one's (the directions agree within
        # max_angle modulo pi)
        flip = math.cos(kept.direction - direction) < 0.0
        normal = kept.direction + 0.5 * math.pi + (math.pi if flip else 0.0)
        kn = (math.cos(normal), math.sin(normal))
        innovation = (kept.offset if not flip else -kept.offset) - (
            kn[0] * centre[0] + kn[1] * centre[1])
        return WallOffset(normal, innovation, kept.variance + variance)

    def _match(self, stamp: float, direction: float, centre: tuple[float, float],
               offset: float, along: float, half_span: float, side: float) -> _Kept | None:
        """The nearest kept wall the new one matches (module docstring), or None."""
        p = self.params
        reach = p.max_offset + half_span + p.overlap_margin
        cx, cy = self._cell(centre)
        span = math.ceil(reach / _CELL) + 1
        best: _Kept | None = None
        best_gap = math.inf
        tolerance = math.radians(p.max_angle)
        for i in range(cx - span, cx + span + 1):
            for j in range(cy - span, cy + span + 1):
                for kept in self._cells.get((i, j), ()):
                    if stamp - kept.stamp < p.min_age:
                        continue
                    turn = (kept.direction - direction + 0.5 * math.pi) % math.pi - 0.5 * math.pi
                    if abs(turn) > tolerance:
                        continue
                    flip = math.cos(kept.direction - direction) < 0.0
                    sign = -1.0 if flip else 1.0
                    if kept.side * sign != side:
                        continue
                    gap = abs(kept.offset * sign - offset)
                    if gap > p.max_offset or gap >= best_gap:
                        continue
                    low, high = (kept.low, kept.high) if not flip else (-kept.high, -kept.low)
                    if high + p.overlap_margin < along - half_span or \
                            low - p.overlap_margin > along + half_span:
                        continue
                    best, best_gap = kept, gap
        return best

    @staticmethod
    def _cell(point: tuple[float, float]) -> tuple[int, int]:
        """The grid cell of a point."""
        return (math.floor(point[0] / _CELL), math.floor(point[1] / _CELL))
