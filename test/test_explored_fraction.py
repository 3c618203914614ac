"""explored_fraction (csom_mapper/evaluation/explored.py) on hand-made worlds whose lattice
can be counted: an open room, a room split by a wall, a wall with a gap, and a drive; and
path_length_m of a hand-made trajectory."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from csom_mapper.evaluation.explored import ExploredArea, explored_series, mean_series
from csom_mapper.evaluation.simulated import path_length
from sim_bridge.world import Box, WorldSpec

H = 0.2  # half height of every box (footprints do not depend on it)


def _room(*walls: Box) -> WorldSpec:
    """A 2 m x 1 m floor, no outer walls (the bounds close it), the entrance at (0.5, 0.5)."""
    return WorldSpec(name='room', bounds=(0.0, 0.0, 2.0, 1.0), cell_size=1.0,
                     entrance=(0.5, 0.5), walls=tuple(walls))


def test_an_open_room_is_all_area_and_a_robot_standing_still_sees_its_disc() -> None:
    """The lattice of an open 2 x 1 m room is its 20 x 10 cell centres; a robot at (1.0, 0.5)
    with a 0.25 m reach sees the 16 centres +-0.05 and +-0.15 m from it in x and y (the
    next, at 0.255 m, are out): 16 / 200."""
    area = ExploredArea(_room(), reach=0.25)
    assert len(area.points) == 200
    seen = area.first_seen([(1.0, 0.5)], [3.0])
    assert np.count_nonzero(np.isfinite(seen)) == 16
    assert set(seen[np.isfinite(seen)].tolist()) == {3.0}
    times, fractions = explored_series(seen, 12.0, step=5.0)
    assert times == [0.0, 5.0, 10.0, 12.0]
    assert fractions == [0.0, 16 / 200, 16 / 200, 16 / 200]


def test_floor_behind_a_wall_the_robot_cannot_reach_is_no_area() -> None:
    """A 0.2 m wall across the room at x 0.9-1.1: the centres of the 9 columns left of it
    are the area (90); the two columns in the wall and the 9 behind it are not (the robot
    cannot get there, nor see past the wall)."""
    wall = Box((1.0, 0.5, H), (0.1, 0.5, H))
    area = ExploredArea(_room(wall), reach=0.5)
    assert len(area.points) == 90
    assert float(area.points[:, 0].max()) == pytest.approx(0.85)


def test_a_wall_hides_what_lies_behind_it_within_reach() -> None:
    """A thin wall at x 0.98-1.02 for y 0-0.6, the way round it above: the room is all area
    but the wall's own cells, and a robot at (0.8, 0.2) sees (0.75, 0.25) beside it but not
    (1.15, 0.15) behind the wall, 0.35 m away; from (0.8, 0.8), above the wall's end, it
    sees (1.15, 0.75)."""
    wall = Box((1.0, 0.3, H), (0.02, 0.3, H))
    area = ExploredArea(_room(wall), reach=0.5)
    assert len(area.points) == 200  # the lattice's x 0.95 and 1.05 miss the 4 cm wall

    def index(x: float, y: float) -> int:
        return int(np.argmin(np.hypot(area.points[:, 0] - x, area.points[:, 1] - y)))

    seen = area.first_seen([(0.8, 0.2)], [0.0])
    assert math.isfinite(seen[index(0.75, 0.25)])
    assert not math.isfinite(seen[index(1.15, 0.15)])
    seen = area.first_seen([(0.8, 0.8)], [0.0])
    assert math.isfinite(seen[index(1.15, 0.75)])


def test_a_drive_sees_each_point_when_it_first_comes_within_reach() -> None:
    """Down the open room's middle at 0.1 m/s from x 0.25 (t 0) to x 1.75 (t 15), a point
    every 0.1 m, reach 0.22 m: the centre (1.45, 0.45) is first within reach from x 1.25
    (t 10, 0.206 m; from x 1.15, 0.304 m); the series grows and ends with the band swept."""
    area = ExploredArea(_room(), reach=0.22)
    xs = 0.25 + 0.1 * np.arange(16)
    path = np.column_stack([xs, np.full(len(xs), 0.5)])
    seen = area.first_seen(path, np.arange(16, dtype=float))
    k = int(np.argmin(np.hypot(area.points[:, 0] - 1.45, area.points[:, 1] - 0.45)))
    assert seen[k] == 10.0
    _, fractions = explored_series(seen, 15.0, step=1.0)
    assert all(a <= b for a, b in itertools.pairwise(fractions))
    # rows y 0.45, 0.55 (0.05 m off the line: within 0.214 m of it in x) from x 0.05 to
    # 1.95, rows y 0.35, 0.65 (0.15 m off: 0.161 m) from x 0.15 to 1.85; nothing else
    assert fractions[-1] == pytest.approx((2 * 20 + 2 * 18) / 200)


def test_a_run_shorter_than_the_series_holds_its_last_value_and_lines_share() -> None:
    """The series runs to `until` whatever the path's length; mean_series averages the runs
    per method, and methods with the same series in every run share one line."""
    seen = np.array([0.0, 4.0, math.inf, math.inf])
    times, fractions = explored_series(seen, 20.0, step=10.0)
    assert (times, fractions) == ([0.0, 10.0, 20.0], [0.25, 0.5, 0.5])
    runs = [{'explored_fraction': {'t_s': [0.0, 10.0], 'a': [0.1, 0.2], 'b': [0.1, 0.2],
                                   'c': [0.0, 0.4]}},
            {'explored_fraction': {'t_s': [0.0, 10.0], 'a': [0.3, 0.4], 'b': [0.3, 0.4],
                                   'c': [0.0, 0.0]}}]
    t, lines = mean_series(runs)
    assert t == [0.0, 10.0]
    assert lines == {'a, b': pytest.approx([0.2, 0.3]), 'c': pytest.approx([0.0, 0.2])}


def test_bad_input_is_a_clear_error() -> None:
    """A path with a time missing, or a reach of 0, is refused by name."""
    area = ExploredArea(_room(), reach=0.25)
    with pytest.raises(ValueError, match='one time per path point'):
        area.first_seen([(1.0, 0.5), (1.1, 0.5)], [0.0])
    with pytest.raises(ValueError, match='reach'):
        ExploredArea(_room(), reach=0.0)


def test_path_length_is_the_sampled_trajectorys_length() -> None:
    """path_length_m of a hand-made trajectory: 3 m east, 4 m north, a point repeated (a
    turn on the spot adds nothing): 7 m; one point or none: 0."""
    assert path_length([(0.0, 0.0), (3.0, 0.0), (3.0, 0.0), (3.0, 4.0)]) == pytest.approx(7.0)
    assert path_length([(1.0, 1.0)]) == 0.0 and path_length([]) == 0.0
