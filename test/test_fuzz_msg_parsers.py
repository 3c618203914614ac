"""Fuzz: msg_defs parsers, the point-cloud reader and the session fed mutated messages.

The messages are rosbags messages (what `csom replay` and `csom eval` decode) of a short,
plausible run, with fields replaced by NaN, infinities, extreme or wrongly typed values,
arrays of the wrong length or type, clouds whose sizes disagree, and huge clouds. Nothing
may raise: a parser returns its value or a Rejection with a reason of REASONS; a session
counts every message, and its map and pose estimate stay finite.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from fuzz_messages import BASE, READS, T, check_session, new_session
from fuzz_strategies import AWKWARD_FLOATS, awkward, floats, fuzz, ints, numbers
from hypothesis import example, given
from hypothesis import strategies as st

from msg_defs import builders, parsers
from msg_defs.parsers import REASONS, Rejection
from msg_defs.pointcloud import PointCloudError, pack_points, unpack_points

PARSERS = {
    'gps': parsers.parse_navsatfix,
    'odometry': parsers.parse_odometry,
    'pose': parsers.parse_pose_stamped,
    'imu': parsers.parse_imu,
    'range': parsers.parse_range,
    'detections': parsers.parse_detections,
}
#: One message of each channel, the templates of the single-message fuzz.
TEMPLATES = {channel: msg for channel, _, msg in reversed(BASE)}


def _fields(msg: Any) -> list[str]:
    """The data fields of a rosbags message (not its constants, not __msgtype__)."""
    return [f.name for f in dataclasses.fields(msg) if f.name[:1].islower()]


def _array(draw: st.DrawFn, old: np.ndarray) -> Any:
    """A replacement for an array field: an element made awkward, another length, another
    type, or not an array at all."""
    kind = draw(st.sampled_from(('element', 'length', 'list', 'other')))
    if kind == 'element' and old.size:
        new = old.copy()
        value = draw(st.sampled_from(AWKWARD_FLOATS) if new.dtype.kind == 'f' else ints())
        with contextlib.suppress(OverflowError, ValueError):  # not of this dtype: kept
            new.flat[draw(st.integers(0, old.size - 1))] = value
        return new
    if kind == 'length':
        n = draw(st.sampled_from((0, 1, max(old.size - 1, 0), old.size + 1, 4 * old.size + 7)))
        return np.resize(old, n)
    if kind == 'list':
        return [draw(numbers()) for _ in range(draw(st.integers(0, 12)))]
    return draw(awkward())


def _scalar(draw: st.DrawFn, old: Any) -> Any:
    """A replacement for a scalar field: something awkward, or another value of its kind."""
    if draw(st.booleans()):
        return draw(awkward())
    if isinstance(old, bool):
        return draw(st.booleans())
    if isinstance(old, int):
        return draw(ints())
    if isinstance(old, float):
        return draw(floats())
    return draw(st.text(max_size=8))


def _mutate_msg(draw: st.DrawFn, msg: Any) -> None:
    """Replace one field somewhere inside `msg` (in place)."""
    name = draw(st.sampled_from(_fields(msg)))
    old = getattr(msg, name)
    if dataclasses.is_dataclass(old) and draw(st.integers(0, 3)) > 0:
        _mutate_msg(draw, old)
    elif isinstance(old, list) and old and dataclasses.is_dataclass(old[0]) \
            and draw(st.integers(0, 3)) > 0:  # PointCloud2.fields
        i = draw(st.integers(0, len(old) - 1))
        op = draw(st.sampled_from(('mutate', 'drop', 'duplicate', 'shuffle')))
        if op == 'mutate':
            _mutate_msg(draw, old[i])
        elif op == 'drop':
            setattr(msg, name, old[:i] + old[i + 1:])
        elif op == 'duplicate':
            setattr(msg, name, [*old, copy.deepcopy(old[i])])
        else:
            setattr(msg, name, list(draw(st.permutations(old))))
    elif isinstance(old, np.ndarray):
        setattr(msg, name, _array(draw, old))
    else:
        setattr(msg, name, _scalar(draw, old))


def _leaf_fields(msg: Any) -> Iterator[tuple[Any, str]]:
    """(message, field) of every scalar or array field inside `msg`, nested ones included."""
    for name in _fields(msg):
        value = getattr(msg, name)
        if dataclasses.is_dataclass(value):
            yield from _leaf_fields(value)
        elif not isinstance(value, list):
            yield msg, name


@st.composite
def mutated_msg(draw: st.DrawFn, msg: Any, max_mutations: int = 3) -> Any:
    """A deep copy of `msg` with 1..max_mutations fields replaced: half of them chosen among
    all its scalar and array fields alike (a nested position as often as the stamp), half
    by walking down from the top (PointCloud2's list of fields included)."""
    msg = copy.deepcopy(msg)
    for _ in range(draw(st.integers(1, max_mutations))):
        if draw(st.booleans()):
            owner, name = draw(st.sampled_from(list(_leaf_fields(msg))))
            old = getattr(owner, name)
            setattr(owner, name, _array(draw, old) if isinstance(old, np.ndarray)
                    else _scalar(draw, old))
        else:
            _mutate_msg(draw, msg)
    return msg


def _check_reading(channel: str, result: Any) -> None:
    """A Rejection with a known reason, or a reading whose numbers are what it promises."""
    if isinstance(result, Rejection):
        assert result.reason in REASONS, result
        assert isinstance(result.detail, str)
        return
    if channel == 'gps':
        assert -90.0 <= result.latitude <= 90.0 and -180.0 <= result.longitude <= 180.0
        assert not math.isinf(result.altitude) and math.isfinite(result.stamp)
    elif channel == 'range':
        assert 0.0 <= result.gamma <= 1.0 and not math.isnan(result.range)
        assert 0.0 <= result.min_range < result.max_range < math.inf
    elif channel == 'imu':
        assert math.isfinite(result.yaw) and all(map(math.isfinite, result.quaternion))
        assert math.isfinite(result.yaw_variance) and result.yaw_variance >= 0.0
    elif channel in ('odometry', 'pose'):
        assert all(map(math.isfinite, (result.x, result.y, result.z)))
        assert result.yaw is None or math.isfinite(result.yaw)
        assert result.planar_cov is None or all(map(math.isfinite, result.planar_cov))
    else:
        for d in result.points:
            assert all(map(math.isfinite, d[:4])) and 0.0 <= d.confidence <= 1.0
            assert d.span is None or (math.isfinite(d.span) and d.span >= 0.0)
            assert d.top is None or math.isfinite(d.top)
    assert result.stamp >= 0.0 and isinstance(result.frame_id, str)


@fuzz(250)
@given(st.sampled_from(sorted(TEMPLATES)).flatmap(
    lambda channel: st.tuples(st.just(channel), mutated_msg(TEMPLATES[channel]),
                              st.booleans())))
def test_every_parser_returns_a_value_or_a_rejection(case: tuple[str, Any, bool]) -> None:
    """One field or three replaced by NaN, inf, a wrong type or a wrong-length array."""
    channel, msg, clamp = case
    parse = functools.partial(parsers.parse_range, clamp=clamp) if channel == 'range' \
        else PARSERS[channel]
    _check_reading(channel, parse(msg))


@fuzz(40)
@given(st.sampled_from(sorted(PARSERS)), awkward())
def test_parsers_take_anything(channel: str, value: Any) -> None:
    """Not a message at all (None, a number, a list): a rejection, never an exception."""
    assert isinstance(PARSERS[channel](value), Rejection)


def _cloud(points: list[tuple[float, ...]]) -> Any:
    """A well-formed detection cloud of these points, whatever their values."""
    msg = builders.build_detections(T, 1_000_000_000, 'base_link', [])
    msg.width, msg.row_step = len(points), 16 * len(points)
    msg.data = T.uint8_array(pack_points(points))
    return msg


_F32 = st.one_of(st.sampled_from((math.nan, math.inf, -math.inf, 3.4028234663852886e38,
                                  -0.0, 1e-45)),
                 st.floats(width=32))


@fuzz(60)
@given(st.lists(st.tuples(_F32, _F32, _F32, _F32), max_size=30))
@example([(math.nan, 0.0, 0.0, 0.5)])
@example([(0.0, 0.0, 0.0, 1.5)])
def test_detection_points_of_any_value(points: list[tuple[float, ...]]) -> None:
    """Any float32 in a well-formed cloud: the cloud, or cloud_nan / confidence_out_of_range."""
    result = parsers.parse_detections(_cloud(points))
    _check_reading('detections', result)
    finite = all(math.isfinite(v) for p in points for v in p)
    in_range = all(0.0 <= p[3] <= 1.0 for p in points)
    assert isinstance(result, Rejection) == (not (finite and in_range))


@fuzz(80)
@given(height=ints(), width=ints(), point_step=ints(), row_step=ints(),
       data=st.one_of(st.binary(max_size=200), st.sampled_from((b'\0' * (16 << 16),))))
@example(height=1, width=1 << 40, point_step=16, row_step=16 << 40, data=b'\0' * 16)
@example(height=1 << 20, width=1 << 20, point_step=0, row_step=0, data=b'')
def test_cloud_sizes_that_disagree(height: int, width: int, point_step: int, row_step: int,
                                   data: bytes) -> None:
    """Sizes that overflow, lie or are negative, huge data: a PointCloudError or the points."""
    msg = _cloud([])
    msg.height, msg.width, msg.point_step, msg.row_step = height, width, point_step, row_step
    msg.data = np.frombuffer(data, dtype=np.uint8)
    try:
        values = unpack_points(msg)
    except PointCloudError as exc:
        assert exc.reason in ('cloud_layout', 'cloud_fields')
        return
    assert values.shape == (height * width, 4)


def test_a_huge_cloud_parses() -> None:
    """65,536 detections in one cloud (1 MiB of data) are read, not refused."""
    points = [(0.5, 0.0, 0.0, 0.75)] * 65_536
    result = parsers.parse_detections(_cloud(points))
    assert not isinstance(result, Rejection) and len(result.points) == 65_536


@st.composite
def mutated_stream(draw: st.DrawFn, pose_source: str) -> list[tuple[str, str | None, Any]]:
    """The base run's messages the session reads, a few mutated (each channel as often as
    the others), dropped or repeated."""
    stream = [m for m in BASE if m[0] in READS[pose_source]]
    for _ in range(draw(st.integers(1, 6))):
        channel = draw(st.sampled_from(READS[pose_source]))
        i = draw(st.sampled_from([i for i, m in enumerate(stream) if m[0] == channel]
                                 or range(len(stream))))
        channel, key, msg = stream[i]
        op = draw(st.sampled_from(('mutate', 'mutate', 'mutate', 'drop', 'repeat')))
        if op == 'mutate':
            stream[i] = (channel, key, draw(mutated_msg(msg)))
        elif op == 'drop':
            del stream[i]
        else:
            stream.insert(i, stream[i])
    return stream


@fuzz(200)
@given(st.sampled_from(sorted(READS)).flatmap(lambda source: st.tuples(
    st.just(source), mutated_stream(source))), st.sampled_from(('projected', 'robot')),
    st.booleans(), st.sampled_from(('ir', 'pose')), st.booleans())
def test_a_session_fed_mutated_messages_never_raises(
        case: tuple[str, list[tuple[str, str | None, Any]]], mode: str, datum: bool,
        free_space_from: str, clamp: bool) -> None:
    """A whole run with broken messages in it, through every pose source and setting of the
    assembler: every message counted, the map and the pose estimate finite."""
    pose_source, stream = case
    session = new_session(pose_source, mode, datum, free_space_from=free_space_from,
                          clamp_ranges=clamp)
    for channel, key, msg in stream:
        session.handle(channel, msg, key)
    check_session(session, len(stream))



@fuzz(80)
@given(st.sampled_from(('odometry', 'pose', 'fused')),
       st.lists(st.tuples(floats(), floats(), floats()), min_size=1, max_size=8))
@example('fused', [(0.0, 1e308, 0.01)])
@example('odometry', [(0.0, 0.0, 0.01), (1e308, 0.0, 0.01), (0.1, 0.0, 0.01)])
def test_poses_and_variances_of_any_magnitude(
        pose_source: str, steps: list[tuple[float, float, float]]) -> None:
    """The run's odometry and poses moved to any x, y, and the variances of its odometry and
    fixes set to any value (1e308, 5e-324, NaN, ...): counted, mapped, finite."""
    session = new_session(pose_source, 'projected', datum=False)
    drawn = iter(steps)
    fed = 0
    for channel, key, msg in BASE:
        if channel not in READS[pose_source]:
            continue
        if channel in ('odometry', 'pose', 'gps'):
            x, y, variance = next(drawn, (None, None, None))
            if x is not None:
                msg = copy.deepcopy(msg)
                if channel == 'gps':
                    msg.position_covariance[0] = msg.position_covariance[4] = variance
                else:
                    pose = msg.pose.pose if channel == 'odometry' else msg.pose
                    pose.position.x, pose.position.y = x, y
                    if channel == 'odometry':
                        msg.pose.covariance[0] = msg.pose.covariance[7] = variance
        session.handle(channel, msg, key)
        fed += 1
    check_session(session, fed)
