"""PointCloud2 packing and strictly validated unpacking, for either world's messages.

The detection cloud of the contract has fields x, y, z, confidence, all FLOAT32 count 1,
at offsets 0, 4, 8, 12, point_step 16, little endian, height 1; a detector that measures
each detection's size adds `EXTENT_FIELDS` span and top at 16 and 20 (point_step 24; see
msg_defs.person for what they mean). Unpacking accepts any
cloud whose layout is self-consistent and has the requested float32 fields (extra fields,
padding, big endian and height > 1 are fine), and rejects everything else with a
`PointCloudError` whose `reason` is a stable string ('cloud_layout', 'cloud_fields').
"""

from __future__ import annotations

import array
import itertools
import struct
from collections.abc import Sequence
from typing import Any, Final, NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = [
    'DETECTION_FIELDS',
    'DETECTION_POINT_STEP',
    'EXTENT_FIELDS',
    'FLOAT32',
    'FieldSpec',
    'PointCloudError',
    'cloud_bytes',
    'detection_fields',
    'field_names',
    'pack_points',
    'unpack_points',
]

FLOAT32: Final = 7
"""sensor_msgs/PointField FLOAT32 datatype."""
_DATATYPE_SIZES: Final = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}
DETECTION_FIELDS: Final = ('x', 'y', 'z', 'confidence')
DETECTION_POINT_STEP: Final = 16
#: Optional fields of a detection: its measured span and top (m), after DETECTION_FIELDS.
EXTENT_FIELDS: Final = ('span', 'top')


class FieldSpec(NamedTuple):
    """A PointField without a world: name, byte offset, datatype, count."""

    name: str
    offset: int
    datatype: int = FLOAT32
    count: int = 1  # type: ignore[assignment]  # PointField's name; shadows tuple.count


def detection_fields(*, extent: bool = False) -> tuple[FieldSpec, ...]:
    """The fields of the contract's detection cloud, in order; with `extent`, span and top
    follow (point_step 24 then)."""
    names = (*DETECTION_FIELDS, *EXTENT_FIELDS) if extent else DETECTION_FIELDS
    return tuple(FieldSpec(name, 4 * i) for i, name in enumerate(names))


def field_names(msg: Any) -> frozenset[str]:
    """The names of a PointCloud2's fields (duck-typed; none when it has no `fields`)."""
    return frozenset(str(getattr(f, 'name', '')) for f in getattr(msg, 'fields', None) or ())


class PointCloudError(ValueError):
    """A cloud whose layout is inconsistent; `reason` is the stable rejection string."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail


def pack_points(points: Sequence[Sequence[float]], *, extent: bool = False) -> bytes:
    """Little-endian float32 bytes of (x, y, z, confidence) points, 16 bytes each, or with
    `extent` of (x, y, z, confidence, span, top) points, 24 bytes each."""
    size = len(DETECTION_FIELDS) + (len(EXTENT_FIELDS) if extent else 0)
    packer = struct.Struct(f'<{size}f')
    out = bytearray(packer.size * len(points))
    for i, point in enumerate(points):
        if len(point) != size:
            what = '(x, y, z, confidence, span, top)' if extent else '(x, y, z, confidence)'
            raise ValueError(f'point {i} must be {what}, got {point!r}')
        packer.pack_into(out, i * packer.size, *point)
    return bytes(out)


def cloud_bytes(data: Any) -> bytes:
    """The bytes of a uint8 sequence as any world stores it: bytes, numpy, array.array, list."""
    if isinstance(data, bytes | bytearray | memoryview):
        return bytes(data)
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8:
            raise PointCloudError('cloud_layout', f'data must be uint8, got {data.dtype}')
        return data.tobytes()
    if isinstance(data, array.array):
        if data.typecode != 'B':
            raise PointCloudError('cloud_layout', f'data must be uint8, got {data.typecode!r}')
        return data.tobytes()
    try:
        return bytes(data)
    except (TypeError, ValueError):
        raise PointCloudError(
            'cloud_layout', f'data is not a byte sequence: {type(data)}'
        ) from None


def _int_field(msg: Any, name: str) -> int:
    value = getattr(msg, name, None)
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise PointCloudError('cloud_layout', f'{name} must be a non-negative integer: {value!r}')
    return int(value)


def unpack_points(msg: Any, names: Sequence[str] = DETECTION_FIELDS) -> npt.NDArray[np.float64]:
    """The requested float32 fields of every point of a PointCloud2, as an (N, k) float64 array.

    Duck-typed (rclpy or rosbags messages). Raises PointCloudError:
    'cloud_fields' when a requested field is missing, duplicated, not FLOAT32 or has a count
    other than 1; 'cloud_layout' when offsets do not fit in point_step, requested fields
    overlap, point_step * width != row_step, row_step * height != len(data), or a size is
    not an integer. A cloud with no points and no data is valid whatever its fields.
    """
    height = _int_field(msg, 'height')
    width = _int_field(msg, 'width')
    point_step = _int_field(msg, 'point_step')
    row_step = _int_field(msg, 'row_step')
    data = cloud_bytes(getattr(msg, 'data', b''))
    if height * width == 0 and not data:
        return np.empty((0, len(names)), dtype=np.float64)
    big = getattr(msg, 'is_bigendian', False)
    if not isinstance(big, bool | np.bool_):
        raise PointCloudError('cloud_layout', f'is_bigendian must be a bool: {big!r}')
    fields = list(getattr(msg, 'fields', None) or ())
    by_name: dict[str, Any] = {}
    for field in fields:
        fname = getattr(field, 'name', None)
        if fname in by_name:
            raise PointCloudError('cloud_fields', f'field {fname!r} appears twice')
        by_name[str(fname)] = field
    offsets: list[int] = []
    for name in names:
        field = by_name.get(name)
        if field is None:
            have = ', '.join(by_name) or 'none'
            raise PointCloudError('cloud_fields', f'field {name!r} missing (fields: {have})')
        if field.datatype != FLOAT32:
            raise PointCloudError(
                'cloud_fields', f'field {name!r} has datatype {field.datatype}, not FLOAT32 (7)'
            )
        if field.count != 1:
            raise PointCloudError('cloud_fields', f'field {name!r} has count {field.count}, not 1')
        offset = field.offset
        if isinstance(offset, bool) or not isinstance(offset, int | np.integer) or offset < 0:
            raise PointCloudError('cloud_layout', f'field {name!r} has offset {offset!r}')
        if offset + 4 > point_step:
            raise PointCloudError(
                'cloud_layout',
                f'field {name!r} at offset {offset} does not fit in point_step {point_step}',
            )
        offsets.append(int(offset))
    spans = sorted(offsets)
    for a, b in itertools.pairwise(spans):
        if b < a + 4:
            raise PointCloudError('cloud_layout', f'fields overlap at offsets {a} and {b}')
    if point_step * width != row_step:
        raise PointCloudError(
            'cloud_layout', f'point_step {point_step} * width {width} != row_step {row_step}'
        )
    if row_step * height != len(data):
        raise PointCloudError(
            'cloud_layout', f'row_step {row_step} * height {height} != data length {len(data)}'
        )
    n = width * height
    if n == 0:
        return np.empty((0, len(names)), dtype=np.float64)
    fmt = '>f4' if big else '<f4'
    # Each field as a strided view of the bytes (one float32 every point_step bytes from its
    # offset): the layout checks above keep every view inside the data.
    out = np.empty((n, len(names)), dtype=np.float64)
    for i, offset in enumerate(offsets):
        out[:, i] = np.ndarray((n,), dtype=fmt, buffer=data, offset=offset, strides=(point_step,))
    return out
