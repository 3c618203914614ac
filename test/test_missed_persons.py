"""missed_persons: the true persons the map reports no one at, on hand-made maps."""

from __future__ import annotations

import numpy as np
import pytest

from csom_mapper import CsomParams, NodeClass
from csom_mapper.core.state import PriorEdge, PriorNode
from csom_mapper.evaluation import missed_persons, scoring, spec, victim_metrics
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.world import Victim, WorldSpec

# Three persons in an empty 6 m x 6 m room; the robot drove from the entrance to (2, 0).
PERSONS = ((1.0, 0.0), (0.0, 2.0), (-2.0, -2.0))
WORLD = WorldSpec(name='room', bounds=(-3.0, -3.0, 3.0, 3.0), cell_size=1.0,
                  entrance=(0.0, 0.0), walls=(),
                  victims=tuple(Victim(x, y) for x, y in PERSONS))
PATH = [(0.0, 0.0), (2.0, 0.0)]


def test_a_person_with_no_node_near_is_missed() -> None:
    """A node 0.1 m off each of two persons, none within the radius of the third."""
    nodes = [(1.1, 0.0), (0.0, 1.9), (-2.0, 0.5)]  # the last is 2.5 m from (-2, -2)
    assert missed_persons(nodes, PERSONS, radius=1.0) == 1
    assert missed_persons([], PERSONS, radius=1.0) == 3
    assert missed_persons(nodes, [], radius=1.0) == 0


def test_missed_persons_follow_the_one_to_one_matching() -> None:
    """Two persons 0.4 m apart with one node between them: the node finds one, one is missed;
    the count is true persons x (1 - recall)."""
    truth = [(0.0, 0.0), (0.4, 0.0)]
    nodes = [(0.2, 0.0)]
    assert missed_persons(nodes, truth, radius=1.0) == 1
    recall = victim_metrics(nodes, truth, radius=1.0)['recall']
    assert recall is not None and missed_persons(nodes, truth, radius=1.0) == 2 * (1 - recall)


def _map(victims: list[tuple[float, float]]) -> scoring.RecordingSOM:
    """The entrance and one active victim node per (x, y), each linked to the entrance."""
    som = scoring.RecordingSOM(CsomParams())
    nodes = [PriorNode(0, NodeClass.WAYPOINT, 0.0, 0.0, 0.0, 1, 1.0, True)]
    nodes += [PriorNode(k + 1, NodeClass.VICTIM, x, y, 0.0, 1, 1.0, False)
              for k, (x, y) in enumerate(victims)]
    som.add_prior(nodes, [PriorEdge(0, k + 1, 2) for k in range(len(victims))])
    assert som.shown_victims() == list(range(1, len(victims) + 1))
    return som


def _score(som: scoring.RecordingSOM) -> dict[str, float | None]:
    gt = GroundTruth(WORLD)
    options = spec.EvalOptions()
    lengths = scoring.true_route_lengths(WORLD, gt)
    return scoring.score_csom(som, WORLD, gt, PATH, options, true_lengths=lengths,
                              driven=scoring.driven_route_ratio(WORLD, gt, PATH, options,
                                                                lengths))


def test_the_runner_counts_a_person_under_an_inactive_node_as_missed() -> None:
    """A node on every person; the one on (1, 0) refuted (inactive): that person is missed,
    as recall says, and the inactive node is no false victim either."""
    som = _map([(1.05, 0.0), (0.0, 2.05), (-2.0, -1.95)])
    assert _score(som)['missed_persons'] == 0.0
    assert som.refute([(1.0, 0.0)], 0.5, stamp=1.0) == (1,)
    got = _score(som)
    assert got['missed_persons'] == 1.0
    assert got['recall'] == pytest.approx(2 / 3)
    assert got['false_victims'] == 0.0


def test_a_confirmed_node_is_no_missed_person() -> None:
    """The operator's confirm keeps a person found: a refute afterwards leaves it shown."""
    som = _map([(1.05, 0.0), (0.0, 2.05)])
    assert som.victim_command(2, 'confirm', stamp=1.0)
    assert som.refute([(0.0, 2.0), (1.0, 0.0)], 0.5, stamp=2.0) == (1,)
    got = _score(som)
    assert got['missed_persons'] == 2.0  # (1, 0) refuted, (-2, -2) never had a node
    assert som.shown_victims() == [2]


def test_every_method_scores_missed_persons_beside_decoys_reported() -> None:
    """The metric is in every method's table, right after decoys_reported, SOM and GNG too."""
    names = list(spec.METRICS)
    assert names[names.index('decoys_reported') + 1] == 'missed_persons'
    gt = GroundTruth(WORLD)
    got = scoring.score_points(np.array([[1.0, 0.1]]), None, WORLD, gt, 0.0, 1,
                               spec.EvalOptions())
    assert got['missed_persons'] == 2.0
