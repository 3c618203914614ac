"""plan_to_victim: a start or goal that is no map position is an empty plan, not an error."""

from __future__ import annotations

import pytest

from csom_mapper import ConstructiveSOM, NodeClass, Observation
from csom_mapper.core.planning import plan_to_victim


def corridor_with_victim() -> ConstructiveSOM:
    som = ConstructiveSOM()
    for k in range(6):
        som.observe(Observation(NodeClass.WAYPOINT, (0.3 * k, 0.0, 0.0), 0.9, 0.1 * k))
    som.observe(Observation(NodeClass.VICTIM, (1.8, 0.5, 0.0), 0.9, 1.0))
    return som


@pytest.mark.parametrize('where', ['start', 'goal'])
@pytest.mark.parametrize('point', [(1e308, 0.0, 0.0), (0.0, -2e7, 0.0), (10**400, 0, 0)])
def test_a_point_beyond_the_map_is_an_empty_plan(where: str, point: tuple[float, ...]) -> None:
    """A GetPlan request at 1e308 m raised OverflowError in the grid index, out of the
    mapper node's service callback; now the plan is empty and says why."""
    plan = plan_to_victim(corridor_with_victim(), **{where: point})
    assert plan.node_ids == [] and plan.reason.startswith(f'{where} must be 3')


def test_a_plan_still_reaches_the_victim() -> None:
    """The check leaves ordinary requests alone: from near the entrance to the victim."""
    som = corridor_with_victim()
    plan = plan_to_victim(som, start=(0.1, 0.0, 0.0), goal=(1.8, 0.5, 0.0))
    assert plan.node_ids[0] == 0 and som.node(plan.node_ids[-1]).kind is NodeClass.VICTIM, plan
