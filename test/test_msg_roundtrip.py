"""Every builder -> CDR -> parser, in both worlds and across them (rclpy <-> rosbags)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from msg_defs import builders, contract, markers, parsers
from msg_defs.parsers import Rejection
from msg_defs.types import MessageTypes, RclpyTypes, RosbagsTypes, jazzy_typestore

STORE = jazzy_typestore()
RCLPY = RclpyTypes()
ROSBAGS = RosbagsTypes(STORE)
WORLDS = {'rclpy': RCLPY, 'rosbags': ROSBAGS}


def serialize(T: MessageTypes, msg: Any, msgtype: str) -> bytes:
    """The CDR bytes of a message, serialized by its own world."""
    if T is RCLPY:
        return serialize_message(msg)
    return bytes(STORE.serialize_cdr(msg, msgtype))


def decodings(T: MessageTypes, msg: Any, msgtype: str) -> list[Any]:
    """The message as its own world and the other world decode its CDR bytes."""
    raw = serialize(T, msg, msgtype)
    by_rclpy = deserialize_message(raw, RCLPY.get(msgtype))
    by_rosbags = STORE.deserialize_cdr(raw, msgtype)
    # Re-encoding in either world gives the same CDR layout (alignment padding bytes are
    # unspecified in CDR, rclpy leaves them uninitialised, so compare sizes, then values).
    assert len(serialize_message(by_rclpy)) == len(raw)
    assert len(STORE.serialize_cdr(by_rosbags, msgtype)) == len(raw)
    return [msg, by_rclpy, by_rosbags]


@pytest.fixture(params=sorted(WORLDS))
def T(request: pytest.FixtureRequest) -> MessageTypes:
    """Each message world in turn."""
    return WORLDS[request.param]


def test_navsatfix(T: MessageTypes):
    """NavSatFix: lat/lon/alt, stamp, frame and diagonal covariance survive every decoding."""
    stamp = 1_700_000_000 * 10**9 + 123_456_789
    msg = builders.build_navsatfix(
        T, stamp, contract.GPS_FRAME, 29.6468, -82.3467, 12.5, (0.25, 0.36, 1.0)
    )
    for m in decodings(T, msg, contract.GPS_FIX.msg_type):
        assert m.position_covariance_type == 2  # DIAGONAL_KNOWN
        assert m.status.status == 0 and m.status.service == 1
        fix = parsers.parse_navsatfix(m)
        assert not isinstance(fix, Rejection)
        assert (fix.latitude, fix.longitude, fix.altitude) == (29.6468, -82.3467, 12.5)
        assert fix.covariance_diag == (0.25, 0.36, 1.0)
        assert fix.stamp == pytest.approx(1_700_000_000.123456789)
        assert fix.frame_id == 'gps_link'
        assert parsers.stamp_ns(m.header) == stamp


def test_navsatfix_no_fix(T: MessageTypes):
    """status_ok=False gives NO_FIX, which the parser refuses."""
    msg = builders.build_navsatfix(T, 0, 'gps_link', 1.0, 2.0, 3.0, (1, 1, 1), status_ok=False)
    for m in decodings(T, msg, 'sensor_msgs/msg/NavSatFix'):
        assert parsers.parse_navsatfix(m).reason == 'gps_no_fix'


@pytest.mark.parametrize(
    ('given', 'sent', 'gamma'),
    [
        (0.05, 0.05, 0.5),
        (0.01, 0.01, 1.0),
        (0.09, 0.09, 0.0),
        (None, math.inf, 0.0),
        (0.5, math.inf, 0.0),
        (0.001, -math.inf, 1.0),
    ],
)
def test_range(T: MessageTypes, given: float | None, sent: float, gamma: float):
    """Range: INFRARED, REP 117 applied by the builder, gamma from the parser."""
    msg = builders.build_range(T, 5, contract.ir_frame(2), given, 0.01, 0.09, 0.1, 1e-4)
    for m in decodings(T, msg, 'sensor_msgs/msg/Range'):
        assert m.radiation_type == 1
        r = parsers.parse_range(m)
        assert not isinstance(r, Rejection)
        assert r.range == pytest.approx(sent, rel=1e-6)  # float32 on the wire
        assert r.gamma == pytest.approx(gamma, abs=1e-6)
        assert r.frame_id == 'ir_front_2_link'


def test_imu(T: MessageTypes):
    """Imu: orientation and its covariance; angular velocity marked 'no estimate'."""
    q = builders.yaw_to_quaternion(2.5)
    msg = builders.build_imu(T, 7, contract.IMU_FRAME, q, 0.01)
    for m in decodings(T, msg, 'sensor_msgs/msg/Imu'):
        assert m.orientation_covariance[8] == 0.01
        assert m.angular_velocity_covariance[0] == -1.0
        r = parsers.parse_imu(m)
        assert not isinstance(r, Rejection)
        assert r.yaw == pytest.approx(2.5)


@pytest.mark.parametrize(
    'points', [[], [(1.5, -0.25, 0.375, 0.75)], [(1, 2, 3, 0.0), (4, 5, 6, 1)]]
)
def test_detections(T: MessageTypes, points: list[tuple[float, float, float, float]]):
    """PointCloud2: x, y, z, confidence float32, 16-byte points, empty cloud allowed."""
    msg = builders.build_detections(T, 9, contract.BASE_FRAME, points)
    for m in decodings(T, msg, contract.DETECTIONS.msg_type):
        assert (m.height, m.width, m.point_step) == (1, len(points), 16)
        assert m.row_step == 16 * len(points) and m.is_dense and not m.is_bigendian
        assert [f.name for f in m.fields] == ['x', 'y', 'z', 'confidence']
        assert all(f.datatype == 7 and f.count == 1 for f in m.fields)
        cloud = parsers.parse_detections(m)
        assert not isinstance(cloud, Rejection)
        assert [tuple(d) for d in cloud.points] == [(*map(float, p), None, None)
                                                    for p in points]


def test_detections_with_extent(T: MessageTypes) -> None:
    """Six-value points add the fields span and top (24-byte points), read back as such."""
    points = [(1.5, -0.25, 0.375, 0.75, 0.25, 0.5), (1.0, 2.0, 3.0, 0.0, 0.0, 0.125)]
    msg = builders.build_detections(T, 9, contract.BASE_FRAME, points)
    for m in decodings(T, msg, contract.DETECTIONS.msg_type):
        assert (m.point_step, m.row_step) == (24, 48)
        assert [f.name for f in m.fields] == ['x', 'y', 'z', 'confidence', 'span', 'top']
        cloud = parsers.parse_detections(m)
        assert not isinstance(cloud, Rejection)
        assert [tuple(d) for d in cloud.points] == points
    with pytest.raises(ValueError, match='in every point'):
        builders.build_detections(T, 9, 'b', [points[0], (1.0, 2.0, 3.0, 0.5)])
    with pytest.raises(ValueError, match='span must be >= 0'):
        builders.build_detections(T, 9, 'b', [(1.0, 2.0, 3.0, 0.5, -0.1, 0.2)])


def test_clock(T: MessageTypes):
    """Clock: integer nanoseconds split into sec and nanosec."""
    msg = builders.build_clock(T, 12 * 10**9 + 5)
    for m in decodings(T, msg, contract.CLOCK.msg_type):
        assert (m.clock.sec, m.clock.nanosec) == (12, 5)


def test_pose_with_covariance(T: MessageTypes):
    """PoseWithCovarianceStamped: x, y, yaw and the (x, y, yaw) block at 0, 1, 5 of the 6 x 6."""
    stamp = 42 * 10**9 + 7
    cov3 = ((0.11, 0.12, 0.15), (0.12, 0.22, 0.25), (0.15, 0.25, 0.55))
    msg = builders.build_pose_with_covariance(T, stamp, contract.MAP_FRAME, 1.5, -2.25, 2.5,
                                              cov3)
    for m in decodings(T, msg, contract.POSE_ESTIMATE.msg_type):
        assert m.header.frame_id == 'map'
        assert parsers.stamp_ns(m.header) == stamp
        p, q = m.pose.pose.position, m.pose.pose.orientation
        assert (p.x, p.y, p.z) == (1.5, -2.25, 0.0)
        assert parsers.quaternion_to_yaw(q.x, q.y, q.z, q.w) == pytest.approx(2.5)
        c = [float(v) for v in m.pose.covariance]
        assert (c[0], c[1], c[5]) == (0.11, 0.12, 0.15)
        assert (c[6], c[7], c[11]) == (0.12, 0.22, 0.25)
        assert (c[30], c[31], c[35]) == (0.15, 0.25, 0.55)
        assert (c[14], c[21], c[28]) == (builders.UNUSED_VARIANCE,) * 3
        placed = {0, 1, 5, 6, 7, 11, 30, 31, 35, 14, 21, 28}
        assert all(v == 0.0 for i, v in enumerate(c) if i not in placed)


class Node(NamedTuple):
    id: int
    kind: str
    position: tuple[float, float, float]
    hits: int
    confidence: float
    fixed: bool


class Edge(NamedTuple):
    a: int
    b: int
    evidence: int


def test_ground_truth_markers(T: MessageTypes):
    """Ground truth: obstacles as CUBEs, victims as light grey CYLINDERs, read back exactly."""
    obstacles = [markers.Box((1.0, 2.0, 0.25), (2.0, 0.1, 0.5), 0.5), ((3, 3, 0.1), (1, 1, 0.2))]
    victims = [(4.0, 1.0, 0.25), markers.VictimShape((0.0, 5.0, 0.25), 0.2, 0.5)]
    msg = markers.build_ground_truth_markers(T, 0, obstacles, victims, (0.0, 0.0, 0.0))
    for m in decodings(T, msg, contract.GROUND_TRUTH.msg_type):
        kinds = [(k.ns, k.type) for k in m.markers]
        assert kinds == [('obstacles', 1)] * 2 + [('victims', 3)] * 2 + [('entrance', 3)]
        assert m.markers[2].color.r == pytest.approx(0.8)
        assert m.markers[0].header.frame_id == 'map'
        gt = parsers.parse_ground_truth_markers(m)
        assert not isinstance(gt, Rejection)
        assert gt.obstacles[0].yaw == pytest.approx(0.5)
        assert gt.obstacles[0].size == pytest.approx((2.0, 0.1, 0.5))
        assert gt.victims[1].center == (0.0, 5.0, 0.25)
        assert gt.victims[1].radius == pytest.approx(0.2)
        assert gt.entrance == (0.0, 0.0, 0.0)


def test_ground_truth_marks_decoys(T: MessageTypes):
    """Decoys: a light grey CUBE and CYLINDER in ns 'decoys', read back apart from victims."""
    slab = markers.Box((2.0, 1.0, 0.1), (0.5, 0.3, 0.04), 0.3, (0.28, 0.04, 0.15, 0.95))
    drum = markers.VictimShape((3.0, 2.0, 0.2), 0.18, 0.4)
    msg = markers.build_ground_truth_markers(T, 0, [], [(4.0, 1.0, 0.25)], (0.0, 0.0, 0.0),
                                             decoys=[slab, drum])
    for m in decodings(T, msg, contract.GROUND_TRUTH.msg_type):
        kinds = [(k.ns, k.id, k.type) for k in m.markers]
        assert kinds == [('victims', 0, 3), ('decoys', 0, 1), ('decoys', 1, 3), ('entrance', 0, 3)]
        assert m.markers[1].color.r == m.markers[0].color.r == pytest.approx(0.8)
        gt = parsers.parse_ground_truth_markers(m)
        assert not isinstance(gt, Rejection)
        assert len(gt.victims) == 1 and len(gt.decoys) == 2
        box, cylinder = gt.decoys
        assert isinstance(box, markers.Box) and box.size == pytest.approx((0.5, 0.3, 0.04))
        assert box.orientation == pytest.approx(slab.orientation)
        assert cylinder == markers.VictimShape((3.0, 2.0, 0.2), pytest.approx(0.18),
                                               pytest.approx(0.4))


def test_camera_info(T: MessageTypes):
    """CameraInfo: size, K and P of the pinhole, plumb_bob with zero D, in both worlds."""
    msg = builders.build_camera_info(T, 5, contract.CAMERA_FRAME, 80, 60, math.radians(60.0))
    f = 40.0 / math.tan(math.radians(30.0))
    for m in decodings(T, msg, contract.CAMERA_INFO.msg_type):
        assert (m.width, m.height, m.header.frame_id) == (80, 60, 'camera_link')
        assert list(m.k) == pytest.approx([f, 0, 39.5, 0, f, 29.5, 0, 0, 1])
        assert list(m.p) == pytest.approx([f, 0, 39.5, 0, 0, f, 29.5, 0, 0, 0, 1, 0])
        assert list(m.d) == [0.0] * 5 and m.distortion_model == 'plumb_bob'
        assert list(m.r) == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    with pytest.raises(ValueError, match='field of view'):
        builders.build_camera_info(T, 5, contract.CAMERA_FRAME, 80, 60, math.pi)


def test_map_markers(T: MessageTypes):
    """Map markers: DELETEALL first, shapes/colours by class and status, one LINE_LIST, labels."""
    nodes = [
        Node(0, 'waypoint', (0, 0, 0), 10, 1.0, True),
        Node(1, 'waypoint', (1, 0, 0), 2, 0.9, False),
        Node(5, 'victim', (1, 1, 0), 4, 0.62, False),
    ]
    edges = [Edge(0, 1, 5), Edge(1, 5, 1)]
    msg = markers.build_map_markers(T, 3, nodes, edges)
    for m in decodings(T, msg, contract.MARKERS.msg_type):
        mk = m.markers
        assert mk[0].action == 3  # DELETEALL
        assert [(k.ns, k.id, k.type) for k in mk[1:4]] == [
            ('csom_waypoints', 0, 1),  # fixed: CUBE
            ('csom_waypoints', 1, 2),  # variable: SPHERE
            ('csom_victims', 5, 2),
        ]
        assert mk[1].color.r == pytest.approx(0.8) and mk[3].color.r == pytest.approx(0.25)
        lines = [k for k in mk if k.type == 5]
        assert len(lines) == 1 and len(lines[0].points) == 4
        assert lines[0].colors[0].a > lines[0].colors[2].a  # more evidence, more opaque
        labels = [k for k in mk if k.type == 9]
        assert len(labels) == 1 and labels[0].text == 'victim 5\nconf 0.62 hits 4'


def test_map_markers_no_edges_and_bad_edge():
    """No edges: no LINE_LIST; an edge to an unknown node is a bug and raises."""
    nodes = [Node(0, 'waypoint', (0, 0, 0), 1, 1.0, True)]
    msg = markers.build_map_markers(ROSBAGS, 0, nodes, [])
    assert [k.type for k in msg.markers][1:] == [1]
    with pytest.raises(ValueError, match='not in the map'):
        markers.build_map_markers(ROSBAGS, 0, nodes, [Edge(0, 7, 1)])


@pytest.mark.parametrize(
    'call',
    [
        lambda T: builders.build_range(T, 0, 'f', float('nan'), 0.0, 1.0, 0.1),
        lambda T: builders.build_range(T, 0, 'f', 0.5, 1.0, 0.5, 0.1),
        lambda T: builders.build_navsatfix(T, 0, 'f', float('nan'), 0.0, 0.0, (1, 1, 1)),
        lambda T: builders.build_detections(T, 0, 'f', [(0, 0, 0, 1.5)]),
        lambda T: builders.build_header(T, -1, 'f'),
        lambda T: builders.build_pose_with_covariance(T, 0, 'map', math.nan, 0.0, 0.0,
                                                      ((1, 0, 0), (0, 1, 0), (0, 0, 1))),
        lambda T: builders.build_pose_with_covariance(T, 0, 'map', 0.0, 0.0, 0.0,
                                                      ((1, 0), (0, 1))),
    ],
)
def test_builders_refuse_invalid_arguments(call: Callable[[MessageTypes], Any]):
    """A builder never makes an invalid message."""
    with pytest.raises(ValueError):
        call(RCLPY)


def test_rosbags_arrays_are_numpy():
    """rosbags messages carry numpy arrays (float64 covariance, uint8 data)."""
    fix = builders.build_navsatfix(ROSBAGS, 0, 'g', 0, 0, 0, (1, 2, 3))
    assert fix.position_covariance.dtype == np.float64
    cloud = builders.build_detections(ROSBAGS, 0, 'b', [(0, 0, 0, 1)])
    assert cloud.data.dtype == np.uint8
