"""plan_to_victim: the nearest victim or the one at a goal, a tolerance, and no route."""

from __future__ import annotations

import pytest

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass
from csom_mapper.core.planning import plan_to_victim
from csom_mapper.core.state import PriorEdge, PriorNode

WP, VI = NodeClass.WAYPOINT, NodeClass.VICTIM
TRUSTED, UNTRUSTED = 2, 1  # evidence, with min_edge_evidence 2


def corridor() -> ConstructiveSOM:
    """Entrance 0 - 1 (2, 0) - 2 (4, 0) - 3 (6, 0) of waypoints; victims 4 at (2, 1) off 1,
    5 at (6, 1) off 3 (both trusted) and 6 at (0, -3) over an untrusted edge from 0."""
    som = ConstructiveSOM(CsomParams(min_edge_evidence=2))
    nodes = [(WP, 0.0, 0.0), (WP, 2.0, 0.0), (WP, 4.0, 0.0), (WP, 6.0, 0.0),
             (VI, 2.0, 1.0), (VI, 6.0, 1.0), (VI, 0.0, -3.0)]
    som.add_prior([PriorNode(i, kind, x, y, 0.0, 1, 0.9, i == 0)
                   for i, (kind, x, y) in enumerate(nodes)],
                  [PriorEdge(0, 1, TRUSTED), PriorEdge(1, 2, TRUSTED), PriorEdge(2, 3, TRUSTED),
                   PriorEdge(1, 4, TRUSTED), PriorEdge(3, 5, TRUSTED),
                   PriorEdge(0, 6, UNTRUSTED)])
    return som


def test_without_a_goal_the_victim_with_the_shortest_route() -> None:
    """Victim 4 (3 m by the graph), not victim 6 (3 m away too, but over an untrusted edge)."""
    plan = plan_to_victim(corridor())
    assert plan.node_ids == [0, 1, 4]
    assert plan.reason == 'route of 3 nodes, 3.00 m'


def test_a_goal_picks_the_victim_nearest_to_it() -> None:
    """A goal near (6, 1) plans to victim 5, past the nearer-by-route victim 4."""
    plan = plan_to_victim(corridor(), goal=(5.8, 1.3, 0.0))
    assert plan.node_ids == [0, 1, 2, 3, 5]


@pytest.mark.parametrize(('tolerance', 'planned'), [(0.0, True), (1.0, True), (0.3, False)])
def test_a_tolerance_bounds_the_goal_distance(tolerance: float, planned: bool) -> None:
    """The goal 0.5 m from victim 5: within 1 m it plans, within 0.3 m it does not; 0 = any."""
    plan = plan_to_victim(corridor(), goal=(6.0, 1.5, 0.0), tolerance=tolerance)
    if planned:
        assert plan.node_ids == [0, 1, 2, 3, 5]
    else:
        assert plan.node_ids == []
        assert plan.reason == ('no victim within 0.3 m of the goal '
                               '(nearest: victim 5, 0.50 m away)')


def test_a_start_plans_from_the_waypoint_nearest_to_it() -> None:
    """From (5.8, -0.3): waypoint 3, then victim 5 (1 m from there, victim 4 5 m)."""
    plan = plan_to_victim(corridor(), start=(5.8, -0.3, 0.0))
    assert plan.node_ids == [3, 5]


def test_no_route_is_an_empty_plan_with_the_reason() -> None:
    """Victim 6 has only an untrusted edge; a map without victims has nothing to plan to."""
    som = corridor()
    plan = plan_to_victim(som, goal=(0.0, -3.0, 0.0))
    assert plan.node_ids == []
    assert plan.reason == ('no trusted route from the entrance to victim 6 '
                           '(edges need 2 pieces of evidence)')
    plan = plan_to_victim(som, goal=(0.0, -3.0, 0.0), start=(2.0, 0.0, 0.0))
    assert plan.reason.startswith('no trusted route from the waypoint nearest the start')
    cut = ConstructiveSOM(CsomParams(min_edge_evidence=2))
    cut.add_prior([PriorNode(0, WP, 0.0, 0.0, 0.0, 1, 0.9, True),
                   PriorNode(1, VI, 0.0, -3.0, 0.0, 1, 0.9, False)], [PriorEdge(0, 1, UNTRUSTED)])
    assert plan_to_victim(cut).reason.startswith('no trusted route from the entrance to any')
    assert plan_to_victim(ConstructiveSOM()) == ([], 'the map has no victim yet')
