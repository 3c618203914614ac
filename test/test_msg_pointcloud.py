"""PointCloud2 unpacking: the contract layout, tolerated variants, and each malformation."""

from __future__ import annotations

import array
import struct
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from msg_defs import builders, parsers
from msg_defs.parsers import Rejection
from msg_defs.pointcloud import PointCloudError, cloud_bytes, unpack_points
from msg_defs.types import RclpyTypes, RosbagsTypes, jazzy_typestore

ROSBAGS = RosbagsTypes(jazzy_typestore())
POINTS = [(1.0, 2.0, 3.0, 0.5), (-1.0, 0.5, 0.25, 1.0)]


def field(name: str, offset: int, datatype: int = 7, count: int = 1) -> SimpleNamespace:
    return SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count)


def cloud(**overrides: Any) -> SimpleNamespace:
    """A duck-typed copy of a good two-point detection cloud, with fields overridden."""
    good = builders.build_detections(ROSBAGS, 1, 'base_link', POINTS)
    values = {
        'header': good.header,
        'height': good.height,
        'width': good.width,
        'fields': [field(f.name, f.offset, f.datatype, f.count) for f in good.fields],
        'is_bigendian': good.is_bigendian,
        'point_step': good.point_step,
        'row_step': good.row_step,
        'data': good.data,
        'is_dense': good.is_dense,
    }
    values.update(overrides)
    return SimpleNamespace(**values)


def test_good_cloud_unpacks():
    """The builder's cloud unpacks to the points given."""
    assert unpack_points(cloud()).tolist() == [list(p) for p in POINTS]


@pytest.mark.parametrize(
    'data',
    [
        lambda b: b,
        lambda b: bytearray(b),
        lambda b: np.frombuffer(b, dtype=np.uint8),
        lambda b: array.array('B', b),
        lambda b: list(b),
    ],
)
def test_data_in_every_container(data: Any):
    """data may be bytes, bytearray, numpy uint8, array.array('B') or a list of ints."""
    raw = bytes(cloud().data)
    assert unpack_points(cloud(data=data(raw))).shape == (2, 4)


def test_big_endian_extra_fields_and_padding():
    """A big-endian cloud with an extra field, reordered fields and padding is read right."""
    step = 24
    data = b''.join(struct.pack('>f4xffff', c, 9.0, x, y, z) for x, y, z, c in POINTS)
    fields = [
        field('confidence', 0),
        field('intensity', 8),
        field('x', 12),
        field('y', 16),
        field('z', 20),
    ]
    msg = cloud(is_bigendian=True, point_step=step, row_step=2 * step, data=data, fields=fields)
    assert len(data) == 2 * step
    assert unpack_points(msg).tolist() == [list(p) for p in POINTS]


def test_height_two_cloud():
    """An organised cloud (height 2, width 1) is read as two points."""
    msg = cloud(height=2, width=1, row_step=16)
    assert unpack_points(msg).shape == (2, 4)


def test_empty_cloud_without_fields_is_valid():
    """No points and no data: valid whatever the fields (looked and saw nobody)."""
    msg = cloud(width=0, row_step=0, data=b'', fields=[])
    result = parsers.parse_detections(msg)
    assert not isinstance(result, Rejection) and result.points == ()


GOOD_FIELDS = [field('x', 0), field('y', 4), field('z', 8), field('confidence', 12)]


@pytest.mark.parametrize(
    ('overrides', 'reason'),
    [
        ({'fields': GOOD_FIELDS[:3]}, 'cloud_fields'),
        ({'fields': [*GOOD_FIELDS[:3], field('confidence', 12, datatype=8)]}, 'cloud_fields'),
        ({'fields': [*GOOD_FIELDS[:3], field('confidence', 12, count=2)]}, 'cloud_fields'),
        ({'fields': [*GOOD_FIELDS, field('x', 0)]}, 'cloud_fields'),
        ({'fields': [*GOOD_FIELDS[:3], field('confidence', 14)]}, 'cloud_layout'),
        ({'fields': [*GOOD_FIELDS[:3], field('confidence', 6)]}, 'cloud_layout'),
        ({'fields': [*GOOD_FIELDS[:3], field('confidence', -4)]}, 'cloud_layout'),
        ({'point_step': 12, 'row_step': 24}, 'cloud_layout'),
        ({'row_step': 31}, 'cloud_layout'),
        ({'point_step': 20}, 'cloud_layout'),
        ({'width': 3}, 'cloud_layout'),
        ({'height': 2}, 'cloud_layout'),
        ({'data': b'\0' * 31}, 'cloud_layout'),
        ({'data': np.zeros(32, dtype=np.float32)}, 'cloud_layout'),
        ({'width': -1}, 'cloud_layout'),
        ({'width': 2.0}, 'cloud_layout'),
        ({'is_bigendian': 'yes'}, 'cloud_layout'),
        ({'data': struct.pack('<8f', 1, 2, 3, 0.5, float('nan'), 0, 0, 1)}, 'cloud_nan'),
        ({'data': struct.pack('<8f', 1, 2, 3, 0.5, 0, 0, 0, float('inf'))}, 'cloud_nan'),
        ({'data': struct.pack('<8f', 1, 2, 3, 1.5, 0, 0, 0, 1)}, 'confidence_out_of_range'),
        ({'data': struct.pack('<8f', 1, 2, 3, -0.1, 0, 0, 0, 1)}, 'confidence_out_of_range'),
        ({'fields': None, 'data': None}, 'cloud_layout'),
    ],
)
def test_malformed_cloud_rejected(overrides: dict[str, Any], reason: str):
    """Each malformation gives its reason; the parser never raises."""
    result = parsers.parse_detections(cloud(**overrides))
    assert isinstance(result, Rejection), result
    assert result.reason == reason, result


def test_unpack_raises_with_reason():
    """unpack_points itself raises PointCloudError carrying the same reason."""
    with pytest.raises(PointCloudError, match='row_step') as info:
        unpack_points(cloud(row_step=31))
    assert info.value.reason == 'cloud_layout'


def test_not_a_cloud_is_malformed():
    """Something that is not a PointCloud2 at all is 'malformed_message', not an exception."""
    assert parsers.parse_detections(object()).reason == 'malformed_message'


def test_cloud_bytes_rejects_wrong_array_types():
    """Arrays of another element type are not silently reinterpreted."""
    with pytest.raises(PointCloudError):
        cloud_bytes(array.array('f', [1.0]))


def test_rclpy_cloud_is_accepted():
    """The rclpy message (array.array data) parses like the rosbags one."""
    msg = builders.build_detections(RclpyTypes(), 1, 'base_link', POINTS)
    assert isinstance(msg.data, array.array)
    assert parsers.parse_detections(msg).points[1].confidence == 1.0
