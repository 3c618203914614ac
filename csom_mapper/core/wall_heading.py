"""A heading reference from the building's walls: the IR's hits along a straight wall give the
wall's direction against the robot, and walls run along a few directions (the building's
axes), so the wall says where the robot heads, whatever the GPS bias does to its position.

Why: a MEMS gyro's yaw drifts, and the fixes that should hold it (the GPS course, through the
filter's position-heading covariance) wander with the receiver's multipath bias (0.5 m over
30 s moves the fixes about as fast as the robot drives), so the heading bends and the map
with it. A wall's direction does not move with the position's error. This is heuristic drift
elimination (Borenstein, Ojeda and Kwanmuang, "Heuristic Drift Elimination for Personnel
Tracking Systems", Journal of Navigation 62(1), 2009: corridors and walls of most buildings
run along dominant directions 90 degrees apart) applied to a wheeled robot's IR. A collapsed
building keeps most of its standing walls on its axes; rubble, a leaning slab or a person's
body is not a straight line of the length asked, or is off the axes and gated out.

How:
- Each IR beam's hits are put in the filter's dead-reckoning frame (`local_pose`: the motion
  alone, no update's correction; it drifts over minutes, not over the seconds a wall takes
  to pass: a gyro bias of 0.0005 rad/s turns it 0.1 degree in 3 s). The last `window_s` of
  each beam's hits are fitted with a line (principal axis); a beam that reads nothing, or
  hits farther than `max_gap` from the previous one, starts over.
- A fit is a wall when it has `min_points` hits or more (6), spans `min_span` m or more (0.2
  m: with the sim's 3 mm of IR noise its direction is then good to about a degree) and
  every hit lies within `max_residual` m of the line (else its oldest hit is dropped: a
  corner passes out of the window); its direction's variance is
  12 sigma^2 / (n span^2) (a line through n points spread over the span, sigma the RMS
  residual or the IR's noise, `range_sigma`, whichever is larger). The beam then starts over: each
  hit is in one wall only, so two walls are independent measurements.
- The axes: `axis` in degrees (the building's axes, 90 degrees apart, in `map`: from its
  plan, or an aerial image of its footprint), or learnt ('auto') from the first
  `learn_lines` walls' directions in `map`, taken only while the heading's sigma is within
  `learn_yaw_sigma` degrees (early in a run, before the gyro drifted): the circular mean
  (of four times the angle) of the largest set of them that agree within 3 degrees, once it
  holds half of them.
- A wall whose direction in `map` (its local direction turned by the map's yaw less the
  local yaw) is e off the nearest axis gives the heading measurement yaw - e, with the
  variance of its direction plus `wall_sigma`^2 (how far real walls stray from the axes).
  The pose filter gates it like a compass (`PoseFilter.update_wall_heading`): an error of
  more than three sigma of the heading is a wall off the axes, refused and counted.

No ROS here; deterministic (no randomness, no clock).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Final, NamedTuple

from csom_mapper.core.param_spec import check_fields, param_field

__all__ = ['WALL_HEADING_MODES', 'WallHeading', 'WallHeadingParams', 'WallSighting']

#: the session's `wall_heading` setting: off, the axes learnt, or given (`wall_axis`)
WALL_HEADING_MODES: Final = ('off', 'auto', 'axis')

_QUARTER: Final = 0.5 * math.pi
_LEARN_TOLERANCE: Final = math.radians(3.0)  # walls of one axis agree within this when learnt


@dataclass(frozen=True, slots=True)
class WallHeadingParams:
    """The wall heading's tunables; a bad value raises ValueError with its range."""

    window_s: float = param_field(
        4.0, "a beam's hits of the last this many seconds make a wall", low=0.0, high=60.0,
        low_open=True)
    min_points: int = param_field(6, 'hits a wall needs at least', low=3, high=10_000)
    min_span: float = param_field(
        0.2, 'a wall spans at least this (m) along its line', low=0.0, high=100.0, low_open=True)
    max_residual: float = param_field(
        0.012, "every hit of a wall lies within this (m) of its line (a corner's last hits "
        'would tilt a line that only asked it of their RMS)', low=0.0, high=1.0,
        low_open=True)
    max_gap: float = param_field(
        0.15, 'a hit farther than this (m) from the previous hit of its beam starts over (a '
        'corner, a doorway)', low=0.0, high=10.0, low_open=True)
    range_sigma: float = param_field(
        0.003, "the IR's range noise (m, 1 sigma): the least residual a wall is weighed by",
        low=0.0, high=1.0, low_open=True)
    wall_sigma: float = param_field(
        1.0, "how far the building's walls stray from its axes (deg, 1 sigma)", low=0.0,
        high=45.0, low_open=True)
    learn_lines: int = param_field(
        8, "walls averaged for the axes when they are learnt ('auto')", low=1, high=10_000)
    learn_yaw_sigma: float = param_field(
        2.0, "walls are learnt only while the heading's sigma is within this (deg)", low=0.0,
        high=45.0, low_open=True)

    def __post_init__(self) -> None:
        """Each value checked by its spec."""
        check_fields(self)


class WallSighting(NamedTuple):
    """A wall seen: the heading it measures (rad, in `map`) and that measurement's variance
    (rad^2), with the wall's direction in the dead-reckoning frame (rad, in [0, pi))."""

    yaw: float
    variance: float
    local_direction: float


class _Fit(NamedTuple):
    direction: float  # rad in [0, pi)
    span: float  # m
    residual: float  # m, RMS
    worst: float  # m, the farthest hit from the line


def _fit(points: deque[tuple[float, float, float]]) -> _Fit:
    """The principal axis of the points (stamp, x, y): its direction, the span along it and
    the RMS distance across it."""
    n = len(points)
    mx = sum(p[1] for p in points) / n
    my = sum(p[2] for p in points) / n
    sxx = sum((p[1] - mx) ** 2 for p in points) / n
    syy = sum((p[2] - my) ** 2 for p in points) / n
    sxy = sum((p[1] - mx) * (p[2] - my) for p in points) / n
    direction = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    c, s = math.cos(direction), math.sin(direction)
    along = [(p[1] - mx) * c + (p[2] - my) * s for p in points]
    across = [(p[2] - my) * c - (p[1] - mx) * s for p in points]
    rms = math.sqrt(sum(a * a for a in across) / n)
    return _Fit(direction % math.pi, max(along) - min(along), rms, max(map(abs, across)))


def _off_axis(direction: float, axis: float) -> float:
    """How far a line's direction is from the nearest of the axes axis + k pi/2 (rad, in
    [-pi/4, pi/4))."""
    return (direction - axis + 0.5 * _QUARTER) % _QUARTER - 0.5 * _QUARTER


class WallHeading:
    """Walls from the IR's hits, and the heading each one measures (module docstring)."""

    def __init__(self, params: WallHeadingParams | None = None, *,
                 axis_deg: float | None = None) -> None:
        self.params = params if params is not None else WallHeadingParams()
        self._axis = None if axis_deg is None else math.radians(axis_deg) % _QUARTER
        self._learnt: list[float] = []
        self._beams: dict[str, deque[tuple[float, float, float]]] = {}
        self.walls = 0  # walls seen (a fit that passed), whether or not the axes are known

    @property
    def axis(self) -> float | None:
        """The building's axis (rad, in [0, pi/2)), None until learnt."""
        return self._axis

    def observe(self, stamp: float, local: tuple[float, float, float],
                hits: list[tuple[str, float, float | None]], map_yaw: float,
                yaw_variance: float) -> list[WallSighting]:
        """One set of IR readings: `hits` are (beam, its angle in base_link (rad), the
        distance (m) from base_link to the hit, or None for no hit); `local` is the robot's
        dead-reckoning pose (x, y, yaw), `map_yaw` and `yaw_variance` the filter's heading
        now. The walls completed by these hits, as heading measurements (none while the axes
        are unknown)."""
        p = self.params
        lx, ly, lyaw = local
        found: list[tuple[float, float]] = []  # (local direction, its variance)
        for beam, angle, distance in hits:
            points = self._beams.setdefault(beam, deque())
            if distance is None:
                points.clear()
                continue
            hx = lx + distance * math.cos(lyaw + angle)
            hy = ly + distance * math.sin(lyaw + angle)
            if points and math.hypot(hx - points[-1][1], hy - points[-1][2]) > p.max_gap:
                points.clear()
            points.append((stamp, hx, hy))
            while points[0][0] < stamp - p.window_s:
                points.popleft()
            if len(points) < p.min_points:
                continue
            fit = _fit(points)
            if fit.worst > p.max_residual:
                points.popleft()  # a corner or rubble in the window: let it pass
                continue
            if fit.span < p.min_span:
                continue
            sigma = max(fit.residual, p.range_sigma)
            found.append((fit.direction, 12.0 * sigma * sigma / (len(points) * fit.span ** 2)))
            points.clear()
            self.walls += 1
        out = []
        turn = map_yaw - lyaw
        for direction, variance in found:
            in_map = (direction + turn) % math.pi
            if self._axis is None:
                if yaw_variance <= math.radians(p.learn_yaw_sigma) ** 2:
                    self._learn(in_map)
                continue
            error = _off_axis(in_map, self._axis)
            out.append(WallSighting(map_yaw - error,
                                    variance + math.radians(p.wall_sigma) ** 2, direction))
        return out

    def _learn(self, direction: float) -> None:
        """One wall towards the axes. Once `learn_lines` are in, the largest set of them
        within `_LEARN_TOLERANCE` of one another (modulo 90 degrees: a piece of rubble or a
        leaning slab must not tilt the axes) gives them, by its circular mean (four times
        the angle), if it holds half of the walls or more; else learning goes on."""
        learnt = self._learnt
        learnt.append(direction % _QUARTER)
        if len(learnt) < self.params.learn_lines:
            return
        best: list[float] = []
        for centre in learnt:
            near = [d for d in learnt if abs(_off_axis(d, centre)) <= _LEARN_TOLERANCE]
            if len(near) > len(best):
                best = near
        if 2 * len(best) < len(learnt):
            return
        s = sum(math.sin(4.0 * d) for d in best)
        c = sum(math.cos(4.0 * d) for d in best)
        self._axis = (0.25 * math.atan2(s, c)) % _QUARTER
