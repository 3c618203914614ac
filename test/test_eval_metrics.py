"""Each evaluation metric on a hand-made case whose answer is known."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import pytest

from csom_mapper import CsomParams, NodeClass, Observation
from csom_mapper.core.state import PriorEdge, PriorNode
from csom_mapper.evaluation import (
    THROUGH_WALL_M,
    components,
    coverage,
    decoys_reported,
    driven_route_lengths,
    duplicate_reports,
    edges_through_walls,
    invalid_edges,
    match_victims,
    nodes_in_obstacles,
    route_ratio,
    scoring,
    spec,
    time_to_all_victims,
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
    """Greedy nearest-first takes the 0.1 m pair and leaves a 2 m one (dropped at 1.5 m):
    recall 0.5. The optimum (1.9 m summed against greedy's 2.1 m) matches both, crosswise."""
    nodes = [(1.0, 0.0), (0.0, 0.0)]
    truth = [(0.9, 0.0), (2.0, 0.0)]
    pairs = sorted((m.node, m.truth) for m in match_victims(nodes, truth, radius=1.5))
    assert pairs == [(0, 1), (1, 0)]
    m = victim_metrics(nodes, truth, radius=1.5)
    assert m['recall'] == 1.0 and m['false_victims'] == 0.0
    assert m['victim_error_m'] == pytest.approx(0.95)


def test_matching_is_one_to_one() -> None:
    """One node between two victims matches one of them, not both (nearest-node-per-victim
    would give recall 1 and no false node)."""
    m = victim_metrics([(0.0, 0.0)], [(-0.4, 0.0), (0.5, 0.0)], radius=1.0)
    assert m == {'victim_error_m': pytest.approx(0.4), 'recall': 0.5, 'false_victims': 0.0}


def test_error_is_the_mean_of_the_kept_pairs_only() -> None:
    """Pairs at 0.2 and 0.4 m kept, one at 3 m dropped: 0.3 m (0.4+ with the dropped pair)."""
    nodes = [(0.2, 0.0), (5.0, 0.4), (10.0, 3.0)]
    truth = [(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)]
    m = victim_metrics(nodes, truth, radius=1.0)
    assert m['victim_error_m'] == pytest.approx(0.3)
    assert m['recall'] == pytest.approx(2 / 3) and m['false_victims'] == 1.0


def test_recall_is_over_true_victims_and_false_victims_over_nodes() -> None:
    """4 nodes, 2 true victims, 1 match: recall 1/2 (not 1/4), 3 false nodes (not 1 miss)."""
    nodes = [(0.1, 0.0), (0.0, 20.0), (0.0, 30.0), (0.0, 40.0)]
    truth = [(0.0, 0.0), (-20.0, 0.0)]
    m = victim_metrics(nodes, truth, radius=1.0)
    assert m['recall'] == 0.5 and m['false_victims'] == 3.0
    three = victim_metrics(nodes[:1], [*truth, (-40.0, 0.0)], radius=1.0)
    assert three['recall'] == pytest.approx(1 / 3) and three['false_victims'] == 0.0


def test_pairs_beyond_the_radius_are_a_miss_and_a_false_node() -> None:
    """A node 3 m from the truth with a 1 m radius: recall 0, one false node, error undefined."""
    m = victim_metrics([(3.0, 0.0)], [(0.0, 0.0)], radius=1.0)
    assert m == {'victim_error_m': None, 'recall': 0.0, 'false_victims': 1.0}


def test_extra_nodes_count_as_false_victims() -> None:
    """25 neurons every 0.2 m, one on each of 5 victims: those 5 match at 0 m, 20 are false."""
    truth = [(float(i), 0.0) for i in range(5)]
    nodes = [(i * 0.2, 0.0) for i in range(25)]
    m = victim_metrics(nodes, truth, radius=0.5)
    assert m['recall'] == 1.0 and m['false_victims'] == 20.0
    assert m['victim_error_m'] == pytest.approx(0.0, abs=1e-12)
    assert victim_metrics(nodes, [], radius=0.5) == {
        'victim_error_m': None, 'recall': None, 'false_victims': 25.0}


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


def test_coverage_weighs_length_not_logged_poses() -> None:
    """11 poses on the first metre, one at 10 m: the first metre is 0.1 of the path, not 11/12."""
    path = [(0.1 * k, 0.0) for k in range(11)] + [(10.0, 0.0)]
    got = coverage(path, [(0.5, 0.0)], radius=0.5, spacing=0.01)
    assert got == pytest.approx(0.1, abs=0.002)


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
    # the mean of the ratios (1.2 and 2.0), not the ratio of the sums (14 / 11 = 1.27)
    assert route_ratio([12.0, 2.0], [10.0, 1.0]) == pytest.approx(1.6)
    assert route_ratio([None], [3.0]) is None
    with pytest.raises(ValueError, match='one graph length per true length'):
        route_ratio([1.0], [1.0, 2.0])


# A square tour of 4 m sides from the origin, east, north, west and back south to 0.05 m short
# of where it began: its last pass meets its first there.
LOOP = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0), (0.0, 0.05)]


def _left_of_x(x: float) -> Callable[[tuple[float, float], tuple[float, float]], bool]:
    """A wall along x = `x`, of unlimited length: sight only between points on one side."""
    return lambda a, b: (a[0] < x) == (b[0] < x)


def test_driven_route_lengths_take_the_shorter_way_where_passes_meet() -> None:
    """The way to (0, 4.5) goes back along the last pass (4 m, then 0.5 m by sight), not
    round the tour (12 m); without the meeting (-0.5, 4) is 12.5 m away; sight stops at
    walls and at range. The link, 0.06 m, joins the 5 cm samples and the meeting, not a corner's two
    sides (0.07 m apart), so every way here is a sum of legs."""
    clear = _left_of_x(100.0)
    got = driven_route_lengths(LOOP, [(0.0, 4.5), (4.5, 0.0)], clear, link=0.06,
                               sight_range=1.0)
    assert got == [pytest.approx(4.5, abs=1e-9), pytest.approx(4.5, abs=1e-9)]
    open_end = [*LOOP[:-1], (0.0, 0.5)]  # ends 0.5 m from the start: the passes never meet
    assert driven_route_lengths(open_end, [(-0.5, 4.0)], clear, link=0.06,
                                sight_range=1.0) == [pytest.approx(12.5, abs=1e-9)]
    # a wall at x = 4.2 hides (4.5, 0) from every pose of the tour; (9, 9) is out of range
    hidden = driven_route_lengths(LOOP, [(4.5, 0.0), (9.0, 9.0)], _left_of_x(4.2), link=0.06,
                                  sight_range=1.0)
    assert hidden == [None, None]
    # a link wide enough to join a corner's two sides (0.07 m) cuts the corner at (4, 0): the
    # two 5 cm steps round it become one of 0.07 m
    cut = driven_route_lengths(open_end, [(4.0, 4.5)], clear, link=0.1, sight_range=1.0)
    assert cut == [pytest.approx(8.5 - (0.1 - 0.05 * math.sqrt(2.0)), abs=1e-3)]


def test_driven_route_lengths_refuse_bad_input() -> None:
    """An empty path, or a link, range or spacing that is not positive."""
    clear = _left_of_x(100.0)
    with pytest.raises(ValueError, match='non-empty path'):
        driven_route_lengths([], [(0.0, 0.0)], clear, link=0.1, sight_range=1.0)
    for bad in ({'link': 0.0, 'sight_range': 1.0}, {'link': 0.1, 'sight_range': -1.0},
                {'link': 0.1, 'sight_range': 1.0, 'spacing': 0.0}):
        with pytest.raises(ValueError, match='> 0'):
            driven_route_lengths(LOOP, [(0.0, 0.0)], clear, **bad)


def test_bad_position_arrays_are_refused() -> None:
    """A flat list of numbers is not a set of positions."""
    with pytest.raises(ValueError, match='n x 2'):
        victim_metrics([1.0, 2.0], [(0.0, 0.0)], radius=1.0)


def test_coverage_of_a_path_that_never_moved() -> None:
    """A robot that stood still: covered (1) by a waypoint on it, not (0) by one 1 m away."""
    assert coverage([(0.0, 0.0), (0.0, 0.0)], [(0.05, 0.0)], radius=0.1) == 1.0
    assert coverage([(0.0, 0.0)], [(1.0, 0.0)], radius=0.1) == 0.0
    with pytest.raises(ValueError, match='non-empty true path'):
        coverage([], [(0.0, 0.0)], radius=0.1)


# --------------------------------------------------------------------------- as the runner scores

WP, VI = NodeClass.WAYPOINT, NodeClass.VICTIM
# A wall x in [1.95, 2.05], y in [-1, 3]; true victims at (1, 0), (3, 0) behind it, (0, 2.5).
HAND_WORLD = WorldSpec(name='hand', bounds=(-3.0, -3.0, 5.0, 4.0), cell_size=1.0,
                       entrance=(0.0, 0.0), walls=(Box((2.0, 1.0, H), (0.05, 2.0, H)),),
                       victims=(Victim(1.0, 0.0), Victim(3.0, 0.0), Victim(0.0, 2.5)))
HAND_NODES = [
    (WP, 0.0, 0.0),    # 0 the entrance
    (WP, 0.8, 0.0),    # 1
    (VI, 1.0, 0.1),    # 2 victim (1, 0), 0.1 m off
    (WP, 2.0, -1.5),   # 3 below the wall's end
    (VI, 3.0, -0.2),   # 4 victim (3, 0), 0.2 m off, reached round the wall
    (VI, 0.0, 2.6),    # 5 victim (0, 2.5), 0.1 m off, over an untrusted edge only
    (WP, 3.0, 1.0),    # 6 linked to 1 through the wall by an untrusted edge
    (WP, 2.5, 2.0),    # 7 } a trusted edge through the wall
    (WP, 1.5, 2.0),    # 8 }
    (VI, 0.0, -1.2),   # 9 a false victim, reachable
    (VI, 2.0, 1.5),    # 10 a false victim inside the wall
    (WP, 2.0, 0.5),    # 11 a waypoint inside the wall
]
TRUSTED, UNTRUSTED = 2, 1  # evidence, with min_edge_evidence 2
HAND_EDGES = [(0, 1, TRUSTED), (1, 2, TRUSTED), (1, 3, TRUSTED), (3, 4, TRUSTED),
              (0, 5, UNTRUSTED), (1, 6, UNTRUSTED), (7, 8, TRUSTED), (0, 9, TRUSTED)]


def test_the_runner_scores_a_hand_built_map() -> None:
    """Every CSOM metric of a hand-built map, against the rule it might be mistaken for.

    Which nodes and edges each metric takes is the runner's choice (score_csom): waypoints
    for coverage, every edge for invalid_edges, trusted ones for edges_through_walls,
    components and routes, every node for nodes_in_obstacles, true victims for reachable.
    """
    som = scoring.RecordingSOM(CsomParams(min_edge_evidence=2))
    som.add_prior([PriorNode(i, kind, x, y, 0.0, 1, 1.0, i == 0)
                   for i, (kind, x, y) in enumerate(HAND_NODES)],
                  [PriorEdge(a, b, ev) for a, b, ev in HAND_EDGES])
    assert len(som) == len(HAND_NODES)
    gt = GroundTruth(HAND_WORLD)
    path = [(0.0, 0.0), (0.0, -2.0)]  # the robot went 2 m south: only 0.5 m near a waypoint
    options = spec.EvalOptions()
    # of the three victims only (1, 0) is within reach of the path (match_radius 1 m): from
    # the entrance, 0 m along and 1 m by sight, over its true path of 1 m
    true_lengths = scoring.true_route_lengths(HAND_WORLD, gt)
    driven = scoring.driven_route_ratio(HAND_WORLD, gt, path, options, true_lengths)
    assert driven == pytest.approx(1.0 / gt.shortest_path_length((0.0, 0.0), (1.0, 0.0)))
    got = scoring.score_csom(som, HAND_WORLD, gt, path, options, true_lengths=true_lengths,
                             driven=driven)
    assert got['driven_route_ratio'] == driven
    assert got['victim_error_m'] == pytest.approx((0.1 + 0.2 + 0.1) / 3)
    assert got['recall'] == 1.0
    assert got['false_victims'] == 2.0
    # 11 of the 41 samples every 5 cm lie within 0.5 m of the entrance; victim node 9 on the
    # path is no waypoint (with it: 0.78); the path's two vertices would give 0.5
    assert got['coverage'] == pytest.approx(11 / 41)
    assert got['invalid_edges'] == 2.0          # 1-6 (untrusted) and 7-8; trusted only: 1
    assert got['edges_through_walls'] == 1.0    # 7-8; every edge: 2
    assert got['nodes_in_obstacles'] == 2.0     # waypoint 11 and victim 10; one class: 1
    # {0, 1, 2, 3, 4, 9}, {7, 8} and the lone 5, 6, 10, 11; over every edge: 4
    assert got['components'] == 6.0
    # victims (1, 0) and (3, 0) of three true ones; by victim nodes: 3 of 5
    assert got['reachable'] == pytest.approx(2 / 3)
    # routes 0-1-2 and 0-1-3-4 over the true paths: 1 m straight, and round the wall's end
    # keeping the robot's 0.1 m (two legs to the inflated corners and 0.3 m across)
    near = gt.shortest_path_length((0.0, 0.0), (1.0, 0.0))
    far = gt.shortest_path_length((0.0, 0.0), (3.0, 0.0))
    assert near == pytest.approx(1.0, abs=0.01)
    assert far == pytest.approx(math.hypot(1.85, 1.1) + 0.3 + math.hypot(0.85, 1.1), abs=0.03)
    routes = (0.8 + math.hypot(0.2, 0.1), 0.8 + math.hypot(1.2, 1.5) + math.hypot(1.0, 1.3))
    assert got['route_ratio'] == pytest.approx((routes[0] / near + routes[1] / far) / 2)
    assert got['route_ratio'] == pytest.approx(1.08, abs=0.01)


# --------------------------------------------------------------- time to all victims


def test_time_to_all_victims_is_the_first_stamp_that_matches_every_true_victim() -> None:
    """Two true victims 4 m apart: at 3 s one is reported, at 5 s both but one 0.9 m off
    (beyond the 0.5 m radius), at 7 s both within it: 7 s. A later loss does not undo it."""
    truth = [(0.0, 0.0), (4.0, 0.0)]
    timeline = [(1.0, []), (3.0, [(0.1, 0.0)]), (5.0, [(0.1, 0.0), (4.9, 0.0)]),
                (7.0, [(0.1, 0.0), (4.2, 0.1)]), (9.0, [(0.1, 0.0)])]
    assert time_to_all_victims(timeline, truth, radius=0.5) == 7.0
    assert time_to_all_victims(timeline, truth, radius=1.0) == 5.0


def test_time_to_all_victims_needs_one_node_per_victim_and_is_none_when_never() -> None:
    """Two nodes on one victim do not cover two victims (the matching is one to one); a run
    that never covers them all, and a world without victims, give None."""
    truth = [(0.0, 0.0), (4.0, 0.0)]
    assert time_to_all_victims([(2.0, [(0.0, 0.1), (0.1, 0.0)])], truth, radius=0.5) is None
    assert time_to_all_victims([], truth, radius=0.5) is None
    assert time_to_all_victims([(2.0, [(0.0, 0.0)])], [], radius=0.5) is None


# ------------------------------------------------------------------- duplicate reports


def test_duplicate_reports_counts_reports_per_person_found() -> None:
    """Three nodes on person A, one on B, one far from both (a false victim, not a
    duplicate), person C unfound: 4 reports of 2 persons found, 2.0. One node each: 1.0."""
    truth = [(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)]
    nodes = [(0.1, 0.0), (-0.2, 0.1), (0.0, 0.3), (5.1, 0.0), (7.5, 3.0)]
    assert duplicate_reports(nodes, truth, radius=0.5) == 2.0
    assert duplicate_reports([(0.1, 0.0), (5.0, 0.2)], truth, radius=0.5) == 1.0


def test_duplicate_reports_gives_a_node_to_its_nearest_person_and_none_without_finds() -> None:
    """A node between two persons counts for the nearer; nothing found gives None."""
    truth = [(0.0, 0.0), (0.8, 0.0)]
    assert duplicate_reports([(0.3, 0.0), (0.0, 0.0)], truth, radius=0.5) == 2.0
    assert duplicate_reports([(3.0, 3.0)], truth, radius=0.5) is None
    assert duplicate_reports([], truth, radius=0.5) is None


def test_a_victim_merged_into_another_is_no_component_of_its_own() -> None:
    """Two nodes of one person merge (the second, made by a detection 1.05 m off, is pulled
    within victim_merge_radius): the one merged away keeps its record, out of every query and
    without edges, and the map is one component, not two (without the obstacle grid, as
    test_victims' merge, so the nodes move freely)."""
    world = WorldSpec(name='open', bounds=(-3.0, -3.0, 5.0, 4.0), cell_size=1.0,
                      entrance=(0.0, 0.0), walls=(), victims=(Victim(2.0, 0.0),))
    som = scoring.RecordingSOM(CsomParams(obstacle_cell=0.0))
    for k in range(11):
        som.observe(Observation(WP, (0.1 * k, 0.0, 0.0), 0.9, stamp=0.1 * k))
    for k in range(2):
        som.observe(Observation(VI, (2.0, 0.0, 0.12), 0.9, stamp=1.1 + 0.1 * k))
    som.observe(Observation(VI, (3.05, 0.0, 0.12), 0.9, stamp=2.0))
    gone = max(n.id for n in som.nodes if n.kind is VI)
    for k in range(20):
        som.observe(Observation(VI, (2.6, 0.0, 0.12), 0.9, stamp=3.0 + 0.1 * k))
    assert som.victim(gone).merged_into is not None
    assert som.neighbours(gone, trusted=False) == []
    gt = GroundTruth(world)
    path = [(0.0, 0.0), (1.0, 0.0)]
    got = scoring.score_csom(som, world, gt, path, spec.EvalOptions(),
                             true_lengths=scoring.true_route_lengths(world, gt), driven=None)
    assert got['components'] == 1.0
    assert got['false_victims'] == 0.0 and got['reachable'] == 1.0
