"""bag_play end to end: the real console script plays a bag written by BagWriter to a test node."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import TestClient
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import open_bag
from csom_mapper.bags.writer import BagWriter, make_qos
from csom_mapper.ros.bag_play import parse_remaps, publisher_qos
from csom_mapper.ros.bag_record import message_class
from csom_mapper.ros.ros_env import isolated_ros_env

pytestmark = pytest.mark.ros

BAG_PLAY = shutil.which('bag_play', path=str(Path(sys.executable).parent)) or 'bag_play'
STORE = get_typestore(Stores.ROS2_JAZZY)
START_NS = 1_700_000_000_000_000_000
STEP_NS = 10_000_000  # 10 ms between messages in the bag


@pytest.fixture
def ros() -> Iterator[TestClient]:
    client = TestClient()
    yield client
    client.close()


def _write_bag(path: Path, n: int, storage: str = 'mcap') -> None:
    string = STORE.types['std_msgs/msg/String']
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String', qos=make_qos(depth=10))
        bag.add_topic(
            '/latched', 'std_msgs/msg/String', qos=make_qos(durability='transient_local', depth=1)
        )
        bag.write(
            '/latched', START_NS, STORE.serialize_cdr(string(data='map'), 'std_msgs/msg/String')
        )
        for i in range(n):
            raw = STORE.serialize_cdr(string(data=f'msg {i}'), 'std_msgs/msg/String')
            bag.write('/chatter', START_NS + i * STEP_NS, raw)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_play_remapped_with_clock_and_timing(ros: TestClient, tmp_path: Path, storage: str) -> None:
    """Every message arrives in order on the remapped topic, /clock follows the bag times."""
    n = 50
    bag = tmp_path / 'bag'
    _write_bag(bag, n, storage)
    received: list[tuple[float, str]] = []
    clocks: list[int] = []
    latched: list[str] = []
    ros.node.create_subscription(
        String,
        '/played',
        lambda m: received.append((time.monotonic(), m.data)),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    )
    ros.node.create_subscription(
        Clock, '/clock', lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 100
    )
    ros.node.create_subscription(
        String,
        '/latched',
        lambda m: latched.append(m.data),
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    proc = subprocess.Popen(
        [
            BAG_PLAY,
            str(bag),
            '--clock',
            '--rate',
            '2',
            '--remap',
            '/chatter:=/played',
            '--wait-for-subscribers',
            '1',
        ],
        env=isolated_ros_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ros.require(
            lambda: (len(received) >= n and bool(latched)) or proc.poll() is not None,
            30,
            f'{n} played messages',
        )
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f'published {n + 1} message(s)' in out
    assert [data for _, data in received] == [f'msg {i}' for i in range(n)]
    assert latched == ['map']
    # 49 steps of 10 ms at rate 2: about 0.245 s; a player that ignores timing takes ~0 s.
    span = received[-1][0] - received[0][0]
    assert 0.15 < span < 3.0, span
    assert clocks and min(clocks) >= START_NS and max(clocks) <= START_NS + (n - 1) * STEP_NS


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_looping_play_stopped_by_a_signal_exits_0(ros: TestClient, tmp_path: Path,
                                                    sig: signal.Signals) -> None:
    """While it publishes (--loop at 20x), SIGINT or SIGTERM: exit 0, says so, no traceback."""
    bag = tmp_path / 'bag'
    _write_bag(bag, 200)
    received: list[str] = []
    ros.node.create_subscription(String, '/chatter', lambda m: received.append(m.data),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    proc = subprocess.Popen([BAG_PLAY, str(bag), '--loop', '--rate', '20'],
                            env=isolated_ros_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        ros.require(lambda: len(received) > 250 or proc.poll() is not None, 60,
                    'a loop and more played')
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert '(stopped by a signal)' in out
    assert 'Traceback' not in out + err


def test_play_missing_bag_fails_cleanly(tmp_path: Path) -> None:
    """A bag that is not there: a one-line error and exit code 1, no traceback."""
    proc = subprocess.run(
        [BAG_PLAY, str(tmp_path / 'nothere')],
        env=isolated_ros_env(),
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert proc.returncode == 1 and 'does not exist' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_publisher_qos_and_remaps() -> None:
    """Recorded profiles map to the replay profile; remaps parse to absolute names."""
    latched = publisher_qos([make_qos(durability='transient_local', depth=1)])
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 1
    mixed = publisher_qos([make_qos(), make_qos(reliability='best_effort')])
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert publisher_qos([]).reliability == ReliabilityPolicy.RELIABLE
    assert parse_remaps(['chatter:=/a/b']) == {'/chatter': '/a/b'}
    with pytest.raises(BagError, match='OLD:=NEW'):
        parse_remaps(['chatter'])


# Of a Webots e-puck recorded on Humble (49 Hz each): a Range (no `variance`, which Jazzy's
# has: played as recorded, no subscriber could decode it) and an Illuminance (the same layout
# in both: played as recorded). At rate 10, ~800 messages/s: within a Python subscriber.
REAL_TOPICS = {'/ps0': ('range', 'min_range', 'max_range', 'field_of_view', 'radiation_type'),
               '/ls0': ('illuminance', 'variance')}


def test_play_a_real_rosbag2_bag(ros: TestClient, shared_data: Path) -> None:
    """Every message of a bag that `ros2 bag record` wrote arrives with the bag's values."""
    path = shared_data / 'realbags' / 'webots_epuck_range'
    want: dict[str, list[Any]] = {}
    received: dict[str, list[Any]] = {}
    with open_bag(path) as reader:
        for topic in REAL_TOPICS:
            want[topic] = [reader.deserialize(m) for m in reader.messages([topic])]
            received[topic] = []
            ros.node.create_subscription(
                message_class(reader.topics[topic].msgtype), f'/played{topic}',
                received[topic].append,
                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    proc = subprocess.Popen(
        [BAG_PLAY, str(path), '--rate', '10', '--wait-for-subscribers', '--topics',
         *REAL_TOPICS, '--remap', *(f'{t}:=/played{t}' for t in REAL_TOPICS)],
        env=isolated_ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    total = sum(len(w) for w in want.values())
    try:
        # bag_play exits once every sample is acknowledged: all are in our queues by then
        ros.require(lambda: proc.poll() is not None, 60, 'bag_play to finish')
        out, err = proc.communicate(timeout=20)
        ros.require(lambda: sum(len(r) for r in received.values()) >= total, 10,
                    f'{total} messages')
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f'published {total} message(s)' in out

    def values(m: Any, fields: tuple[str, ...]) -> str:  # repr: a NaN equals a NaN
        stamp = (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id)
        return repr((*stamp, *(np.asarray(getattr(m, f)).tolist() for f in fields)))

    for topic, fields in REAL_TOPICS.items():
        assert len(received[topic]) == len(want[topic]) > 50, topic
        assert [values(m, fields) for m in received[topic]] == \
            [values(m, fields) for m in want[topic]], topic
    assert {m.variance for m in received['/ps0']} == {0.0}  # Humble lacks it: the default
