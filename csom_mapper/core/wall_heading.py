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
  holds half of them. A learnt axis carries the heading's error while its walls were seen;
  'auto' keeps it, 'auto_state' gives it to the pose filter as a state whose error is the
  heading's (`learnt`, `axis_variance`, `follow`; pipeline/pose_filter.py, Walls), which
  later fixes correct (docs/evaluation.md measures both).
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

#: the session's `wall_heading` setting: off, the axes learnt (and kept, or estimated by the
#: pose filter as a state), or given (`wall_axis`)
WALL_HEADING_MODES: Final = ('off', 'auto', 'auto_state', 'axis')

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
    """A wall seen: the heading it measures (rad, in `map`) against the axis `axis` (rad) and
    that measurement's variance (rad^2), with the wall's direction in the dead-reckoning
    frame (rad, in [0, pi))."""

    yaw: float
    variance: float
    local_direction: float
    axis: float
    local_centre: tuple[float, float] = (0.0, 0.0)  # m: its hits' mean, dead-reckoning frame
    half_span: float = 0.0  # m: half its length


class _Fit(NamedTuple):
    direction: float  # rad in [0, pi)
    centre: tuple[float, float]  # m: the points' mean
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
    return _Fit(direction % math.pi, (mx, my), max(along) - min(along), rms,
                max(map(abs, across)))


def _off_axis(direction: float, axis: float) -> float:
    """How far a line's direction is from the nearest of the axes axis + k pi/2 (rad, in
    [-pi/4, pi/4))."""
    return (direction - axis + 0.5 * _QUARTER) % _QUARTER - 0.5 * _QUARTER


class WallHeading:
    """Walls from the IR's hits, and the heading each one measures (module docstring)."""

    def __init__(self, params: WallHeadingParams | None = None, *,
                 axis_deg: float | None = None, as_state: bool = False) -> None:
        self.params = params if params is not None else WallHeadingParams()
        self._axis = None if axis_deg is None else math.radians(axis_deg) % _QUARTER
        self._axis_variance = 0.0  # rad^2: a learnt axis's scatter (given axes are exact)
        self._as_state = as_state and axis_deg is None
        self._learnt: list[float] = []
        self._beams: dict[str, deque[tuple[float, float, float]]] = {}
        self.walls = 0  # walls seen (a fit that passed), whether or not the axes are known

    @property
    def axis(self) -> float | None:
        """The building's axis (rad, in [0, pi/2)), None until learnt."""
        return self._axis

    @property
    def learnt(self) -> bool:
        """Whether the axis was learnt from walls for the pose filter to estimate ('auto_state':
        it carries the heading's error while they were seen; `follow`)."""
        return self._as_state and self._axis is not None

    @property
    def axis_variance(self) -> float:
        """A learnt axis's variance (rad^2) beyond the heading's error while it was learnt:
        the scatter of its walls' directions over their number; 0 for given axes."""
        return self._axis_variance

    def follow(self, axis: float) -> None:
        """A learnt axis as the pose filter now estimates it (rad): later walls are taken
        against it. Ignored unless `learnt`."""
        if self.learnt:
            self._axis = axis % _QUARTER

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
        found: list[tuple[_Fit, float]] = []  # (the line, its direction's variance)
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
            found.append((fit, 12.0 * sigma * sigma / (len(points) * fit.span ** 2)))
            points.clear()
            self.walls += 1
        out: list[WallSighting] = []
        turn = map_yaw - lyaw
        axis = self._axis
        for fit, variance in found:
            direction = fit.direction
            in_map = (direction + turn) % math.pi
            if axis is None:
                if self._axis is None and yaw_variance <= math.radians(p.learn_yaw_sigma) ** 2:
                    self._learn(in_map)
                # this set's later walls measure against axes just learnt, unless the filter
                # is to estimate them: it takes them after this set
                if not self._as_state:
                    axis = self._axis
                continue
            error = _off_axis(in_map, axis)
            out.append(WallSighting(map_yaw - error, variance + math.radians(p.wall_sigma) ** 2,
                                    direction, axis, fit.centre, 0.5 * fit.span))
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
        axis = (0.25 * math.atan2(s, c)) % _QUARTER
        # each wall strays from the axis by wall_sigma (or by what their scatter shows)
        scatter = sum(_off_axis(d, axis) ** 2 for d in best) / max(len(best) - 1, 1)
        self._axis_variance = max(scatter, math.radians(self.params.wall_sigma) ** 2) / len(best)
        self._axis = axis
