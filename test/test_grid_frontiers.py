"""The grid-frontier baseline (csom_mapper/core/grid_frontiers.py, explore_lite's rule) on
hand-made grids: rays, frontier groups and their size limit, the cost's order, the route
round an obstacle, the blacklist after the progress timeout, determinism."""

from __future__ import annotations

import math

import pytest

from csom_mapper.core.grid_frontiers import (
    FREE,
    OCCUPIED,
    GridFrontierParams,
    GridFrontierPlanner,
    OccupancyGrid,
    grid_frontiers,
    plan_route,
)


def room(width: float, height: float, *, gap: tuple[float, float] | None = None) -> OccupancyGrid:
    """A grid whose rectangle [0, width] x [0, height] is free, walled all round (one cell
    outside it), the east wall open over y in `gap`."""
    grid = OccupancyGrid(0.05)
    ni, nj = round(width / 0.05), round(height / 0.05)
    for i in range(ni):
        for j in range(nj):
            grid.cells[(i, j)] = FREE
    for i in range(-1, ni + 1):
        grid.cells[(i, -1)] = grid.cells[(i, nj)] = OCCUPIED
    for j in range(-1, nj + 1):
        grid.cells[(-1, j)] = OCCUPIED
        y = (j + 0.5) * 0.05
        if gap is None or not gap[0] < y < gap[1]:
            grid.cells[(ni, j)] = OCCUPIED
    return grid


def test_a_ray_frees_its_cells_and_occupies_its_end() -> None:
    """A 0.3 m reading east from the origin: the cells before it free, its end occupied; +inf
    frees the whole max range and occupies nothing; -inf adds nothing."""
    grid = OccupancyGrid(0.05)
    grid.add_ray(0.01, 0.01, 0.0, 0.3, 0.4)
    assert grid.cells[(6, 0)] == OCCUPIED
    assert all(grid.cells[(i, 0)] == FREE for i in range(6))
    other = OccupancyGrid(0.05)
    other.add_ray(0.01, 0.01, 0.0, math.inf, 0.4)
    assert set(other.cells.values()) == {FREE} and max(i for i, _ in other.cells) == 7
    other.add_ray(0.01, 0.01, math.pi, -math.inf, 0.4)
    assert max(i for i, _ in other.cells) == 7 and min(i for i, _ in other.cells) == 0


def test_a_closed_room_has_no_frontier_and_an_opening_has_one() -> None:
    """A walled 1 m room: none (the planner is finished); the same with a 0.9 m gap in its
    east wall: one frontier, in the gap, its size the gap's cells."""
    assert grid_frontiers(room(1.0, 1.0), (0.5, 0.5)) == []
    planner = GridFrontierPlanner()
    planner.grid = room(1.0, 1.0)
    assert planner.next_goal((0.5, 0.5), 0.0) is None and planner.finished
    (f,) = grid_frontiers(room(1.0, 1.2, gap=(0.15, 1.05)), (0.5, 0.5))
    assert f.size == 18 and f.centroid[0] == pytest.approx(1.025)
    assert 0.15 < f.centroid[1] < 1.05


def test_a_frontier_below_the_minimum_size_is_left_out() -> None:
    """A 0.5 m gap is 10 cells, 0.5 m < min_frontier_size 0.75 m: no frontier; the control:
    with a 0.4 m minimum it is one."""
    grid = room(1.0, 1.0, gap=(0.25, 0.75))
    assert grid_frontiers(grid, (0.5, 0.5)) == []
    assert len(grid_frontiers(grid, (0.5, 0.5), GridFrontierParams(min_frontier_size=0.4))) == 1


def test_the_cost_weighs_size_over_distance_as_explore_lite_does() -> None:
    """cost = 3 x distance x resolution - size x resolution: a frontier of 40 cells 3 m away
    is cheaper than one of 20 cells beside the robot."""
    grid = room(4.0, 1.0)
    for j in range(20):  # a 1 m gap beside the robot, in the west wall
        grid.cells.pop((-1, j))
    for i in range(40, 80):  # and 2 m of open south wall, from 2 m east on
        grid.cells.pop((i, -1))
    near, far = sorted(grid_frontiers(grid, (0.2, 0.5)), key=lambda f: f.distance)
    assert near.size == 20 and far.size == 40 and far.distance > 1.5
    assert far.cost == pytest.approx(3 * far.distance * 0.05 - 40 * 0.05)
    assert grid_frontiers(grid, (0.2, 0.5))[0] == far


def test_the_route_goes_round_an_obstacle() -> None:
    """A wall across the middle of a 2 m room with a way round its north end: the route from
    west to east keeps the inflation clear of every occupied cell; fully walled: None."""
    grid = room(2.0, 2.0)
    for j in range(0, 30):
        grid.cells[(20, j)] = OCCUPIED
    route = plan_route(grid, (0.5, 0.5), (1.5, 0.5))
    assert route is not None and route[0] == (0.5, 0.5) and route[-1] == (1.5, 0.5)
    assert max(y for _, y in route) > 1.5  # round the wall's north end
    occupied = [grid.centre(c) for c, v in grid.cells.items() if v == OCCUPIED]
    assert all(math.dist(q, o) >= 0.15 for q in route[1:-1] for o in occupied)
    for j in range(30, 40):
        grid.cells[(20, j)] = OCCUPIED
    assert plan_route(grid, (0.5, 0.5), (1.5, 0.5)) is None


def test_a_goal_without_progress_is_blacklisted_after_the_timeout() -> None:
    """A robot that does not move: after 30 s its goal is blacklisted and the next one taken;
    30 s later that one too, and with every frontier blacklisted the planner stops (as
    explore_lite does)."""
    grid = room(3.0, 1.0, gap=(0.05, 0.95))
    for j in range(20):
        grid.cells.pop((-1, j))
    planner = GridFrontierPlanner()
    planner.grid = grid
    first = planner.next_goal((1.5, 0.5), 0.0)
    assert first is not None
    assert planner.next_goal((1.5, 0.5), 29.0)[0] == first[0]
    second = planner.next_goal((1.5, 0.5), 31.0)
    assert second is not None and second[0].centroid != first[0].centroid
    assert planner.timeouts == 1 and planner.blacklist == [first[0].centroid]
    assert planner.next_goal((1.5, 0.5), 60.0)[0] == second[0]
    assert planner.next_goal((1.5, 0.5), 62.0) is None
    assert planner.finished and planner.timeouts == 2


def test_the_grid_rule_is_deterministic() -> None:
    """The same grid gives the same frontiers and route, to the bit."""
    a, b = room(2.0, 1.0, gap=(0.1, 0.95)), room(2.0, 1.0, gap=(0.1, 0.95))
    assert grid_frontiers(a, (0.3, 0.5)) == grid_frontiers(b, (0.3, 0.5))
    assert plan_route(a, (0.3, 0.5), (1.9, 0.5)) == plan_route(b, (0.3, 0.5), (1.9, 0.5))


@pytest.mark.parametrize('field, value', [('resolution', 0.0), ('min_frontier_size', -1.0),
                                          ('potential_scale', math.nan)])
def test_bad_parameters_are_refused(field: str, value: float) -> None:
    """A parameter outside its range is a clear ValueError."""
    with pytest.raises(ValueError, match=field):
        GridFrontierParams(**{field: value})
