"""bag_record end to end: the real console script records what a test node publishes."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import NodeProcess, TestClient
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML
from std_msgs.msg import String

from csom_mapper.ros.ros_env import isolated_ros_env

pytestmark = pytest.mark.ros

BAG_RECORD = shutil.which('bag_record', path=str(Path(sys.executable).parent)) or 'bag_record'
STORE = get_typestore(Stores.ROS2_JAZZY)
RELIABLE_ALL = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE)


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
    # when a burst outruns it, and wait_for_all_acked cannot bring them back.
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
    assert 'DDS reported 0 sample(s) lost, 0 incompatible publisher(s)' in out
    assert _custom_data(bag)['bag_record.lost./chatter'] == '0'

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


def _custom_data(bag: Path) -> dict[str, str]:
    """The bag's metadata custom_data as rosbag2 reads it (a string map)."""
    meta = YAML(typ='safe').load((bag / 'metadata.yaml').read_text())
    return meta['rosbag2_bagfile_information']['custom_data']


def _recorded(bag: Path) -> dict[str, list[str]]:
    """Topic -> the data of every String message in the bag, in log-time order."""
    got: dict[str, list[str]] = {}
    with AnyReader([bag], default_typestore=STORE) as reader:
        for connection, _, raw in reader.messages():
            got.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype).data)
    return got


def _stop_recorder(proc: NodeProcess) -> str:
    code = proc.stop(signal.SIGINT)
    out = proc.output()
    assert code == 0, out
    return out


def _acked(pubs: list[Any], timeout: float = 30.0) -> None:
    for pub in pubs:
        assert pub.wait_for_all_acked(Duration(seconds=timeout)), f'{pub.topic_name} not acked'


def test_samples_dds_reports_lost_are_counted_in_the_summary_and_the_bag(
        ros: TestClient, tmp_path: Path) -> None:
    """A recorder stalled through a burst: KEEP_LAST 1 loses samples, counted; KEEP_ALL none.

    The recorder is stopped (SIGSTOP) while both publishers send, so it cannot keep up
    however fast the machine is: the KEEP_LAST 1 writer overwrites what the recorder has
    not acknowledged (more than the transport holds: 2 MB), and Fast DDS tells the
    reliable reader which samples it will never get. The KEEP_ALL writer keeps them all
    and repairs after SIGCONT. Each lossy sample is either in the bag or counted lost.
    """
    n = 2000
    bag = tmp_path / 'rec'
    proc = NodeProcess('bag_record', ['-o', str(bag), '--topics', '/lossy', '/whole'],
                       tmp_path / 'record.log')
    lossy = ros.node.create_publisher(String, '/lossy', QoSProfile(
        depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE))
    whole = ros.node.create_publisher(String, '/whole', RELIABLE_ALL)
    pubs = [lossy, whole]
    ros.require(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 20,
                'bag_record to subscribe')
    for pub in pubs:
        pub.publish(String(data='warm-up'))
    _acked(pubs)  # matched both ways: the recorder has the warm-up
    pad = 'x' * 1000
    os.kill(proc.proc.pid, signal.SIGSTOP)
    try:
        for i in range(n):
            lossy.publish(String(data=f'{i} {pad}'))
            whole.publish(String(data=f'{i} {pad}'))
    finally:
        os.kill(proc.proc.pid, signal.SIGCONT)
    for pub in pubs:
        pub.publish(String(data='tail'))
    _acked(pubs)  # every sample delivered or, for /lossy, given up by the writer
    out = _stop_recorder(proc)

    got = _recorded(bag)
    sent = [f'{i} {pad}' for i in range(n)]
    assert got['/whole'] == ['warm-up', *sent, 'tail']
    kept = got['/lossy']
    assert kept[0] == 'warm-up' and kept[-1] == 'tail'
    some = set(kept)
    assert kept[1:-1] == [m for m in sent if m in some]  # in order, nothing twice
    line = re.search(r'^  /lossy: (\d+), lost (\d+)$', out, re.MULTILINE)
    assert line, out
    lost = int(line[2])
    assert int(line[1]) == len(kept) and lost > 0
    assert len(kept) + lost == n + 2, f'{len(kept)} recorded + {lost} lost of {n + 2} sent'
    assert re.search(rf'^  /whole: {n + 2}$', out, re.MULTILINE), out
    assert f'DDS reported {lost} sample(s) lost, 0 incompatible publisher(s)' in out
    assert _custom_data(bag) == {
        'bag_record.lost./lossy': str(lost), 'bag_record.incompatible_qos./lossy': '0',
        'bag_record.lost./whole': '0', 'bag_record.incompatible_qos./whole': '0'}


def test_a_publisher_the_recorder_cannot_match_is_counted(
        ros: TestClient, tmp_path: Path) -> None:
    """A best-effort publisher joins a topic recorded reliably: counted, in sqlite3 too."""
    bag = tmp_path / 'rec'
    proc = NodeProcess('bag_record', ['-o', str(bag), '-s', 'sqlite3', '--topics', '/mixed'],
                       tmp_path / 'record.log')
    reliable = ros.node.create_publisher(String, '/mixed', RELIABLE_ALL)
    ros.require(lambda: reliable.get_subscription_count() >= 1, 20, 'bag_record to subscribe')
    for i in range(5):
        reliable.publish(String(data=f'reliable {i}'))
    _acked([reliable])
    best_effort = ros.node.create_publisher(String, '/mixed', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    ros.require(lambda: 'offers incompatible QoS (RELIABILITY)' in proc.output(), 20,
                'the recorder to see the best-effort publisher')
    best_effort.publish(String(data='never recorded'))
    out = _stop_recorder(proc)

    assert _recorded(bag) == {'/mixed': [f'reliable {i}' for i in range(5)]}
    assert re.search(r'^  /mixed: 5, 1 incompatible publisher\(s\)$', out, re.MULTILINE), out
    assert 'DDS reported 0 sample(s) lost, 1 incompatible publisher(s)' in out
    assert _custom_data(bag) == {'bag_record.lost./mixed': '0',
                                 'bag_record.incompatible_qos./mixed': '1'}
