"""BagWriter round trips: write, read back with rosbags AnyReader and the Jazzy store."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import open_bag
from csom_mapper.bags.writer import INFINITE_NS, BagWriter, make_qos

STORE = get_typestore(Stores.ROS2_JAZZY)
FIX = 'sensor_msgs/msg/NavSatFix'
RANGE = 'sensor_msgs/msg/Range'


def _fix(i: int) -> bytes:
    t = STORE.types
    msg = t[FIX](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id='gps'
        ),
        status=t['sensor_msgs/msg/NavSatStatus'](status=0, service=1),
        latitude=48.0 + i * 1e-5,
        longitude=11.0,
        altitude=500.0,
        position_covariance=np.eye(3).ravel() * 4.0,
        position_covariance_type=2,
    )
    return STORE.serialize_cdr(msg, FIX)


def _range(i: int) -> bytes:
    t = STORE.types
    msg = t[RANGE](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id='ir0'
        ),
        radiation_type=1,
        field_of_view=0.1,
        min_range=0.0,
        max_range=0.1,
        range=0.05,
        variance=0.0,
    )
    return STORE.serialize_cdr(msg, RANGE)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip(tmp_path: Path, storage: str) -> None:
    """Every message decodes with AnyReader + Jazzy; metadata says jazzy and has the QoS."""
    path = tmp_path / 'bag'
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic('/gps/fix', FIX, qos=make_qos(depth=10))
        bag.add_topic('/ir/front_0', RANGE, qos=make_qos(reliability='best_effort', depth=5))
        bag.add_topic(
            '/latched', 'std_msgs/msg/String', qos=make_qos(durability='transient_local', depth=1)
        )
        for i in range(50):
            bag.write('/gps/fix', 1_000_000_000 + i * 10_000_000, _fix(i))
            bag.write('/ir/front_0', 1_000_000_000 + i * 10_000_000 + 1, _range(i))
        bag.write(
            '/latched',
            5,
            STORE.serialize_cdr(
                STORE.types['std_msgs/msg/String'](data='map'), 'std_msgs/msg/String'
            ),
        )
    assert bag.counts == {'/gps/fix': 50, '/ir/front_0': 50, '/latched': 1}

    meta = YAML(typ='safe').load((path / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information'
    ]
    assert meta['ros_distro'] == 'jazzy' and meta['version'] == 9
    assert meta['storage_identifier'] == storage and meta['message_count'] == 101
    topics = {
        t['topic_metadata']['name']: t['topic_metadata'] for t in meta['topics_with_message_count']
    }
    profile = topics['/latched']['offered_qos_profiles'][0]
    assert profile['durability'] == 'transient_local' and profile['reliability'] == 'reliable'
    assert profile['deadline'] == {'sec': INFINITE_NS // 10**9, 'nsec': INFINITE_NS % 10**9}
    assert topics['/gps/fix']['type_description_hash'] == STORE.hash_rihs01(FIX)

    with AnyReader([path], default_typestore=STORE) as reader:
        decoded = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        assert all(c.msgdef.data for c in reader.connections)  # definitions embedded
    assert len(decoded) == 101
    fixes = [m for topic, m in decoded if topic == '/gps/fix']
    assert [f.header.stamp.sec for f in fixes] == list(range(50))
    assert qos['/ir/front_0'].reliability == QosReliability.BEST_EFFORT
    assert qos['/latched'].durability == QosDurability.TRANSIENT_LOCAL

    with open_bag(path) as back:  # our reader: distro from the metadata
        assert (back.distro, back.distro_source) == ('jazzy', 'metadata')
        assert sum(1 for _ in back.messages()) == 101 and back.shortfall() is None


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_custom_data_is_a_string_map_in_the_metadata_and_the_file(
        tmp_path: Path, storage: str) -> None:
    """custom_data reaches metadata.yaml and the storage file's copy, every value a string."""
    path = tmp_path / 'bag'
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic('/x', 'std_msgs/msg/String')
        bag.set_custom_data('bag_record.lost./x', '12')
        bag.set_custom_data('note', 'a lossy run')
        with pytest.raises(BagError, match='strings to strings'):
            bag.set_custom_data('count', 12)  # type: ignore[arg-type]
    want = {'bag_record.lost./x': '12', 'note': 'a lossy run'}
    meta = YAML(typ='safe').load((path / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['custom_data'] == want  # '12' stays a string
    with Reader(path) as reader:
        assert reader.storage.metadata.custom == want
    stored = next(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3')).read_bytes()
    assert b"bag_record.lost./x: '12'" in stored  # the metadata copy inside the storage file
    with pytest.raises(BagError, match='not open'):
        bag.set_custom_data('late', 'x')


def test_sqlite_schema_table_names_jazzy(tmp_path: Path) -> None:
    """The sqlite3 schema table carries the distro, as rosbag2 writes it."""
    with BagWriter(tmp_path / 'b', storage='sqlite3') as bag:
        bag.add_topic('/x', 'std_msgs/msg/String')
    db = next((tmp_path / 'b').glob('*.db3'))
    con = sqlite3.connect(db)
    assert con.execute('SELECT ros_distro FROM schema').fetchone() == ('jazzy',)
    con.close()


def test_misuse_is_a_bag_error(tmp_path: Path) -> None:
    """Unknown types, unknown topics, duplicate topics and existing folders are refused."""
    with BagWriter(tmp_path / 'b') as bag:
        with pytest.raises(BagError, match=r'not in the ROS 2 jazzy type store'):
            bag.add_topic('/a', 'ackermann_msgs/msg/AckermannDriveStamped')
        with pytest.raises(BagError, match=r'was not added'):
            bag.write('/nope', 1, b'')
        bag.add_topic('/x', 'std_msgs/msg/String')
        with pytest.raises(BagError, match=r'already added'):
            bag.add_topic('/x', 'std_msgs/msg/String')
    with pytest.raises(BagError, match=r'exists already'):
        BagWriter(tmp_path / 'b').open()
    with pytest.raises(BagError, match=r'unknown storage'):
        BagWriter(tmp_path / 'c', storage='zip')
