"""Each evaluation metric on a hand-made case whose answer is known."""

from __future__ import annotations

import math

import pytest

from csom_mapper.evaluation import (
    coverage,
    invalid_edges,
    match_victims,
    route_ratio,
    victim_metrics,
)


def test_victim_error_of_one_node_point_three_metres_away() -> None:
    """A victim node 0.3 m from the only true victim: error 0.3, recall 1, no false node."""
    m = victim_metrics([(1.3, 2.0, 0.0)], [(1.0, 2.0)], radius=1.0)
    assert m['victim_error_m'] == pytest.approx(0.3)
    assert m['recall'] == 1.0
    assert m['false_victims'] == 0.0


def test_matching_is_optimal_not_greedy() -> None:
    """Greedy nearest-first would pair node 0 with truth 1; the optimum pairs crosswise."""
    nodes = [(0.0, 0.0), (2.1, 0.0)]
    truth = [(-1.0, 0.0), (1.0, 0.0)]
    pairs = sorted((m.node, m.truth) for m in match_victims(nodes, truth, radius=5.0))
    assert pairs == [(0, 0), (1, 1)]


def test_pairs_beyond_the_radius_are_a_miss_and_a_false_node() -> None:
    """A node 3 m from the truth with a 1 m radius: recall 0, one false node, error undefined."""
    m = victim_metrics([(3.0, 0.0)], [(0.0, 0.0)], radius=1.0)
    assert m == {'victim_error_m': None, 'recall': 0.0, 'false_victims': 1.0}


def test_extra_nodes_count_as_false_victims() -> None:
    """25 SOM neurons around 5 victims: at most 5 match, at least 20 are false."""
    truth = [(float(i), 0.0) for i in range(5)]
    nodes = [(i * 0.2, 0.0) for i in range(25)]
    m = victim_metrics(nodes, truth, radius=0.5)
    assert m['false_victims'] == 25 - 5 * m['recall']


def test_coverage_counts_arc_length_within_the_radius() -> None:
    """A 10 m straight path with waypoints covering its first 4 m (+ radius) gives 0.5."""
    path = [(0.0, 0.0), (10.0, 0.0)]
    waypoints = [(0.0, 0.0), (2.0, 0.0), (4.0, 0.0)]
    assert coverage(path, waypoints, radius=1.0, spacing=0.01) == pytest.approx(0.5, abs=0.01)
    assert coverage(path, [], radius=1.0) == 0.0


def test_an_edge_through_a_wall_counts_one() -> None:
    """A wall on x = 1: the edge crossing it counts, the one beside it does not."""
    def crosses(a: tuple[float, float], b: tuple[float, float]) -> bool:
        return min(a[0], b[0]) < 1.0 < max(a[0], b[0])

    edges = [((0.0, 0.0), (2.0, 0.0)), ((0.0, 0.0), (0.5, 1.0))]
    assert invalid_edges(edges, crosses) == 1


def test_route_ratio_leaves_out_unreachable_victims() -> None:
    """Routes of 12 m and 10 m over true paths of 10 m; an unreachable victim is left out."""
    assert route_ratio([12.0, None, 10.0], [10.0, 5.0, 10.0]) == pytest.approx(1.1)
    assert route_ratio([None], [3.0]) is None
    with pytest.raises(ValueError, match='one graph length per true length'):
        route_ratio([1.0], [1.0, 2.0])


def test_bad_position_arrays_are_refused() -> None:
    """A flat list of numbers is not a set of positions."""
    with pytest.raises(ValueError, match='n x 2'):
        victim_metrics([1.0, 2.0], [(0.0, 0.0)], radius=1.0)
    assert math.isfinite(coverage([(0.0, 0.0)], [(0.0, 0.0)], radius=0.1))
