"""Fuzz: random and damaged CDR bytes through the path `csom replay` takes.

`BagReader.deserialize` either gives a message or raises BagError; what it gives goes into
`MappingSession.handle`, which never raises; `replay` on a bag of damaged messages or with
a damaged storage file reports them (or raises BagError when the file cannot be opened).
The messages are those of a plausible run written with BagWriter, and the real Humble
messages of the shared bags (read in place).
"""

from __future__ import annotations

import functools
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import SHARED_DATA
from fuzz_messages import BASE, READS, T, check_session, new_session, topic_of
from fuzz_strategies import fuzz
from hypothesis import example, given
from hypothesis import strategies as st

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import BagMessage, BagReader, open_bag
from csom_mapper.bags.writer import BagWriter
from csom_mapper.pipeline.replay import ReplayConfig, replay
from msg_defs import parsers
from msg_defs.parsers import REASONS, Rejection

#: topic -> (channel, IR key) of the run's bag.
ROUTES = {topic_of(channel, key): (channel, key) for channel, key, _ in BASE}
#: The run's messages as a bag stores them: (topic, msgtype, log time, CDR bytes).
RAW = [BagMessage(topic_of(channel, key), msg.__msgtype__, 1_000_000_000 + 1_000 * i,
                  T.typestore.serialize_cdr(msg, msg.__msgtype__))
       for i, (channel, key, msg) in enumerate(BASE)]


def write_bag(path: Path, messages: list[BagMessage]) -> Path:
    """A rosbag2 MCAP bag of these raw messages (whatever their bytes)."""
    with BagWriter(path) as bag:
        for m in messages:
            if not bag.has_topic(m.topic):
                bag.add_topic(m.topic, m.msgtype)
            bag.write(m.topic, m.timestamp_ns, m.rawdata)
    return path


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Iterator[BagReader]:
    """The run's bag, open: its reader's type store decodes what replay decodes."""
    bag = open_bag(write_bag(tmp_path_factory.mktemp('cdr') / 'bag', RAW))
    yield bag
    bag.close()


@st.composite
def damaged(draw: st.DrawFn, raw: bytes) -> bytes:
    """`raw` with 1..4 edits: bytes flipped or set, cut short, grown, a length field (any
    aligned uint32) made huge, or all of it random."""
    data = bytearray(raw)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(('flip', 'set', 'cut', 'grow', 'length', 'length', 'random')))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == 'flip' and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == 'set' and data:
            data[at] = draw(st.integers(0, 255))
        elif op == 'cut':
            del data[at:]
        elif op == 'grow':
            data[at:at] = draw(st.binary(min_size=1, max_size=64))
        elif op == 'length' and len(data) >= 8:
            word = 4 * draw(st.integers(1, len(data) // 4 - 1))
            value = draw(st.sampled_from((0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 1 << 20, 0)))
            data[word:word + 4] = struct.pack('<I', value)
        else:
            data = bytearray(draw(st.binary(max_size=2 * len(raw) + 8)))
    return bytes(data)


def _decode(bag: BagReader, message: BagMessage) -> Any | None:
    """The message, or None when deserialize raised its documented BagError."""
    try:
        return bag.deserialize(message)
    except BagError as exc:
        assert message.msgtype in str(exc) and message.topic in str(exc)
        return None


@fuzz(150)
@given(st.sampled_from(range(len(RAW))).flatmap(
    lambda i: st.tuples(st.just(i), damaged(RAW[i].rawdata))),
    st.sampled_from(sorted(READS)))
@example((0, b''), 'fused')
@example((0, b'\x00\x01\x00\x00' + b'\xff' * 12), 'gps')
def test_damaged_bytes_decode_or_raise_bag_error(run_bag: BagReader, case: tuple[int, bytes],
                                                  pose_source: str) -> None:
    """One message of the run damaged: BagError, or a message the session counts; the rest
    of the run maps on."""
    index, data = case
    session = new_session(pose_source, 'projected', datum=False)
    fed = 0
    for i, original in enumerate(RAW):
        message = original._replace(rawdata=data) if i == index else original
        msg = _decode(run_bag, message)
        if msg is not None:
            channel, key = ROUTES[message.topic]
            session.handle(channel, msg, key)
            fed += 1
    assert fed >= len(RAW) - 1
    check_session(session, fed)


#: Real Humble messages: (bag folder, topic, how the mapper parses them).
REAL = (('gps_nav_ws_bag_navsatfix', '/gps', parsers.parse_navsatfix),
        ('webots_epuck_range', '/ps0', functools.partial(parsers.parse_range, clamp=True)))


@pytest.fixture(scope='module')
def real_bags() -> Iterator[list[tuple[BagReader, tuple[BagMessage, ...]]]]:
    """The real bags of REAL, open (read in place), with the raw messages of their topic."""
    bags = [open_bag(SHARED_DATA / 'realbags' / folder) for folder, _, _ in REAL]
    yield [(bag, tuple(bag.messages([topic]))) for bag, (_, topic, _) in zip(bags, REAL,
                                                                               strict=True)]
    for bag in bags:
        bag.close()


@fuzz(80)
@given(st.sampled_from(range(len(REAL))), st.integers(0, 100), st.data())
def test_damaged_real_humble_messages(real_bags: list[tuple[BagReader, tuple[BagMessage, ...]]],
                                      index: int, which: int, data: st.DataObject) -> None:
    """A real NavSatFix or e-puck Range damaged: BagError, or a value or a rejection."""
    bag, messages = real_bags[index]
    parse = REAL[index][2]
    original = messages[which % len(messages)]
    msg = _decode(bag, original._replace(rawdata=data.draw(damaged(original.rawdata))))
    if msg is not None:
        result = parse(msg)
        assert not isinstance(result, Rejection) or result.reason in REASONS


def _undecodable(messages: list[BagMessage], bag: BagReader) -> dict[str, int]:
    """Per topic, the messages rosbags itself cannot decode (independently of replay)."""
    out: dict[str, int] = {}
    for m in messages:
        try:
            bag.typestore.deserialize_cdr(m.rawdata, m.msgtype)
        except Exception:  # any library error: the count replay must report
            out[m.topic] = out.get(m.topic, 0) + 1
    return out


@fuzz(8)
@given(st.lists(st.tuples(st.sampled_from(range(len(RAW))), st.binary(max_size=80)),
                min_size=1, max_size=4), st.booleans())
def test_replay_of_a_bag_with_damaged_messages(run_bag: BagReader,
                                                damage: list[tuple[int, bytes]],
                                                allow_partial: bool) -> None:
    """`replay` of a bag with random bytes for some messages: counted per topic as
    undecodable, exit status 1 unless --allow-partial, nothing raised."""
    messages = list(RAW)
    for i, data in damage:
        messages[i] = messages[i]._replace(rawdata=data)
    bad = _undecodable(messages, run_bag)
    with tempfile.TemporaryDirectory() as tmp:
        bag = write_bag(Path(tmp) / 'bag', messages)
        result = replay(bag, Path(tmp) / 'out', ReplayConfig(allow_partial=allow_partial,
                                                             figure=False))
    topics = result.report['topics']
    assert {t: v['undecodable'] for t, v in topics.items() if 'undecodable' in v} == {
        t: n for t, n in bad.items() if topics[t]['input'] is not None}
    assert result.status == (1 if any(topics[t]['input'] for t in bad) and not allow_partial
                             else 0)
    check_session(result.session, sum(result.session.received.values()))


@fuzz(8)
@given(st.data())
def test_replay_of_a_damaged_storage_file(tmp_path_factory: pytest.TempPathFactory,
                                          data: st.DataObject) -> None:
    """Bytes of the MCAP file itself damaged: BagError, or a replay that says what it lost."""
    folder = tmp_path_factory.mktemp('storage')
    bag = write_bag(folder / 'bag', RAW)
    storage = next(bag.glob('*.mcap'))
    storage.write_bytes(data.draw(damaged(storage.read_bytes())))
    try:
        result = replay(bag, None, ReplayConfig(figure=False))
    except BagError as exc:
        assert str(bag) in str(exc)
        return
    assert result.status in (0, 1)
    assert (result.status == 1) == bool(result.report['problems'])
