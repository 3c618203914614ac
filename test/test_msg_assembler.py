"""ObservationAssembler: free space, victims in both modes, datum, rejections, live == offline."""

from __future__ import annotations

import math
from typing import Any

import pytest
from rclpy.serialization import serialize_message

from csom_mapper.core.geodesy import enu_to_geodetic
from csom_mapper.core.observation import NodeClass, Observation, ObstacleSighting
from csom_mapper.pipeline.pose_filter import PoseFilter
from msg_defs import builders, contract
from msg_defs.assembler import AssemblerOptions, ObservationAssembler
from msg_defs.parsers import Rejection
from msg_defs.types import MessageTypes, RclpyTypes, RosbagsTypes, jazzy_typestore

STORE = jazzy_typestore()
RCLPY = RclpyTypes()
ROSBAGS = RosbagsTypes(STORE)
DATUM = (47.0, 8.0, 400.0)
S = 1_000_000_000


def raw(**options: Any) -> ObservationAssembler:
    """An assembler of the raw GPS pipeline in the paper's victim mode, unless `options` say
    otherwise."""
    return ObservationAssembler(AssemblerOptions(**{'pose_source': 'gps', 'victim_mode': 'robot',
                                                    **options}))


def gps(T: MessageTypes, t: float, e: float, n: float, ok: bool = True) -> Any:
    lat, lon, alt = enu_to_geodetic(e, n, 0.0, *DATUM)
    return builders.build_navsatfix(T, int(t * S), 'gps_link', lat, lon, alt, (1, 1, 1), ok)


def ir(T: MessageTypes, t: float, value: float | None) -> Any:
    return builders.build_range(T, int(t * S), 'ir', value, 0.0, 0.1, 0.1)


def imu(T: MessageTypes, t: float, yaw: float) -> Any:
    return builders.build_imu(T, int(t * S), 'imu_link', builders.yaw_to_quaternion(yaw), 0.01)


def det(T: MessageTypes, t: float, points: list[tuple[float, float, float, float]]) -> Any:
    return builders.build_detections(T, int(t * S), 'base_link', points)


def odom(T: MessageTypes, t: float, x: float, y: float, yaw: float) -> Any:
    q = builders.yaw_to_quaternion(yaw)
    msg = RCLPY.Odometry()
    msg.header.stamp.sec = int(t)
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.orientation.z = q[2]
    msg.pose.pose.orientation.w = q[3]
    return msg


def test_free_space_from_four_ir_readings():
    """One WAYPOINT per complete set of fresh IR readings, confidence 1 - mean gamma."""
    a = raw(datum=DATUM)
    assert a.on_navsatfix(gps(RCLPY, 0.0, 3.0, 4.0)) == []
    # gammas: +inf -> 0, 0.05 -> 0.5, 0.0 (min) -> 1, -inf... here 0.075 -> 0.25
    out: list[Any] = []
    for i, value in enumerate([None, 0.05, 0.0, 0.075]):
        out.append(a.on_range(i, ir(RCLPY, 1.0 + i * 0.01, value)))
    assert out[:3] == [[], [], []]
    (obs,) = out[3]
    assert obs.kind is NodeClass.WAYPOINT
    assert obs.confidence == pytest.approx(1.0 - (0 + 0.5 + 1.0 + 0.25) / 4)
    assert obs.position == pytest.approx((3.0, 4.0, 0.0), abs=1e-6)
    assert obs.stamp == pytest.approx(1.03)
    # A second reading of one sensor alone does not complete a new set.
    assert a.on_range(0, ir(RCLPY, 2.0, None)) == []
    assert a.on_range('front_1', ir(RCLPY, 2.0, None)) == []
    assert a.on_range(2, ir(RCLPY, 2.0, None)) == []
    (obs,) = a.on_range(3, ir(RCLPY, 2.1, -math.inf))
    assert obs.confidence == pytest.approx(0.75)
    assert a.emitted[NodeClass.WAYPOINT] == 2


def test_a_reading_applied_ahead_of_its_set_counts_for_the_next():
    """Sensor 0's reading of the next cycle applied before the others' of this one (an idle
    flush took one topic ahead): this set completes, and so does the next one."""
    a = raw(datum=DATUM)
    a.on_navsatfix(gps(RCLPY, 0.0, 0.0, 0.0))
    assert a.on_range(0, ir(RCLPY, 1.0, None)) == []
    assert a.on_range(1, ir(RCLPY, 1.0, None)) == []
    assert a.on_range(0, ir(RCLPY, 1.1, None)) == []  # the next cycle's, early
    assert len(a.on_range(2, ir(RCLPY, 1.0, None))) == 0
    (first,) = a.on_range(3, ir(RCLPY, 1.0, None))
    assert first.stamp == 1.0
    assert a.on_range(1, ir(RCLPY, 1.1, None)) == []
    assert a.on_range(2, ir(RCLPY, 1.1, None)) == []
    (second,) = a.on_range(3, ir(RCLPY, 1.1, None))
    assert second.stamp == pytest.approx(1.1)
    assert a.emitted[NodeClass.WAYPOINT] == 2


def test_free_space_waits_for_a_pose():
    """A complete IR set before any pose emits nothing; the first pose then emits it."""
    a = raw(datum=DATUM)
    for i in range(4):
        assert a.on_range(i, ir(RCLPY, 1.0, None)) == []
    (obs,) = a.on_navsatfix(gps(RCLPY, 1.5, 0.0, 0.0))
    assert obs.confidence == 1.0 and obs.stamp == 1.5
    assert a.on_navsatfix(gps(RCLPY, 1.6, 1.0, 0.0)) == []


def test_rejected_ir_reading_does_not_count():
    """A Range outside its limits is rejected, counted, and does not refresh its sensor."""
    a = raw(datum=DATUM)
    a.on_navsatfix(gps(RCLPY, 0.0, 0.0, 0.0))
    for i in range(3):
        a.on_range(i, ir(RCLPY, 1.0, None))
    bad = ir(RCLPY, 1.0, 0.05)
    bad.range = 0.5
    assert a.on_range(3, bad).reason == 'range_outside_limits'
    assert a.rejections.count('range_outside_limits') == 1
    assert len(a.on_range(3, ir(RCLPY, 1.1, None))) == 1


def test_datum_from_first_valid_fix():
    """NO_FIX and NaN fixes are rejected; the first valid fix is the datum, at (0, 0, 0)."""
    a = raw(free_space_from='pose', default_free_confidence=0.7)
    assert a.on_navsatfix(gps(RCLPY, 0.0, 5.0, 5.0, ok=False)).reason == 'gps_no_fix'
    nan_fix = gps(RCLPY, 0.1, 5.0, 5.0)
    nan_fix.latitude = math.nan
    assert a.on_navsatfix(nan_fix).reason == 'gps_nan'
    assert a.datum is None and a.position is None
    first = gps(RCLPY, 1.0, 10.0, -20.0)
    (obs,) = a.on_navsatfix(first)
    assert a.datum == pytest.approx((first.latitude, first.longitude, first.altitude))
    assert obs.position == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert obs.confidence == 0.7
    (obs,) = a.on_navsatfix(gps(RCLPY, 2.0, 10.0, -10.0))
    assert obs.position == pytest.approx((0.0, 10.0, 0.0), abs=1e-3)
    assert a.rejections.as_dict() == {'gps_nan': 1, 'gps_no_fix': 1}
    assert a.rejections.total == 2


def test_explicit_datum_and_ir_ignored_in_pose_mode():
    """With a datum given, positions are ENU around it; IR is ignored when free space is 'pose'."""
    a = raw(datum=DATUM, free_space_from='pose')
    (obs,) = a.on_navsatfix(gps(RCLPY, 0.0, 12.0, 34.0))
    assert obs.position == pytest.approx((12.0, 34.0, 0.0), abs=1e-6)
    assert a.on_range(0, ir(RCLPY, 0.0, None)) == []


def test_victims_robot_mode():
    """Each detection becomes a VICTIM at the robot's position with its confidence."""
    a = raw(datum=DATUM)
    assert a.on_detections(det(RCLPY, 0.0, [(1, 0, 0, 0.5)])).reason == 'no_pose'
    a.on_navsatfix(gps(RCLPY, 0.5, 2.0, 1.0))
    assert a.on_detections(det(RCLPY, 1.0, [])) == []
    obs = a.on_detections(det(RCLPY, 1.0, [(1, 0, 0, 0.5), (2, 1, 0, 0.25)]))
    assert [o.kind for o in obs] == [NodeClass.VICTIM] * 2
    assert [o.confidence for o in obs] == [0.5, 0.25]
    assert all(o.position == pytest.approx((2.0, 1.0, 0.0), abs=1e-6) for o in obs)
    assert a.rejections.count('no_pose') == 1


def test_victims_projected_with_imu_yaw():
    """GPS has no heading: projected victims use the IMU yaw, pose + Rz(yaw) (x, y, z)."""
    a = raw(datum=DATUM, victim_mode='projected')
    a.on_navsatfix(gps(RCLPY, 0.0, 2.0, 1.0))
    assert a.on_detections(det(RCLPY, 0.1, [(1, 0, 0, 0.5)])).reason == 'no_yaw'
    assert a.on_imu(imu(RCLPY, 0.2, math.pi / 2)) == []
    (obs,) = a.on_detections(det(RCLPY, 0.3, [(2.0, 0.5, 0.25, 0.75)]))
    assert obs.position == pytest.approx((2.0 - 0.5, 1.0 + 2.0, 0.25), abs=1e-6)


def test_victims_projected_with_odometry_yaw():
    """Odometry's orientation wins over the IMU; the projection is checked numerically."""
    a = raw(pose_source='odometry', victim_mode='projected')
    a.on_imu(imu(RCLPY, 0.0, 2.0))  # ignored while odometry has a yaw
    yaw = math.radians(30.0)
    a.on_odometry(odom(RCLPY, 1.0, 1.0, -1.0, yaw))
    assert a.yaw == pytest.approx(yaw)
    (obs,) = a.on_detections(det(RCLPY, 1.0, [(1.0, 1.0, 0.0, 1.0)]))
    c, s = math.cos(yaw), math.sin(yaw)
    assert obs.position == pytest.approx((1.0 + c - s, -1.0 + s + c, 0.0), abs=1e-6)
    # GPS messages are ignored with an odometry pose source.
    assert a.on_navsatfix(gps(RCLPY, 1.0, 50, 50)) == []
    assert a.position == pytest.approx((1.0, -1.0, 0.0))


def test_pose_source_pose_and_custom_ir_keys():
    """PoseStamped as pose source, e-puck style IR keys, clamped readings, unknown keys."""
    a = raw(pose_source='pose', ir_keys=('ps0', 'ps7'), clamp_ranges=True)
    pose = RCLPY.PoseStamped()
    pose.pose.position.x = 4.0
    pose.pose.orientation.w = 1.0
    assert a.on_pose(pose) == []
    assert a.on_odometry(odom(RCLPY, 0.0, 9, 9, 0)) == []
    assert a.on_range('front_0', ir(RCLPY, 0.0, None)).reason == 'unknown_ir_sensor'
    assert a.on_range(2, ir(RCLPY, 0.0, None)).reason == 'unknown_ir_sensor'
    far = ir(RCLPY, 0.0, 0.05)
    far.range = 0.2  # above max_range, finite: Webots does this
    assert a.on_range('ps0', far) == []
    (obs,) = a.on_range('ps7', ir(RCLPY, 0.0, 0.05))
    assert obs.confidence == pytest.approx(1.0 - 0.25)
    assert obs.position == (4.0, 0.0, 0.0)
    assert a.clamped_ranges == 1


@pytest.mark.parametrize(
    'kwargs',
    [
        {'pose_source': 'lidar'},
        {'victim_mode': 'guess'},
        {'free_space_from': 'camera'},
        {'default_free_confidence': 1.5},
        {'ir_keys': ()},
        {'ir_keys': ('a', 'a')},
        {'datum': (1.0, 2.0)},
        {'ir_offset': -0.1},
        {'gps_fallback_sigma': 0.0},
        {'ir_angles': (0.0, math.inf, 0.0, 0.0)},
        {'camera_mount': (0.1, 0.0)},
    ],
)
def test_bad_options_refused(kwargs: dict[str, Any]):
    """Misuse fails fast when the options are made."""
    with pytest.raises(ValueError):
        AssemblerOptions(**kwargs)


def script(T: MessageTypes) -> list[tuple[str, Any, Any]]:
    """A short run of messages: (method, key, message)."""
    steps: list[tuple[str, Any, Any]] = []
    for k in range(30):
        t = 0.1 * k
        steps.append(('on_navsatfix', None, gps(T, t, 0.3 * k, 0.1 * k, ok=k != 7)))
        steps.append(('on_imu', None, imu(T, t, 0.05 * k)))
        for i in range(4):
            steps.append(('on_range', i, ir(T, t + 0.01 * i, None if (k + i) % 3 else 0.04)))
        if k % 5 == 0:
            steps.append(('on_detections', None, det(T, t, [(1.5, -0.5, 0.0, 0.1 * (k % 10))])))
    return steps


def run(a: ObservationAssembler, steps: list[tuple[str, Any, Any]]) -> list[Observation]:
    out: list[Observation] = []
    for method, key, msg in steps:
        result = getattr(a, method)(msg) if key is None else getattr(a, method)(key, msg)
        if not isinstance(result, Rejection):
            out.extend(result)
    return out


@pytest.mark.parametrize('mode', ['robot', 'projected'])
def test_live_equals_offline(mode: str):
    """rclpy messages (live) and the same bytes decoded by rosbags (offline) give equal output."""
    live_steps = script(RCLPY)
    offline_steps = []
    for method, key, msg in live_steps:
        msgtype = {
            'on_navsatfix': contract.GPS_FIX.msg_type,
            'on_imu': contract.IMU.msg_type,
            'on_range': 'sensor_msgs/msg/Range',
            'on_detections': contract.DETECTIONS.msg_type,
        }[method]
        offline_steps.append((method, key, STORE.deserialize_cdr(serialize_message(msg), msgtype)))
    live = raw(victim_mode=mode)
    offline = raw(victim_mode=mode)
    a, b = run(live, live_steps), run(offline, offline_steps)
    assert len(a) > 10
    assert a == b  # bit for bit
    assert live.rejections.as_dict() == offline.rejections.as_dict() == {'gps_no_fix': 1}
    # Built directly with rosbags types, too.
    assert run(raw(victim_mode=mode), script(ROSBAGS)) == a


# -- the fused pose -----------------------------------------------------------------------

def _fused(**kw: Any) -> ObservationAssembler:
    return ObservationAssembler(AssemblerOptions(pose_source='fused', datum=DATUM,
                                                 victim_mode='projected', **kw),
                                pose_estimator=PoseFilter())


def _odom(T: MessageTypes, t: float, x: float, y: float, yaw: float, var: float) -> Any:
    cov = [0.0] * 9
    cov[0] = cov[4] = var
    cov[8] = var / 10
    return builders.build_odometry(T, int(t * S), 'odom', 'base_link', x, y, yaw, cov, 0.3, 0.0,
                                   [0.0] * 4)


@pytest.mark.parametrize('T', [RCLPY, ROSBAGS], ids=['rclpy', 'rosbags'])
def test_fused_pose_follows_odometry_and_gates_a_gps_outlier(T: MessageTypes) -> None:
    """Odometry moves the estimate; a fix 6 m off is gated out (counted 'gps_outlier') and
    does not move it; consistent fixes are taken. The robot starts at the entrance."""
    a = _fused(free_space_from='pose')
    a.on_imu(imu(T, 0.0, 0.0))
    for k in range(11):  # 1 m east in 10 steps
        out = a.on_odometry(_odom(T, 0.1 * k, 0.1 * k, 0.0, 0.0, 0.0004 * k))
        assert isinstance(out, list) and len(out) == 1
    assert a.position is not None
    assert a.position[0] == pytest.approx(1.0, abs=1e-6) and a.position[2] == 0.0
    out = a.on_navsatfix(gps(T, 1.05, 7.0, 0.0))
    assert isinstance(out, Rejection) and out.reason == 'gps_outlier'
    assert a.rejections.as_dict() == {'gps_outlier': 1}
    assert a.position[0] == pytest.approx(1.0, abs=1e-6)
    out = a.on_navsatfix(gps(T, 1.1, 1.05, 0.0))
    assert isinstance(out, list) and len(out) == 1
    assert out[0].continuous and 1.0 < out[0].position[0] < 1.05


def test_fused_needs_its_estimator() -> None:
    """'fused' without an estimator is a usage error, not a silent raw pipeline."""
    with pytest.raises(ValueError, match='pose_estimator'):
        ObservationAssembler(AssemblerOptions(pose_source='fused'))


def test_ir_hits_become_obstacle_sightings() -> None:
    """A complete IR set with a yaw gives the points it hit, in the map frame, before the
    waypoint observation: pose + R(yaw + angle) (offset + range)."""
    a = raw(pose_source='odometry')
    a.on_odometry(odom(RCLPY, 0.0, 1.0, 2.0, math.pi / 2))
    out: list[Any] = []
    for i, value in enumerate([None, 0.05, None, None]):
        res = a.on_range(i, ir(RCLPY, 0.1, value))
        assert isinstance(res, list)
        out += res
    assert isinstance(out[0], ObstacleSighting) and isinstance(out[1], Observation)
    (x, y), = out[0].points
    d = contract.IR_OFFSET + 0.05
    angle = math.pi / 2 + contract.IR_ANGLES[1]
    assert (x, y) == pytest.approx((1.0 + d * math.cos(angle), 2.0 + d * math.sin(angle)))
    with pytest.raises(ValueError, match='one angle per IR sensor'):
        AssemblerOptions(ir_angles=(0.0, 1.0))
