"""Pure functions from sensor data to ROS messages, for either world (the RViz markers of the
map and the ground truth are msg_defs.markers).

Each builder takes a message namespace `T` first (`RclpyTypes()` or `RosbagsTypes(store)`,
see msg_defs.types) and passes every field by keyword, so the same call makes an rclpy
message for a publisher or a rosbags message for a bag writer. Stamps are integer
nanoseconds (the sim's clock), frames come from msg_defs.contract. Builders fail fast with
ValueError on arguments that would make an invalid message (NaN position, ...); they are
called by our own code, so a bad argument is a bug, not data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

from msg_defs.pointcloud import detection_fields, pack_points
from msg_defs.types import MessageTypes

__all__ = [
    'UNUSED_VARIANCE',
    'build_camera_info',
    'build_clock',
    'build_detections',
    'build_header',
    'build_imu',
    'build_navsatfix',
    'build_odometry',
    'build_path',
    'build_point',
    'build_pose_stamped',
    'build_pose_with_covariance',
    'build_quaternion',
    'build_range',
    'build_time',
    'build_vector3',
    'check_finite',
    'pinhole_intrinsics',
    'yaw_to_quaternion',
]


# -- basics -----------------------------------------------------------------------------------


def check_finite(name: str, *values: float) -> None:
    """ValueError naming `name` unless every value is finite."""
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f'{name} must be finite, got {values}')


def build_time(T: MessageTypes, stamp_ns: int) -> Any:
    """builtin_interfaces/Time from integer nanoseconds (>= 0)."""
    stamp_ns = int(stamp_ns)
    if stamp_ns < 0:
        raise ValueError(f'stamp must be >= 0 ns, got {stamp_ns}')
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return T.Time(sec=sec, nanosec=nanosec)


def build_header(T: MessageTypes, stamp_ns: int, frame_id: str) -> Any:
    """std_msgs/Header with a stamp in integer nanoseconds."""
    return T.Header(stamp=build_time(T, stamp_ns), frame_id=str(frame_id))


def build_clock(T: MessageTypes, stamp_ns: int) -> Any:
    """rosgraph_msgs/Clock for sim time `stamp_ns`."""
    return T.Clock(clock=build_time(T, stamp_ns))


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The (x, y, z, w) quaternion of a rotation by `yaw` radians about +z."""
    half = 0.5 * yaw
    return (0.0, 0.0, math.sin(half), math.cos(half))


def build_point(T: MessageTypes, p: Sequence[float]) -> Any:
    """geometry_msgs/Point of (x, y, z)."""
    return T.Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def build_quaternion(T: MessageTypes, q: Sequence[float]) -> Any:
    """geometry_msgs/Quaternion of (x, y, z, w)."""
    return T.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def build_vector3(T: MessageTypes, v: Sequence[float]) -> Any:
    """geometry_msgs/Vector3 of (x, y, z)."""
    return T.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _diag9(T: MessageTypes, diag: Sequence[float]) -> Any:
    if len(diag) != 3:
        raise ValueError(f'a covariance diagonal has 3 values, got {len(diag)}')
    d0, d1, d2 = (float(v) for v in diag)
    return T.float64_array((d0, 0.0, 0.0, 0.0, d1, 0.0, 0.0, 0.0, d2))


# -- sensors ----------------------------------------------------------------------------------


def build_navsatfix(
    T: MessageTypes,
    stamp_ns: int,
    frame_id: str,
    lat: float,
    lon: float,
    alt: float,
    covariance_diag: Sequence[float],
    status_ok: bool = True,
) -> Any:
    """sensor_msgs/NavSatFix, GPS service, covariance DIAGONAL_KNOWN (east, north, up m^2).

    `status_ok=False` gives STATUS_NO_FIX (what the sim sends when the fix is invalid).
    """
    check_finite('lat/lon/alt', lat, lon, alt)
    status = T.NavSatStatus(
        status=T.NavSatStatus.STATUS_FIX if status_ok else T.NavSatStatus.STATUS_NO_FIX,
        service=T.NavSatStatus.SERVICE_GPS,
    )
    return T.NavSatFix(
        header=build_header(T, stamp_ns, frame_id),
        status=status,
        latitude=float(lat),
        longitude=float(lon),
        altitude=float(alt),
        position_covariance=_diag9(T, covariance_diag),
        position_covariance_type=T.NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN,
    )


UNUSED_VARIANCE: Final = 1e6
"""Variance of an axis a message does not measure (z, roll, pitch of planar odometry): large,
not 0, so a filter such as robot_localization does not take it as exact."""
# Indices of x, y, yaw in the 6 x 6 covariances (x, y, z, roll, pitch, yaw) of ROS messages.
_PLANAR: Final = (0, 1, 5)


def _covariance6(T: MessageTypes, planar: Sequence[float], axes: Sequence[int],
                 unused_variance: float) -> Any:
    """A 6 x 6 row-major covariance with the n x n block `planar` on `axes`, the unused
    variance on the other diagonal entries, and 0 elsewhere."""
    n = len(axes)
    if len(planar) != n * n:
        raise ValueError(f'a {n} x {n} covariance has {n * n} values, got {len(planar)}')
    check_finite('covariance', *planar)
    cov = [0.0] * 36
    for i in range(6):
        cov[7 * i] = float(unused_variance)
    for i, a in enumerate(axes):
        for j, b in enumerate(axes):
            cov[6 * a + b] = float(planar[n * i + j])
    return T.float64_array(cov)


def build_odometry(
    T: MessageTypes,
    stamp_ns: int,
    frame_id: str,
    child_frame_id: str,
    x: float,
    y: float,
    yaw: float,
    pose_covariance: Sequence[float],
    linear: float,
    angular: float,
    twist_covariance: Sequence[float],
    *,
    unused_variance: float = UNUSED_VARIANCE,
) -> Any:
    """nav_msgs/Odometry of a planar robot (REP 105 frames, REP 103 units).

    The pose (x, y m, yaw rad) is in `frame_id` ('odom'), the twist (`linear` m/s ahead,
    `angular` rad/s about z) in `child_frame_id` ('base_link'). `pose_covariance` is the
    3 x 3 (x, y, yaw) and `twist_covariance` the 2 x 2 (vx, wz) block, row-major; z, roll
    and pitch (and vy, vz, wx, wy) get `unused_variance`.
    """
    check_finite('odometry pose/twist', x, y, yaw, linear, angular)
    pose = T.Pose(position=build_point(T, (x, y, 0.0)),
                  orientation=build_quaternion(T, yaw_to_quaternion(yaw)))
    twist = T.Twist(linear=build_vector3(T, (linear, 0.0, 0.0)),
                    angular=build_vector3(T, (0.0, 0.0, angular)))
    return T.Odometry(
        header=build_header(T, stamp_ns, frame_id),
        child_frame_id=str(child_frame_id),
        pose=T.PoseWithCovariance(
            pose=pose, covariance=_covariance6(T, pose_covariance, _PLANAR, unused_variance)),
        twist=T.TwistWithCovariance(
            twist=twist, covariance=_covariance6(T, twist_covariance, (0, 5), unused_variance)),
    )


def build_pose_with_covariance(
    T: MessageTypes,
    stamp_ns: int,
    frame_id: str,
    x: float,
    y: float,
    yaw: float,
    cov3: Sequence[Sequence[float]],
    *,
    unused_variance: float = UNUSED_VARIANCE,
) -> Any:
    """geometry_msgs/PoseWithCovarianceStamped of a planar pose estimate (the mapper's).

    The pose (x, y m, yaw rad) is in `frame_id` ('map') on the ground plane; `cov3` is the
    3 x 3 covariance of (x, y, yaw) as rows (PoseEstimate.cov), placed on the x, y and yaw
    axes of the 6 x 6 (indices 0, 1, 5); z, roll and pitch get `unused_variance`.
    """
    check_finite('pose', x, y, yaw)
    rows = [list(row) for row in cov3]
    if len(rows) != 3 or any(len(row) != 3 for row in rows):
        raise ValueError(f'cov3 must be 3 rows of 3 values, got {cov3!r}')
    pose = T.Pose(position=build_point(T, (x, y, 0.0)),
                  orientation=build_quaternion(T, yaw_to_quaternion(yaw)))
    return T.PoseWithCovarianceStamped(
        header=build_header(T, stamp_ns, frame_id),
        pose=T.PoseWithCovariance(
            pose=pose, covariance=_covariance6(T, [v for row in rows for v in row], _PLANAR,
                                               unused_variance)),
    )


def build_pose_stamped(T: MessageTypes, stamp_ns: int, frame_id: str, x: float, y: float,
                       yaw: float) -> Any:
    """geometry_msgs/PoseStamped of a planar pose (x, y m, yaw rad) on the ground plane."""
    check_finite('pose', x, y, yaw)
    return T.PoseStamped(header=build_header(T, stamp_ns, frame_id),
                         pose=T.Pose(position=build_point(T, (x, y, 0.0)),
                                     orientation=build_quaternion(T, yaw_to_quaternion(yaw))))


def build_path(T: MessageTypes, stamp_ns: int, frame_id: str,
               points: Sequence[Sequence[float]]) -> Any:
    """nav_msgs/Path through planar points (x, y m): each pose faces the next point (the
    last faces as the one before it), all stamped alike."""
    yaws: list[float] = []
    for k, p in enumerate(points):
        q = points[k + 1] if k + 1 < len(points) else None
        if q is not None and (q[0], q[1]) != (p[0], p[1]):
            yaws.append(math.atan2(q[1] - p[1], q[0] - p[0]))
        else:
            yaws.append(yaws[-1] if yaws else 0.0)
    poses = [build_pose_stamped(T, stamp_ns, frame_id, float(p[0]), float(p[1]), yaw)
             for p, yaw in zip(points, yaws, strict=True)]
    return T.get('nav_msgs/msg/Path')(header=build_header(T, stamp_ns, frame_id), poses=poses)


def build_range(
    T: MessageTypes,
    stamp_ns: int,
    frame_id: str,
    range_m: float | None,
    min_range: float,
    max_range: float,
    fov: float,
    variance: float = 0.0,
) -> Any:
    """sensor_msgs/Range, INFRARED, with REP 117 semantics applied to `range_m`.

    `range_m` None (no hit) or above max_range gives +inf; below min_range gives -inf;
    an explicit +/-inf is kept. NaN is refused (a sensor model bug).
    """
    check_finite('min_range/max_range/fov', min_range, max_range, fov)
    if not 0.0 <= min_range < max_range:
        raise ValueError(f'need 0 <= min_range < max_range, got {min_range}, {max_range}')
    if range_m is None:
        value = math.inf
    else:
        value = float(range_m)
        if math.isnan(value):
            raise ValueError('range must not be NaN (use None or +inf for no hit)')
        if value > max_range:
            value = math.inf
        elif value < min_range:
            value = -math.inf
    return T.Range(
        header=build_header(T, stamp_ns, frame_id),
        radiation_type=T.Range.INFRARED,
        field_of_view=float(fov),
        min_range=float(min_range),
        max_range=float(max_range),
        range=value,
        variance=float(variance),
    )


def build_imu(
    T: MessageTypes,
    stamp_ns: int,
    frame_id: str,
    quaternion: Sequence[float],
    orientation_var_yaw: float,
    *,
    orientation_var_roll_pitch: float = 1e-6,
    angular_velocity: Sequence[float] | None = None,
    angular_velocity_var: float = 0.0,
    linear_acceleration: Sequence[float] | None = None,
    linear_acceleration_var: float = 0.0,
) -> Any:
    """sensor_msgs/Imu with orientation (x, y, z, w) and a diagonal orientation covariance.

    An absent angular velocity or linear acceleration is sent as zeros with covariance[0]
    = -1, which sensor_msgs/Imu defines as 'no estimate'.
    """
    if len(quaternion) != 4:
        raise ValueError(f'quaternion must be (x, y, z, w), got {quaternion!r}')
    check_finite('quaternion', *quaternion)
    unknown = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if angular_velocity is None:
        angular_velocity = (0.0, 0.0, 0.0)
        av_cov = T.float64_array(unknown)
    else:
        av_cov = _diag9(T, (angular_velocity_var,) * 3)
    if linear_acceleration is None:
        linear_acceleration = (0.0, 0.0, 0.0)
        la_cov = T.float64_array(unknown)
    else:
        la_cov = _diag9(T, (linear_acceleration_var,) * 3)
    rp = orientation_var_roll_pitch
    return T.Imu(
        header=build_header(T, stamp_ns, frame_id),
        orientation=build_quaternion(T, quaternion),
        orientation_covariance=_diag9(T, (rp, rp, orientation_var_yaw)),
        angular_velocity=build_vector3(T, angular_velocity),
        angular_velocity_covariance=av_cov,
        linear_acceleration=build_vector3(T, linear_acceleration),
        linear_acceleration_covariance=la_cov,
    )


def build_detections(
    T: MessageTypes, stamp_ns: int, frame_id: str, points: Sequence[Sequence[float]]
) -> Any:
    """sensor_msgs/PointCloud2 of detections: fields x, y, z, confidence (FLOAT32), 16 bytes a
    point, little endian, height 1, dense. Points of six values (x, y, z, confidence, span,
    top: a detector that measured each detection's size, msg_defs.person) add the fields
    span and top, 24 bytes a point; every point must then have them. An empty list gives an
    empty cloud with the four fields (looked and saw nobody).
    """
    extent = bool(points) and len(points[0]) == 6
    for i, p in enumerate(points):
        if len(p) != (6 if extent else 4):
            raise ValueError(f'point {i} must be (x, y, z, confidence) or, in every point, '
                             f'(x, y, z, confidence, span, top), got {p!r}')
        check_finite(f'point {i}', *p)
        if not 0.0 <= p[3] <= 1.0:
            raise ValueError(f'point {i} confidence must be in [0, 1], got {p[3]}')
        if extent and p[4] < 0.0:
            raise ValueError(f'point {i} span must be >= 0 m, got {p[4]}')
    fields = [
        T.PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
        for f in detection_fields(extent=extent)
    ]
    n = len(points)
    step = 4 * len(fields)
    return T.PointCloud2(
        header=build_header(T, stamp_ns, frame_id),
        height=1,
        width=n,
        fields=fields,
        is_bigendian=False,
        point_step=step,
        row_step=step * n,
        data=T.uint8_array(pack_points(points, extent=extent)),
        is_dense=True,
    )


def pinhole_intrinsics(width: int, height: int, hfov: float) -> tuple[float, float, float]:
    """(f, cx, cy) in pixels of a square-pixel pinhole with horizontal field of view `hfov` rad.

    f = (width / 2) / tan(hfov / 2); the principal point is the image centre in the
    CameraInfo convention (pixel centres at integers): ((width - 1) / 2, (height - 1) / 2).
    """
    if width < 1 or height < 1:
        raise ValueError(f'image size must be positive, got {width} x {height}')
    if not 0.0 < hfov < math.pi:
        raise ValueError(f'horizontal field of view must be in (0, pi) rad, got {hfov}')
    f = (width / 2.0) / math.tan(hfov / 2.0)
    return f, (width - 1) / 2.0, (height - 1) / 2.0


def build_camera_info(T: MessageTypes, stamp_ns: int, frame_id: str, width: int, height: int,
                      hfov: float) -> Any:
    """sensor_msgs/CameraInfo of an ideal camera: `width` x `height` pixels, horizontal field
    of view `hfov` rad, no distortion ('plumb_bob', D all 0), R identity, P = [K | 0], full
    image (no binning, no ROI). The vertical field of view follows from f and the height.
    """
    f, cx, cy = pinhole_intrinsics(int(width), int(height), float(hfov))
    return T.CameraInfo(
        header=build_header(T, stamp_ns, frame_id),
        height=int(height),
        width=int(width),
        distortion_model='plumb_bob',
        d=T.float64_sequence((0.0,) * 5),
        k=T.float64_array((f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0)),
        r=T.float64_array((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)),
        p=T.float64_array((f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0)),
        binning_x=0,
        binning_y=0,
        roi=T.RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )
