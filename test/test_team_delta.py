"""The radio's deltas (csom_mapper.core.team_delta): diff then apply gives the new map to the
bit, chunks fit the SubT radio's 1,500 bytes with the victims first, and decoding is strict."""

from __future__ import annotations

import struct

import pytest
from team_runs import big_map, paper_snapshots

from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.core.state import MapState, Node
from csom_mapper.core.team_delta import (
    CHUNK_LIMIT,
    DeltaError,
    MapDelta,
    Mirror,
    SetNode,
    SetVictim,
    apply_delta,
    decode,
    decode_delta,
    diff_states,
    encode,
)
from csom_mapper.core.victims import VictimRecord, VictimState
from csom_mapper.formats.mapfile import encode_map, map_to_dict

WP, VI = NodeClass.WAYPOINT, NodeClass.VICTIM


def _bytes(state: MapState) -> bytes:
    """The map file's bytes: equal bytes are equal maps, floats to the bit."""
    return encode_map(map_to_dict(state))


def _chunked(old: MapState | None, new: MapState, mirror: Mirror) -> list[bytes]:
    """Encode diff(old, new), check every chunk's size, apply it chunk by chunk."""
    chunks = encode(diff_states(old, new))
    assert all(len(c) <= CHUNK_LIMIT for c in chunks)
    for c in chunks:
        mirror.apply(decode(c).items)
    return chunks


def test_real_run_round_trip_is_bit_exact() -> None:
    """Every snapshot of a real run (1 s apart): apply(old, diff(old, new)) is new to the bit,
    and so is the mirror rebuilt from the decoded chunks alone."""
    snaps = paper_snapshots()
    assert len(snaps) >= 40 and len(snaps[-1].nodes) > 10 and snaps[-1].victims
    mirror = Mirror()
    old: MapState | None = None
    for new in snaps:
        delta = diff_states(old, new)
        assert _bytes(apply_delta(old, delta)) == _bytes(new)
        chunks = _chunked(old, new, mirror)
        if chunks:
            assert decode_delta(chunks) == delta
        assert _bytes(mirror.state()) == _bytes(new) and mirror.state() == new
        old = new
    # a delta across many snapshots too, and a map's delta to itself is empty
    assert apply_delta(snaps[3], diff_states(snaps[3], snaps[-1])) == snaps[-1]
    assert diff_states(snaps[-1], snaps[-1]) == MapDelta(False, ())
    assert encode(diff_states(snaps[-1], snaps[-1])) == []


def test_large_map_fits_the_radio_with_victims_first() -> None:
    """A map of 4,000 nodes and 300 victims with full histories: every chunk at most 1,500
    bytes; the chunks with the victims come first, and once they are applied the base holds
    every victim, position and record, before any waypoint arrived."""
    state = big_map()
    chunks = encode(diff_states(None, state))
    assert len(chunks) > 100 and max(map(len, chunks)) <= CHUNK_LIMIT
    kinds = []
    for c in chunks:
        items = decode(c).items
        kinds.append({'victim' if isinstance(i, SetVictim) or (isinstance(i, SetNode)
                      and i.node.kind is VI) else 'other' for i in items})
    last_victim = max(k for k, s in enumerate(kinds) if 'victim' in s)
    first_other = min(k for k, s in enumerate(kinds) if 'other' in s)
    assert first_other >= last_victim  # the chunk between holds the end of one, start of other
    mirror = Mirror()
    for c in chunks[:last_victim + 1]:
        mirror.apply(decode(c).items)
    shown = mirror.victims_shown()
    assert [n.id for n, _ in shown] == [r.id for r in state.victims]
    assert all(r == state.victims[k] for k, (_, r) in enumerate(shown))
    with pytest.raises(DeltaError):
        mirror.state()  # the delta is under way: no whole map yet
    for c in chunks[last_victim + 1:]:
        mirror.apply(decode(c).items)
    assert _bytes(mirror.state()) == _bytes(state)


def test_removals_and_signs_of_zero_round_trip() -> None:
    """A smaller map after a larger one (nodes, edges, victims, cells, trail, camera frame
    gone) and a coordinate that only changes the sign of zero: exact both ways."""
    big = big_map(400, 30)
    small = big._replace(
        nodes=big.nodes[:200], edges=[e for e in big.edges if e[1] < 200][::2],
        victims=(), obstacles=big.obstacles[::3], swept=big.swept[5:-40], trail=big.trail[:9],
        victim_frame=None, last_waypoint=None, last_position=None, datum=None,
        counters={'observations': 1}, params=CsomParams().replace(learning_rate=0.2))
    for old, new in ((big, small), (small, big)):
        assert _bytes(apply_delta(old, diff_states(old, new))) == _bytes(new)
        mirror = Mirror.of(old)
        assert mirror.state() == old  # then the swept cells change by insertion
        _chunked(old, new, mirror)
        assert _bytes(mirror.state()) == _bytes(new)
    flipped = small._replace(nodes=[small.nodes[0]._replace(position=(-0.0, 0.0, 0.0)),
                                    *small.nodes[1:]])
    delta = diff_states(small, flipped)
    assert len(delta.items) == 1
    assert struct.pack('<d', apply_delta(small, delta).nodes[0].position[0]) == \
        struct.pack('<d', -0.0)


def _node_chunk(**fields: object) -> bytes:
    node = Node(1, WP, (1.0, 2.0, 0.0), 3, 0.5, False)._replace(**fields)
    return encode(MapDelta(False, (SetNode(node),)))[0]


def test_decode_is_strict() -> None:
    """A wrong version, a truncated chunk, unknown flags or items, NaN, a coordinate beyond
    10,000 km, a confidence above 1, a bad parameter set: DeltaError, never another error."""
    good = _node_chunk()
    assert decode(good).items[0].node.position == (1.0, 2.0, 0.0)  # type: ignore[union-attr]
    nan = good[:8] + struct.pack('<d', float('nan')) + good[16:]
    cases = {
        'version': bytes([9]) + good[1:], 'truncated': good[:-3], 'flags': good[:1] + b'\x80'
        + good[2:], 'unknown item': good[:2] + b'\xee', 'not a finite': nan,
        'coordinate': _node_chunk(position=(2e7, 0.0, 0.0)),
        'confidence': _node_chunk(confidence=1.5), 'empty': b''}
    for what, data in cases.items():
        with pytest.raises(DeltaError):
            decode(data)
            pytest.fail(f'{what}: decoded')
    params = next(c for c in encode(diff_states(None, big_map(40, 8)))
                  if b'"learning_rate":0.1' in c)
    at = params.find(b'"learning_rate":0.1')
    assert at > 0
    bad = params[:at] + b'"learning_rate":9.9' + params[at + 19:]
    with pytest.raises(DeltaError, match='parameters'):
        decode(bad)


def test_an_item_too_large_for_a_chunk_is_an_error() -> None:
    """A victim record with more ids than a chunk holds is refused when encoding."""
    record = VictimRecord(1, VictimState.ACTIVE, 1.0, None, None, 0.0, None,
                          tuple(range(2, 400)))
    with pytest.raises(DeltaError, match='does not fit'):
        encode(MapDelta(False, (SetVictim(record),)))
    with pytest.raises(DeltaError, match='needs the map'):
        apply_delta(None, MapDelta(False, ()))


def test_a_sliding_trail_and_counters_send_only_what_changed() -> None:
    """The trail is a window (the oldest point dropped as one is added): the delta drops
    its head and sends the new points only; counters send their changed values only."""
    old = big_map(40, 8)._replace(trail=tuple((0.1 * k, 0.0, 0.0) for k in range(200)))
    new = old._replace(trail=(*old.trail[3:], (9.0, 1.0, 0.0), (9.1, 1.0, 0.0), (9.2, 1.0, 0.0)),
                       counters={**old.counters, 'observations': 9003})
    delta = diff_states(old, new)
    assert [type(i).__name__ for i in delta.items] == ['SetCounterValues', 'DropTrailHead',
                                                       'AddTrail']
    assert len(delta.items[2].points) == 3  # type: ignore[union-attr]
    assert _bytes(apply_delta(old, delta)) == _bytes(new)
    assert sum(map(len, encode(delta))) < 120
