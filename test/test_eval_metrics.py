"""Each evaluation metric on a hand-made case whose answer is known."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from csom_mapper.evaluation import (
    THROUGH_WALL_M,
    components,
    coverage,
    decoys_reported,
    edges_through_walls,
    invalid_edges,
    match_victims,
    nodes_in_obstacles,
    route_ratio,
    victim_metrics,
)
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.world import Box, Decoy, Victim, WorldSpec

H = 0.2  # half height of every box: footprints do not depend on it (no tilt)


@pytest.fixture(scope='module')
def gt() -> GroundTruth:
    """Ground truth of a tiny world: a 0.1 m wall, a 45-degree slab, two overlapping slabs.

    - wall: x in [0.95, 1.05], y in [-1, 1];
    - yawed: 1 m x 0.1 m centred on (0, 3), its long side along the 45-degree diagonal;
    - a: x in [2.5, 3.5], b: x in [2.9, 3.9], both y in [-0.05, 0.05] (rubble, overlapping);
    - a victim of radius 0.1 at (0, -2).
    """
    walls = (Box((1.0, 0.0, H), (0.05, 1.0, H)),
             Box((0.0, 3.0, H), (0.5, 0.05, H), yaw=math.pi / 4))
    rubble = (Box((3.0, 0.0, H), (0.5, 0.05, H)), Box((3.4, 0.0, H), (0.5, 0.05, H)))
    world = WorldSpec(name='tiny', bounds=(-2.0, -3.0, 5.0, 4.0), cell_size=1.0,
                      entrance=(0.0, 0.0), walls=walls, rubble=rubble,
                      victims=(Victim(0.0, -2.0),))
    return GroundTruth(world, resolution=0.05)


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


def test_decoys_reported_are_the_false_victims_near_a_decoy() -> None:
    """Two persons, a 1 m x 0.4 m slab at x = 4 and a drum at (0, 3); six victim nodes:
    one on each person (matched), a second one 0.3 m from person 0 (false, no decoy near),
    one on the slab's far end (1 m from its centre, on its footprint), one 0.8 m off the
    drum's rim, one in the open (false, no decoy near): false_victims 4, decoys_reported 2."""
    world = WorldSpec(name='decoys', bounds=(-2.0, -2.0, 7.0, 5.0), cell_size=1.0,
                      entrance=(-1.0, -1.0), walls=(),
                      victims=(Victim(0.0, 0.0), Victim(2.0, 0.0)),
                      decoys=(Decoy('box', (4.0, 0.0, 0.02), (1.0, 0.2, 0.02), math.pi / 2),
                              Decoy('cylinder', (0.0, 3.0, 0.2), (0.2, 0.2, 0.2))))
    gt = GroundTruth(world, resolution=0.05)
    truth = [(v.x, v.y) for v in world.victims]
    nodes = [(0.05, 0.0), (2.0, 0.1), (0.0, 0.3), (4.0, 1.0), (0.0, 4.0), (6.0, 4.0)]
    assert gt.decoy_distance(4.0, 1.0) == 0.0 and gt.decoy_distance(0.0, 4.0) == pytest.approx(0.8)
    assert victim_metrics(nodes, truth, radius=1.0)['false_victims'] == 4.0
    assert decoys_reported(nodes, truth, gt.decoy_distance, radius=1.0) == 2
    # A tighter radius: the node off the drum is too far. Near a decoy but matched to a
    # person, a node is no reported decoy; the unmatched one beside it is.
    assert decoys_reported(nodes, truth, gt.decoy_distance, radius=0.5) == 1
    near = [(2.0, 0.0), (2.9, 0.0)]  # the person's node, then one between person and slab
    assert decoys_reported(near, truth, gt.decoy_distance, radius=1.0) == 1
    assert decoys_reported(nodes, truth, GroundTruth(replace(world, decoys=())).decoy_distance,
                           radius=1.0) == 0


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


# A segment cutting the wall's corner (1.05, 1.0) along x + y = 2.03: inside for x in
# [1.03, 1.05], i.e. 0.02 * sqrt(2) = 0.028 m. invalid_edges counts it, edges_through_walls not.
CORNER = ((0.83, 1.2), (1.23, 0.8))
DIAGONAL = (-1.0 / math.sqrt(2), 3.0 - 1.0 / math.sqrt(2)), (1.0 / math.sqrt(2),
                                                            3.0 + 1.0 / math.sqrt(2))


@pytest.mark.parametrize(('segment', 'inside'), [
    (((0.0, 0.0), (2.0, 0.0)), 0.1),              # the 0.1 m wall crossed square-on
    (((0.0, 0.5), (2.0, -0.5)), 0.1 * math.hypot(2.0, 1.0) / 2.0),  # crossed slantwise
    (CORNER, 0.02 * math.sqrt(2)),                # a corner cut by 2 cm
    (((1.0, -0.5), (1.0, 0.5)), 1.0),             # along the wall's inside
    (((0.0, 0.0), (0.9, 0.9)), 0.0),              # beside the wall
    (DIAGONAL, 1.0),                              # the long axis of the 45-degree slab
    (((2.0, 0.0), (5.0, 0.0)), 1.4),              # two overlapping slabs: [2.5, 3.9], once
    (((0.0, -3.0), (0.0, -1.0)), 0.0),            # through the victim: not an obstacle
])
def test_segment_inside_length_is_exact(gt: GroundTruth, segment: tuple[tuple[float, float], ...],
                                        inside: float) -> None:
    """The length of a segment inside the union of the oriented footprints, by clipping."""
    assert gt.segment_inside_length(*segment) == pytest.approx(inside, abs=1e-9)
    assert gt.segment_inside_length(segment[1], segment[0]) == pytest.approx(inside, abs=1e-9)


def test_edges_through_walls_skip_corner_cuts(gt: GroundTruth) -> None:
    """Of four edges, two cross a body (wall, slabs); the corner cut is invalid, not through."""
    edges = [((0.0, 0.0), (2.0, 0.0)), CORNER, ((0.0, 0.0), (0.9, 0.9)),
             ((2.0, 0.0), (5.0, 0.0))]
    assert edges_through_walls(edges, gt.segment_inside_length) == 2
    assert invalid_edges(edges, gt.segment_crosses_obstacle) == 3
    assert THROUGH_WALL_M == 0.05
    # The threshold is an argument: below the corner's 2.8 cm the cut counts too.
    assert edges_through_walls(edges, gt.segment_inside_length, min_inside=0.02) == 3
    assert edges_through_walls([], gt.segment_inside_length) == 0


def test_nodes_in_obstacles(gt: GroundTruth) -> None:
    """Nodes in the wall and in a slab count; beside the wall and on the victim they do not."""
    nodes = [(1.0, 0.0, 0.0),     # the wall's centre
             (1.04, 0.99, 0.0),   # inside, near its corner
             (1.06, 0.0, 0.0),    # 1 cm beside it
             (0.3, 3.3, 0.0),     # on the 45-degree slab's axis
             (0.3, 2.7, 0.0),     # beside the slab (0.42 m off its axis)
             (0.0, -2.0, 0.0),    # on the victim
             (3.7, 0.0, 0.0)]     # in the second slab only
    assert nodes_in_obstacles(nodes, gt.inside_obstacle) == 4
    assert nodes_in_obstacles([], gt.inside_obstacle) == 0


def test_components_of_a_hand_built_graph() -> None:
    """0-1-2 and 3-4 and the lone 5: three components; no edge, one per node; no node, none."""
    assert components(6, [(0, 1), (1, 2), (3, 4)]) == 3
    assert components(6, [(0, 1), (1, 2), (3, 4), (2, 3), (4, 5)]) == 1
    assert components(6, [(0, 1), (0, 1)]) == 5
    assert components(3, []) == 3
    assert components(0, []) == 0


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
