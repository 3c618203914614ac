"""One test per rule listed in csom_mapper/core/som.py (the paper's and ours), and the API."""

from __future__ import annotations

import itertools
import math

import pytest

from csom_mapper import (
    ConstructiveSOM,
    CsomParams,
    NodeClass,
    Observation,
    ObservationError,
)
from csom_mapper.core.state import PriorEdge, PriorNode
from csom_mapper.formats.mapfile import som_to_dict
from csom_mapper.formats.route_graph import RouteEdge, RouteGraph, RouteNode, add_route_graph

WP = NodeClass.WAYPOINT
VI = NodeClass.VICTIM


def wp(x: float, y: float, conf: float = 0.9) -> Observation:
    return Observation(WP, (x, y, 0.0), conf)


def vi(x: float, y: float, conf: float = 0.9) -> Observation:
    return Observation(VI, (x, y, 0.0), conf)


def walk(som: ConstructiveSOM, points: list[tuple[float, float]], step: float = 0.1) -> None:
    """Observe free space every `step` metres along a polyline."""
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        n = max(1, round(math.hypot(x1 - x0, y1 - y0) / step))
        for k in range(n):
            f = k / n
            som.observe(wp(x0 + f * (x1 - x0), y0 + f * (y1 - y0)))
    som.observe(wp(*points[-1]))


def prior(nodes: list[tuple[float, float]], edges: list[tuple[int, int]],
          params: CsomParams | None = None) -> ConstructiveSOM:
    """A map with variable waypoints 1..n at `nodes` and the given links (trusted)."""
    graph = RouteGraph(
        tuple(RouteNode(i + 1, x, y, 'map', {}) for i, (x, y) in enumerate(nodes)),
        tuple(RouteEdge(100 + k, a, b, 1.0, {}) for k, (a, b) in enumerate(edges)),
    )
    som = ConstructiveSOM(params)
    add_route_graph(som, graph, fixed=False)
    return som


def test_entrance_fixed() -> None:
    """The map starts with one fixed waypoint at the origin, which never moves."""
    som = ConstructiveSOM()
    assert len(som.nodes) == 1
    entrance = som.node(0)
    assert entrance.kind is WP and entrance.fixed and entrance.position == (0.0, 0.0, 0.0)
    for _ in range(30):
        assert som.observe(wp(0.3, -0.2)).node_id == 0
    assert som.node(0).position == (0.0, 0.0, 0.0)
    assert som.node(0).hits == 30
    walk(som, [(0, 0), (3, 0)])
    som.reset()
    assert som.nodes == (entrance,)
    assert som.stats['observations'] == 0


def test_class_specific_winner() -> None:
    """The winner is the nearest node of the observation's class; the other class is ignored."""
    som = ConstructiveSOM()
    som.observe(vi(0.05, 0.0))  # a victim right at the entrance
    victim = som.node(1)
    res = som.observe(wp(0.1, 0.0))
    assert res.action == 'updated' and res.node_id == 0  # the entrance, not the closer victim
    assert som.node(1) == victim
    res = som.observe(vi(0.1, 0.0))
    assert res.node_id == 1


def test_insertion() -> None:
    """Farther than the insertion distance: a new node there; closer: the winner is updated."""
    params = CsomParams()
    som = ConstructiveSOM(params)
    d = params.waypoint_insertion_distance
    res = som.observe(wp(d, 0.0, conf=0.7))  # exactly at the distance: not below it
    assert res.action == 'inserted' and res.node_id == 1
    node = som.node(1)
    assert node.position == (d, 0.0, 0.0) and node.hits == 1 and node.confidence == 0.7
    assert not node.fixed
    res = som.observe(wp(d + 0.1, 0.0))
    assert res.action == 'updated' and res.node_id == 1
    assert som.node(1).position[0] == pytest.approx(d + params.learning_rate * 0.1)
    res = som.observe(vi(5.0, 5.0))
    assert res.action == 'inserted' and som.node(res.node_id).kind is VI
    res = som.observe(vi(5.0 + params.victim_insertion_distance * 0.9, 5.0))
    assert res.action == 'updated'
    assert som.stats['inserted'] == 2 and som.stats['updated'] == 2


def test_confidence_weighted_victim_update() -> None:
    """A victim moves alpha * confidence of the way; a waypoint alpha (not weighted)."""
    params = CsomParams(learning_rate=0.2)
    som = ConstructiveSOM(params)
    som.observe(vi(2.0, 2.0, conf=1.0))
    som.observe(vi(2.5, 2.0, conf=0.4))
    assert som.node(1).position[0] == pytest.approx(2.0 + 0.2 * 0.4 * 0.5)
    assert som.node(1).confidence == pytest.approx(0.7)  # running mean of 1.0 and 0.4
    som.observe(wp(5.0, 0.0, conf=0.4))
    som.observe(wp(5.4, 0.0, conf=0.4))
    assert som.node(2).position[0] == pytest.approx(5.0 + 0.2 * 0.4)


def test_victims_under_threshold_counted_and_ignored() -> None:
    """Victim observations under the threshold change nothing but the counter."""
    som = ConstructiveSOM(CsomParams(victim_confidence_threshold=0.3))
    som.observe(vi(1.0, 1.0, conf=0.9))
    before = som_to_dict(som)
    res = som.observe(vi(1.1, 1.0, conf=0.29))
    assert res.action == 'ignored' and res.node_id is None and 'threshold' in res.reason
    res = som.observe(vi(9.0, 9.0, conf=0.0))
    assert res.action == 'ignored'
    after = som_to_dict(som)
    assert after['nodes'] == before['nodes'] and after['edges'] == before['edges']
    assert som.stats['ignored_low_confidence'] == 2
    assert som.stats['observations'] == 3
    assert som.observe(vi(1.1, 1.0, conf=0.3)).action == 'updated'  # at the threshold: used


def test_fix_rule() -> None:
    """hits >= fix_hits with average confidence >= fix_confidence fixes a node for good."""
    som = ConstructiveSOM(CsomParams(fix_hits=3, fix_confidence=0.6))
    som.observe(wp(2.0, 0.0, conf=0.9))
    som.observe(wp(2.1, 0.0, conf=0.9))
    assert not som.node(1).fixed
    som.observe(wp(2.1, 0.0, conf=0.9))
    assert som.node(1).fixed and som.node(1).hits == 3
    # Low confidence: never fixed, however many hits.
    som.observe(wp(5.0, 0.0, conf=0.2))
    for _ in range(10):
        som.observe(wp(5.0, 0.1, conf=0.2))
    assert not som.node(2).fixed


def test_fix_rule_at_exactly_the_confidence_threshold() -> None:
    """An average confidence equal to fix_confidence fixes (>=, not >), at the fix_hits-th hit."""
    som = ConstructiveSOM(CsomParams(fix_hits=3, fix_confidence=0.6))
    som.observe(wp(2.0, 0.0, conf=0.6))
    som.observe(wp(2.0, 0.05, conf=0.6))
    assert not som.node(1).fixed
    som.observe(wp(2.0, 0.1, conf=0.6))
    assert som.node(1).confidence == 0.6 and som.node(1).hits == 3
    assert som.node(1).fixed
    zero = ConstructiveSOM(CsomParams(fix_hits=2, fix_confidence=0.0))
    zero.observe(wp(2.0, 0.0, conf=0.0))
    zero.observe(wp(2.0, 0.1, conf=0.0))
    assert zero.node(1).fixed  # 0.0 >= 0.0


@pytest.mark.parametrize(('conf', 'fixed'), [(0.9, True), (0.6, True), (0.59, False)])
def test_fix_hits_one_fixes_a_node_when_it_is_inserted(conf: float, fixed: bool) -> None:
    """With fix_hits 1 the inserting observation is the first hit: fixed at once, never moved."""
    som = ConstructiveSOM(CsomParams(fix_hits=1, fix_confidence=0.6))
    res = som.observe(wp(2.0, 0.0, conf=conf))
    assert res.action == 'inserted' and som.node(1).fixed is fixed
    som.observe(wp(2.3, 0.0, conf=conf))  # wins node 1
    assert (som.node(1).position == (2.0, 0.0, 0.0)) is fixed


def test_fixed_nodes_never_move() -> None:
    """A fixed node is neither moved as the winner nor as a neighbour."""
    som = prior([(1.0, 0.0), (2.0, 0.0)], [(1, 2)], CsomParams(fix_hits=2))
    som.observe(wp(1.0, 0.0))
    som.observe(wp(1.0, 0.0))  # node 1 now fixed (2 hits at confidence 0.9)
    assert som.node(1).fixed
    fixed_at = som.node(1).position
    for _ in range(20):
        som.observe(wp(1.2, 0.3))  # node 1 wins
        som.observe(wp(2.2, 0.3))  # node 2 wins, node 1 is its neighbour
    assert som.node(1).position == fixed_at
    assert som.node(2).position != (2.0, 0.0, 0.0)


def test_accessibility_limited_vicinity() -> None:
    """A node across a wall, closer in metres than a linked one but not linked, is not moved."""
    # A (1, 0) linked to B (2, 0); C (1, 0.8) is behind a wall at y = 0.4: no link.
    params = CsomParams(vicinity_radius=5.0)
    som = prior([(1.0, 0.0), (2.0, 0.0), (1.0, 0.8)], [(1, 2)], params)
    res = som.observe(wp(1.1, 0.3))
    assert res.node_id == 1
    b = som.node(2).position
    step = params.neighbour_factor * params.learning_rate
    assert b[0] == pytest.approx(2.0 + step * (1.1 - 2.0))
    assert b[1] == pytest.approx(step * 0.3)
    assert som.node(3).position == (1.0, 0.8, 0.0)


def test_vicinity_hops_and_radius() -> None:
    """h = neighbour_factor ** hops up to vicinity_hops; no neighbour beyond vicinity_radius."""
    chain = [(1.0, 0.0), (2.0, 0.0), (3.0, 0.0), (4.0, 0.0)]
    links = [(1, 2), (2, 3), (3, 4)]
    som = prior(chain, links, CsomParams(vicinity_hops=2, vicinity_radius=2.5))
    som.observe(wp(1.0, 0.4))
    a = CsomParams().learning_rate
    assert som.node(2).position[1] == pytest.approx(0.5 * a * 0.4)
    assert som.node(3).position[1] == pytest.approx(0.25 * a * 0.4)
    assert som.node(4).position == (4.0, 0.0, 0.0)  # 3 hops
    som = prior(chain, links, CsomParams(vicinity_hops=2, vicinity_radius=1.5))
    som.observe(wp(1.0, 0.4))
    assert som.node(3).position == (3.0, 0.0, 0.0)  # 2 m from the winner
    som = prior(chain, links, CsomParams(vicinity_hops=0))
    som.observe(wp(1.0, 0.4))
    assert som.node(2).position == (2.0, 0.0, 0.0)


@pytest.mark.parametrize(('radius', 'moved'), [(0.8, False), (1.2, True)])
def test_one_hop_vicinity_keeps_to_the_radius(radius: float, moved: bool) -> None:
    """The default one-hop vicinity (its own fast path) moves no neighbour beyond the radius."""
    params = CsomParams(vicinity_radius=radius)
    assert params.vicinity_hops == 1
    som = prior([(1.0, 0.0), (2.0, 0.0)], [(1, 2)], params)
    assert som.observe(wp(1.0, 0.3)).node_id == 1
    step = params.neighbour_factor * params.learning_rate
    assert som.node(2).position[1] == (pytest.approx(step * 0.3) if moved else 0.0)


def test_fixed_nodes_never_move_in_a_multi_hop_vicinity() -> None:
    """Two hops: the fixed neighbour stays, the variable node beyond it moves with h = 0.25."""
    params = CsomParams(vicinity_hops=2, vicinity_radius=5.0)
    som = ConstructiveSOM(params)
    som.add_prior([PriorNode(k, WP, x, 0.0, 0.0, 1, 0.9, k == 2)
                   for k, x in ((1, 1.0), (2, 2.0), (3, 3.0))],
                  [PriorEdge(1, 2, 1), PriorEdge(2, 3, 1)])
    assert [n.fixed for n in som.nodes] == [True, False, True, False]
    assert som.observe(wp(1.0, 0.4)).node_id == 1
    assert som.node(2).position == (2.0, 0.0, 0.0)
    a = params.learning_rate
    assert som.node(3).position[1] == pytest.approx(0.25 * a * 0.4)


def test_accessibility_edges_from_transitions() -> None:
    """Consecutive waypoint winners link; each transition adds one evidence."""
    som = ConstructiveSOM()
    walk(som, [(0, 0), (2, 0)])
    chain = [n.id for n in som.nodes]
    assert len(chain) >= 4
    assert [(e.a, e.b) for e in som.edges] == list(itertools.pairwise(chain))
    assert all(e.evidence >= 1 for e in som.edges)
    before = {(e.a, e.b): e.evidence for e in som.edges}
    walk(som, [(2, 0), (0, 0)])
    after = {(e.a, e.b): e.evidence for e in som.edges}
    assert any(after[k] > v for k, v in before.items())


def test_gps_jump_links_nothing() -> None:
    """A move longer than max_step between observations adds no evidence, even when close."""
    som = ConstructiveSOM(CsomParams(max_step=0.5, link_radius=1.2))
    som.observe(wp(0.0, 0.0))
    res = som.observe(wp(0.0, 0.9))  # a 0.9 m jump: new node, within link radius, no link
    assert res.action == 'inserted'
    assert som.edges == ()
    som.observe(wp(0.0, 0.5))  # still node 1's region: no transition
    assert som.edges == ()
    som.observe(wp(0.0, 0.2))  # a 0.3 m step into the entrance's region: a transition
    assert som.edges == ((0, 1, 1),)


def test_victim_links_to_the_waypoint_it_was_seen_from() -> None:
    """A victim observation adds evidence to the edge to the robot's last waypoint node."""
    som = ConstructiveSOM()
    walk(som, [(0, 0), (1.5, 0)])
    here = som.last_waypoint
    assert here is not None
    som.observe(vi(2.5, 0.5))
    som.observe(vi(2.5, 0.5))
    victim = som.nearest(VI, (2.5, 0.5, 0.0))
    assert victim is not None
    assert [e for e in som.edges if victim.id in (e.a, e.b)] == [
        (here, victim.id, 2)
    ]
    far = ConstructiveSOM(CsomParams(victim_link_radius=0.5))
    far.observe(vi(2.0, 0.0))
    assert far.edges == ()  # no waypoint observation yet: the robot's place is unknown


def test_untrusted_edges_are_kept_but_not_used() -> None:
    """Edges under min_edge_evidence are kept and saved, but routes do not use them."""
    som = ConstructiveSOM(CsomParams(min_edge_evidence=2))
    walk(som, [(0, 0), (2, 0)])
    last = som.last_waypoint
    assert last is not None
    assert som.edges and som.trusted_edges() == ()
    assert som.route(0, last) is None
    som.set_params(som.params.replace(min_edge_evidence=1))
    route = som.route(0, last)
    assert route is not None and route[0] == 0 and route[-1] == last


def test_routes_and_victim_queries() -> None:
    """Shortest routes over trusted edges, to the nearest victim, victims reachable."""
    som = ConstructiveSOM()
    walk(som, [(0, 0), (3, 0), (3, 3)])
    som.observe(vi(3.2, 3.2))
    near = som.last_waypoint
    som.observe(vi(20.0, 20.0))  # seen after a jump: far from every waypoint, no link
    victims = [n.id for n in som.nodes if n.kind is VI]
    assert len(victims) == 2
    assert som.reachable_victims() == [victims[0]]
    path = som.route_to_victim()
    assert path is not None and path[0] == 0 and path[-1] == victims[0]
    assert path[-2] == near
    assert som.route_to_victim(victims[1]) is None
    from_start = som.route_to_victim(start=(3.0, 0.1, 0.0))
    assert from_start is not None and from_start[-1] == victims[0]
    assert som.node(from_start[0]).position[0] == pytest.approx(3.0, abs=0.6)
    assert som.route(0, 0) == [0]
    assert som.route(victims[0], 0) == list(reversed(path))
    with pytest.raises(KeyError, match='not a victim'):
        som.route_to_victim(0)
    with pytest.raises(KeyError, match='no node with id 999'):
        som.route(0, 999)


def test_routes_never_pass_through_a_victim() -> None:
    """A victim seen from two waypoints is no passage between them."""
    som = prior([(5.0, 0.0), (5.0, 2.0)], [], CsomParams())
    som.observe(wp(5.0, 0.0))
    som.observe(vi(5.0, 1.0))
    som.observe(wp(5.0, 2.0))  # a jump (2 m): no waypoint link
    som.observe(vi(5.0, 1.0))
    victim = som.nearest(VI, (5.0, 1.0, 0.0))
    assert victim is not None
    assert len(som.neighbours(victim.id)) == 2
    assert som.route(1, 2) is None
    assert som.route(1, victim.id) == [1, victim.id]


def test_nearest() -> None:
    """nearest() returns the nearest node of a class, lowest id on a tie, None if none."""
    som = ConstructiveSOM()
    assert som.nearest(VI, (0, 0, 0)) is None
    som.observe(vi(1.0, 0.0))
    som.observe(vi(-1.0, 0.0))
    found = som.nearest('victim', (0.0, 0.0, 0.0))
    assert found is not None and found.id == 1
    assert som.nearest(WP, (100.0, 100.0, 0.0)).id == 0  # type: ignore[union-attr]


def test_params_validated() -> None:
    """A bad parameter raises ValueError naming it and its allowed range."""
    with pytest.raises(ValueError, match=r'learning_rate must be a number in \(0, 1\], got 0'):
        CsomParams(learning_rate=0)
    with pytest.raises(ValueError, match=r'fix_hits must be an integer in \[1, '):
        CsomParams(fix_hits=2.5)
    with pytest.raises(ValueError, match='vicinity_hops must be an integer'):
        CsomParams(vicinity_hops=True)
    with pytest.raises(ValueError, match='victim_confidence_threshold'):
        CsomParams(victim_confidence_threshold=float('nan'))
    with pytest.raises(ValueError, match='link_radius must exceed waypoint_insertion_distance'):
        CsomParams(link_radius=0.4)
    with pytest.raises(ValueError, match="victim_position_mode must be one of 'robot'"):
        CsomParams(victim_position_mode='guess')
    with pytest.raises(ValueError, match='unknown parameter'):
        CsomParams.from_dict({'learning_rat': 0.1})
    assert CsomParams.from_dict(CsomParams().to_dict()) == CsomParams()
    assert [s.name for s in CsomParams.specs()] == list(CsomParams().to_dict())


def test_observations_validated_and_map_unchanged() -> None:
    """Invalid observations never reach the map."""
    som = ConstructiveSOM()
    before = som_to_dict(som)
    for bad in [dict(position=(math.nan, 0, 0)), dict(position=(math.inf, 0, 0)),
                dict(confidence=1.5), dict(confidence=-0.1), dict(kind='rubble')]:
        args = {'kind': WP, 'position': (0.0, 0.0, 0.0), 'confidence': 0.5, **bad}
        with pytest.raises(ObservationError):
            som.observe(Observation(**args))
    with pytest.raises(ObservationError, match='expected an Observation'):
        som.observe((0.0, 0.0, 0.0))  # type: ignore[arg-type]
    assert som_to_dict(som) == before


def test_live_parameter_change_and_datum() -> None:
    """set_params keeps the map (reindexed), with_params copies; datum is validated."""
    som = ConstructiveSOM(datum=(48.1, 11.5, 520.0))
    walk(som, [(0, 0), (3, 0)])
    nodes = som.nodes
    other = som.with_params(CsomParams(waypoint_insertion_distance=2.0, link_radius=3.0))
    assert som.nodes == nodes and other.nodes == nodes
    assert other.observe(wp(1.5, 0.0)).action == 'updated'
    som.set_params(CsomParams(waypoint_insertion_distance=0.1))
    assert som.observe(wp(1.55, 0.2)).action == 'inserted'
    assert som.datum == (48.1, 11.5, 520.0)
    som.set_datum(None)
    assert som.datum is None
    with pytest.raises(ValueError, match='latitude'):
        som.set_datum((95.0, 0.0, 0.0))
    with pytest.raises(TypeError, match='CsomParams'):
        som.set_params({'learning_rate': 0.2})  # type: ignore[arg-type]


@pytest.mark.parametrize(('change', 'match'), [
    ({'obstacle_cell': 5e-324}, r'obstacle_cell must be 0 \(off\) or at least 0.002 m'),
    ({'obstacle_cell': 1e-300}, r'obstacle_cell must be 0 \(off\) or at least 0.002 m'),
    ({'obstacle_cell': 0.01, 'chord_tolerance': 1.0}, 'obstacle_cell must be 0 .* at least 0.02'),
    ({'waypoint_insertion_distance': 5e-324}, 'waypoint_insertion_distance must be at least'),
    ({'victim_insertion_distance': 1e-300}, 'victim_insertion_distance must be at least'),
], ids=['cell-5e-324', 'cell-1e-300', 'cell-chord', 'waypoint-5e-324', 'victim-1e-300'])
def test_grids_too_fine_to_compute_are_refused(change: dict[str, float], match: str) -> None:
    """Values in range that broke the map: an obstacle_cell of 5e-324 m raised OverflowError
    at the first observation, 1e-300 m hung it sweeping; the insertion distances likewise.
    Refused with the reason (a live `ros2 param set` gets it, a map file a MapFileError)."""
    with pytest.raises(ValueError, match=match):
        CsomParams(**change)
    assert CsomParams(obstacle_cell=0.0).obstacle_cell == 0.0  # off stays allowed
