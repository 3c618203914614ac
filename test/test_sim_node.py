"""sim_node over loopback DDS: latched ground truth, /clock in steps, camera info with the
detections, bad parameters refused."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import NodeProcess, TestClient
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Imu, NavSatFix, PointCloud2, Range
from visualization_msgs.msg import MarkerArray

from sim_bridge.sensors import CameraConfig
from sim_bridge.world import load_world

pytestmark = pytest.mark.ros


def test_sim_node_publishes_ground_truth_clock_and_gps(tmp_path: Path) -> None:
    """Late joiners get sim/ground_truth; /clock advances in 10 ms steps; fixes and wheel
    odometry (odom -> base_link) arrive; camera/camera_info states the camera (frame
    camera_optical_frame, the configured size and field of view) at the stamps of the detections."""
    proc = NodeProcess('sim_node', ['--ros-args', '-r', '__ns:=/simtest', '-p',
                                    'real_time_factor:=2', '-p', 'duration:=20.0'],
                       tmp_path / 'sim.log')
    client = TestClient()
    try:
        truth: list[MarkerArray] = []
        clocks: list[Clock] = []
        fixes: list[NavSatFix] = []
        odoms: list[Odometry] = []
        infos: list[CameraInfo] = []
        clouds: list[PointCloud2] = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node = client.node
        node.create_subscription(MarkerArray, '/simtest/sim/ground_truth', truth.append, latched)
        node.create_subscription(Clock, '/clock', clocks.append, 100)
        node.create_subscription(NavSatFix, '/simtest/gps/fix', fixes.append, 100)
        node.create_subscription(Odometry, '/simtest/odom', odoms.append, 100)
        node.create_subscription(CameraInfo, '/simtest/camera/camera_info', infos.append, 100)
        node.create_subscription(PointCloud2, '/simtest/victim/detections', clouds.append, 100)
        client.require(lambda: bool(truth) and len(clocks) > 20 and len(fixes) > 3
                       and len(odoms) > 3 and len(infos) > 3 and len(clouds) > 3, 30.0,
                       'ground truth, clock, fixes, odometry, camera info and detections')
        victims = [m for m in truth[0].markers if m.ns == 'victims']
        assert len(victims) == len(load_world('paper').victims)
        ns = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clocks]
        assert all(b > a and (b - a) % 10_000_000 == 0 for a, b in itertools.pairwise(ns))
        assert fixes[-1].header.frame_id == 'gps_link'
        assert (odoms[-1].header.frame_id, odoms[-1].child_frame_id) == ('odom', 'base_link')
        assert odoms[-1].pose.covariance[14] == 1e6  # z: unused axis
        camera, info = CameraConfig(), infos[-1]
        assert (info.header.frame_id, info.width, info.height) == (
            'camera_optical_frame', camera.width, camera.height)
        hfov = 2 * math.degrees(math.atan(info.width / 2 / info.k[0]))
        assert hfov == pytest.approx(camera.hfov_deg)
        assert clouds[-1].header.frame_id == 'base_link'
        stamp = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in (*infos, *clouds)]
        assert set(stamp[:len(infos)]) & set(stamp[len(infos):])  # one camera frame, two topics
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()


def test_wait_for_nodes_holds_time_until_that_node_has_every_sensor_topic(
        tmp_path: Path) -> None:
    """Time stays at 0 while the named node lacks one sensor topic (the sim says which);
    once it has them all, time starts and it gets the first fix."""
    proc = NodeProcess('sim_node', ['--ros-args', '-r', '__ns:=/simwait', '-p',
                                    'real_time_factor:=4', '-p', 'duration:=3.0', '-p',
                                    'wait_for_nodes:=[csom_waiter]'], tmp_path / 'sim.log')
    client = TestClient('csom_waiter')
    try:
        clocks: list[Clock] = []
        fixes: list[NavSatFix] = []
        node = client.node
        node.create_subscription(Clock, '/clock', clocks.append, 1000)
        node.create_subscription(NavSatFix, '/simwait/gps/fix', fixes.append, 100)
        for msg_type, topic in [(Imu, 'imu/data'), (PointCloud2, 'victim/detections'),
                                (CameraInfo, 'camera/camera_info'),
                                *((Range, f'ir/front_{i}') for i in range(4))]:
            node.create_subscription(msg_type, f'/simwait/{topic}', lambda _m: None, 100)
        client.require(lambda: proc.output().rstrip().endswith(
            'holding time: waiting for csom_waiter on odom'), 30.0, 'the sim waiting for odom')
        assert not clocks, 'time ran before the named node had every sensor topic'
        node.create_subscription(Odometry, '/simwait/odom', lambda _m: None, 100)
        client.require(lambda: bool(clocks) and bool(fixes), 30.0, 'time to start')
        assert 'every sensor topic has its subscribers: starting' in proc.output()
        stamp = fixes[0].header.stamp
        assert (stamp.sec, stamp.nanosec) == (0, 0)  # the sim's first fix: none was missed
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()


def test_two_robots_publish_under_their_namespaces_with_prefixed_frames(tmp_path: Path) -> None:
    """robots:=2: /ns/robot_K/... topics, their frames and TF prefixed robot_K/, one /clock;
    robot 2's first fix at its entry (start_delay)."""
    from tf2_msgs.msg import TFMessage

    proc = NodeProcess('sim_node', ['--ros-args', '-r', '__ns:=/simteam', '-p',
                                    'real_time_factor:=4', '-p', 'duration:=60.0', '-p',
                                    'robots:=2', '-p', 'start_delay:=1.0'], tmp_path / 'sim.log')
    client = TestClient()
    try:
        fixes: dict[int, list[NavSatFix]] = {1: [], 2: []}
        odoms: list[Odometry] = []
        tf: list[TFMessage] = []
        static: list[TFMessage] = []
        node = client.node
        for k in (1, 2):
            node.create_subscription(NavSatFix, f'/simteam/robot_{k}/gps/fix', fixes[k].append,
                                     100)
        node.create_subscription(Odometry, '/simteam/robot_2/odom', odoms.append, 100)
        node.create_subscription(TFMessage, '/tf', tf.append, 100)
        node.create_subscription(TFMessage, '/tf_static', static.append, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        client.require(lambda: len(fixes[1]) > 3 and len(fixes[2]) > 3 and len(odoms) > 3
                       and bool(tf) and bool(static), 40.0, 'both robots, TF')
        assert fixes[1][-1].header.frame_id == 'robot_1/gps_link'
        assert fixes[2][-1].header.frame_id == 'robot_2/gps_link'
        assert fixes[2][0].header.stamp.sec >= 1  # robot 2 enters after start_delay
        assert (odoms[-1].header.frame_id, odoms[-1].child_frame_id) == (
            'robot_2/odom', 'robot_2/base_link')
        moving = {(t.header.frame_id, t.child_frame_id) for m in tf for t in m.transforms}
        assert ('robot_2/odom', 'robot_2/base_link') in moving
        assert moving <= {('robot_1/odom', 'robot_1/base_link'),
                          ('robot_2/odom', 'robot_2/base_link')}
        fixed = {(t.header.frame_id, t.child_frame_id) for t in static[0].transforms}
        for k in (1, 2):
            assert (f'robot_{k}/base_link', f'robot_{k}/camera_link') in fixed
            assert (f'robot_{k}/camera_link', f'robot_{k}/camera_optical_frame') in fixed
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize(('param', 'message'), [
    ('seed:=-1', 'out of range'),
    ('robots:=0', 'out of range'),
    ('world_file:=no_such_world', 'no_such_world'),
    ('gps_rate:=3.0', 'gps_rate'),
    ('gps_faults:=bogus', "unknown GPS fault preset 'bogus'"),
    ('gps_bias_tau:=0.0', 'GPS bias_tau must be > 0'),
])
def test_a_bad_sim_parameter_is_one_clear_line(tmp_path: Path, param: str, message: str) -> None:
    """A bad value: exit 2 with the reason, never a traceback."""
    proc = NodeProcess('sim_node', ['--ros-args', '-r', '__ns:=/badsim', '-p', param],
                       tmp_path / 'sim.log')
    proc.proc.wait(60)
    assert proc.stop() == 2
    assert message in proc.output()
    assert 'Traceback' not in proc.output()


def test_frontier_alone_warns_once_that_no_route_came(tmp_path: Path) -> None:
    """controller 'frontier' with no mapper to give routes: the robot stands still, one
    warning says why, and the end counts no route."""
    proc = NodeProcess('sim_node', ['--ros-args', '-r', '__ns:=/lonely', '-p',
                                    'controller:=frontier', '-p', 'real_time_factor:=2',
                                    '-p', 'duration:=30.0'], tmp_path / 'sim.log')
    proc.proc.wait(120)
    assert proc.stop() == 0, proc.output()
    out = proc.output()
    assert out.count("controller 'frontier': no route from the mapper in") == 1, out
    assert 'frontier: 0 pose estimates and 0 routes from the mapper' in out, out


def test_frontier_refuses_a_team(tmp_path: Path) -> None:
    """A team's frontiers are not shared out over DDS: exit 2 with the reason."""
    proc = NodeProcess('sim_node', ['--ros-args', '-r', '__ns:=/frontierteam', '-p',
                                    'controller:=frontier', '-p', 'robots:=2'],
                       tmp_path / 'sim.log')
    proc.proc.wait(60)
    assert proc.stop() == 2
    assert "controller 'frontier' drives one robot" in proc.output()
    assert 'Traceback' not in proc.output()
