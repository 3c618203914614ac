"""Parsers: NaN / NO_FIX GPS, Range limits, Humble-style Range, IMU, poses; never raise."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import pytest

from msg_defs import builders, parsers
from msg_defs.parsers import REASONS, Rejection, RejectionCounter
from msg_defs.types import RclpyTypes, RosbagsTypes, jazzy_typestore

RCLPY = RclpyTypes()
ROSBAGS = RosbagsTypes(jazzy_typestore())


def header(sec: int = 1, nanosec: int = 500_000_000, frame: str = 'f') -> SimpleNamespace:
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=frame)


def fix(**overrides: Any) -> Any:
    msg = builders.build_navsatfix(RCLPY, 10**9, 'gps_link', 29.6, -82.3, 10.0, (1, 1, 4))
    for name, value in overrides.items():
        if name == 'status':
            msg.status.status = value
        else:
            setattr(msg, name, value)
    return msg


@pytest.mark.parametrize(
    ('overrides', 'reason'),
    [
        ({'status': -1}, 'gps_no_fix'),
        ({'status': -2}, 'gps_no_fix'),
        ({'latitude': math.nan}, 'gps_nan'),
        ({'longitude': math.nan}, 'gps_nan'),
        ({'longitude': math.inf}, 'gps_nan'),
        ({'altitude': -math.inf}, 'gps_nan'),
        ({'latitude': 91.0}, 'gps_out_of_range'),
        ({'longitude': -180.5}, 'gps_out_of_range'),
    ],
)
def test_navsatfix_rejections(overrides: dict[str, Any], reason: str):
    """NO_FIX, NaN and impossible coordinates are refused with their reason."""
    result = parsers.parse_navsatfix(fix(**overrides))
    assert isinstance(result, Rejection) and result.reason == reason


def test_navsatfix_without_altitude_is_valid():
    """NavSatFix allows a NaN altitude (no altitude available): the fix stays usable."""
    result = parsers.parse_navsatfix(fix(altitude=math.nan))
    assert not isinstance(result, Rejection) and math.isnan(result.altitude)


def test_navsatfix_unknown_covariance():
    """COVARIANCE_TYPE_UNKNOWN gives no covariance diagonal."""
    assert parsers.parse_navsatfix(fix(position_covariance_type=0)).covariance_diag is None


def rng(value: float, lo: float = 0.02, hi: float = 0.1) -> Any:
    msg = builders.build_range(ROSBAGS, 0, 'ir', 0.05, lo, hi, 0.1)
    msg.range = value
    return msg


@pytest.mark.parametrize(
    ('value', 'lo', 'hi', 'reason'),
    [
        (math.nan, 0.02, 0.1, 'range_nan'),
        (0.2, 0.02, 0.1, 'range_outside_limits'),
        (0.01, 0.02, 0.1, 'range_outside_limits'),
        (0.05, 0.1, 0.02, 'range_limits_invalid'),
        (0.05, math.nan, 0.1, 'range_limits_invalid'),
        (0.05, -0.01, 0.1, 'range_limits_invalid'),
    ],
)
def test_range_rejections(value: float, lo: float, hi: float, reason: str):
    """NaN, finite-outside-limits and broken limits are refused; +/-inf are not."""
    msg = rng(value)
    msg.min_range, msg.max_range = lo, hi
    result = parsers.parse_range(msg)
    assert isinstance(result, Rejection) and result.reason == reason


@pytest.mark.parametrize(
    ('value', 'gamma'), [(math.inf, 0.0), (-math.inf, 1.0), (0.1, 0.0), (0.02, 1.0), (0.04, 0.75)]
)
def test_range_gamma(value: float, gamma: float):
    """REP 117 infinities and in-range readings map to the Khepera value."""
    result = parsers.parse_range(rng(value))
    assert not isinstance(result, Rejection)
    assert result.gamma == pytest.approx(gamma)


def test_range_clamp_mode():
    """clamp=True takes finite readings outside the limits as +/-inf (Webots e-puck style)."""
    above = parsers.parse_range(rng(0.2), clamp=True)
    below = parsers.parse_range(rng(0.01), clamp=True)
    assert (above.gamma, above.clamped, above.range) == (0.0, True, math.inf)
    assert (below.gamma, below.clamped) == (1.0, True)
    assert parsers.parse_range(rng(0.05), clamp=True).clamped is False


class HumbleRange:
    """A Humble sensor_msgs/Range: no `variance` attribute at all (reading it would raise)."""

    __slots__ = ('field_of_view', 'header', 'max_range', 'min_range', 'radiation_type', 'range')

    def __init__(self, value: float) -> None:
        self.header = header(frame='ps0')
        self.radiation_type = 1
        self.field_of_view = 0.1
        self.min_range = 0.0
        self.max_range = 0.0666
        self.range = value


def test_humble_range_accepted():
    """A Range without `variance` parses; so does a Humble rosbags message."""
    result = parsers.parse_range(HumbleRange(0.0333))
    assert not isinstance(result, Rejection)
    assert result.gamma == pytest.approx(0.5, abs=1e-3)
    assert result.stamp == 1.5 and result.frame_id == 'ps0'
    from rosbags.typesys import Stores, get_typestore

    humble = get_typestore(Stores.ROS2_HUMBLE)
    cls = humble.types['sensor_msgs/msg/Range']
    assert 'variance' not in cls.__dataclass_fields__
    Time = humble.types['builtin_interfaces/msg/Time']
    Header = humble.types['std_msgs/msg/Header']
    msg = cls(
        header=Header(stamp=Time(sec=3, nanosec=0), frame_id='ps1'),
        radiation_type=1,
        field_of_view=0.1,
        min_range=0.0,
        max_range=0.0666,
        range=math.inf,
    )
    raw = humble.serialize_cdr(msg, 'sensor_msgs/msg/Range')
    back = humble.deserialize_cdr(raw, 'sensor_msgs/msg/Range')
    assert parsers.parse_range(back).gamma == 0.0


def test_imu_rejections():
    """No orientation estimate, NaN and zero quaternions are refused."""
    msg = builders.build_imu(RCLPY, 0, 'imu_link', (0, 0, 0, 1), 0.01)
    msg.orientation_covariance[0] = -1.0
    assert parsers.parse_imu(msg).reason == 'imu_no_orientation'
    msg = builders.build_imu(RCLPY, 0, 'imu_link', (0, 0, 0, 1), 0.01)
    msg.orientation.z = math.nan
    assert parsers.parse_imu(msg).reason == 'imu_nan'
    msg.orientation.z = 0.0
    msg.orientation.w = 0.0
    assert parsers.parse_imu(msg).reason == 'imu_orientation_invalid'


def test_odometry_and_pose():
    """Odometry and PoseStamped give position and yaw; NaN is 'pose_nan'; zero quaternion no yaw."""
    q = builders.yaw_to_quaternion(-1.0)
    pose = RCLPY.Pose(
        position=RCLPY.Point(x=1.0, y=2.0, z=0.5),
        orientation=RCLPY.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    odom = RCLPY.Odometry()
    odom.header.frame_id = 'odom'
    odom.pose.pose = pose
    r = parsers.parse_odometry(odom)
    assert (r.x, r.y, r.z, r.frame_id) == (1.0, 2.0, 0.5, 'odom')
    assert r.yaw == pytest.approx(-1.0)
    stamped = RCLPY.PoseStamped(pose=pose)
    assert parsers.parse_pose_stamped(stamped).yaw == pytest.approx(-1.0)
    stamped.pose.orientation.w = 0.0
    stamped.pose.orientation.z = 0.0
    assert parsers.parse_pose_stamped(stamped).yaw is None
    stamped.pose.position.x = math.nan
    assert parsers.parse_pose_stamped(stamped).reason == 'pose_nan'


@pytest.mark.parametrize('nanosec', [-1, 1_000_000_000])
def test_invalid_stamp(nanosec: int):
    """A header stamp with nanosec outside [0, 1e9) is refused."""
    msg = HumbleRange(0.01)
    msg.header = header(nanosec=nanosec)
    assert parsers.parse_range(msg).reason == 'stamp_invalid'


@pytest.mark.parametrize(
    'parse',
    [
        parsers.parse_navsatfix,
        parsers.parse_range,
        parsers.parse_imu,
        parsers.parse_odometry,
        parsers.parse_pose_stamped,
        parsers.parse_detections,
        parsers.parse_ground_truth_markers,
    ],
)
@pytest.mark.parametrize('junk', [None, 3, 'text', SimpleNamespace(header=None)])
def test_parsers_never_raise(parse: Any, junk: Any):
    """Any object at all gives a Rejection with a known reason, never an exception."""
    result = parse(junk)
    assert isinstance(result, Rejection)
    assert result.reason in REASONS


def test_rejection_counter():
    """Counts by reason, sorted dict, total."""
    c = RejectionCounter()
    c.add(Rejection('gps_nan', 'x'))
    c.add('cloud_nan')
    c.add(Rejection('gps_nan', 'y'))
    assert c.count('gps_nan') == 2 and c.count('never') == 0
    assert c.as_dict() == {'cloud_nan': 1, 'gps_nan': 2}
    assert c.total == 3


def test_reasons_are_snake_case():
    """Reasons are short stable snake_case strings."""
    for reason in REASONS:
        assert reason.replace('_', '').isalpha() and reason == reason.lower()
