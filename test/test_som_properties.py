"""Invariants of the CSOM over random observation streams (hypothesis)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation
from csom_mapper.core.spatial_index import GridIndex, brute_force_nearest
from csom_mapper.formats.mapfile import encode_map, som_from_dict, som_to_dict

SETTINGS = settings(max_examples=60, deadline=None)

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
streams = st.lists(observation, min_size=1, max_size=60)
params = st.builds(
    CsomParams,
    learning_rate=st.sampled_from([0.1, 0.5, 1.0]),
    vicinity_hops=st.integers(0, 3),
    vicinity_radius=st.sampled_from([0.5, 1.5, 5.0]),
    neighbour_factor=st.sampled_from([0.0, 0.5, 1.0]),
    fix_hits=st.integers(1, 4),
    fix_confidence=st.sampled_from([0.0, 0.6]),
    max_step=st.sampled_from([0.5, 3.0]),
    min_edge_evidence=st.integers(1, 2),
)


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


@SETTINGS
@given(params, streams, st.lists(st.tuples(coord, coord, zcoord), min_size=1, max_size=10))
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
    """GridIndex.within / nearest equal brute force (far queries, duplicates, borders)."""
    xs = [p[0] for p in points]
    ys = [p[1] for p in points]
    zs = [p[2] for p in points]
    index = GridIndex(cell, xs, ys, zs)
    for i in range(len(points)):
        index.insert(i)
    ids = list(range(len(points)))
    for q in queries + points[:5]:
        best = brute_force_nearest(ids, xs, ys, zs, q)
        assert index.nearest(*q) == best
        if best >= 0:
            dx, dy, dz = xs[best] - q[0], ys[best] - q[1], zs[best] - q[2]
            inside = dx * dx + dy * dy + dz * dz < cell * cell
        else:
            inside = False
        assert index.within(*q) == (best if inside else -1)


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
