"""Frontier places and the next goal (csom_mapper/core/frontiers.py) on small hand-made maps:
a corridor with one opening, a dead end, a room driven all over; the timeout; determinism."""

from __future__ import annotations

import itertools
import math

import pytest

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation
from csom_mapper.core.frontiers import FrontierParams, FrontierPlanner, find_frontiers
from csom_mapper.core.state import PriorEdge, PriorNode

Point = tuple[float, float]


def wall_points(a: Point, b: Point, spacing: float = 0.02) -> list[Point]:
    """Obstacle points every `spacing` m along a wall from a to b."""
    n = max(1, round(math.dist(a, b) / spacing))
    return [(a[0] + k / n * (b[0] - a[0]), a[1] + k / n * (b[1] - a[1])) for k in range(n + 1)]


def drive(points: list[Point], walls: list[Point], step: float = 0.03) -> ConstructiveSOM:
    """A map of a robot walking the polyline from the entrance, one free-space observation
    every `step` m, seeing every wall point within 0.7 m of it first (its IR reaches 0.5 m
    from its centre: it looked about as it went, into the corners)."""
    som = ConstructiveSOM(CsomParams())
    t = 0.0
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        n = max(1, round(math.hypot(x1 - x0, y1 - y0) / step))
        for k in range(n + 1):
            x, y = x0 + k / n * (x1 - x0), y0 + k / n * (y1 - y0)
            som.see_obstacles([q for q in walls if math.dist(q, (x, y)) < 0.7])
            som.observe(Observation(NodeClass.WAYPOINT, (x, y, 0.0), 0.9, t))
            t += 0.1
    return som


def corridor(*, south_gap: tuple[float, float] | None, west_open: bool) -> list[Point]:
    """A 0.9 m corridor along y = 0 from x = -0.45 to 2.45, its walls seen in full; the south
    wall has an opening between the x of `south_gap`, the west end is open or closed."""
    walls = wall_points((-0.45, 0.45), (2.45, 0.45)) + wall_points((2.45, -0.45), (2.45, 0.45))
    if south_gap is None:
        walls += wall_points((-0.45, -0.45), (2.45, -0.45))
    else:
        walls += wall_points((-0.45, -0.45), (south_gap[0], -0.45))
        walls += wall_points((south_gap[1], -0.45), (2.45, -0.45))
    if not west_open:
        walls += wall_points((-0.45, -0.45), (-0.45, 0.45))
    return walls


def test_corridor_with_one_opening_leads_through_it() -> None:
    """Every frontier of a closed corridor with a gap in its south wall lies in the gap, and
    the goal is one of them, reached over the driven waypoints."""
    som = drive([(0.0, 0.0), (2.0, 0.0)], corridor(south_gap=(0.9, 1.8), west_open=False))
    frontiers = find_frontiers(som, (2.0, 0.0))
    assert frontiers, 'the opening is a frontier'
    for f in frontiers:
        x, y = f.point
        assert y < -0.45 and 0.8 < x < 1.9, f.point
    assert [f.cost for f in frontiers] == sorted(f.cost for f in frontiers)
    goal = FrontierPlanner().next_goal(som, (2.0, 0.0), 0.0)
    assert goal == frontiers[0]
    assert goal.path[0] == (2.0, 0.0) and goal.path[-1] == goal.point
    assert goal.route[-1] == goal.waypoint


def test_closing_the_opening_leaves_no_frontier() -> None:
    """The control: the same corridor with its south wall whole and its ends closed has no
    frontier, so the planner is finished."""
    som = drive([(0.0, 0.0), (2.0, 0.0)], corridor(south_gap=None, west_open=False))
    assert find_frontiers(som, (2.0, 0.0)) == []
    planner = FrontierPlanner()
    assert planner.next_goal(som, (2.0, 0.0), 0.0) is None
    assert planner.finished


def test_dead_end_sends_the_robot_back_the_way_it_came() -> None:
    """At the closed end of a corridor whose only way out is behind the entrance, the goal is
    beyond the entrance, over the driven route (longer than the straight line's 2 m)."""
    som = drive([(0.0, 0.0), (2.0, 0.0)], corridor(south_gap=None, west_open=True))
    goal = FrontierPlanner().next_goal(som, (2.0, 0.0), 0.0)
    assert goal is not None
    assert goal.point[0] < -0.3 and abs(goal.point[1]) < 0.45
    assert goal.route_length > 2.0
    assert len(goal.route) >= 2 and len(goal.path) >= 3  # over the corridor's waypoints


def test_room_driven_all_over_is_finished() -> None:
    """A closed 1.1 m room the robot drove around in has no frontier."""
    corners = [(-0.55, -0.55), (0.55, -0.55), (0.55, 0.55), (-0.55, 0.55), (-0.55, -0.55)]
    walls = [q for a, b in itertools.pairwise(corners) for q in wall_points(a, b)]
    loop = [(0.0, 0.0), (0.25, -0.25), (0.25, 0.25), (-0.25, 0.25), (-0.25, -0.25), (0.25, -0.25)]
    som = drive(loop, walls)
    planner = FrontierPlanner()
    assert planner.next_goal(som, (0.25, -0.25), 0.0) is None
    assert planner.finished
    # the control: the room before the robot moved has frontiers all round
    assert find_frontiers(ConstructiveSOM(CsomParams()), (0.0, 0.0))


def test_goal_without_progress_is_paused() -> None:
    """A goal kept while the robot does not get closer is paused after the timeout: another
    frontier is chosen while the pause lasts, and the paused one comes back after it; a goal
    with progress is kept."""
    som = drive([(0.0, 0.0), (2.0, 0.0)], corridor(south_gap=(0.9, 1.8), west_open=True))
    params = FrontierParams(progress_timeout=10.0, retry_after=50.0)
    planner = FrontierPlanner(params)
    first = planner.next_goal(som, (2.0, 0.0), 0.0)
    assert first is not None
    assert planner.next_goal(som, (2.0, 0.0), 9.0) == first
    second = planner.next_goal(som, (2.0, 0.0), 10.5)
    assert second is not None and math.dist(second.point, first.point) >= params.merge_radius
    assert planner.timeouts == 1 and planner.paused == [(first.point, 60.5)]
    assert planner.dropped == []
    third = planner.next_goal(som, (2.0, 0.0), 26.0)  # the second paused too
    assert third is not None and planner.timeouts == 2
    assert math.dist(third.point, first.point) >= params.merge_radius
    planner.goal = None  # after the pauses, the cheapest is the first again
    assert planner.next_goal(som, (2.0, 0.0), 80.0) == first
    # progress keeps the goal past the timeout
    planner = FrontierPlanner(params)
    goal = planner.next_goal(som, (2.0, 0.0), 0.0)
    assert goal is not None
    (ax, ay), (bx, by) = goal.path[-2], goal.point  # half way along the goal's last leg
    assert planner.next_goal(som, ((ax + bx) / 2, (ay + by) / 2), 11.0) == planner.goal
    assert planner.goal is not None and math.dist(planner.goal.point, goal.point) < 0.3
    assert planner.timeouts == 0


def test_frontiers_are_deterministic() -> None:
    """The same map gives the same frontiers, to the bit."""
    walls = corridor(south_gap=(0.9, 1.8), west_open=True)
    a = find_frontiers(drive([(0.0, 0.0), (2.0, 0.0)], walls), (2.0, 0.0))
    b = find_frontiers(drive([(0.0, 0.0), (2.0, 0.0)], walls), (2.0, 0.0))
    assert a == b and a


@pytest.mark.parametrize('field, value', [('probe_range', 0.0), ('gain_weight', -1.0),
                                          ('directions', 0), ('progress_timeout', math.inf)])
def test_bad_parameters_are_refused(field: str, value: float) -> None:
    """A parameter outside its range is a clear ValueError."""
    with pytest.raises(ValueError, match=field):
        FrontierParams(**{field: value})


def test_a_goal_found_closed_is_dropped_at_once() -> None:
    """`drop` (the robot saw an obstacle just before its goal) gives the goal up for good: the
    next goal is another frontier, and the dropped one is never offered again."""
    som = drive([(0.0, 0.0), (2.0, 0.0)], corridor(south_gap=(0.9, 1.8), west_open=True))
    planner = FrontierPlanner()
    first = planner.next_goal(som, (2.0, 0.0), 0.0)
    assert first is not None
    planner.drop()
    assert planner.goal is None and planner.dropped == [first.point]
    second = planner.next_goal(som, (2.0, 0.0), 0.5)
    assert second is not None and math.dist(second.point, first.point) >= 0.3


def test_the_strip_before_a_seen_wall_is_no_frontier() -> None:
    """A closed 1.3 m corridor driven down its middle: the floor between the swept band and
    the side walls (0.65 m out) is no way anywhere, so no frontier lies along the sides (the
    undriven ends may keep some); the control: without looking past the point (depth 0)
    that strip is a frontier all along."""
    walls = [q for a, b in itertools.pairwise([(-0.65, -0.65), (2.65, -0.65), (2.65, 0.65),
                                               (-0.65, 0.65), (-0.65, -0.65)])
             for q in wall_points(a, b)]
    som = drive([(0.0, 0.0), (2.0, 0.0)], walls)
    def sides(frontiers: list) -> list:
        return [f for f in frontiers if 0.2 < f.point[0] < 1.8]

    assert sides(find_frontiers(som, (2.0, 0.0))) == []
    strip = sides(find_frontiers(som, (2.0, 0.0), FrontierParams(depth=0.0)))
    assert len(strip) >= 3 and all(0.45 <= abs(f.point[1]) < 0.65 for f in strip), strip


def spur_walls(*, side_open: bool) -> list[Point]:
    """A dead-end corridor 0.9 m wide up x = 0 from y = -0.45 to 1.9; with `side_open` its west
    wall ends at y = 1.4, and a 0.5 m passage leads west from there (y 1.4 to 1.9)."""
    walls = wall_points((0.45, -0.45), (0.45, 1.9)) + wall_points((-0.45, -0.45), (0.45, -0.45))
    if side_open:
        return (walls + wall_points((-0.45, -0.45), (-0.45, 1.4))
                + wall_points((-2.5, 1.9), (0.45, 1.9)) + wall_points((-2.5, 1.4), (-0.45, 1.4)))
    return walls + wall_points((-0.45, -0.45), (-0.45, 1.9)) + wall_points((-0.45, 1.9),
                                                                          (0.45, 1.9))


def spur_drive(walls: list[Point]) -> ConstructiveSOM:
    """The robot stops (looking round) at y = 0, 0.55 and 1.1, drives on to y = 1.55, less
    than the insertion distance past its last waypoint, and turns back to y = 0.9."""
    stops = [(0.0, 0.0)] * 25 + [(0.0, 0.55)] * 25 + [(0.0, 1.1)] * 25
    return drive([*stops, (0.0, 1.55), (0.0, 0.9)], walls)


def test_a_way_seen_from_the_tip_of_a_drive_is_a_frontier() -> None:
    """The way on of a drive's tip, where no waypoint is (medium seed 4's entrance: no
    frontier left at 16 s): the side passage at the corridor's end is seen along the rays
    of the swept band's tip, not from the waypoint 0.45 m back nor its edges; its goal's way
    runs over the waypoints and the band. The control: the corridor closed has none."""
    som = spur_drive(spur_walls(side_open=True))
    waypoints = [n.position[1] for n in som.nodes if n.kind is NodeClass.WAYPOINT]
    assert max(waypoints) < 1.2, waypoints  # the tip has no waypoint of its own
    frontiers = find_frontiers(som, (0.0, 0.9))
    assert frontiers, 'the side passage is a way on'
    for f in frontiers:
        x, y = f.point
        assert x < -0.4 and 1.4 < y < 1.9, f.point
    goal = frontiers[0]
    assert goal.path[0] == (0.0, 0.9) and goal.path[-1] == goal.point
    assert max(y for _, y in goal.path[:-1]) > 1.2  # out along the band to its tip
    assert goal.route_length >= math.dist(goal.path[0], goal.point)
    assert find_frontiers(spur_drive(spur_walls(side_open=False)), (0.0, 0.9)) == []


def test_a_goal_path_goes_round_a_wall_the_route_goes_round() -> None:
    """Two passages one above the other, a wall between them open at its west end: back at the
    first stop of the lower one, the robot's way to the frontier at the upper one's open east
    end follows the route round the wall's end (medium seed 1: the way cut across rubble
    from a node the robot was near, and the robot drove to and fro there for 800 s). The
    path's points before the frontier's ray pass no seen obstacle."""
    walls = (wall_points((-0.5, 0.4), (3.0, 0.4)) + wall_points((0.4, -0.4), (0.4, 0.4))
             + wall_points((-1.3, -0.4), (0.4, -0.4)) + wall_points((-1.3, 1.2), (3.0, 1.2))
             + wall_points((-1.3, -0.4), (-1.3, 1.2)))
    a, b, c, d = (0.0, 0.0), (-0.85, 0.4), (0.0, 0.8), (0.8, 0.8)
    som = drive([*[a] * 40, *[b] * 40, *[c] * 40, *[d] * 40, c, b, a, (0.05, 0.0)], walls)
    grid = som.evidence
    for position in [(0.05, 0.0), (0.0, 0.05), (-0.1, 0.0), (-0.15, 0.1)]:
        east = [f for f in find_frontiers(som, position) if f.point[0] > 1.0]
        assert east, position
        for f in east:
            assert f.path[0] == position and f.path[-1] == f.point
            assert min(x for x, _ in f.path) < -0.5, f.path  # round the wall's west end
            for (ax, ay), (bx, by) in itertools.pairwise(f.path[:-1]):
                assert not grid.blocked(ax, ay, bx, by, swept=False), (position, f.path)


def test_the_route_starts_at_the_best_waypoint_the_robot_can_drive_to() -> None:
    """A corridor east, its waypoints known (a prior graph): the entrance, a stub 0.2 m from
    it linked to it alone, and two on east, the frontier beyond the last. The robot stands
    between the stub (its nearest waypoint, so its own) and the next one east: its way
    starts east along the band, not back over the stub and the entrance (medium seed 0:
    the two ways took turns as the robot moved, and it drove to and fro for 150 s)."""
    walls = (wall_points((-0.45, -0.45), (1.9, -0.45)) + wall_points((-0.45, 0.45), (1.9, 0.45))
             + wall_points((-0.45, -0.45), (-0.45, 0.45)))
    som = ConstructiveSOM(CsomParams())
    w = NodeClass.WAYPOINT
    places = [(0.0, 0.0), (0.2, 0.05), (0.6, 0.0), (1.2, 0.0)]
    som.add_prior([PriorNode(i, w, x, y, 0.0, 30, 0.9, True) for i, (x, y) in enumerate(places)],
                  [PriorEdge(0, 1, 5), PriorEdge(0, 2, 5), PriorEdge(2, 3, 5)])
    som.see_obstacles(walls)
    robot = (0.3, 0.05)
    som.observe(Observation(w, (*robot, 0.0), 0.9, 0.0))
    assert som.last_waypoint == 1  # the stub
    frontiers = find_frontiers(som, robot)
    assert frontiers and all(f.point[0] > 1.4 for f in frontiers), frontiers
    for f in frontiers:
        assert f.path[0] == robot and min(x for x, _ in f.path) >= robot[0], f.path
        assert f.route[0] == 2 and f.route_length == pytest.approx(
            math.dist(robot, places[2]) + 0.6 + math.dist(places[3], f.point), abs=1e-9)
