"""Invariants of the CSOM over random observation streams and robot-like walks (hypothesis).

Independent random points seldom link two nodes, so they hardly ever reach the vicinity or
the fix rule; the walks (a polyline driven back and forth, victims seen near it) do.
derandomize: the same examples every run, so the suite is deterministic.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Sequence

from hypothesis import given, settings
from hypothesis import strategies as st

from csom_mapper import ConstructiveSOM, CsomParams, Node, NodeClass, Observation
from csom_mapper.core import speedups
from csom_mapper.core.spatial_index import GridIndex, brute_force_nearest
from csom_mapper.formats.mapfile import encode_map, som_from_dict, som_to_dict

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None)
#: spatial_index.py run as Python, whatever is built: the compiled index is held to it.
PYTHON_INDEX = speedups.python_module('spatial_index')
WP, VI = NodeClass.WAYPOINT, NodeClass.VICTIM

# Coordinates on a 0.25 m lattice (ties, points exactly on cell borders and at the insertion
# distance) mixed with arbitrary floats.
coord = st.one_of(
    st.integers(-16, 16).map(lambda k: k * 0.25),
    st.floats(-4.0, 4.0, allow_nan=False, allow_infinity=False),
)
zcoord = st.one_of(st.just(0.0), st.floats(-0.5, 0.5, allow_nan=False))
observation = st.builds(
    Observation,
    kind=st.sampled_from(list(NodeClass)),
    position=st.tuples(coord, coord, zcoord),
    confidence=st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 0.3, 1.0])),
)
points = st.lists(observation, min_size=1, max_size=60)
params = st.builds(
    CsomParams,
    learning_rate=st.sampled_from([0.1, 0.5, 1.0]),
    vicinity_hops=st.integers(0, 3),
    # 0.6 and 0.8 lie between the insertion distance and link_radius: linked neighbours
    # on both sides of the radius
    vicinity_radius=st.sampled_from([0.5, 0.6, 0.8, 1.5, 5.0]),
    neighbour_factor=st.sampled_from([0.0, 0.5, 1.0]),
    fix_hits=st.sampled_from([1, 2, 3, 5, 20]),
    fix_confidence=st.sampled_from([0.0, 0.6, 1.0]),
    max_step=st.sampled_from([0.5, 3.0]),
    chord_tolerance=st.sampled_from([0.0, 0.1]),  # 0: no swept-path evidence, exact moves
    min_edge_evidence=st.integers(1, 2),
)
# On walks, a vicinity that moves something: hops 0 and h = 0 are left to the point streams.
walk_params = params.map(lambda p: p.replace(vicinity_hops=max(1, p.vicinity_hops),
                                             neighbour_factor=p.neighbour_factor or 0.5))
MAX_WALK = 100  # observations


@st.composite
def walks(draw: st.DrawFn) -> list[Observation]:
    """A robot driving a polyline back and forth in steps, its position jittered, and victims
    seen (now and then, with a confidence) while it is within 1.5 m of them."""
    lattice = st.integers(-6, 6).map(lambda k: k * 0.5)
    corners = draw(st.lists(st.tuples(lattice, lattice), min_size=2, max_size=4, unique=True))
    step = draw(st.sampled_from([0.05, 0.1, 0.2, 0.35]))
    jitter = draw(st.sampled_from([0.0, 0.02, 0.1]))
    confidences = draw(st.lists(st.sampled_from([0.0, 0.3, 0.6, 1.0]), min_size=1, max_size=2))
    victims = draw(st.lists(st.tuples(lattice, lattice), max_size=2))
    rnd: random.Random = draw(st.randoms(use_true_random=False))
    route = corners + corners[-2::-1] + corners[1:]  # there, back and there again
    out: list[Observation] = []
    for (x0, y0), (x1, y1) in itertools.pairwise(route):
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / step))
        for k in range(n):
            x = x0 + (x1 - x0) * k / n + rnd.uniform(-jitter, jitter)
            y = y0 + (y1 - y0) * k / n + rnd.uniform(-jitter, jitter)
            out.append(Observation(WP, (x, y, 0.0), rnd.choice(confidences)))
            for vx, vy in victims:
                if math.hypot(vx - x, vy - y) < 1.5 and rnd.random() < 0.3:
                    out.append(Observation(VI, (vx + rnd.uniform(-0.2, 0.2),
                                                vy + rnd.uniform(-0.2, 0.2), 0.0),
                                           rnd.choice([0.2, 0.6, 0.9])))
    return out[:MAX_WALK]


streams = st.one_of(points, walks())


def brute_nearest(som: ConstructiveSOM, kind: NodeClass, p: tuple[float, float, float]) -> int:
    best, best_d2 = -1, math.inf
    for n in som.nodes:
        if n.kind is not kind:
            continue
        d2 = sum((a - b) * (a - b) for a, b in zip(n.position, p, strict=True))
        if d2 < best_d2 or (d2 == best_d2 and n.id < best):
            best, best_d2 = n.id, d2
    return best


@SETTINGS
@given(params, streams)
def test_invariants_hold_at_every_step(p: CsomParams, stream: list[Observation]) -> None:
    """Fixed nodes never move, the other class never moves, steps are bounded, ids stable;
    nodes are added only as the observation's own or as waypoints where the robot was."""
    som = ConstructiveSOM(p)
    where_robot_was: set[tuple[float, float, float]] = set()
    for obs in stream:
        before = som.nodes
        if obs.kind is NodeClass.WAYPOINT:
            where_robot_was.add(obs.position)
        res = som.observe(obs)
        after = som.nodes
        own = 1 if res.action == 'inserted' else 0
        assert len(after) - len(before) >= own
        path = [n for n in after[len(before):] if n.id != res.node_id]
        assert len(path) == len(after) - len(before) - own
        assert all(n.kind is NodeClass.WAYPOINT and n.position in where_robot_was
                   for n in path)  # put on the robot's path by the linking rules
        scale = obs.confidence if obs.kind is NodeClass.VICTIM else 1.0
        for old, new in zip(before, after, strict=False):
            assert (new.id, new.kind) == (old.id, old.kind)  # ids are stable
            moved = math.dist(old.position, new.position)
            if old.fixed:
                assert new.position == old.position and new.fixed
            if old.kind is not obs.kind:
                assert new.position == old.position
            limit = p.learning_rate * scale * math.dist(old.position, obs.position)
            assert moved <= limit * (1 + 1e-9) + 1e-12
        if res.action == 'inserted':
            assert res.node_id is not None
            mine = som.node(res.node_id)
            assert mine.position == obs.position and mine.kind is obs.kind
        assert all(e.evidence >= 1 and e.a < e.b for e in som.edges)
        assert list(som.edges) == sorted(som.edges)
    assert som.node(0).position == (0.0, 0.0, 0.0) and som.node(0).fixed


def kohonen(before: Sequence[Node], trusted: Sequence[Sequence[int]], p: CsomParams,
            obs: Observation, winner: int) -> dict[int, tuple[float, float, float]]:
    """Where the rules put the winner and its vicinity: node id -> position (a model).

    h = neighbour_factor ** hops over trusted edges through nodes of the winner's class
    (each node at its fewest hops), never a fixed node, none farther than vicinity_radius
    from the winner; a victim's step is weighted by the observation's confidence.
    """
    px, py, pz = obs.position
    a = p.learning_rate * (obs.confidence if obs.kind is VI else 1.0)
    w = before[winner]
    wx, wy, wz = w.position

    def toward(n: Node, step: float) -> tuple[float, float, float]:
        x, y, z = n.position
        return (x + step * (px - x), y + step * (py - y), z + step * (pz - z))

    out = {} if w.fixed else {winner: toward(w, a)}
    hops_of = {winner: 0}
    frontier = [winner]
    for hops in range(1, p.vicinity_hops + 1):
        nxt = []
        for u in frontier:
            for v in trusted[u]:
                if v in hops_of:
                    continue
                hops_of[v] = hops
                n = before[v]
                if n.kind is not w.kind:
                    continue
                nxt.append(v)
                x, y, z = n.position
                near = (x - wx) ** 2 + (y - wy) ** 2 + (z - wz) ** 2 <= p.vicinity_radius ** 2
                if not n.fixed and near:
                    out[v] = toward(n, p.neighbour_factor ** hops * a)
        frontier = nxt
    return out


@SETTINGS
@given(walk_params, walks())
def test_walks_follow_the_kohonen_and_fix_rules(p: CsomParams,
                                                stream: list[Observation]) -> None:
    """At every step of a walk each node is where the model of the rules puts it (or, with
    swept-path evidence, where it was: a refused move), hits grow on the winner only, and a
    node is fixed exactly when it was or it now has fix_hits and fix_confidence."""
    som = ConstructiveSOM(p)
    for obs in stream:
        before = som.nodes
        trusted = [som.neighbours(n.id) for n in before]
        res = som.observe(obs)
        won = res.node_id if res.action == 'updated' else None
        expected = {} if won is None else kohonen(before, trusted, p, obs, won)
        refusable = som.stats['swept_cells'] > 0
        after = som.nodes
        for old, new in zip(before, after, strict=False):
            want = expected.get(old.id, old.position)
            if refusable and new.position == old.position:
                want = old.position
            assert new.position == want, (old, new, expected)
            assert new.hits == old.hits + (old.id == won)
        for n in after:
            was = n.id < len(before) and before[n.id].fixed
            assert n.fixed == (was or (n.hits >= p.fix_hits
                                       and n.confidence >= p.fix_confidence)), n
            if n.id >= len(before):
                assert n.hits == 1


@SETTINGS
@given(params, points, st.lists(st.tuples(coord, coord, zcoord), min_size=1, max_size=10))
def test_index_agrees_with_brute_force(p: CsomParams, stream: list[Observation],
                                       queries: list[tuple[float, float, float]]) -> None:
    """The winner search and nearest() return exactly what a brute-force search returns."""
    som = ConstructiveSOM(p)
    for obs in stream:
        if obs.kind is NodeClass.VICTIM and obs.confidence < p.victim_confidence_threshold:
            som.observe(obs)
            continue
        expected = brute_nearest(som, obs.kind, obs.position)
        limit = (p.waypoint_insertion_distance if obs.kind is NodeClass.WAYPOINT
                 else p.victim_insertion_distance)
        within = expected >= 0 and sum(
            (a - b) ** 2 for a, b in zip(som.node(expected).position, obs.position, strict=True)
        ) < limit * limit
        res = som.observe(obs)
        if within:
            assert res.action == 'updated' and res.node_id == expected
        else:
            assert res.action == 'inserted'
    for q in queries:
        for kind in NodeClass:
            found = som.nearest(kind, q)
            assert (found.id if found else -1) == brute_nearest(som, kind, q)


@SETTINGS
@given(
    st.sampled_from([0.25, 0.5, 1.0, 0.3]),
    st.lists(st.tuples(coord, coord, zcoord), min_size=0, max_size=40),
    st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), zcoord), min_size=1,
             max_size=10),
)
def test_grid_index_exact(cell: float, points: list[tuple[float, float, float]],
                          queries: list[tuple[float, float, float]]) -> None:
    """GridIndex.within / nearest equal brute force (far queries, duplicates, borders), in
    both forms (compiled where built, and run as Python)."""
    xs = [p[0] for p in points]
    ys = [p[1] for p in points]
    zs = [p[2] for p in points]
    index = GridIndex(cell, xs, ys, zs)
    python = PYTHON_INDEX.GridIndex(cell, xs, ys, zs)
    for i in range(len(points)):
        index.insert(i)
        python.insert(i)
    ids = list(range(len(points)))
    for q in queries + points[:5]:
        best = brute_force_nearest(ids, xs, ys, zs, q)
        assert index.nearest(*q) == best
        if best >= 0:
            dx, dy, dz = xs[best] - q[0], ys[best] - q[1], zs[best] - q[2]
            inside = dx * dx + dy * dy + dz * dz < cell * cell
        else:
            inside = False
        assert index.within(*q) == python.within(*q) == (best if inside else -1)
        assert python.nearest(*q) == best


@SETTINGS
@given(
    st.sampled_from([0.25, 0.5, 1.0, 0.3]),
    st.lists(st.tuples(coord, coord, zcoord), min_size=1, max_size=30),
    st.lists(st.tuples(st.integers(0, 29), coord, coord), min_size=1, max_size=60),
)
def test_grid_index_moves_file_nodes_as_python_does(
        cell: float, points: list[tuple[float, float, float]],
        moves: list[tuple[int, float, float]]) -> None:
    """GridIndex.move (compiled where built) files every node in the cell, and in the order
    within it, that the Python form does; within agrees after the moves."""
    indexes = []
    for form in (GridIndex, PYTHON_INDEX.GridIndex):
        xs, ys, zs = [p[0] for p in points], [p[1] for p in points], [p[2] for p in points]
        index = form(cell, xs, ys, zs)
        for i in range(len(points)):
            index.insert(i)
        for node, x, y in moves:
            node %= len(points)
            xs[node], ys[node] = x, y
            index.move(node)
        indexes.append(index)
    fast, slow = indexes
    assert fast._cells == slow._cells and fast._cell_of == slow._cell_of
    for _node, x, y in moves[:5]:
        assert fast.within(x, y, 0.0) == slow.within(x, y, 0.0)


@SETTINGS
@given(params, streams)
def test_deterministic_bit_for_bit(p: CsomParams, stream: list[Observation]) -> None:
    """The same observations give the same map, byte for byte, also across a save/load."""
    a, b = ConstructiveSOM(p), ConstructiveSOM(p)
    half = len(stream) // 2
    for obs in stream[:half]:
        a.observe(obs)
        b.observe(obs)
    b = som_from_dict(som_to_dict(b))  # continue from a reloaded copy
    for obs in stream[half:]:
        a.observe(obs)
        b.observe(obs)
    assert encode_map(som_to_dict(a)) == encode_map(som_to_dict(b))
