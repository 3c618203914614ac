"""Pure functions from sensor data and map state to ROS messages, for either world.

Each builder takes a message namespace `T` first (`RclpyTypes()` or `RosbagsTypes(store)`,
see msg_defs.types) and passes every field by keyword, so the same call makes an rclpy
message for a publisher or a rosbags message for a bag writer. Stamps are integer
nanoseconds (the sim's clock), frames come from msg_defs.contract. Builders fail fast with
ValueError on arguments that would make an invalid message (NaN position, ...); they are
called by our own code, so a bad argument is a bug, not data.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, Final, NamedTuple

from msg_defs import contract
from msg_defs.pointcloud import detection_fields, pack_points
from msg_defs.types import MessageTypes

__all__ = [
    'DARK_GREY',
    'EDGE_COLOUR',
    'ENTRANCE_COLOUR',
    'LIGHT_GREY',
    'OBSTACLE_COLOUR',
    'UNUSED_VARIANCE',
    'Box',
    'Colour',
    'VictimShape',
    'build_camera_info',
    'build_clock',
    'build_detections',
    'build_ground_truth_markers',
    'build_header',
    'build_imu',
    'build_map_markers',
    'build_navsatfix',
    'build_odometry',
    'build_pose_with_covariance',
    'build_range',
    'build_time',
    'pinhole_intrinsics',
    'yaw_to_quaternion',
]


class Colour(NamedTuple):
    """An RGBA colour, components in [0, 1]."""

    r: float
    g: float
    b: float
    a: float = 1.0


LIGHT_GREY: Final = Colour(0.8, 0.8, 0.8)
"""Waypoints in the map and victims in the ground truth (the paper's light grey cylinders)."""
DARK_GREY: Final = Colour(0.25, 0.25, 0.25)
"""Victim nodes in the map."""
EDGE_COLOUR: Final = Colour(0.2, 0.45, 0.9, 0.9)
OBSTACLE_COLOUR: Final = Colour(0.55, 0.4, 0.3, 0.9)
ENTRANCE_COLOUR: Final = Colour(0.1, 0.8, 0.2, 0.9)
TEXT_COLOUR: Final = Colour(1.0, 1.0, 1.0)

# Marker namespaces; the ground-truth parser reads obstacles and victims back by these.
NS_OBSTACLES: Final = 'obstacles'
NS_VICTIMS: Final = 'victims'
NS_DECOYS: Final = 'decoys'
NS_ENTRANCE: Final = 'entrance'
NS_WAYPOINT_NODES: Final = 'csom_waypoints'
NS_VICTIM_NODES: Final = 'csom_victims'
NS_EDGES: Final = 'csom_edges'
NS_LABELS: Final = 'csom_labels'


class Box(NamedTuple):
    """An obstacle as the ground truth draws it: centre (m), full size (m), yaw (rad).

    `orientation` (quaternion x, y, z, w), when given, overrides `yaw` (tilted slabs).
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    orientation: tuple[float, float, float, float] | None = None


class VictimShape(NamedTuple):
    """A victim as the ground truth draws it: an upright cylinder at `center` (m)."""

    center: tuple[float, float, float]
    radius: float = 0.15
    height: float = 0.5


# -- basics -----------------------------------------------------------------------------------


def _finite(name: str, *values: float) -> None:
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


def _point(T: MessageTypes, p: Sequence[float]) -> Any:
    return T.Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _quaternion(T: MessageTypes, q: Sequence[float]) -> Any:
    return T.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def _vector3(T: MessageTypes, v: Sequence[float]) -> Any:
    return T.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _colour(T: MessageTypes, c: Colour) -> Any:
    return T.ColorRGBA(r=float(c.r), g=float(c.g), b=float(c.b), a=float(c.a))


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
    _finite('lat/lon/alt', lat, lon, alt)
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
    _finite('covariance', *planar)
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
    _finite('odometry pose/twist', x, y, yaw, linear, angular)
    pose = T.Pose(position=_point(T, (x, y, 0.0)),
                  orientation=_quaternion(T, yaw_to_quaternion(yaw)))
    twist = T.Twist(linear=_vector3(T, (linear, 0.0, 0.0)),
                    angular=_vector3(T, (0.0, 0.0, angular)))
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
    _finite('pose', x, y, yaw)
    rows = [list(row) for row in cov3]
    if len(rows) != 3 or any(len(row) != 3 for row in rows):
        raise ValueError(f'cov3 must be 3 rows of 3 values, got {cov3!r}')
    pose = T.Pose(position=_point(T, (x, y, 0.0)),
                  orientation=_quaternion(T, yaw_to_quaternion(yaw)))
    return T.PoseWithCovarianceStamped(
        header=build_header(T, stamp_ns, frame_id),
        pose=T.PoseWithCovariance(
            pose=pose, covariance=_covariance6(T, [v for row in rows for v in row], _PLANAR,
                                               unused_variance)),
    )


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
    _finite('min_range/max_range/fov', min_range, max_range, fov)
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
    _finite('quaternion', *quaternion)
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
        orientation=_quaternion(T, quaternion),
        orientation_covariance=_diag9(T, (rp, rp, orientation_var_yaw)),
        angular_velocity=_vector3(T, angular_velocity),
        angular_velocity_covariance=av_cov,
        linear_acceleration=_vector3(T, linear_acceleration),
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
        _finite(f'point {i}', *p)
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


# -- markers ----------------------------------------------------------------------------------


def _marker(
    T: MessageTypes,
    header: Any,
    *,
    ns: str,
    marker_id: int,
    marker_type: int,
    action: int | None = None,
    position: Sequence[float] = (0.0, 0.0, 0.0),
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    scale: Sequence[float] = (1.0, 1.0, 1.0),
    colour: Colour = LIGHT_GREY,
    points: Iterable[Sequence[float]] = (),
    colours: Iterable[Colour] = (),
    text: str = '',
) -> Any:
    """A Marker with every field given (the rosbags dataclasses have no defaults)."""
    return T.Marker(
        header=header,
        ns=ns,
        id=int(marker_id),
        type=int(marker_type),
        action=T.Marker.ADD if action is None else int(action),
        pose=T.Pose(position=_point(T, position), orientation=_quaternion(T, orientation)),
        scale=_vector3(T, scale),
        color=_colour(T, colour),
        lifetime=T.Duration(sec=0, nanosec=0),
        frame_locked=False,
        points=[_point(T, p) for p in points],
        colors=[_colour(T, c) for c in colours],
        texture_resource='',
        texture=T.CompressedImage(
            header=T.Header(stamp=T.Time(sec=0, nanosec=0), frame_id=''),
            format='',
            data=T.uint8_array(b''),
        ),
        uv_coordinates=[],
        text=text,
        mesh_resource='',
        mesh_file=T.MeshFile(filename='', data=T.uint8_array(b'')),
        mesh_use_embedded_materials=False,
    )


def _get(obj: Any, *names: str, default: Any = None) -> Any:
    for name in names:
        value = getattr(obj, name, None)
        if value is not None:
            return value
    return default


def _as_box(obstacle: Any) -> Box:
    if isinstance(obstacle, Box):
        return obstacle
    center = _get(obstacle, 'center', 'position')
    size = _get(obstacle, 'size', 'extent')
    if center is None or size is None:
        # A plain tuple: (center, size[, yaw[, orientation]]).
        return Box(*obstacle)
    return Box(
        tuple(center),
        tuple(size),
        float(_get(obstacle, 'yaw', default=0.0)),
        _get(obstacle, 'orientation'),
    )


def _as_victim(victim: Any) -> VictimShape:
    if isinstance(victim, VictimShape):
        return victim
    center = _get(victim, 'center', 'position')
    if center is None:
        return VictimShape(tuple(victim))  # a plain (x, y, z)
    return VictimShape(
        tuple(center),
        float(_get(victim, 'radius', default=0.15)),
        float(_get(victim, 'height', default=0.5)),
    )


def build_ground_truth_markers(
    T: MessageTypes,
    stamp_ns: int,
    obstacles: Iterable[Any],
    victims: Iterable[Any],
    entrance: Sequence[float] = (0.0, 0.0, 0.0),
    frame_id: str = contract.MAP_FRAME,
    *,
    decoys: Iterable[Box | VictimShape] = (),
) -> Any:
    """visualization_msgs/MarkerArray of the sim's ground truth (for RViz and the evaluator).

    Obstacles: `Box` or anything with `center`/`position`, `size` and optional `yaw` /
    `orientation`, or a plain (center, size[, yaw]) tuple -> CUBE markers in ns 'obstacles'
    (ids 0..). Victims: `VictimShape`, anything with `center`/`position` and optional
    `radius`, `height`, or a plain (x, y, z) -> light grey CYLINDER markers in ns 'victims'
    (ids 0.., in the given order). Decoys (person-coloured debris): a `Box` is a CUBE, a
    `VictimShape` an upright CYLINDER, light grey like the victims, in ns 'decoys' (ids 0..).
    Entrance: a flat green CYLINDER in ns 'entrance'.
    `msg_defs.parsers.parse_ground_truth_markers` reads these back.
    """
    header = build_header(T, stamp_ns, frame_id)
    markers = []
    for i, raw in enumerate(obstacles):
        box = _as_box(raw)
        _finite(f'obstacle {i}', *box.center, *box.size, box.yaw)
        q = box.orientation if box.orientation is not None else yaw_to_quaternion(box.yaw)
        markers.append(
            _marker(
                T,
                header,
                ns=NS_OBSTACLES,
                marker_id=i,
                marker_type=T.Marker.CUBE,
                position=box.center,
                orientation=q,
                scale=box.size,
                colour=OBSTACLE_COLOUR,
            )
        )
    for i, raw in enumerate(victims):
        victim = _as_victim(raw)
        _finite(f'victim {i}', *victim.center, victim.radius, victim.height)
        d = 2.0 * victim.radius
        markers.append(
            _marker(
                T,
                header,
                ns=NS_VICTIMS,
                marker_id=i,
                marker_type=T.Marker.CYLINDER,
                position=victim.center,
                scale=(d, d, victim.height),
                colour=LIGHT_GREY,
            )
        )
    for i, decoy in enumerate(decoys):
        markers.append(_decoy_marker(T, header, i, decoy))
    _finite('entrance', *entrance)
    markers.append(
        _marker(
            T,
            header,
            ns=NS_ENTRANCE,
            marker_id=0,
            marker_type=T.Marker.CYLINDER,
            position=entrance,
            scale=(0.3, 0.3, 0.01),
            colour=ENTRANCE_COLOUR,
        )
    )
    return T.MarkerArray(markers=markers)


def _decoy_marker(T: MessageTypes, header: Any, i: int, decoy: Box | VictimShape) -> Any:
    """One decoy of the ground truth: a light grey CUBE or CYLINDER in ns 'decoys'."""
    if isinstance(decoy, VictimShape):
        _finite(f'decoy {i}', *decoy.center, decoy.radius, decoy.height)
        d = 2.0 * decoy.radius
        return _marker(T, header, ns=NS_DECOYS, marker_id=i, marker_type=T.Marker.CYLINDER,
                       position=decoy.center, scale=(d, d, decoy.height), colour=LIGHT_GREY)
    _finite(f'decoy {i}', *decoy.center, *decoy.size, decoy.yaw)
    q = decoy.orientation if decoy.orientation is not None else yaw_to_quaternion(decoy.yaw)
    return _marker(T, header, ns=NS_DECOYS, marker_id=i, marker_type=T.Marker.CUBE,
                   position=decoy.center, orientation=q, scale=decoy.size, colour=LIGHT_GREY)


def _kind_name(kind: Any) -> str:
    return str(getattr(kind, 'value', kind)).lower()


def build_map_markers(
    T: MessageTypes,
    stamp_ns: int,
    nodes: Iterable[Any],
    edges: Iterable[Any],
    *,
    frame_id: str = contract.MAP_FRAME,
    waypoint_scale: float = 0.08,
    victim_scale: float = 0.2,
    edge_width: float = 0.02,
) -> Any:
    """visualization_msgs/MarkerArray of the CSOM map, for `csom/markers`.

    `nodes`: objects with `id`, `kind` (NodeClass or 'waypoint'/'victim'), `position`,
    `hits`, `confidence`, `fixed`; `edges`: objects with `a`, `b` (node ids), `evidence`.
    The first marker is DELETEALL, so nodes removed since the last message disappear; then
    one marker per node (waypoints light grey, victims dark grey; variable = SPHERE, fixed =
    CUBE; marker id = node id, ns 'csom_waypoints' / 'csom_victims'), all edges as one
    LINE_LIST (ns 'csom_edges', omitted when there are none; per-vertex colours, more
    opaque with more evidence), and a TEXT_VIEW_FACING label
    per victim: 'victim <id>', its average confidence and hits (ns 'csom_labels').
    """
    header = build_header(T, stamp_ns, frame_id)
    markers = [
        _marker(
            T,
            header,
            ns='',
            marker_id=0,
            marker_type=T.Marker.SPHERE,
            action=T.Marker.DELETEALL,
        )
    ]
    positions: dict[Any, tuple[float, float, float]] = {}
    labels = []
    for node in nodes:
        p = node.position
        pos = (float(p[0]), float(p[1]), float(p[2]))
        _finite(f'node {node.id} position', *pos)
        positions[node.id] = pos
        victim = _kind_name(node.kind) == 'victim'
        size = victim_scale if victim else waypoint_scale
        markers.append(
            _marker(
                T,
                header,
                ns=NS_VICTIM_NODES if victim else NS_WAYPOINT_NODES,
                marker_id=int(node.id),
                marker_type=T.Marker.CUBE if node.fixed else T.Marker.SPHERE,
                position=pos,
                scale=(size, size, size),
                colour=DARK_GREY if victim else LIGHT_GREY,
            )
        )
        if victim:
            labels.append(
                _marker(
                    T,
                    header,
                    ns=NS_LABELS,
                    marker_id=int(node.id),
                    marker_type=T.Marker.TEXT_VIEW_FACING,
                    position=(pos[0], pos[1], pos[2] + victim_scale + 0.1),
                    scale=(0.0, 0.0, 0.12),
                    colour=TEXT_COLOUR,
                    text=f'victim {node.id}\nconf {float(node.confidence):.2f} '
                    f'hits {int(node.hits)}',
                )
            )
    segment_points: list[tuple[float, float, float]] = []
    segment_colours: list[Colour] = []
    for edge in edges:
        a = positions.get(edge.a)
        b = positions.get(edge.b)
        if a is None or b is None:
            raise ValueError(f'edge ({edge.a}, {edge.b}) names a node that is not in the map')
        segment_points.extend((a, b))
        # More evidence, more opaque: an edge seen once is drawn faint.
        alpha = min(1.0, 0.25 + 0.15 * max(0, int(edge.evidence)))
        colour = EDGE_COLOUR._replace(a=alpha)
        segment_colours.extend((colour, colour))
    if segment_points:
        markers.append(
            _marker(
                T,
                header,
                ns=NS_EDGES,
                marker_id=0,
                marker_type=T.Marker.LINE_LIST,
                scale=(edge_width, 0.0, 0.0),
                colour=EDGE_COLOUR,
                points=segment_points,
                colours=segment_colours,
            )
        )
    markers.extend(labels)
    return T.MarkerArray(markers=markers)
