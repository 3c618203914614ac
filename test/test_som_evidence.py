"""The linking rules that do not depend on the noise level (csom_mapper/core/som.py):
continuity, obstacle evidence from range hits, the swept path, and line of sight to victims."""

from __future__ import annotations

import itertools
import math

import pytest

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation
from csom_mapper.core.errors import ObservationError
from csom_mapper.core.state import Node
from csom_mapper.formats.mapfile import som_from_dict, som_to_dict

WP = NodeClass.WAYPOINT
VI = NodeClass.VICTIM
Point = tuple[float, float]


def wp(x: float, y: float, *, continuous: bool = True) -> Observation:
    return Observation(WP, (x, y, 0.0), 0.9, 0.0, continuous)


def walk(som: ConstructiveSOM, points: list[Point], step: float = 0.03,
         wall: list[Point] | None = None) -> None:
    """Observe free space every `step` m along a polyline (a robot at 10 Hz, 0.3 m/s), seeing
    the obstacle points of `wall` within 0.4 m (its IR) before each observation."""
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        n = max(1, round(math.hypot(x1 - x0, y1 - y0) / step))
        for k in range(n):
            x, y = x0 + k / n * (x1 - x0), y0 + k / n * (y1 - y0)
            if wall:
                som.see_obstacles([q for q in wall if math.dist(q, (x, y)) < 0.4])
            som.observe(wp(x, y))
    som.observe(wp(*points[-1]))


def wall_points(a: Point, b: Point, spacing: float = 0.02) -> list[Point]:
    n = round(math.dist(a, b) / spacing)
    return [(a[0] + k / n * (b[0] - a[0]), a[1] + k / n * (b[1] - a[1])) for k in range(n + 1)]


def crossing(som: ConstructiveSOM, a: Point, b: Point) -> list[tuple[int, int]]:
    """Edges whose segment crosses segment ab (a wall)."""
    def side(p: Point, q: Point, r: Point) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    out = []
    for e in som.edges:
        p, q = som.node(e.a).position[:2], som.node(e.b).position[:2]
        if side(a, b, p) * side(a, b, q) < 0 and side(p, q, a) * side(p, q, b) < 0:
            out.append((e.a, e.b))
    return out


def connected(som: ConstructiveSOM) -> bool:
    seen, todo = {0}, [0]
    while todo:
        for v in som.neighbours(todo.pop()):
            if v not in seen:
                seen.add(v)
                todo.append(v)
    return len(seen) == len(som)


@pytest.mark.parametrize('tracked', [False, True])
def test_max_step_holds_untracked_poses_only(tracked: bool) -> None:
    """A 0.7 m step (longer than max_step 0.5): a jump for a raw fix, which links nothing; a
    step of a tracked estimate, which reports its jumps itself, links as the robot went."""
    som = ConstructiveSOM()
    for x in (0.0, 0.3, 0.6, 1.3, 1.6):
        som.observe(Observation(WP, (x, 0.0, 0.0), 0.9, 0.0, True, tracked))
    far = som.nearest('waypoint', (1.3, 0.0, 0.0))
    near = som.nearest('waypoint', (0.6, 0.0, 0.0))
    assert far is not None and near is not None and far.id != near.id
    assert (som.route(near.id, far.id) is not None) == tracked
    with pytest.raises(ObservationError, match='tracked'):
        Observation(WP, (0.0, 0.0, 0.0), 1.0, 0.0, True, 1)  # type: ignore[arg-type]


def test_a_jump_of_the_estimate_links_nothing() -> None:
    """An observation that is not continuous (a re-initialised pose filter) adds no edge,
    however short the step; the next continuous one links again."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    edges = len(som.edges)
    som.observe(wp(1.6, 0.0, continuous=False))  # a new node, not linked
    assert len(som.edges) == edges
    walk(som, [(1.62, 0.0), (3.2, 0.0)])
    assert len(som) > 3
    assert len(som.edges) == edges + len(som) - 3  # a chain from node 2 on, none to it
    assert 2 not in som.neighbours(1, trusted=False)
    with pytest.raises(ObservationError, match='continuous'):
        Observation(WP, (0.0, 0.0, 0.0), 1.0, 0.0, 'yes')  # type: ignore[arg-type]


def test_a_u_turn_round_a_thin_wall_never_links_through_it() -> None:
    """Along one side of a 1 m wall, round its end, back along the other side 0.3 m away:
    the nodes on either side are within link and insertion distance, yet no edge crosses
    the wall the IR saw, no node is dragged through it, and the graph stays one piece."""
    wall = wall_points((0.0, 0.15), (1.0, 0.15))
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.2, 0.0), (1.2, 0.3), (0.0, 0.3)], wall=wall)
    assert crossing(som, (0.0, 0.15), (1.0, 0.15)) == []
    assert not [n for n in som.nodes if n.position[0] <= 1.0 and abs(n.position[1] - 0.15) < 0.05]
    assert connected(som)
    # the rules of the raw pipeline (no obstacle evidence, no swept path) link through it
    raw = ConstructiveSOM(CsomParams(chord_tolerance=0.0, obstacle_cell=0.0))
    walk(raw, [(0.0, 0.0), (1.2, 0.0), (1.2, 0.3), (0.0, 0.3)], wall=wall)
    assert crossing(raw, (0.0, 0.15), (1.0, 0.15))


def test_without_sensor_evidence_the_swept_path_keeps_edges_off_the_wall() -> None:
    """The same U-turn with the IR blind: the swept path alone keeps the edges on it."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.2, 0.0), (1.2, 0.3), (0.0, 0.3)])
    assert crossing(som, (0.0, 0.15), (1.0, 0.15)) == []
    assert connected(som)


def _off_path(som: ConstructiveSOM, path: list[Point]) -> float:
    """How far (m) the farthest point of any edge lies from the walked polyline."""
    def to_path(x: float, y: float) -> float:
        best = math.inf
        for (ax, ay), (bx, by) in itertools.pairwise(path):
            ex, ey = bx - ax, by - ay
            t = max(0.0, min(1.0, ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)))
            best = min(best, math.hypot(x - ax - t * ex, y - ay - t * ey))
        return best
    worst = 0.0
    for e in som.edges:
        (ax, ay, _), (bx, by, _) = som.node(e.a).position, som.node(e.b).position
        for t in (i / 50 for i in range(51)):
            worst = max(worst, to_path(ax + t * (bx - ax), ay + t * (by - ay)))
    return worst


@pytest.mark.parametrize(('path', 'raw_cuts'), [
    ([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (2.0, 1.0)], True),  # two right angles
    ([(0.0, 0.0), (1.2, 0.0), (1.2, 0.3), (0.0, 0.3)], True),  # a hairpin
    ([(0.0, 0.0), (0.6, 0.6), (1.2, 0.0), (1.8, 0.6)], False),  # zigzag
])
def test_edges_follow_the_path_the_robot_swept(path: list[Point], raw_cuts: bool) -> None:
    """Every edge lies within chord_tolerance (plus half a cell's diagonal, the grid's
    resolution) of where the robot went, and the graph is one piece; the raw rules cut
    the right-angled turns and the hairpin by more."""
    som = ConstructiveSOM()
    walk(som, path)
    p = som.params
    bound = p.chord_tolerance + p.obstacle_cell * math.sqrt(2) / 2
    assert _off_path(som, path) <= bound
    assert connected(som)
    raw = ConstructiveSOM(CsomParams(chord_tolerance=0.0, obstacle_cell=0.0))
    walk(raw, path)
    assert (_off_path(raw, path) > bound) is raw_cuts


def test_a_victim_behind_a_wall_is_linked_from_where_the_robot_stood() -> None:
    """The victim is seen through a gap from the robot's position; the waypoint that won last
    is behind the wall relative to the victim: the link goes from where the robot stood."""
    wall = wall_points((0.6, -1.0), (0.6, 0.3))
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.5), (0.9, 0.5)], wall=[])
    som.see_obstacles(wall)
    last = som.last_waypoint
    assert last is not None
    som.observe(Observation(VI, (1.8, -0.3, 0.0), 0.9))
    victim = next(n.id for n in som.nodes if n.kind is VI)
    assert crossing(som, (0.6, -1.0), (0.6, 0.3)) == []
    assert som.neighbours(victim, trusted=False)
    robot = som.node(som.neighbours(victim, trusted=False)[0]).position
    assert math.dist(robot[:2], (0.9, 0.5)) < 0.15


def test_a_victim_seen_from_a_waypoint_follows_its_later_detections() -> None:
    """A projected victim linked by its line of sight moves to where it is seen from then on:
    its edge is a line of sight, never swept, so the swept band's rule held it in its first
    cell, 0.4 m from where every later detection put the person."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    som.observe(Observation(VI, (2.4, 0.6, 0.0), 0.9))
    victim = next(n.id for n in som.nodes if n.kind is VI)
    assert som.neighbours(victim)
    for _ in range(15):
        som.observe(Observation(VI, (2.0, 0.6, 0.0), 0.9))
    x, y, _ = som.node(victim).position
    assert math.dist((x, y), (2.0, 0.6)) < 0.1
    assert som.neighbours(victim)


def test_a_victim_is_not_moved_where_a_wall_hides_it_from_its_waypoints() -> None:
    """The same victim, a wall the IR saw below its line of sight, and detections that pull it
    behind that wall as its waypoint sees it: it moves only while the line stays clear, so it
    ends with its line of sight over the wall's end, and linked."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    som.observe(Observation(VI, (2.0, 0.6, 0.0), 0.9))
    victim = next(n.id for n in som.nodes if n.kind is VI)
    (waypoint,) = som.neighbours(victim)
    som.see_obstacles(wall_points((1.9, -0.6), (1.9, 0.35)))
    assert som.neighbours(victim) == [waypoint]
    for _ in range(30):
        som.observe(Observation(VI, (2.3, -0.2, 0.0), 0.9))
    p = som.node(victim).position[:2]
    w = som.node(waypoint).position[:2]
    assert p[1] < 0.5  # it did move towards the detections
    assert som.evidence.sight_clear(w[0], w[1], p[0], p[1], som.params.victim_body_radius,
                                    False)
    assert som.neighbours(victim) == [waypoint]


def test_a_node_of_an_earlier_pass_links_from_where_the_later_pass_entered_its_region() -> None:
    """Issue 9's one split: a node A of the first pass wins on a second pass that touches the
    first one, then runs off diagonally; the second pass's closest approach to A lies across
    cells neither pass swept, so pulling the string from there finds no way. It starts again
    from where the second pass entered A's region (A won there: the way was swept), and the
    new node is linked to A."""
    def arm(t: float) -> tuple[float, float, float]:
        return (0.1 + 0.8 * t, 0.6 + 0.6 * t, 0.0)

    swept = ConstructiveSOM()  # both passes' swept cells, made by walking them
    walk(swept, [(0.0, 0.0), (0.0, 1.6)])
    swept.observe(wp(arm(0.0)[0], arm(0.0)[1], continuous=False))
    walk(swept, [arm(0.0)[:2], arm(0.53)[:2]])
    trail = tuple(arm(0.03 * k) for k in range(17))  # the second pass while A won
    state = swept.state()._replace(
        nodes=[Node(0, WP, (0.0, 0.0, 0.0), 0, 1.0, True),
               Node(1, WP, (0.0, 1.0, 0.0), 5, 0.9, False)],  # A, on the first pass
        edges=[(0, 1, 1)], last_waypoint=1, last_position=trail[-1], trail=trail,
        obstacles=())
    som = ConstructiveSOM.from_state(state)
    closest = min(trail, key=lambda q: math.dist(q[:2], (0.0, 1.0)))
    after = trail[trail.index(closest) + 1]
    # the case: no way from there
    assert som._store.grid.blocked(0.0, 1.0, after[0], after[1], swept=True)
    assert not som._store.grid.blocked(0.0, 1.0, trail[0][0], trail[0][1], swept=True)
    result = som.observe(wp(*arm(0.53)[:2]))
    assert result.action == 'inserted'
    assert connected(som)
    for e in som.edges:  # and every edge runs through swept cells only
        (ax, ay, _), (bx, by, _) = som.node(e.a).position, som.node(e.b).position
        assert not som._store.grid.blocked(ax, ay, bx, by, swept=True), e


def test_a_node_is_not_dragged_onto_the_rim_of_the_swept_band() -> None:
    """The swept band reaches half a cell past chord_tolerance; a Kohonen step that would put
    one of a node's edges on the band's rim (a swept cell beside an unswept one) is not taken,
    while the same step along the band's middle is."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (2.0, 0.0)])
    rim = max(y for y in (0.08 + 0.005 * k for k in range(20))
              if not som._store.grid.blocked(0.5, y, 1.5, y, swept=True))
    assert som._store.grid.blocked(0.5, rim, 1.5, rim, swept=True, inner=True)
    assert not som._store.grid.blocked(0.5, 0.0, 1.5, 0.0, swept=True, inner=True)
    v = next(n.id for n in som.nodes if 0.8 < n.position[0] < 1.2)
    assert som.neighbours(v)
    x, y = som.node(v).position[:2]
    store = som._store  # the move rule of Learner._move_toward
    xs, ys, edges = store.xs, store.ys, store.adjacency[v]
    assert not som._store.grid.moves_inside(x, y, x, rim, xs, ys, edges)
    assert som._store.grid.moves_inside(x, y, x + 0.06, 0.0, xs, ys, edges)


def test_a_wall_seen_after_a_sight_line_refutes_its_edge() -> None:
    """A victim seen past a corner the IR has not seen yet is linked by its line of sight;
    when the IR then sees the wall between the two nodes, that edge goes (and is counted),
    the waypoint edges along the swept path stay, and a sighting from a clear place links
    the victim again."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
    victim = next(n.id for n in som.nodes if n.kind is VI)
    seen_from = som.neighbours(victim)
    assert seen_from
    waypoint_edges = [e for e in som.edges if victim not in (e.a, e.b)]
    som.see_obstacles(wall_points((1.6, 0.2), (1.6, 1.2)))  # between them, off the path
    assert som.neighbours(victim, trusted=False) == []
    assert som.stats['refuted_edges'] == len(seen_from)
    assert [e for e in som.edges if victim not in (e.a, e.b)] == waypoint_edges
    assert crossing(som, (1.6, 0.2), (1.6, 1.2)) == []
    walk(som, [(1.0, 0.0), (2.4, 0.0)])
    som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
    assert som.neighbours(victim)
    assert crossing(som, (1.6, 0.2), (1.6, 1.2)) == []


def test_a_hit_on_the_swept_path_or_beside_a_sight_line_refutes_nothing() -> None:
    """Hits in cells the robot swept (the pose's noise) and hits off the line of sight leave
    the victim's edge as it was."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
    before = som.edges
    som.see_obstacles([(0.5, 0.02), (0.8, -0.03)])  # on the swept path
    som.see_obstacles(wall_points((1.6, -0.8), (1.6, -0.2)))  # below the line of sight
    assert som.edges == before
    assert som.stats['refuted_edges'] == 0


def test_a_grazing_sight_line_links_only_until_a_clean_one_replaces_it() -> None:
    """A line of sight that passes within a cell of a wall face the IR saw may cross the
    wall's unseen far half: it links a victim that has no other line (weak evidence of a
    way beats none), and the victim's first clean line of sight drops it."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    # a wall face 0.05 m above the sight line from (1, 0) to the victim, off the path
    ux, uy = 1.5 / math.hypot(1.5, 1.0), 1.0 / math.hypot(1.5, 1.0)
    face = [(1.0 + t * ux - 0.05 * uy, t * uy + 0.05 * ux) for t in (0.7, 0.72, 0.74, 0.76)]
    som.see_obstacles(face)
    som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
    victim = next(n.id for n in som.nodes if n.kind is VI)
    grazing = som.neighbours(victim, trusted=False)
    assert len(grazing) == 1 and som.stats['refuted_edges'] == 0
    walk(som, [(1.0, 0.0), (2.5, 0.0)])
    som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
    now = som.neighbours(victim, trusted=False)
    assert grazing[0] not in now and len(now) == 1
    assert math.dist(som.node(now[0]).position[:2], (2.5, 0.0)) < 0.2
    assert som.stats['refuted_edges'] == 1


@pytest.mark.parametrize('second_views', [0, 1, 3])
def test_a_wall_seen_beside_a_sight_line_later_drops_it_when_a_clean_one_exists(
        second_views: int) -> None:
    """Hits seen beside a victim's line of sight after it was linked make it grazing: the
    edge goes when the victim has a trusted clean line from elsewhere, seen more often, and
    stays when it is the victim's only way in."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
    victim = next(n.id for n in som.nodes if n.kind is VI)
    first = som.neighbours(victim, trusted=False)
    assert len(first) == 1
    if second_views:
        walk(som, [(1.0, 0.0), (2.5, 0.0)])
        for _ in range(second_views):
            som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
        assert len(som.neighbours(victim, trusted=False)) == 2
    a = som.node(first[0]).position
    dx, dy = 2.5 - a[0], 1.0 - a[1]
    d = math.hypot(dx, dy)
    ux, uy = dx / d, dy / d
    som.see_obstacles([(a[0] + t * ux - 0.065 * uy, a[1] + t * uy + 0.065 * ux)
                       for t in (0.7, 0.72, 0.74, 0.76)])
    # the premise: the face lies beside the line (in a cell next to one it crosses), not on it
    assert som._linker.sight_clear(a[0], a[1], 2.5, 1.0)
    assert not som._linker.sight_clear(a[0], a[1], 2.5, 1.0, margin=True)
    now = som.neighbours(victim, trusted=False)
    dropped = second_views == 3  # a clean line of one sighting is not trusted
    assert (first[0] in now) is not dropped
    assert som.stats['refuted_edges'] == int(dropped)


def test_refuted_edges_are_counted_across_a_save() -> None:
    """The count of refuted edges is kept in the map file; a file without it reads as 0."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    som.observe(Observation(VI, (2.5, 1.0, 0.0), 0.9))
    som.see_obstacles(wall_points((1.6, 0.2), (1.6, 1.2)))
    d = som_to_dict(som)
    assert som_from_dict(d).stats['refuted_edges'] == som.stats['refuted_edges'] > 0
    del d['state']['refuted_edges']
    assert som_from_dict(d).stats['refuted_edges'] == 0


def test_obstacle_evidence_and_the_swept_path_survive_a_save() -> None:
    """The map file keeps the hits, the swept cells and the trail: a reloaded map continues
    exactly as the original (schema 2 on)."""
    wall = wall_points((0.0, 0.15), (1.0, 0.15))
    a = ConstructiveSOM()
    walk(a, [(0.0, 0.0), (1.2, 0.0), (1.2, 0.3)], wall=wall)
    d = som_to_dict(a)
    assert d['schema_version'] >= 2 and d['obstacles'] and d['swept'] and d['trail']
    b = som_from_dict(d)
    assert som_to_dict(b) == d
    for som in (a, b):
        walk(som, [(1.2, 0.3), (0.0, 0.3)], wall=wall)
    assert som_to_dict(a) == som_to_dict(b)


def test_a_version_1_map_file_still_loads() -> None:
    """A map written before obstacle evidence (schema 1, no obstacles/trail/swept) loads."""
    som = ConstructiveSOM()
    walk(som, [(0.0, 0.0), (1.0, 0.0)])
    d = som_to_dict(som)
    for key in ('obstacles', 'trail', 'swept', 'victims'):
        del d[key]
    d['schema_version'] = 1
    for key in ('chord_tolerance', 'obstacle_cell'):
        del d['params'][key]
    old = som_from_dict(d)
    assert [n.position for n in old.nodes] == [n.position for n in som.nodes]


def test_obstacle_points_must_be_finite() -> None:
    """A NaN hit is refused with a clear error and leaves the map as it was."""
    som = ConstructiveSOM()
    with pytest.raises(ObservationError, match='finite'):
        som.see_obstacles([(0.5, 0.5), (math.nan, 0.0)])
    assert som.stats['obstacle_cells'] == 0


def test_a_new_grid_is_swept_again_from_the_next_step() -> None:
    """Changing obstacle_cell or chord_tolerance live drops the old cells; the robot's next
    observation, even in the same cell as the last, marks the new grid."""
    som = ConstructiveSOM()
    som.observe(wp(0.3, 0.0))
    som.set_params(som.params.replace(chord_tolerance=0.2))
    assert som.stats['swept_cells'] == 0
    som.observe(wp(0.3, 0.0))
    assert som.stats['swept_cells'] > 0
