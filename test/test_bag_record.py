"""bag_record end to end: the real console script records what a test node publishes."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import TestClient
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import String

from csom_mapper.ros.ros_env import isolated_ros_env

BAG_RECORD = shutil.which('bag_record', path=str(Path(sys.executable).parent)) or 'bag_record'


@pytest.fixture
def ros() -> Iterator[TestClient]:
    client = TestClient()
    yield client
    client.close()


def _stop(proc: subprocess.Popen[str], sig: int) -> str:
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f'bag_record did not stop on signal {sig}: {err}')
    assert proc.returncode == 0, err
    return out


@pytest.mark.parametrize(('storage', 'sig'), [('mcap', signal.SIGINT), ('sqlite3', signal.SIGTERM)])
def test_record_until_signal_every_message_decodes(
    ros: TestClient, tmp_path: Path, storage: str, sig: int
) -> None:
    """N messages at full speed, a topic that appears later, a latched one; stop; all decode."""
    n = 3000
    bag = tmp_path / 'rec'
    # KEEP_ALL: a KEEP_LAST writer overwrites samples the reader has not yet acknowledged
    # when a burst outruns it, and wait_for_all_acked cannot bring them back (issue 11 §1).
    reliable = QoSProfile(
        depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE
    )
    chatter = ros.node.create_publisher(String, '/chatter', reliable)
    proc = subprocess.Popen(
        [
            BAG_RECORD,
            '-o',
            str(bag),
            '--storage',
            storage,
            '--topics',
            '/chatter',
            '/latched',
            '--regex',
            '^/late_',
        ],
        env=isolated_ros_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ros.require(lambda: chatter.get_subscription_count() >= 1, 20, 'bag_record to subscribe')
        for i in range(n):
            chatter.publish(String(data=f'msg {i}'))
        latched = ros.node.create_publisher(
            String, '/latched', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        )
        latched.publish(String(data='latched before the recorder subscribed'))
        late = ros.node.create_publisher(String, '/late_topic', reliable)
        ros.require(
            lambda: late.get_subscription_count() >= 1 and latched.get_subscription_count() >= 1,
            20,
            'the late topics',
        )
        for i in range(10):
            late.publish(String(data=f'late {i}'))
        for pub in (chatter, late, latched):
            assert pub.wait_for_all_acked(Duration(seconds=10))
    finally:
        out = _stop(proc, sig)
    assert f'wrote {n + 11} message(s) on 3 topic(s)' in out

    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=store) as reader:
        got: dict[str, list[str]] = {}
        for connection, _, raw in reader.messages():
            got.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype).data
            )
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert got['/chatter'] == [f'msg {i}' for i in range(n)]
    assert got['/late_topic'] == [f'late {i}' for i in range(10)]
    assert got['/latched'] == ['latched before the recorder subscribed']
    assert qos['/latched'][0].durability == QosDurability.TRANSIENT_LOCAL
    # DDS discovery does not carry history/depth: rosbag2 records UNKNOWN/0 too (see Humble bags).
    assert qos['/chatter'][0].reliability == QosReliability.RELIABLE


def test_record_needs_a_selection(tmp_path: Path) -> None:
    """No --topics/--regex/--all: a usage error, no bag."""
    proc = subprocess.run(
        [BAG_RECORD, '-o', str(tmp_path / 'x')],
        env=isolated_ros_env(),
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert proc.returncode == 2 and 'choose what to record' in proc.stderr
    assert not (tmp_path / 'x').exists()
