"""Flat CDR decoders for the few message types the mapper reads, for a fast replay.

rosbags decodes a message through one generated function and one object per nested type
(and a numpy array per fixed array). These decoders read the same little-endian CDR with
one `struct` call per fixed-layout run and give a tree of NamedTuples with every field of
the message (a fixed float64 array as a memoryview of its bytes cast to doubles, indexed
like rosbags' numpy array; a uint8 sequence as bytes), so the parsers of msg_defs, which
read fields by name, see the very same numbers: a float64 is the same double, a float32 the
same float32 widened, an integer the same integer. Each decoder is as strict as rosbags'
(string length and terminator, UTF-8, sequence lengths, at most 3 trailing bytes;
struct.error on a short buffer), so a message it decodes is one rosbags decodes to the same
values; on any error the caller asks rosbags (`BagReader.decoder`), which gives the usual
error.

A decoder is used only where the bag's type store defines the type exactly as the decoder
reads it (`decoder_for` compares the definitions, nested types included, with those of the
Jazzy store; Range may also lack `variance`, as Humble's does), and only for little-endian
CDR (the encapsulation 00 01) on a little-endian machine (the views are native doubles);
anything else is decoded by rosbags.
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Callable, Sequence
from typing import Any, Final, NamedTuple

from rosbags.typesys.store import Typestore

__all__ = ['DecodeError', 'Decoder', 'decoder_for', 'fast_types']

Decoder = Callable[[bytes], Any]


class DecodeError(ValueError):
    """The bytes are not what the flat decoder reads: the caller asks rosbags instead."""


class Time(NamedTuple):
    """builtin_interfaces/Time."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """std_msgs/Header."""

    stamp: Time
    frame_id: str


class Vector3(NamedTuple):
    """geometry_msgs/Vector3."""

    x: float
    y: float
    z: float


class Point(NamedTuple):
    """geometry_msgs/Point."""

    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    """geometry_msgs/Quaternion."""

    x: float
    y: float
    z: float
    w: float


class Pose(NamedTuple):
    """geometry_msgs/Pose."""

    position: Point
    orientation: Quaternion


class PoseWithCovariance(NamedTuple):
    """geometry_msgs/PoseWithCovariance."""

    pose: Pose
    covariance: Sequence[float]


class Twist(NamedTuple):
    """geometry_msgs/Twist."""

    linear: Vector3
    angular: Vector3


class TwistWithCovariance(NamedTuple):
    """geometry_msgs/TwistWithCovariance."""

    twist: Twist
    covariance: Sequence[float]


class Odometry(NamedTuple):
    """nav_msgs/Odometry."""

    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


class PoseStamped(NamedTuple):
    """geometry_msgs/PoseStamped."""

    header: Header
    pose: Pose


class NavSatStatus(NamedTuple):
    """sensor_msgs/NavSatStatus."""

    status: int
    service: int


class NavSatFix(NamedTuple):
    """sensor_msgs/NavSatFix."""

    header: Header
    status: NavSatStatus
    latitude: float
    longitude: float
    altitude: float
    position_covariance: Sequence[float]
    position_covariance_type: int


class Imu(NamedTuple):
    """sensor_msgs/Imu."""

    header: Header
    orientation: Quaternion
    orientation_covariance: Sequence[float]
    angular_velocity: Vector3
    angular_velocity_covariance: Sequence[float]
    linear_acceleration: Vector3
    linear_acceleration_covariance: Sequence[float]


class Range(NamedTuple):
    """sensor_msgs/Range (Jazzy; a Humble message has variance 0.0 here: nothing reads it)."""

    header: Header
    radiation_type: int
    field_of_view: float
    min_range: float
    max_range: float
    range: float
    variance: float


class RegionOfInterest(NamedTuple):
    """sensor_msgs/RegionOfInterest."""

    x_offset: int
    y_offset: int
    height: int
    width: int
    do_rectify: bool


class CameraInfo(NamedTuple):
    """sensor_msgs/CameraInfo."""

    header: Header
    height: int
    width: int
    distortion_model: str
    d: tuple[float, ...]
    k: Sequence[float]
    r: Sequence[float]
    p: Sequence[float]
    binning_x: int
    binning_y: int
    roi: RegionOfInterest


class PointField(NamedTuple):
    """sensor_msgs/PointField."""

    name: str
    offset: int
    datatype: int
    count: int  # type: ignore[assignment]  # the message's name; shadows tuple.count


class PointCloud2(NamedTuple):
    """sensor_msgs/PointCloud2 (data as bytes)."""

    header: Header
    height: int
    width: int
    fields: tuple[PointField, ...]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: bytes
    is_dense: bool


# Each class's ROS type name as rosbags' messages carry it (`msg.__msgtype__`).
for _cls, _name in (
        (Time, 'builtin_interfaces/msg/Time'),
        (Header, 'std_msgs/msg/Header'),
        (Vector3, 'geometry_msgs/msg/Vector3'),
        (Point, 'geometry_msgs/msg/Point'),
        (Quaternion, 'geometry_msgs/msg/Quaternion'),
        (Pose, 'geometry_msgs/msg/Pose'),
        (PoseWithCovariance, 'geometry_msgs/msg/PoseWithCovariance'),
        (Twist, 'geometry_msgs/msg/Twist'),
        (TwistWithCovariance, 'geometry_msgs/msg/TwistWithCovariance'),
        (Odometry, 'nav_msgs/msg/Odometry'),
        (PoseStamped, 'geometry_msgs/msg/PoseStamped'),
        (NavSatStatus, 'sensor_msgs/msg/NavSatStatus'),
        (NavSatFix, 'sensor_msgs/msg/NavSatFix'),
        (Imu, 'sensor_msgs/msg/Imu'),
        (Range, 'sensor_msgs/msg/Range'),
        (RegionOfInterest, 'sensor_msgs/msg/RegionOfInterest'),
        (CameraInfo, 'sensor_msgs/msg/CameraInfo'),
        (PointField, 'sensor_msgs/msg/PointField'),
        (PointCloud2, 'sensor_msgs/msg/PointCloud2'),
):
    setattr(_cls, '__msgtype__', _name)  # noqa: B010 (mypy knows no such attribute)


_HEAD: Final = struct.Struct('<iII')  # stamp.sec, stamp.nanosec, frame_id's length
_U32: Final = struct.Struct('<I')
_U8: Final = struct.Struct('<B')
_BOOL: Final = struct.Struct('<?')
_INT8: Final = struct.Struct('<b')
_U16: Final = struct.Struct('<H')
_D7: Final = struct.Struct('<7d')
# the scalars of a message, its fixed float64 arrays skipped (read as views, `_floats`)
_FIX: Final = struct.Struct('<3d72xB')  # lat, lon, alt, [covariance], covariance type
_ODOM: Final = struct.Struct('<7d288x6d')  # pose, [covariance], twist
_IMU: Final = struct.Struct('<4d72x3d72x3d')  # orientation, [c], rate, [c], acceleration
_F4: Final = struct.Struct('<4f')
_F1: Final = struct.Struct('<f')
_U32X3: Final = struct.Struct('<III')
_U32X2: Final = struct.Struct('<II')
_U32X6B: Final = struct.Struct('<IIIIII?')
_U32_B_U32: Final = struct.Struct('<IB3xI')
_MAX_SEQUENCE: Final = 2**32 - 1  # rosbags' max_sequence_length default
_DOUBLES: dict[int, struct.Struct] = {}


def _align(pos: int, size: int) -> int:
    """`pos` (an index into the whole buffer) aligned to `size` within the CDR data, which
    starts after the 4-byte encapsulation."""
    return 4 + ((pos - 4 + size - 1) & -size)


def _string(raw: bytes, pos: int) -> tuple[str, int]:
    """A CDR string at `pos` (4-aligned): its text and the index after it, checked as
    rosbags checks it (length at least 1, in the buffer, NUL-terminated)."""
    (length,) = _U32.unpack_from(raw, pos)
    end = pos + 4 + length
    if length < 1 or end > len(raw) or raw[end - 1] != 0:
        raise DecodeError(f'bad string at {pos}')
    return raw[pos + 4:end - 1].decode(), end


def _header(raw: bytes) -> tuple[Header, int]:
    """The std_msgs/Header every decoded type starts with, and the index after it; checks the
    encapsulation (little-endian CDR) first."""
    if raw[:2] != b'\x00\x01':
        raise DecodeError('not little-endian CDR')
    sec, nanosec, length = _HEAD.unpack_from(raw, 4)
    end = 16 + length
    if length < 1 or end > len(raw) or raw[end - 1] != 0:
        raise DecodeError('bad frame_id')
    return Header(Time(sec, nanosec), raw[16:end - 1].decode()), end


def _floats(view: memoryview, pos: int, count: int) -> Sequence[float]:
    """`count` float64 at `pos` as a read-only sequence of floats (a view of the message's
    bytes, indexed like rosbags' numpy array), checked to be inside the buffer."""
    end = pos + 8 * count
    if end > len(view):
        raise DecodeError('array beyond the message')
    return view[pos:end].cast('d')


def _done(raw: bytes, pos: int) -> None:
    """rosbags refuses more than 3 bytes after the last field."""
    if pos + 3 < len(raw):
        raise DecodeError('trailing bytes')


def _doubles(count: int) -> struct.Struct:
    """A Struct of `count` little-endian float64 (cached)."""
    packer = _DOUBLES.get(count)
    if packer is None:
        packer = _DOUBLES[count] = struct.Struct(f'<{count}d')
    return packer


def decode_navsatfix(raw: bytes) -> NavSatFix:
    """sensor_msgs/NavSatFix."""
    header, pos = _header(raw)
    (status,) = _INT8.unpack_from(raw, pos)
    pos = _align(pos + 1, 2)
    (service,) = _U16.unpack_from(raw, pos)
    pos = _align(pos + 2, 8)
    lat, lon, alt, cov_type = _FIX.unpack_from(raw, pos)
    _done(raw, pos + 97)
    return NavSatFix(header, NavSatStatus(status, service), lat, lon, alt,
                     _floats(memoryview(raw), pos + 24, 9), cov_type)


def decode_odometry(raw: bytes) -> Odometry:
    """nav_msgs/Odometry."""
    header, pos = _header(raw)
    child, pos = _string(raw, _align(pos, 4))
    pos = _align(pos, 8)
    v = _ODOM.unpack_from(raw, pos)
    _done(raw, pos + 680)
    view = memoryview(raw)
    pose = PoseWithCovariance(Pose(Point(v[0], v[1], v[2]), Quaternion(v[3], v[4], v[5], v[6])),
                              _floats(view, pos + 56, 36))
    twist = TwistWithCovariance(Twist(Vector3(v[7], v[8], v[9]), Vector3(v[10], v[11], v[12])),
                                _floats(view, pos + 392, 36))
    return Odometry(header, child, pose, twist)


def decode_pose_stamped(raw: bytes) -> PoseStamped:
    """geometry_msgs/PoseStamped."""
    header, pos = _header(raw)
    pos = _align(pos, 8)
    v = _D7.unpack_from(raw, pos)
    _done(raw, pos + 56)
    return PoseStamped(header, Pose(Point(v[0], v[1], v[2]), Quaternion(v[3], v[4], v[5], v[6])))


def decode_imu(raw: bytes) -> Imu:
    """sensor_msgs/Imu."""
    header, pos = _header(raw)
    pos = _align(pos, 8)
    v = _IMU.unpack_from(raw, pos)
    _done(raw, pos + 296)
    view = memoryview(raw)
    return Imu(header, Quaternion(v[0], v[1], v[2], v[3]), _floats(view, pos + 32, 9),
               Vector3(v[4], v[5], v[6]), _floats(view, pos + 128, 9),
               Vector3(v[7], v[8], v[9]), _floats(view, pos + 224, 9))


def _range_decoder(with_variance: bool) -> Decoder:
    """sensor_msgs/Range: Jazzy's (with variance) or Humble's (without)."""
    tail = 4 if with_variance else 0

    def decode_range(raw: bytes) -> Range:
        """sensor_msgs/Range."""
        header, pos = _header(raw)
        (kind,) = _U8.unpack_from(raw, pos)
        pos = _align(pos + 1, 4)
        fov, lo, hi, value = _F4.unpack_from(raw, pos)
        pos += 16
        variance = _F1.unpack_from(raw, pos)[0] if tail else 0.0
        _done(raw, pos + tail)
        return Range(header, kind, fov, lo, hi, value, variance)

    return decode_range


def decode_camera_info(raw: bytes) -> CameraInfo:
    """sensor_msgs/CameraInfo."""
    header, pos = _header(raw)
    pos = _align(pos, 4)
    height, width = _U32X2.unpack_from(raw, pos)
    model, pos = _string(raw, pos + 8)
    pos = _align(pos, 4)
    (n,) = _U32.unpack_from(raw, pos)
    pos += 4
    d: tuple[float, ...] = ()
    if n:
        pos = _align(pos, 8)
        if pos + 8 * n > len(raw):
            raise DecodeError('d longer than the message')
        d = _doubles(n).unpack_from(raw, pos)
        pos += 8 * n
    pos = _align(pos, 8)
    bx, by, x0, y0, rh, rw, rect = _U32X6B.unpack_from(raw, pos + 240)
    _done(raw, pos + 265)
    view = memoryview(raw)
    return CameraInfo(header, height, width, model, d, _floats(view, pos, 9),
                      _floats(view, pos + 72, 9), _floats(view, pos + 144, 12), bx, by,
                      RegionOfInterest(x0, y0, rh, rw, rect))


def decode_point_cloud2(raw: bytes) -> PointCloud2:
    """sensor_msgs/PointCloud2."""
    header, pos = _header(raw)
    pos = _align(pos, 4)
    height, width, n = _U32X3.unpack_from(raw, pos)
    pos += 12
    if pos + n > len(raw):
        raise DecodeError('more fields than bytes')
    fields = []
    for _ in range(n):
        name, pos = _string(raw, _align(pos, 4))
        pos = _align(pos, 4)
        offset, datatype, count = _U32_B_U32.unpack_from(raw, pos)
        pos += 12
        fields.append(PointField(name, offset, datatype, count))
    (big,) = _BOOL.unpack_from(raw, pos)
    pos = _align(pos + 1, 4)
    point_step, row_step, size = _U32X3.unpack_from(raw, pos)
    pos += 12
    if pos + size > len(raw):
        raise DecodeError('data longer than the message')
    data = raw[pos:pos + size]
    pos += size
    (dense,) = _BOOL.unpack_from(raw, pos)
    _done(raw, pos + 1)
    return PointCloud2(header, height, width, tuple(fields), big, point_step, row_step, data,
                       dense)


_JAZZY_DECODERS: Final[dict[str, Decoder]] = {
    'sensor_msgs/msg/NavSatFix': decode_navsatfix,
    'nav_msgs/msg/Odometry': decode_odometry,
    'geometry_msgs/msg/PoseStamped': decode_pose_stamped,
    'sensor_msgs/msg/Imu': decode_imu,
    'sensor_msgs/msg/Range': _range_decoder(with_variance=True),
    'sensor_msgs/msg/CameraInfo': decode_camera_info,
    'sensor_msgs/msg/PointCloud2': decode_point_cloud2,
}
_HUMBLE_RANGE: Final = _range_decoder(with_variance=False)
_SIGNATURES: dict[tuple[int, str], Any] = {}


def fast_types() -> tuple[str, ...]:
    """The message types a flat decoder exists for."""
    return tuple(_JAZZY_DECODERS)


def _signature(store: Typestore, msgtype: str) -> Any:
    """A type's definition with every nested type expanded (comparable across stores)."""
    _, fields = store.fielddefs[msgtype]
    out = []
    for name, desc in fields:
        out.append((name, _expand(store, desc)))
    return tuple(out)


def _expand(store: Typestore, desc: Any) -> Any:
    """A field description with nested message names replaced by their signatures."""
    kind, rest = desc
    if kind.name == 'NAME':
        return ('NAME', _signature(store, rest))
    if kind.name in ('ARRAY', 'SEQUENCE'):
        sub, size = rest
        return (kind.name, _expand(store, sub), size)
    return (kind.name, tuple(rest))


def _reference_signature(reference: Typestore, msgtype: str) -> Any:
    """The reference (Jazzy) store's signature of a type, computed once per store."""
    key = (id(reference), msgtype)
    if key not in _SIGNATURES:
        _SIGNATURES[key] = _signature(reference, msgtype)
    return _SIGNATURES[key]


def decoder_for(store: Typestore, msgtype: str, jazzy: Typestore) -> Decoder | None:
    """The flat decoder of `msgtype` when `store` defines it as the decoder reads it (as the
    `jazzy` store does; Range also without variance); None (decode with rosbags) otherwise."""
    decoder = _JAZZY_DECODERS.get(msgtype)
    if decoder is None or msgtype not in store.fielddefs or sys.byteorder != 'little':
        return None
    if getattr(store, 'max_sequence_length', _MAX_SEQUENCE) != _MAX_SEQUENCE:
        return None
    try:
        mine = _signature(store, msgtype)
        want = _reference_signature(jazzy, msgtype)
    except KeyError:  # a nested type the store lacks
        return None
    if mine == want:
        return decoder
    if msgtype == 'sensor_msgs/msg/Range' and mine == want[:-1] and want[-1][0] == 'variance':
        return _HUMBLE_RANGE
    return None
