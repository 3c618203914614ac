"""Victim lifecycle boundaries (csom_mapper.core.victims) through ConstructiveSOM's public API:
the activation support reached exactly, and a discarded node that wins no detection."""

from __future__ import annotations

import pytest

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation
from csom_mapper.core.victims import VictimState

WP, VI = NodeClass.WAYPOINT, NodeClass.VICTIM
PERSON = (2.0, 0.0, 0.12)


def walked(params: CsomParams | None = None) -> ConstructiveSOM:
    """A map after a 1 m walk east from the entrance (the robot's waypoints, no victim)."""
    som = ConstructiveSOM(params or CsomParams())
    for k in range(11):
        som.observe(Observation(WP, (0.1 * k, 0.0, 0.0), 0.9, stamp=0.1 * k))
    return som


@pytest.mark.parametrize(('params', 'first', 'second'), [
    (CsomParams(), 0.45, 0.3),  # 0.45 + 0.3 is 0.75 to the bit, the default activation support
    (CsomParams(victim_activation_support=1.0), 0.5, 0.5),  # sums that are exact in binary
])
def test_a_candidate_is_active_when_a_detection_brings_it_exactly_to_the_activation_support(
        params: CsomParams, first: float, second: float) -> None:
    """A candidate whose support reaches victim_activation_support exactly (>=) is active."""
    assert first + second == params.victim_activation_support  # the boundary, no rounding
    assert second >= params.victim_confidence_threshold
    som = walked(params)
    made = som.observe(Observation(VI, PERSON, first, stamp=2.0))
    assert made.action == 'inserted' and made.node_id is not None
    v = made.node_id
    assert som.victim(v).state is VictimState.CANDIDATE and som.shown_victims() == []
    won = som.observe(Observation(VI, PERSON, second, stamp=2.1))
    assert (won.action, won.node_id) == ('updated', v)
    record = som.victim(v)
    assert record.support == params.victim_activation_support
    assert record.state is VictimState.ACTIVE, record
    assert record.history[-1] == (2.1, 'active', 'detection')
    assert som.shown_victims() == [v]


def test_a_first_detection_of_exactly_the_activation_support_makes_an_active_node() -> None:
    """A new node whose first support equals victim_activation_support is active at once."""
    som = walked()
    made = som.observe(Observation(VI, PERSON, 0.75, stamp=2.0))
    assert made.action == 'inserted' and made.node_id is not None
    record = som.victim(made.node_id)
    assert record.support == som.params.victim_activation_support
    assert record.state is VictimState.ACTIVE, record
    assert som.shown_victims() == [made.node_id]


def test_a_candidate_just_below_the_activation_support_stays_a_candidate() -> None:
    """One step below the boundary (0.45 + 0.29 < 0.75) the node is still a candidate."""
    som = walked(CsomParams(victim_confidence_threshold=0.25))
    v = som.observe(Observation(VI, PERSON, 0.45, stamp=2.0)).node_id
    assert v is not None
    som.observe(Observation(VI, PERSON, 0.29, stamp=2.1))
    assert som.victim(v).support < som.params.victim_activation_support
    assert som.victim(v).state is VictimState.CANDIDATE and som.shown_victims() == []


def test_a_discarded_node_wins_no_detection_within_the_insertion_distance() -> None:
    """A detection 0.3 m from a discarded node (inside victim_insertion_distance) is ignored:
    the node keeps its position, hits and support; the detection only adds to `suppressed`."""
    som = walked()
    for k in range(3):
        som.observe(Observation(VI, PERSON, 0.9, stamp=2.0 + 0.1 * k))
    (v,) = [n.id for n in som.nodes if n.kind is VI]
    assert som.victim_command(v, 'discard', 3.0) is True
    node, record = som.node(v), som.victim(v)
    assert record.state is VictimState.DISCARDED and record.suppressed == 0.0
    near = (PERSON[0] + 0.3, PERSON[1], PERSON[2])
    assert som.params.victim_insertion_distance > 0.3
    n_before = len(som)
    result = som.observe(Observation(VI, near, 0.9, stamp=4.0))
    assert result.action == 'ignored' and result.node_id == v, result
    assert len(som) == n_before
    after, later = som.node(v), som.victim(v)
    assert after.position == node.position
    assert after.hits == node.hits
    assert later.support == record.support
    assert later.last_seen == record.last_seen
    assert later.state is VictimState.DISCARDED
    assert later.suppressed == 0.9
    assert som.shown_victims() == []
