"""The fast replay (the bag read whole, the mapper's types decoded flat) against the plain one
(rosbags alone): the same map to the bit on a simulated and on real bags, the same values
message by message, and bad input refused as the plain path refuses it."""

from __future__ import annotations

import dataclasses
import json
import math
import random
import shutil
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.fast_cdr import decoder_for, fast_types
from csom_mapper.bags.reader import BagMessage, BagReader, open_bag, typestore_for_distro
from csom_mapper.pipeline.replay import ReplayConfig, replay
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

#: The store whose definitions the flat decoders read.
JAZZY = typestore_for_distro('jazzy', shared=True)[1]
#: The replay report's fields that are timings (they differ from run to run).
TIMINGS = ('wall_seconds', 'cpu_seconds', 'msgs_per_s', 'x_real_time')


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bag of a 20 s paper-world run of `csom simulate` (MCAP)."""
    out = tmp_path_factory.mktemp('paper20fast')
    simulate(out, SimulateOptions(duration=20.0, seed=0))
    return out / BAG_DIR


@pytest.fixture(scope='module')
def realbags(shared_data: Path) -> Path:
    """The folder of real rosbag2 recordings (read only)."""
    return shared_data / 'realbags'


def _both(bag: Path, tmp_path: Path) -> tuple[tuple[bytes, dict[str, Any], int], ...]:
    """(map.json bytes, report without timings, status) of the plain and the fast replay."""
    out = []
    for fast in (False, True):
        where = tmp_path / ('fast' if fast else 'plain')
        result = replay(bag, where, ReplayConfig(figure=False, fast_read=fast))
        report = {k: v for k, v in result.report.items() if k not in (*TIMINGS, 'outputs')}
        map_file = where / 'map.json'
        out.append((map_file.read_bytes() if map_file.exists() else b'', report, result.status))
    return tuple(out)


def _same_values(rosbags_msg: Any, flat: Any, path: str = 'msg') -> None:
    """Every field rosbags decoded equals the flat decoder's, value and Python type."""
    if dataclasses.is_dataclass(rosbags_msg):
        assert flat.__msgtype__ == rosbags_msg.__msgtype__, path
        for f in dataclasses.fields(rosbags_msg):
            # the message's constants are class data; its type name is compared above
            if not f.name.isupper() and f.name != '__msgtype__':
                _same_values(getattr(rosbags_msg, f.name), getattr(flat, f.name),
                             f'{path}.{f.name}')
    elif isinstance(rosbags_msg, np.ndarray):
        if rosbags_msg.dtype == np.uint8:
            assert rosbags_msg.tobytes() == flat, path
        else:
            assert list(flat) == rosbags_msg.tolist() or all(
                (math.isnan(a) and math.isnan(b)) or a == b
                for a, b in zip(rosbags_msg.tolist(), flat, strict=True)), path
    elif isinstance(rosbags_msg, list):
        assert len(rosbags_msg) == len(flat), path
        for i, (a, b) in enumerate(zip(rosbags_msg, flat, strict=True)):
            _same_values(a, b, f'{path}[{i}]')
    else:
        assert type(rosbags_msg) is type(flat), (path, rosbags_msg, flat)
        assert rosbags_msg == flat or (isinstance(flat, float) and math.isnan(flat)
                                       and math.isnan(rosbags_msg)), (path, rosbags_msg, flat)


def test_sim_bag_same_map_to_the_bit(sim_bag: Path, tmp_path: Path) -> None:
    """A simulated MCAP bag: read whole and decoded flat, the same map file byte for byte and
    the same report (counts, rejections, pose) as with rosbags alone."""
    with open_bag(sim_bag) as bag:
        assert bag.read_batch({'/odom'}) is not None, 'the batch reader declined the sim bag'
    (plain_map, plain, plain_status), (fast_map, fast, fast_status) = _both(sim_bag, tmp_path)
    assert plain_status == fast_status == 0
    assert plain_map and fast_map == plain_map
    assert fast == plain


@pytest.mark.parametrize('folder', ['gps_nav_ws_bag_navsatfix', 'webots_epuck_range'])
def test_real_bags_same_map_to_the_bit(realbags: Path, tmp_path: Path, folder: str) -> None:
    """Real sqlite3 bags (Humble: NavSatFix, Odometry; the e-puck's Range has no variance):
    decoded flat, the same map file and report as decoded by rosbags."""
    with open_bag(realbags / folder) as bag:
        flat = [t for t, info in bag.topics.items()
                if decoder_for(bag.typestore, info.msgtype, JAZZY) is not None]
        assert flat, f'no flat decoder applies to {folder}'
    (plain_map, plain, plain_status), (fast_map, fast, fast_status) = _both(
        realbags / folder, tmp_path)
    assert plain_status == fast_status == 0
    assert plain_map and fast_map == plain_map
    assert fast == plain


@pytest.mark.parametrize('which', ['sim', 'gps_nav_ws_bag_navsatfix', 'webots_epuck_range'])
def test_flat_values_are_rosbags_values(sim_bag: Path, realbags: Path, which: str) -> None:
    """Message by message, every field of every type a flat decoder reads: the same value
    and type as rosbags gives (float32 fields the same widened float32)."""
    path = sim_bag if which == 'sim' else realbags / which
    seen: set[str] = set()
    with open_bag(path) as bag:
        decoders = {t: decoder_for(bag.typestore, info.msgtype, JAZZY)
                    for t, info in bag.topics.items()}
        for message in bag.messages([t for t, d in decoders.items() if d is not None]):
            decoder = decoders[message.topic]
            assert decoder is not None
            _same_values(bag.deserialize(message), decoder(message.rawdata))
            seen.add(message.msgtype)
    expected = {'sim': 6, 'gps_nav_ws_bag_navsatfix': 3, 'webots_epuck_range': 2}[which]
    assert len(seen) == expected, seen
    assert seen <= set(fast_types())


def _first(bag: BagReader, msgtype: str) -> BagMessage:
    """The bag's first message of a type."""
    return next(m for m in bag.messages() if m.msgtype == msgtype)


def test_bad_messages_get_rosbags_error(sim_bag: Path) -> None:
    """Bytes the flat decoder refuses (cut short, trailing bytes, a string without its NUL,
    big-endian CDR) go to rosbags: its value where it reads them, its BagError where not."""
    with open_bag(sim_bag) as bag:
        for msgtype in ('nav_msgs/msg/Odometry', 'sensor_msgs/msg/Range',
                        'sensor_msgs/msg/PointCloud2', 'sensor_msgs/msg/CameraInfo'):
            message = _first(bag, msgtype)
            decode = bag.decoder(message.topic)
            raw = message.rawdata
            for bad in (raw[:len(raw) // 2], raw[:-1] if msgtype.endswith('Odometry') else
                        raw[:8], raw + b'\0' * 8):
                with pytest.raises(BagError, match=f'cannot decode a {msgtype} message of '
                                   f'{message.topic}'):
                    decode(bad)
            # frame_id's NUL replaced: rosbags refuses it too
            (length,) = struct.unpack_from('<I', raw, 12)
            no_nul = raw[:16 + length - 1] + b'x' + raw[16 + length:]
            with pytest.raises(BagError, match='cannot decode'):
                decode(no_nul)
            # up to 3 trailing bytes are padding rosbags accepts: the same message
            _same_values(bag.deserialize(message), decode(raw + b'\0\0\0'))


def _outcome(decode: Any, raw: bytes) -> Any:
    """What a decoder makes of `raw`: the message, or its BagError's text."""
    try:
        return decode(raw)
    except BagError as exc:
        return str(exc)


@pytest.mark.parametrize('msgtype', ['sensor_msgs/msg/NavSatFix', 'nav_msgs/msg/Odometry',
                                     'sensor_msgs/msg/Imu', 'sensor_msgs/msg/Range',
                                     'sensor_msgs/msg/CameraInfo', 'sensor_msgs/msg/PointCloud2'])
def test_damaged_bytes_decode_as_rosbags_decodes(sim_bag: Path, msgtype: str) -> None:
    """600 damaged copies of a message (bytes changed, cut, grown, a length made huge; a
    seeded draw): the fast decoder gives what rosbags gives, the message or its error."""
    rng = random.Random(msgtype)
    with open_bag(sim_bag) as bag:
        message = _first(bag, msgtype)
        fast = bag.decoder(message.topic)
        assert decoder_for(bag.typestore, msgtype, JAZZY) is not None

        def plain(raw: bytes) -> Any:
            return bag.deserialize(message._replace(rawdata=raw))

        decoded = 0
        for _ in range(600):
            data = bytearray(message.rawdata)
            for _ in range(rng.randint(1, 3)):
                at = rng.randrange(len(data))
                op = rng.choice(('set', 'set', 'cut', 'grow', 'length'))
                if op == 'set':
                    data[at] = rng.randrange(256)
                elif op == 'cut':
                    del data[at:]
                elif op == 'grow':
                    data[at:at] = rng.randbytes(rng.randint(1, 12))
                elif len(data) >= 8:
                    word = 4 * rng.randint(1, len(data) // 4 - 1)
                    data[word:word + 4] = struct.pack('<I', rng.choice(
                        (0xFFFFFFFF, 0x7FFFFFFF, 1 << 20, 0, 1, 3)))
                if not data:
                    break
            raw = bytes(data)
            want, got = _outcome(plain, raw), _outcome(fast, raw)
            if isinstance(want, str):
                assert got == want
            else:
                _same_values(want, got)
                decoded += 1
        assert decoded > 0  # some damage leaves a readable message (a value changed)


def test_damaged_chunk_replays_as_the_plain_path(sim_bag: Path, tmp_path: Path) -> None:
    """A record inside a chunk whose length runs past the chunk: the batch reader declines
    (reading nothing) and the replay reports the damage exactly as the plain one (status 1,
    no map)."""
    copy = tmp_path / 'damaged'
    shutil.copytree(sim_bag, copy)
    (storage,) = copy.glob('*.mcap')
    data = bytearray(storage.read_bytes())
    with open_bag(copy) as bag:
        chunks = bag._reader.storage.storages[0].chunks  # type: ignore[attr-defined]
        assert chunks[0].compression == ''
        pos = chunks[0].chunk_start_offset + 9 + 40  # the chunk's records (uncompressed)
    for _ in range(30):  # past the chunk's schemas and channels, to a message's record
        pos += 9 + struct.unpack_from('<Q', data, pos + 1)[0]
    assert data[pos] == 0x05
    data[pos + 1:pos + 9] = struct.pack('<Q', 1 << 40)
    storage.write_bytes(bytes(data))
    with open_bag(copy) as bag:
        assert bag.read_batch({'/odom'}) is None
        assert bag.yielded_count == 0
    (plain_map, plain, plain_status), (fast_map, fast, fast_status) = _both(copy, tmp_path)
    assert plain_status == fast_status == 1
    assert plain_map == fast_map == b''
    assert fast == plain
    assert any('damaged after' in p for p in fast['problems']), fast['problems']
    assert fast['read'] < fast['listed']


def test_truncated_mcap_is_a_clear_error(sim_bag: Path, tmp_path: Path) -> None:
    """An MCAP cut in half cannot be opened: the same BagError with or without the fast read."""
    copy = tmp_path / 'cut'
    shutil.copytree(sim_bag, copy)
    (storage,) = copy.glob('*.mcap')
    data = storage.read_bytes()
    storage.write_bytes(data[:len(data) // 2])
    errors = []
    for fast in (False, True):
        with pytest.raises(BagError, match='truncated or corrupt') as info:
            replay(copy, None, ReplayConfig(figure=False, fast_read=fast))
        errors.append(str(info.value))
    assert errors[0] == errors[1]


def test_report_counts_every_topic(sim_bag: Path) -> None:
    """The fast read counts every topic's messages (/clock too) as a full iteration does:
    replay.json's per-topic counts and the shortfall are the plain path's."""
    result = replay(sim_bag, None, ReplayConfig(figure=False))
    topics = result.report['topics']
    assert topics['/clock']['read'] == topics['/clock']['listed'] > 0
    assert all(t['read'] == t['listed'] for t in topics.values())
    assert result.report['complete'] is True
    assert json.dumps(result.report['read']) == json.dumps(result.report['listed'])
