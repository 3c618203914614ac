"""Messages -> plain values, duck-typed over rclpy and rosbags messages; never raises.

Every parser returns a small NamedTuple, or a `Rejection(reason, detail)` that the caller
counts (`RejectionCounter`) and logs. Reasons are short, stable snake_case strings; the
full list is `REASONS`. The parsers read fields by name only, so they accept rclpy
messages, rosbags-deserialized messages of any distro (Humble's Range has no `variance`:
it is never read), and any object of the same shape. Array fields may be numpy arrays,
bytes, array.array or lists.
"""

from __future__ import annotations

import functools
import math
import operator
import struct
from collections.abc import Callable, Iterable
from typing import Any, Final, NamedTuple, ParamSpec, TypeVar

from msg_defs.markers import NS_DECOYS, NS_ENTRANCE, NS_OBSTACLES, NS_VICTIMS, Box, VictimShape
from msg_defs.pointcloud import (
    DETECTION_FIELDS,
    EXTENT_FIELDS,
    PointCloudError,
    field_names,
    unpack_points,
)

__all__ = [
    'REASONS',
    'TWIST_DEFAULT_FRAME',
    'CameraIntrinsics',
    'Detection',
    'DetectionCloud',
    'Fix',
    'GroundTruth',
    'ImuReading',
    'PoseReading',
    'RangeReading',
    'Rejection',
    'RejectionCounter',
    'TwistReading',
    'float32',
    'normalised_range',
    'parse_camera_info',
    'parse_detections',
    'parse_ground_truth_markers',
    'parse_imu',
    'parse_navsatfix',
    'parse_odometry',
    'parse_odometry_twist',
    'parse_pose_stamped',
    'parse_range',
    'quaternion_to_yaw',
    'stamp_ns',
    'stamp_seconds',
]

#: visualization_msgs/Marker.CYLINDER (the parsers read messages of either world, so no T).
MARKER_CYLINDER: Final = 3

REASONS: Final = {
    'malformed_message': 'a field is missing or of the wrong type (not the expected message)',
    'stamp_invalid': 'header stamp with negative seconds or nanosec outside [0, 1e9)',
    'gps_no_fix': 'NavSatFix status below STATUS_FIX (NO_FIX, UNKNOWN)',
    'gps_nan': 'NavSatFix latitude or longitude not finite',
    'gps_out_of_range': 'NavSatFix latitude outside [-90, 90] or longitude outside [-180, 180]',
    'range_nan': 'Range reading is NaN',
    'range_limits_invalid': 'Range min_range/max_range not finite, negative or min > max',
    'range_outside_limits': 'finite Range reading outside [min_range, max_range] (REP 117'
    ' says +inf / -inf there)',
    'imu_no_orientation': 'Imu with neither an orientation nor an angular velocity (both'
    ' covariances\' first element -1), or without the orientation imu_mode needs (assembler)',
    'imu_no_rate': "Imu without the angular velocity imu_mode 'rate' needs (assembler)",
    'imu_nan': 'Imu orientation not finite, or no orientation and angular_velocity.z not finite',
    'imu_orientation_invalid': 'Imu orientation quaternion of zero length',
    'pose_nan': 'Odometry / PoseStamped position or orientation not finite',
    'twist_nan': 'Odometry twist (linear x, y, angular z) not finite, where the twist is used',
    'cloud_layout': 'PointCloud2 sizes disagree (offsets, point_step, row_step, data length)',
    'cloud_fields': 'PointCloud2 lacks x, y, z, confidence as FLOAT32 count 1',
    'cloud_nan': 'PointCloud2 point with a non-finite coordinate or confidence',
    'confidence_out_of_range': 'detection confidence outside [0, 1]',
    'extent_invalid': 'PointCloud2 detection with an infinite or negative span or an infinite'
    ' top (NaN = not measured)',
    'detection_frame': 'Detection3DArray in a frame other than base_link, camera_link or'
    " camera_optical_frame, or a detection in another frame than its array's",
    'detection_invalid': 'Detection3DArray with a non-finite number, a negative box size, a'
    ' zero quaternion, a detection without any hypothesis or a box beyond float32'
    ' (msg_defs/detection3d.py)',
    'not_a_person': 'a detection larger than a person can be (span or top beyond the person'
    ' model, msg_defs.person; assembler, one per detection, the rest of the cloud is used)',
    'ground_truth_layout': 'ground-truth MarkerArray without the expected namespaces',
    'camera_info_invalid': 'CameraInfo that is no pinhole: image size or focal length not'
    ' positive, principal point off the image, K not 9 finite numbers',
    'no_pose': 'detections before any pose is known (assembler)',
    'no_yaw': 'projected victim mode without a yaw from the pose source or IMU (assembler)',
    'unknown_ir_sensor': 'Range for an IR key or index the assembler does not have',
    'observation_invalid': 'the core refused the observation (assembler)',
    'gps_outlier': 'fix gated out by the fused pose filter (Mahalanobis distance, assembler)',
    'yaw_outlier': 'IMU yaw gated out by the fused pose filter (assembler)',
    'heading_outlier': 'magnetometer heading gated out by the fused pose filter (a field'
    ' disturbed by steel; assembler)',
    'pose_filter': 'the fused pose filter refused the input (time backwards, bad covariance)',
}
"""Every rejection reason, with what it means."""


class Rejection(NamedTuple):
    """Why a message did not become data: a stable `reason` (see REASONS) and a `detail`."""

    reason: str
    detail: str


class RejectionCounter:
    """Rejections counted by reason; deterministic order (first seen) in `as_dict`."""

    __slots__ = ('_counts',)

    def __init__(self) -> None:
        self._counts: dict[str, int] = {}

    def __repr__(self) -> str:
        return f'RejectionCounter({self._counts!r})'

    def add(self, rejection: Rejection | str) -> None:
        """Count one rejection (a Rejection or its reason)."""
        reason = rejection if isinstance(rejection, str) else rejection.reason
        self._counts[reason] = self._counts.get(reason, 0) + 1

    def count(self, reason: str) -> int:
        """How many rejections had this reason."""
        return self._counts.get(reason, 0)

    def as_dict(self) -> dict[str, int]:
        """reason -> count, sorted by reason."""
        return dict(sorted(self._counts.items()))

    @property
    def total(self) -> int:
        """All rejections."""
        return sum(self._counts.values())

    def clear(self) -> None:
        """Forget every count."""
        self._counts.clear()


class Fix(NamedTuple):
    """A valid GNSS fix. `altitude` is NaN when the receiver gave none (NavSatFix allows it)."""

    latitude: float
    longitude: float
    altitude: float
    stamp: float
    frame_id: str
    covariance_diag: tuple[float, float, float] | None  # east, north, up m^2; None unknown


class RangeReading(NamedTuple):
    """A valid Range: the raw reading, its limits, and the Khepera-style value `gamma`.

    gamma in [0, 1]: 0 nothing in range (+inf), 1 touching (-inf or min_range),
    (max - r) / (max - min) in between. `clamped`: a finite reading outside the limits was
    taken as +/-inf (only with `clamp=True`).
    """

    range: float
    min_range: float
    max_range: float
    gamma: float
    stamp: float
    frame_id: str
    clamped: bool = False


class ImuReading(NamedTuple):
    """What an Imu gives the planar pose: yaw (rad, about +z, ENU) and the normalised
    quaternion (both None when orientation_covariance[0] is -1: no orientation), and the rate
    about z (rad/s; None when angular_velocity_covariance[0] is -1 or it is not finite)."""

    yaw: float | None
    quaternion: tuple[float, float, float, float] | None
    stamp: float
    frame_id: str
    yaw_variance: float = 0.0  # orientation_covariance[8], rad^2; 0 = not given
    rate: float | None = None  # angular_velocity.z
    rate_variance: float = 0.0  # angular_velocity_covariance[8], (rad/s)^2; 0 = not given


class PoseReading(NamedTuple):
    """A position (m) and yaw (rad; None when the orientation is the zero quaternion).

    `planar_cov`: the (x, y, yaw) block of the message's 6x6 covariance, row-major, or None
    when the message has no covariance (PoseStamped) or an all-zero one (unknown)."""

    x: float
    y: float
    z: float
    yaw: float | None
    stamp: float
    frame_id: str
    planar_cov: tuple[float, ...] | None = None


class TwistReading(NamedTuple):
    """The planar part of an Odometry's twist: vx, vy (m/s) and wz (rad/s) in `frame_id`
    (the message's child_frame_id, 'base_link' when empty, REP 105).

    `planar_cov`: the (vx, vy, wz) block of twist.covariance, row-major, or None when it is
    all zero (unknown, as for a pose: see csom_mapper/pipeline/twist_odometry.py)."""

    vx: float
    vy: float
    wz: float
    stamp: float
    frame_id: str
    planar_cov: tuple[float, ...] | None = None


class Detection(NamedTuple):
    """One detected person in the robot frame (m) with the detector's confidence, and its
    measured span and top (m, msg_defs.person) when the cloud has them (None: not
    measured)."""

    x: float
    y: float
    z: float
    confidence: float
    span: float | None = None
    top: float | None = None


class DetectionCloud(NamedTuple):
    """A parsed detection cloud; no points = looked and saw nobody."""

    points: tuple[Detection, ...]
    stamp: float
    frame_id: str


class CameraIntrinsics(NamedTuple):
    """The pinhole of a CameraInfo: image size (px) and K's focal lengths and principal point."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    stamp: float
    frame_id: str


class GroundTruth(NamedTuple):
    """The sim's ground truth read back from its MarkerArray."""

    obstacles: tuple[Box, ...]
    victims: tuple[VictimShape, ...]
    entrance: tuple[float, float, float]
    decoys: tuple[Box | VictimShape, ...] = ()


class _Reject(Exception):
    """Internal: unwinds a parser to its guard with a Rejection."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(reason, detail)
        self.rejection = Rejection(reason, detail)


_P = ParamSpec('_P')
_R = TypeVar('_R')


def _guarded(func: Callable[_P, _R]) -> Callable[_P, _R | Rejection]:
    """Turn _Reject into its Rejection and any other error into 'malformed_message'."""

    @functools.wraps(func)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R | Rejection:
        try:
            return func(*args, **kwargs)
        except _Reject as exc:
            return exc.rejection
        except PointCloudError as exc:
            return Rejection(exc.reason, exc.detail)
        except Exception as exc:  # a callback must never raise on bad data
            return Rejection('malformed_message', f'{type(exc).__name__}: {exc}')

    return wrapper


# -- shared pieces ----------------------------------------------------------------------------


def stamp_ns(header: Any) -> int:
    """A header's stamp in integer nanoseconds (raises ValueError on an invalid stamp)."""
    stamp = header.stamp
    sec = int(stamp.sec)
    nanosec = int(stamp.nanosec)
    if -2**31 <= sec < 2**31 and 0 <= nanosec < 1_000_000_000:  # Time.sec is an int32
        return sec * 1_000_000_000 + nanosec
    if not -2**31 <= sec < 2**31:
        raise ValueError(f'sec {sec} outside the int32 range')
    raise ValueError(f'nanosec {nanosec} outside [0, 1e9)')


def stamp_seconds(header: Any) -> float:
    """A header's stamp in seconds (float)."""
    return stamp_ns(header) * 1e-9


def _stamp(msg: Any) -> tuple[float, str]:
    header = msg.header
    try:
        seconds = stamp_ns(header) * 1e-9  # stamp_seconds, inlined (a call per message)
    except ValueError as exc:
        raise _Reject('stamp_invalid', str(exc)) from None
    if seconds < 0.0:
        raise _Reject('stamp_invalid', f'negative stamp {seconds} s')
    return seconds, str(header.frame_id)


_F32: Final = struct.Struct('<f')


def float32(value: float) -> float:
    """`value` rounded to float32, as the wire carries a float32 field.

    An rclpy message built in this process keeps the Python float it was given; the same
    message after DDS or a bag carries the float32. Parsers round float32 fields, so live,
    in-process and offline paths see the very same numbers.
    """
    try:
        return _F32.unpack(_F32.pack(value))[0]
    except OverflowError:
        return math.copysign(math.inf, value)


_F32X3: Final = struct.Struct('<3f')


def _float32s(a: float, b: float, c: float) -> tuple[float, float, float]:
    """`float32` of three values in one round trip (each alone when one overflows)."""
    try:
        return _F32X3.unpack(_F32X3.pack(a, b, c))
    except OverflowError:
        return float32(a), float32(b), float32(c)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """The yaw (rad, about +z) of a quaternion, which need not be normalised."""
    return math.atan2(2.0 * (w * z + x * y), (w * w + x * x) - (y * y + z * z))


def normalised_range(value: float, min_range: float, max_range: float) -> float:
    """The Khepera-style reading of a REP 117 range: +inf -> 0, -inf -> 1, else (max-r)/span.

    Values outside [min, max] clip to [0, 1]; NaN is the caller's to refuse.
    """
    if value == math.inf:
        return 0.0
    if value == -math.inf:
        return 1.0
    gamma = (max_range - value) / (max_range - min_range)
    return min(1.0, max(0.0, gamma))


def _quaternion(q: Any, reason: str) -> tuple[float, float, float, float] | None:
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    isfinite = math.isfinite
    if not (isfinite(x) and isfinite(y) and isfinite(z) and isfinite(w)):
        raise _Reject(reason, f'orientation ({x}, {y}, {z}, {w})')
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm < 1e-9:
        return None
    return (x / norm, y / norm, z / norm, w / norm)


# -- sensors ----------------------------------------------------------------------------------


@_guarded
def parse_navsatfix(msg: Any) -> Fix:
    """sensor_msgs/NavSatFix -> Fix | Rejection ('gps_no_fix', 'gps_nan', 'gps_out_of_range')."""
    stamp, frame_id = _stamp(msg)
    status = int(msg.status.status)
    if status < 0:
        raise _Reject('gps_no_fix', f'status {status}')
    lat = float(msg.latitude)
    lon = float(msg.longitude)
    alt = float(msg.altitude)
    if not (math.isfinite(lat) and math.isfinite(lon)) or math.isinf(alt):
        raise _Reject('gps_nan', f'lat {lat}, lon {lon}, alt {alt}')
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise _Reject('gps_out_of_range', f'lat {lat}, lon {lon}')
    cov_diag: tuple[float, float, float] | None = None
    if int(msg.position_covariance_type) != 0:  # COVARIANCE_TYPE_UNKNOWN
        cov = msg.position_covariance
        cov_diag = (float(cov[0]), float(cov[4]), float(cov[8]))
    return Fix(lat, lon, alt, stamp, frame_id, cov_diag)


@_guarded
def parse_range(msg: Any, *, clamp: bool = False) -> RangeReading:
    """sensor_msgs/Range -> RangeReading | Rejection.

    Rejections: 'range_nan', 'range_limits_invalid', and 'range_outside_limits' for a finite
    reading outside [min_range, max_range] (REP 117 wants +inf / -inf there). With `clamp`,
    such a reading is taken as +inf above max and -inf below min instead (robots that do not
    follow REP 117, such as the Webots e-puck, report the raw distance). `variance` is never
    read (Humble has none). The float32 fields are rounded to float32 first (see `float32`).
    """
    stamp, frame_id = _stamp(msg)
    value, lo, hi = _float32s(float(msg.range), float(msg.min_range), float(msg.max_range))
    if math.isnan(value):
        raise _Reject('range_nan', f'range NaN in frame {frame_id!r}')
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0.0 or hi <= lo:
        raise _Reject('range_limits_invalid', f'min_range {lo}, max_range {hi}')
    clamped = False
    if math.isfinite(value) and not lo <= value <= hi:
        if not clamp:
            raise _Reject(
                'range_outside_limits', f'range {value} outside [{lo}, {hi}] in {frame_id!r}'
            )
        value = math.inf if value > hi else -math.inf
        clamped = True
    return RangeReading(value, lo, hi, normalised_range(value, lo, hi), stamp, frame_id, clamped)


@_guarded
def parse_imu(msg: Any) -> ImuReading:
    """sensor_msgs/Imu -> ImuReading | Rejection ('imu_no_orientation', 'imu_nan',
    'imu_orientation_invalid').

    A covariance whose first element is -1 means that field is not given (sensor_msgs/Imu): an
    IMU without orientation (a bare gyro) still gives its rate about z. A rate that is not
    finite is not given, unless it is all the message has ('imu_nan').
    """
    stamp, frame_id = _stamp(msg)
    rate: float | None = None
    rate_var = 0.0
    if float(msg.angular_velocity_covariance[0]) != -1.0:
        rate = float(msg.angular_velocity.z)
        rate_var = float(msg.angular_velocity_covariance[8])
        rate_var = rate_var if math.isfinite(rate_var) and rate_var > 0.0 else 0.0
        if not math.isfinite(rate):
            rate = None
    if float(msg.orientation_covariance[0]) == -1.0:
        if rate is None:
            if float(msg.angular_velocity_covariance[0]) != -1.0:
                raise _Reject('imu_nan', f'no orientation, angular_velocity.z '
                              f'{float(msg.angular_velocity.z)}')
            raise _Reject('imu_no_orientation', 'orientation_covariance[0] == -1 and '
                          'angular_velocity_covariance[0] == -1')
        return ImuReading(None, None, stamp, frame_id, 0.0, rate, rate_var)
    q = _quaternion(msg.orientation, 'imu_nan')
    if q is None:
        raise _Reject('imu_orientation_invalid', 'zero quaternion')
    yaw_var = float(msg.orientation_covariance[8])
    yaw_var = yaw_var if math.isfinite(yaw_var) and yaw_var > 0.0 else 0.0
    return ImuReading(quaternion_to_yaw(*q), q, stamp, frame_id, yaw_var, rate, rate_var)


#: Indices of x, y and yaw in a 6x6 pose covariance (x, y, z, roll, pitch, yaw).
_PLANAR = (0, 1, 5)
#: Their 3 x 3 block's indices in the row-major 6 x 6 covariance.
_planar_items = operator.itemgetter(*(6 * a + b for a in _PLANAR for b in _PLANAR))


#: The frame a twist is in when child_frame_id is empty (REP 105: the body frame).
TWIST_DEFAULT_FRAME: Final = 'base_link'


def _planar_block(covariance: Any) -> tuple[float, ...] | None:
    """The (x, y, yaw) block of a 6x6 covariance, None when all zero or not finite."""
    block = tuple(map(float, _planar_items(covariance)))
    # any() of finite floats is any(v != 0.0): -0.0 and 0.0 are false
    if all(map(math.isfinite, block)) and any(block):
        return block
    return None


def _pose(pose: Any, stamp: float, frame_id: str,
          covariance: Any = None) -> PoseReading:
    p = pose.position
    x, y, z = float(p.x), float(p.y), float(p.z)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise _Reject('pose_nan', f'position ({x}, {y}, {z})')
    q = _quaternion(pose.orientation, 'pose_nan')
    yaw = None if q is None else quaternion_to_yaw(*q)
    planar = None if covariance is None else _planar_block(covariance)
    return PoseReading(x, y, z, yaw, stamp, frame_id, planar)


@_guarded
def parse_odometry(msg: Any) -> PoseReading:
    """nav_msgs/Odometry -> PoseReading | Rejection ('pose_nan'); frame is header.frame_id;
    the (x, y, yaw) block of pose.covariance as `planar_cov` (None when all zero)."""
    stamp, frame_id = _stamp(msg)
    return _pose(msg.pose.pose, stamp, frame_id, msg.pose.covariance)


@_guarded
def parse_odometry_twist(msg: Any) -> TwistReading:
    """nav_msgs/Odometry's twist -> TwistReading | Rejection ('twist_nan'); its frame is
    child_frame_id ('base_link' when empty), the (vx, vy, wz) block of twist.covariance as
    `planar_cov` (None when all zero). Read only where the twist is used: a driver that
    leaves it NaN loses nothing where the pose is taken."""
    stamp, _ = _stamp(msg)
    linear, angular = msg.twist.twist.linear, msg.twist.twist.angular
    vx, vy, wz = float(linear.x), float(linear.y), float(angular.z)
    if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(wz)):
        raise _Reject('twist_nan', f'twist ({vx}, {vy}, {wz})')
    frame = str(msg.child_frame_id).lstrip('/') or TWIST_DEFAULT_FRAME
    return TwistReading(vx, vy, wz, stamp, frame, _planar_block(msg.twist.covariance))


@_guarded
def parse_pose_stamped(msg: Any) -> PoseReading:
    """geometry_msgs/PoseStamped -> PoseReading | Rejection ('pose_nan')."""
    stamp, frame_id = _stamp(msg)
    return _pose(msg.pose, stamp, frame_id)


@_guarded
def parse_detections(msg: Any) -> DetectionCloud:
    """sensor_msgs/PointCloud2 of detections -> DetectionCloud | Rejection.

    Rejections: 'cloud_layout', 'cloud_fields' (see msg_defs.pointcloud.unpack_points),
    'cloud_nan' (any non-finite value), 'confidence_out_of_range', 'extent_invalid'. The
    whole cloud is refused on any bad point: a detector that emits NaN is not to be trusted
    for the rest. A cloud with the fields span and top (msg_defs.person) gives them to
    each detection, a NaN there meaning not measured (None); without them both are None.
    """
    stamp, frame_id = _stamp(msg)
    values = unpack_points(msg, DETECTION_FIELDS)
    names = field_names(msg)
    extents = (unpack_points(msg, EXTENT_FIELDS).tolist()
               if all(n in names for n in EXTENT_FIELDS) and len(values) else None)
    points: list[Detection] = []
    for i, (x, y, z, c) in enumerate(values.tolist()):
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(c)):
            raise _Reject('cloud_nan', f'point {i} = ({x}, {y}, {z}, {c})')
        if not 0.0 <= c <= 1.0:
            raise _Reject('confidence_out_of_range', f'point {i} confidence {c}')
        span: float | None = None
        top: float | None = None
        if extents is not None:
            span, top = extents[i]
            if math.isinf(span) or span < 0.0 or math.isinf(top):
                raise _Reject('extent_invalid', f'point {i} span {span}, top {top}')
            span = None if math.isnan(span) else span
            top = None if math.isnan(top) else top
        points.append(Detection(x, y, z, c, span, top))
    return DetectionCloud(tuple(points), stamp, frame_id)


@_guarded
def parse_camera_info(msg: Any) -> CameraIntrinsics:
    """sensor_msgs/CameraInfo -> CameraIntrinsics | Rejection ('camera_info_invalid').

    Only the pinhole is read (width, height, K): the view's frustum. Distortion, binning and
    ROI are not applied (the full image of an undistorted camera, as the sim's).
    """
    stamp, frame_id = _stamp(msg)
    width, height = int(msg.width), int(msg.height)
    k = [float(v) for v in msg.k]
    if len(k) != 9 or not all(math.isfinite(v) for v in k):
        raise _Reject('camera_info_invalid', f'K must be 9 finite numbers, got {k}')
    fx, cx, fy, cy = k[0], k[2], k[4], k[5]
    if width < 1 or height < 1 or fx <= 0.0 or fy <= 0.0:
        raise _Reject('camera_info_invalid', f'{width} x {height} px, fx {fx}, fy {fy}')
    if not (-0.5 < cx < width - 0.5 and -0.5 < cy < height - 0.5):
        raise _Reject('camera_info_invalid',
                      f'principal point ({cx}, {cy}) off the {width} x {height} image')
    return CameraIntrinsics(width, height, fx, fy, cx, cy, stamp, frame_id)


def _xyz(v: Any) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))


@_guarded
def parse_ground_truth_markers(msg: Any) -> GroundTruth:
    """visualization_msgs/MarkerArray from `build_ground_truth_markers` -> GroundTruth.

    Obstacles from ns 'obstacles' (CUBE: centre, scale as size, orientation), victims from
    ns 'victims' (CYLINDER: centre, radius = scale.x / 2, height = scale.z), decoys from ns
    'decoys' (a CUBE as a Box, a CYLINDER as a VictimShape), each sorted by marker id; the
    entrance from ns 'entrance'. 'ground_truth_layout' when it has none.
    """
    obstacles: list[tuple[int, Box]] = []
    victims: list[tuple[int, VictimShape]] = []
    decoys: list[tuple[int, Box | VictimShape]] = []
    entrance: tuple[float, float, float] | None = None
    markers: Iterable[Any] = msg.markers
    for m in markers:
        centre = _xyz(m.pose.position)
        if m.ns == NS_OBSTACLES:
            q = m.pose.orientation
            quat = (float(q.x), float(q.y), float(q.z), float(q.w))
            box = Box(centre, _xyz(m.scale), quaternion_to_yaw(*quat), quat)
            obstacles.append((int(m.id), box))
        elif m.ns == NS_VICTIMS:
            shape = VictimShape(centre, float(m.scale.x) / 2.0, float(m.scale.z))
            victims.append((int(m.id), shape))
        elif m.ns == NS_DECOYS:
            decoys.append((int(m.id), _decoy_shape(m, centre)))
        elif m.ns == NS_ENTRANCE:
            entrance = centre
    if entrance is None:
        raise _Reject('ground_truth_layout', "no marker in namespace 'entrance'")
    return GroundTruth(
        tuple(b for _, b in sorted(obstacles, key=lambda t: t[0])),
        tuple(v for _, v in sorted(victims, key=lambda t: t[0])),
        entrance,
        tuple(d for _, d in sorted(decoys, key=lambda t: t[0])),
    )


def _decoy_shape(m: Any, centre: tuple[float, float, float]) -> Box | VictimShape:
    """A decoy marker as the builder's shape: a CYLINDER a VictimShape, anything else a Box."""
    if int(m.type) == MARKER_CYLINDER:
        return VictimShape(centre, float(m.scale.x) / 2.0, float(m.scale.z))
    q = m.pose.orientation
    quat = (float(q.x), float(q.y), float(q.z), float(q.w))
    return Box(centre, _xyz(m.scale), quaternion_to_yaw(*quat), quat)
