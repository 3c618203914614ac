"""MappingSession: the map does not depend on how the topics' streams interleave."""

from __future__ import annotations

import json
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csom_mapper import ConstructiveSOM, CsomParams
from csom_mapper.core.geodesy import enu_to_geodetic
from csom_mapper.formats.mapfile import som_to_dict
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from msg_defs import builders
from msg_defs.types import RosbagsTypes, jazzy_typestore

T = RosbagsTypes(jazzy_typestore())
DATUM = (46.5, 6.5, 400.0)


def streams(steps: int = 60) -> dict[tuple[str, str | None], list[object]]:
    """Per-topic message streams of a walk past a victim (each topic in stamp order)."""
    out: dict[tuple[str, str | None], list[object]] = {('gps', None): [], ('detections', None): []}
    for i in range(4):
        out[('range', f'front_{i}')] = []
    for k in range(steps):
        stamp = (k + 1) * 100_000_000
        x = 0.1 * k
        lat, lon, alt = enu_to_geodetic(x, 0.02 * (k % 3), 0.0, *DATUM)
        out[('gps', None)].append(builders.build_navsatfix(T, stamp, 'gps_link', lat, lon, alt,
                                                           (0.01, 0.01, 0.01)))
        for i in range(4):
            r = 0.2 + 0.05 * ((k + i) % 4)
            out[('range', f'front_{i}')].append(builders.build_range(
                T, stamp, f'ir_front_{i}_link', r, 0.02, 0.4, 0.3))
        pts = [(1.0, 0.1, 0.0, 0.8)] if 20 <= k < 35 else []
        out[('detections', None)].append(builders.build_detections(T, stamp, 'base_link', pts))
    return out


def replay(order: list[tuple[str, str | None]], window: float = 5.0) -> str:
    """Feed the streams in the given topic order (one entry = that topic's next message)."""
    data = {k: list(v) for k, v in streams().items()}
    session = MappingSession(options=SessionOptions(reorder_window=window,
                                                    expected_inputs=tuple(data)))
    for source in order:
        channel, key = source
        session.handle(channel, data[source].pop(0), key)
    session.flush()
    return json.dumps(som_to_dict(session.som), sort_keys=True)


def in_stamp_order() -> list[tuple[str, str | None]]:
    keys = list(streams())
    return [k for _ in range(60) for k in keys]


@settings(max_examples=15, deadline=None, derandomize=True, database=None)
@given(st.randoms(use_true_random=False))
def test_any_interleaving_of_the_topics_gives_the_same_map(rnd: random.Random) -> None:
    """Shuffle which topic delivers next (each topic stays in order): the map is identical."""
    order = in_stamp_order()
    rnd.shuffle(order)
    assert replay(order) == replay(in_stamp_order())


def test_one_topic_drained_ahead_of_the_others_gives_the_same_map() -> None:
    """All fixes first, then the IR, then the detections (a backlog drained topic by topic).

    The 6 s of messages fit in a 10 s window; with a 2 s window the fixes are applied before
    the ranges arrive, and the map differs: the window bounds the skew it undoes.
    """
    keys = list(streams())
    order = [k for k in keys for _ in range(60)]
    assert replay(order, window=10.0) == replay(in_stamp_order(), window=10.0)
    assert replay(order, window=2.0) != replay(in_stamp_order(), window=2.0)


def test_without_the_window_order_matters() -> None:
    """The control: applied on arrival, the same drained order gives another map."""
    keys = list(streams())
    order = [k for k in keys for _ in range(60)]
    assert replay(order, window=0.0) != replay(in_stamp_order(), window=0.0)


def test_a_silent_topic_holds_nothing_back_longer_than_the_window() -> None:
    """Detections stop early: fixes and ranges still reach the map within the window."""
    data = streams()
    session = MappingSession(options=SessionOptions(reorder_window=1.0))
    session.handle('detections', data[('detections', None)][0])
    for k in range(60):
        session.handle('gps', data[('gps', None)][k])
        for i in range(4):
            session.handle('range', data[('range', f'front_{i}')][k], f'front_{i}')
    assert session.held <= 6 * 11  # at most the last second of messages is held
    assert session.som.stats['observations'] >= 45


def test_a_gps_only_run_is_not_held_for_the_odometry_it_never_gets() -> None:
    """'fused' expects fixes, odometry and IMU; with fixes alone (a GPS-only robot) the
    silent inputs hold messages back for one window of header time, then no longer: the
    fixes and ranges are applied as they come, nothing waits for a flush."""
    data = streams()
    session = MappingSession(options=SessionOptions(reorder_window=1.0, pose_source='fused'))
    held = []
    for k in range(60):
        session.handle('gps', data[('gps', None)][k])
        session.handle('detections', data[('detections', None)][k])
        for i in range(4):
            session.handle('range', data[('range', f'front_{i}')][k], f'front_{i}')
        held.append(session.held)
    assert held[:10] == [6 * (k + 1) for k in range(10)]  # the first window: all held
    assert max(held[10:]) <= 6  # then at most one step, until the next one completes it
    assert session.som.stats['observations'] >= 55


def test_unknown_channel_is_refused() -> None:
    """A typo in a channel name is a programming error, said plainly."""
    with pytest.raises(ValueError, match='unknown channel'):
        MappingSession().handle('gsp', object())


def pose_run(steps: int = 20) -> list[tuple[str, object]]:
    """A straight drive along +x at 0.5 m/s: odometry, then a fix, every 0.1 s."""
    out: list[tuple[str, object]] = []
    for k in range(1, steps + 1):
        stamp = k * 100_000_000
        x = 0.05 * k
        out.append(('odometry', builders.build_odometry(
            T, stamp, 'odom', 'base_link', x, 0.0, 0.0, (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4),
            0.5, 0.0, (1e-3, 0, 0, 1e-3))))
        lat, lon, alt = enu_to_geodetic(x, 0.0, 0.0, *DATUM)
        out.append(('gps', builders.build_navsatfix(T, stamp, 'gps_link', lat, lon, alt,
                                                    (0.04, 0.04, 0.1))))
    return out


def test_a_first_fix_later_than_the_window_is_a_rejection_not_a_crash() -> None:
    """The IMU moves the fused filter's time on while the fixes and odometry are late (a
    reader DDS matched late, on a busy machine): those older than the filter's time are
    counted as rejected, and the first fix after it starts the filter."""
    session = MappingSession(options=SessionOptions(reorder_window=1.0, pose_source='fused'))
    for k in range(1, 31):  # 3 s of IMU, no fix: past the window, the IMU is applied
        session.handle('imu', builders.build_imu(T, k * 100_000_000, 'imu_link',
                                                 (0.0, 0.0, 0.0, 1.0), 1e-4))
    for channel, msg in pose_run(40):  # the fix of each step before its odometry
        if channel == 'gps':
            session.handle(channel, msg)
    for channel, msg in pose_run(40):
        if channel == 'odometry':
            session.handle(channel, msg)
    session.flush()
    assert session.rejections.get('pose_filter', 0) > 0, session.rejections
    est = session.pose_estimate()
    assert est is not None and est.initialised and est.stamp == pytest.approx(4.0)


def test_pose_estimate_follows_the_applied_messages() -> None:
    """None before the first fix (no datum yet), then the filter's estimate of each step."""
    session = MappingSession(options=SessionOptions(reorder_window=0.0))
    run = pose_run()
    session.handle(*run[0])  # odometry alone: dead reckoning, not a map position
    assert session.pose_estimate() is None
    for k, (channel, msg) in enumerate(run[1:], start=1):
        session.handle(channel, msg)
        est = session.pose_estimate()
        assert est is not None and est.initialised
        step = k // 2 + 1  # the step of the message just applied
        assert est.stamp == pytest.approx(0.1 * step)
        assert est.x == pytest.approx(0.05 * step, abs=0.05)
        assert est.y == pytest.approx(0.0, abs=0.05)
        assert est.yaw == pytest.approx(0.0, abs=0.05)
        assert all(math.isfinite(v) for row in est.cov for v in row)
    assert est.cov[0][0] < 0.04  # fused: tighter than a single fix


def test_pose_estimate_waits_for_the_reorder_window() -> None:
    """Held messages are not in the estimate yet; after flush it is at the last step."""
    session = MappingSession(options=SessionOptions(reorder_window=5.0))
    for channel, msg in pose_run():
        session.handle(channel, msg)
    assert session.held == 40 and session.pose_estimate() is None
    session.flush()
    est = session.pose_estimate()
    assert est is not None
    assert (est.stamp, est.x) == pytest.approx((2.0, 1.0), abs=0.05)
    session.reset()
    assert session.pose_estimate() is None  # a new filter


@pytest.mark.parametrize('pose_source', ['gps', 'odometry'])
def test_pose_estimate_is_none_without_the_filter(pose_source: str) -> None:
    """Only 'fused' has an estimate to give."""
    session = MappingSession(options=SessionOptions(pose_source=pose_source,
                                                    reorder_window=0.0))
    for channel, msg in pose_run(3):
        session.handle(channel, msg)
    assert session.used[pose_source] == 3
    assert session.pose_estimate() is None


def looped(passes: int, on_time_jump: str, window: float) -> MappingSession:
    """The walk's streams played `passes` times in a row, stamps starting again each time
    (bag_play --loop, a restarted sim)."""
    session = MappingSession(options=SessionOptions(
        reorder_window=window, expected_inputs=tuple(streams()), on_time_jump=on_time_jump))
    for _ in range(passes):
        data = {k: list(v) for k, v in streams().items()}
        for channel, key in in_stamp_order():
            session.handle(channel, data[(channel, key)].pop(0), key)
    session.flush()
    return session


@pytest.mark.parametrize('window', [5.0, 0.0])
def test_time_going_back_restarts_the_stream(window: float) -> None:
    """A looped stream: the jump is detected once, nothing of the new stream is refused (the
    pose filter starts again), every observation is made; 'reset' gives the one-pass map."""
    once = looped(1, 'keep', window)
    kept = looped(2, 'keep', window)
    assert [j['input'] for j in kept.time_jumps] == ['gps']
    assert kept.time_jumps[0]['from_s'] == pytest.approx(6.0)
    assert kept.time_jumps[0]['to_s'] == pytest.approx(0.1)
    assert kept.summary()['time_jumps'] == 1
    assert kept.rejections == once.rejections == {}
    assert kept.observations == {k: 2 * n for k, n in once.observations.items()}
    estimate = kept.pose_estimate()
    assert estimate is not None and estimate.x == pytest.approx(5.9, abs=0.05)
    reset = looped(2, 'reset', window)
    assert json.dumps(som_to_dict(reset.som), sort_keys=True) == \
        json.dumps(som_to_dict(once.som), sort_keys=True)


def test_a_late_message_within_a_second_is_no_restart() -> None:
    """A fix 0.5 s older than its topic's newest is reordering, not a restart."""
    session = MappingSession(options=SessionOptions(reorder_window=5.0))
    lat, lon, alt = enu_to_geodetic(0.0, 0.0, 0.0, *DATUM)
    for stamp in (2_000_000_000, 1_500_000_000):
        session.handle('gps', builders.build_navsatfix(T, stamp, 'gps_link', lat, lon, alt,
                                                       (0.01, 0.01, 0.01)))
    assert session.time_jumps == []


def test_fuzz_found_a_pose_beyond_float_cells() -> None:
    """Odometry at x = 1e308 m (found by test_fuzz_msg_parsers.py) raised OverflowError out
    of `handle` (the IR hits' grid cell); now its waypoint is a counted rejection and the
    map goes on from the next pose."""
    session = MappingSession(options=SessionOptions(pose_source='odometry'))
    for k, x in enumerate((0.0, 1e308, 0.1)):
        stamp = (k + 1) * 100_000_000
        session.handle('odometry', builders.build_odometry(
            T, stamp, 'odom', 'base_link', x, 0.0, 0.3, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4],
            0.0, 0.0, [1e-3, 0, 0, 1e-3]))
        for i in range(4):
            session.handle('range', builders.build_range(
                T, stamp, f'ir_front_{i}_link', 0.2, 0.02, 0.4, 0.3), f'front_{i}')
    session.flush()
    assert session.rejections == {'observation_invalid': 1}
    assert session.observations['waypoint'] == 2


def test_damaged_stamps_restart_nothing() -> None:
    """A negative stamp or one beyond int32 seconds (found by the fuzz tests: a KeyError and
    an OverflowError out of the time-jump check) is a counted rejection, not a restart."""
    session = MappingSession(options=SessionOptions(reorder_window=5.0))
    lat, lon, alt = enu_to_geodetic(0.0, 0.0, 0.0, *DATUM)
    for sec in (-5, 10**12, 3):
        fix = builders.build_navsatfix(T, 0, 'gps_link', lat, lon, alt, (0.01, 0.01, 0.01))
        fix.header.stamp.sec = sec
        session.handle('gps', fix)
    session.flush()
    assert session.time_jumps == []
    assert sum(session.rejections.values()) >= 1


def test_a_loaded_map_keeps_the_victim_mode_it_was_built_with() -> None:
    """A robot-mode map handed to a projected-mode session is refused, as a live change is;
    in its own mode the other parameters are taken."""
    loaded = ConstructiveSOM(CsomParams(victim_position_mode='robot'))
    with pytest.raises(ValueError, match="cannot change from 'robot' to 'projected'"):
        MappingSession(CsomParams(), som=loaded)
    assert loaded.params.victim_position_mode == 'robot'
    session = MappingSession(CsomParams(victim_position_mode='robot', learning_rate=0.2),
                             som=loaded)
    assert session.som.params.learning_rate == 0.2
    assert session.assembler.options.victim_mode == 'robot'
    with pytest.raises(ValueError, match="cannot change from 'robot' to 'projected'"):
        session.set_params(CsomParams())
