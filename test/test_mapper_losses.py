"""mapper_node over real DDS: what DDS says it missed is on /diagnostics and in the save."""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import NodeProcess, TestClient
from sensor_msgs.msg import NavSatFix
from std_srvs.srv import Trigger

from csom_mapper.core.geodesy import enu_to_geodetic
from msg_defs import builders
from msg_defs.types import RclpyTypes

pytestmark = pytest.mark.ros

T = RclpyTypes()
CONFIG = Path(__file__).parents[1] / 'config' / 'mapper.yaml'
DATUM = (47.0, 8.0, 400.0)
KEEP_LAST_1 = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
KEEP_ALL = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE)


def _start(tmp_path: Path, ns: str, *extra: str) -> NodeProcess:
    """A mapper_node with the package's config and a map file, in namespace ns."""
    return NodeProcess('mapper_node', [
        '--ros-args', '--params-file', str(CONFIG), '-p', f'map_file:={tmp_path / "map.json"}',
        '-r', f'__ns:={ns}', *extra], tmp_path / 'mapper.log')


def _fix(k: int) -> NavSatFix:
    lat, lon, alt = enu_to_geodetic(0.01 * k, 0.0, 0.0, *DATUM)
    return builders.build_navsatfix(T, (k + 1) * 10_000_000, 'gps_link', lat, lon, alt,
                                    (0.01, 0.01, 0.04))


def _odom(k: int) -> Odometry:
    return builders.build_odometry(T, (k + 1) * 10_000_000, 'odom', 'base_link', 0.01 * k, 0.0,
                                   0.0, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4], 0.0, 0.0, [0.0] * 4)


class Diagnostics:
    """The mapper's latest /diagnostics status, as a dict of its values."""

    def __init__(self, client: TestClient, ns: str) -> None:
        self.client = client
        self.name = f'{ns}/mapper_node'
        self.last: DiagnosticStatus | None = None
        client.node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 10)

    def _on(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(self.name):
                self.last = status

    def values(self) -> dict[str, str]:
        return {} if self.last is None else {v.key: v.value for v in self.last.values}

    def wait(self, condition: Callable[[dict[str, str]], bool], what: str) -> dict[str, str]:
        """Spin until the latest status satisfies `condition`; fail showing it otherwise."""
        if not self.client.spin_until(lambda: condition(self.values()), 30.0):
            raise AssertionError(f'timed out waiting for {what}; last status: {self.values()}')
        return self.values()


def _acked(pubs: list[Any]) -> None:
    for pub in pubs:
        assert pub.wait_for_all_acked(Duration(seconds=30)), f'{pub.topic_name} not acked'


def test_samples_lost_in_a_stall_are_on_diagnostics_and_in_the_save(tmp_path: Path) -> None:
    """The mapper stalled through a burst: the KEEP_LAST 1 fixes it missed are counted.

    SIGSTOP holds the whole process (its DDS threads too), so the KEEP_LAST 1 writer
    overwrites what the mapper has not acknowledged whatever the machine's speed, and the
    reliable reader is told which samples it will never get. The KEEP_ALL odometry, stalled
    the same, arrives whole: received + lost is what was sent, on both topics.
    """
    ns = '/lossy'
    n = 900  # above what the shared-memory transport queues for a stopped reader (512)
    proc = _start(tmp_path, ns)
    client = TestClient()
    try:
        gps = client.node.create_publisher(NavSatFix, f'{ns}/gps/fix', KEEP_LAST_1)
        odom = client.node.create_publisher(Odometry, f'{ns}/odom', KEEP_ALL)
        diags = Diagnostics(client, ns)
        client.require(lambda: gps.get_subscription_count() > 0
                       and odom.get_subscription_count() > 0, 30.0, 'the mapper subscribing')
        gps.publish(_fix(0))
        odom.publish(_odom(0))
        _acked([gps, odom])  # matched both ways before the stall
        os.kill(proc.proc.pid, signal.SIGSTOP)
        try:
            for k in range(1, n + 1):
                gps.publish(_fix(k))
                odom.publish(_odom(k))
        finally:
            os.kill(proc.proc.pid, signal.SIGCONT)
        gps.publish(_fix(n + 1))
        odom.publish(_odom(n + 1))
        _acked([gps, odom])
        sent = n + 2

        def accounted(v: dict[str, str]) -> bool:
            return (int(v.get('received.gps', 0)) + int(v.get(f'lost.{ns}/gps/fix', 0)) == sent
                    and int(v.get('received.odometry', 0)) == sent)

        values = diags.wait(accounted, 'every fix received or lost, all odometry received')
        lost = int(values[f'lost.{ns}/gps/fix'])
        assert lost > 0, values
        assert values[f'lost.{ns}/odom'] == '0' and values[f'incompatible_qos.{ns}/odom'] == '0'
        assert diags.last is not None and diags.last.level == DiagnosticStatus.WARN
        assert f'DDS: {lost} sample(s) lost, 0 incompatible publisher(s)' in diags.last.message

        res = client.call(Trigger, f'{ns}/csom/save_map', Trigger.Request())
        assert res.success, res.message
        assert f'inputs incomplete: DDS reported {lost} sample(s) lost' in res.message
        assert f'{ns}/gps/fix {lost} lost, 0 incompatible' in res.message
    finally:
        client.close()
        code = proc.stop()
    out = proc.output()
    assert code == 0, out
    saved = [line for line in out.splitlines() if line.startswith('[mapper_node] saved')]
    assert saved and f'inputs incomplete: DDS reported {lost} sample(s) lost' in saved[-1], out


def test_a_publisher_a_reliable_only_mapper_cannot_match_is_counted(tmp_path: Path) -> None:
    """input_qos 'reliable' and a best-effort GPS driver: one incompatible publisher, counted.

    csom/reset starts the counts again, as it does the session's: they say what the map lacks.
    """
    ns = '/strict'
    proc = _start(tmp_path, ns, '-p', 'input_qos:=reliable')
    client = TestClient()
    try:
        diags = Diagnostics(client, ns)
        client.node.create_publisher(NavSatFix, f'{ns}/gps/fix', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        values = diags.wait(lambda v: v.get(f'incompatible_qos.{ns}/gps/fix') == '1',
                            'the incompatible GPS publisher to be counted')
        assert values[f'incompatible_qos.{ns}/odom'] == '0'  # every input is listed
        assert values[f'lost.{ns}/gps/fix'] == '0'
        assert diags.last is not None and diags.last.level == DiagnosticStatus.WARN
        assert 'DDS: 0 sample(s) lost, 1 incompatible publisher(s)' in diags.last.message
        res = client.call(Trigger, f'{ns}/csom/save_map', Trigger.Request())
        assert res.success and f'{ns}/gps/fix 0 lost, 1 incompatible' in res.message, res.message
        assert client.call(Trigger, f'{ns}/csom/reset', Trigger.Request()).success
        diags.wait(lambda v: v.get(f'incompatible_qos.{ns}/gps/fix') == '0',
                   'the count to start again with the reset map')
    finally:
        client.close()
        code = proc.stop()
    assert code == 0, proc.output()
    assert 'offers incompatible QoS (RELIABILITY)' in proc.output()
