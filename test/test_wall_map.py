"""The wall map: a wall seen again, long enough after, measures the position along its normal;
a wall seen from its other face, elsewhere along its line, of another direction or too soon
measures nothing; the pose filter gates what it measures."""

from __future__ import annotations

import math

import pytest

from csom_mapper.core.wall_map import WallMap, WallMapParams
from csom_mapper.pipeline.pose_filter import PoseFilter, PoseFilterError, PoseFilterParams

EAST = 0.0  # a wall along x
NORTH = 0.5 * math.pi


def kept_wall_map(**params: float) -> WallMap:
    """A map holding one wall along x at y = 1.0 from x = 0 to 1, seen at t = 0 from below."""
    walls = WallMap(WallMapParams(**params))
    assert walls.observe(0.0, EAST, (0.5, 1.0), 0.5, (0.5, 0.6), 1e-4) is None
    return walls


def test_a_wall_seen_again_measures_the_position_along_its_normal() -> None:
    """Seen 40 s later 0.1 m further north (the position drifted north by 0.1 m): the
    innovation moves the position 0.1 m south, the variance is both walls' with their
    flatness."""
    walls = kept_wall_map()
    found = walls.observe(40.0, EAST, (0.7, 1.1), 0.3, (0.7, 0.7), 4e-4)
    assert found is not None
    nx, ny = math.cos(found.normal), math.sin(found.normal)
    assert (nx * found.innovation, ny * found.innovation) == pytest.approx((0.0, -0.1))
    assert found.variance == pytest.approx(1e-4 + 4e-4 + 2 * 0.02 ** 2)
    assert (walls.walls, walls.matched) == (2, 1)


def test_the_direction_read_the_other_way_is_the_same_wall() -> None:
    """A direction of 179.5 deg is the wall of 0 deg read the other way: it matches, and the
    innovation is the same."""
    walls = kept_wall_map()
    found = walls.observe(40.0, math.radians(179.5), (0.7, 1.1), 0.3, (0.7, 0.7), 4e-4)
    assert found is not None
    nx, ny = math.cos(found.normal), math.sin(found.normal)
    assert ny * found.innovation == pytest.approx(-0.1, abs=1e-12)
    assert abs(nx) < 1e-12


@pytest.mark.parametrize(('stamp', 'direction', 'centre', 'robot', 'why'), [
    (10.0, EAST, (0.7, 1.1), (0.7, 0.7), 'too soon: the same GPS bias'),
    (40.0, EAST, (0.7, 1.1), (0.7, 1.5), 'its other face'),
    (40.0, EAST, (2.5, 1.05), (2.5, 0.7), 'elsewhere along its line'),
    (40.0, math.radians(10.0), (0.7, 1.1), (0.7, 0.7), 'not parallel'),
    (40.0, EAST, (0.7, 1.8), (0.7, 1.4), 'beyond max_offset: another wall'),
    (40.0, NORTH, (0.7, 1.1), (0.3, 1.1), 'across it'),
])
def test_what_is_not_the_same_wall_measures_nothing(
        stamp: float, direction: float, centre: tuple[float, float],
        robot: tuple[float, float], why: str) -> None:
    """Each of these is kept as a wall of its own, and measures nothing."""
    walls = kept_wall_map()
    assert walls.observe(stamp, direction, centre, 0.3, robot, 4e-4) is None, why
    assert (walls.walls, walls.matched) == (2, 0)


def test_the_nearest_kept_wall_is_taken() -> None:
    """Two kept walls along the same line 0.3 m apart: the one the new wall is nearer to."""
    walls = kept_wall_map()
    walls.observe(1.0, EAST, (0.5, 1.3), 0.5, (0.5, 0.9), 1e-4)
    found = walls.observe(40.0, EAST, (0.5, 1.25), 0.5, (0.5, 0.85), 1e-4)
    assert found is not None
    assert abs(found.innovation) == pytest.approx(0.05)


def test_bad_parameters_are_refused() -> None:
    """A parameter out of its range is a ValueError naming it."""
    with pytest.raises(ValueError, match='max_offset'):
        WallMapParams(max_offset=-1.0)


def _filter_at(x: float, y: float, variance: float) -> PoseFilter:
    f = PoseFilter(PoseFilterParams())
    f.start_at(0.0, x, y, variance)
    f.predict_odometry(0.0, 0.0, 0.0, 0.0)
    f.update_yaw(0.0, 0.0, 1e-4)
    return f


def test_the_filter_moves_the_position_along_the_normal_only() -> None:
    """An offset of -0.1 m along north with the position's variance 0.04 and the wall's
    0.01 moves y by -0.08 and leaves x; its variance along north shrinks, east's stays."""
    f = _filter_at(2.0, 3.0, 0.04)
    r = f.update_wall_offset(1.0, NORTH, -0.1, 0.01)
    assert r.accepted
    est = f.state()
    assert est.x == pytest.approx(2.0, abs=1e-12)
    assert est.y == pytest.approx(3.0 - 0.08)
    assert est.cov[1][1] == pytest.approx(0.04 * 0.01 / 0.05)
    assert est.cov[0][0] == pytest.approx(0.04)
    assert f.counters().wall_offset_accepted == 1


def test_the_filter_gates_a_wrong_match_and_counts_it() -> None:
    """An offset of 2 m against a position known to 0.1 m is refused, counted, and the
    estimate is left as it was; a bad variance is an error."""
    f = _filter_at(2.0, 3.0, 0.01)
    before = f.state()
    for k in range(10):
        f.predict_odometry(1.0 + k, 0.0, 0.0, 0.0)  # standing still: no GPS-only random walk
        assert not f.update_wall_offset(1.0 + k, EAST, 2.0, 0.001).accepted
    assert f.state().x == before.x and f.state().y == before.y
    counts = f.counters()
    assert (counts.wall_offset_rejected, counts.gps_resets) == (10, 0)
    with pytest.raises(PoseFilterError, match='variance'):
        f.update_wall_offset(20.0, EAST, 0.1, 0.0)
    with pytest.raises(PoseFilterError):
        f.update_wall_offset(20.0, math.nan, 0.1, 0.01)
