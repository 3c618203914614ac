"""The pose EKF's heading from a gyro: its turn as the heading's motion, the gyro bias as a
state, the heading from GPS course, and a heading covariance that grows through a dropout."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np
import pytest

from csom_mapper.pipeline.pose_filter import PoseFilter, PoseFilterError, PoseFilterParams
from msg_defs import builders, parsers
from msg_defs.assembler import AssemblerOptions, ObservationAssembler
from msg_defs.parsers import Rejection
from msg_defs.types import RclpyTypes

RCLPY = RclpyTypes()
DATUM = (47.0, 8.0, 400.0)

DT = 0.05  # 20 Hz wheel odometry and IMU
GPS_EVERY = 4  # a fix every 4th step: 5 Hz
SPEED = 0.3
FIX_VAR = 0.03  # 0.3 m uniform GPS noise: sigma 0.17 m
# the filter's gyro model here, whatever the defaults: a gyro of 7 deg a minute or less; and
# its GPS model: half of a fix's variance taken for a slow bias, not estimated (these fixes
# are white, so an estimated share is 0, a model of its own: see
# test_the_default_filter_gives_the_gyro_bias_within_its_own_sigma)
GYRO = PoseFilterParams(gyro_arw=0.001, gyro_bias_sigma=0.002, gyro_bias_walk=5e-5,
                        gyro_scale_error=0.01, gps_bias_share=0.5, gps_share_window=0)


class Path(NamedTuple):
    t: list[float]
    x: list[float]
    y: list[float]
    yaw: list[float]


def square_path(duration: float, heading: float = 0.0) -> Path:
    """True poses every DT: 20 s straight at SPEED, then a 90 deg left turn in place over
    3 s, again and again."""
    t, x, y, yaw = [0.0], [0.0], [0.0], [heading]
    for k in range(1, round(duration / DT) + 1):
        phase = (k * DT) % 23.0
        v, w = (SPEED, 0.0) if phase < 20.0 else (0.0, (math.pi / 2.0) / 3.0)
        mid = yaw[-1] + 0.5 * w * DT
        t.append(k * DT)
        x.append(x[-1] + v * DT * math.cos(mid))
        y.append(y[-1] + v * DT * math.sin(mid))
        yaw.append(yaw[-1] + w * DT)
    return Path(t, x, y, yaw)


def drive(path: Path, *, gyro_bias: float, seed: int, gps: bool = True,
          dropout: tuple[float, float] | None = None, start_yaw: float | None = None,
          params: PoseFilterParams = GYRO) -> tuple[PoseFilter, list[tuple[float, ...]]]:
    """Wheel odometry (2 % long, its own heading off by a radius difference) and the gyro's
    turn (true turn + gyro_bias * DT + 1 mrad/sqrt(s) noise) every step, fixes at 5 Hz
    outside the dropout; the filter and (t, yaw error, yaw variance, gyro bias) per step."""
    rng = np.random.default_rng(seed)
    f = PoseFilter(params)
    f.start_at(0.0, path.x[0], path.y[0], 0.0025)
    if start_yaw is not None:
        f.update_yaw(0.0, start_yaw, 1e-4)
    ox = oy = oyaw = 0.0
    trace = []
    for k, stamp in enumerate(path.t):
        if k:
            c, s = math.cos(path.yaw[k - 1]), math.sin(path.yaw[k - 1])
            ex, ey = path.x[k] - path.x[k - 1], path.y[k] - path.y[k - 1]
            bx, by = 1.02 * (c * ex + s * ey), 1.02 * (c * ey - s * ex)
            true_turn = path.yaw[k] - path.yaw[k - 1]
            # a 0.4 % radius difference on a 0.16 m wheel base: 0.025 rad per metre
            dyaw = true_turn + 0.025 * math.hypot(bx, by)
            c, s = math.cos(oyaw), math.sin(oyaw)
            ox, oy, oyaw = ox + c * bx - s * by, oy + s * bx + c * by, oyaw + dyaw
            turn = true_turn + gyro_bias * DT + 0.001 * math.sqrt(DT) * float(rng.normal())
        else:
            turn = 0.0
        f.predict_turn(stamp, turn)
        f.predict_odometry(stamp, ox, oy, oyaw)
        if gps and k % GPS_EVERY == 0 and not (dropout and dropout[0] <= stamp < dropout[1]):
            half = math.sqrt(3.0 * FIX_VAR)
            ex, ey = (float(v) for v in rng.uniform(-half, half, 2))
            f.update_gps(stamp, path.x[k] + ex, path.y[k] + ey, [[FIX_VAR, 0.0], [0.0, FIX_VAR]])
        st = f.state()
        error = math.remainder(st.yaw - path.yaw[k], 2.0 * math.pi)
        trace.append((stamp, error, st.cov[2][2], f.gyro_bias()[0]))
    return f, trace


@pytest.mark.parametrize('bias', [0.002, -0.0015])
def test_a_constant_gyro_bias_is_estimated_and_removed(bias: float) -> None:
    """A gyro off by a constant rate (7 and 5 deg a minute): its integrated turn alone is
    0.4 rad off after 200 s; the filter learns the bias from the GPS and holds the heading."""
    path = square_path(200.0)
    f, trace = drive(path, gyro_bias=bias, seed=3, start_yaw=0.0)
    estimate, variance = f.gyro_bias()
    assert abs(estimate - bias) < 0.3 * abs(bias)
    # at most half the prior's sigma: the bias's walk (5e-5 rad/s per sqrt(s)) holds it there
    assert variance < (f.params.gyro_bias_sigma / 2.0) ** 2
    late = [abs(e) for t, e, _, _ in trace if t > 60.0]
    assert max(late) < 0.04  # rad; the gyro alone: |bias| * t, 0.12 rad at 60 s and more
    assert abs(bias) * 200.0 > 0.25


def test_without_fixes_the_bias_stays_in_the_heading() -> None:
    """Without GPS nothing tells the bias: the heading drifts with it, as the gyro's does
    (the same run as above but for the fixes: the fixes are what removed it)."""
    path = square_path(150.0)
    _, trace = drive(path, gyro_bias=0.002, seed=3, gps=False, start_yaw=0.0)
    assert abs(trace[-1][1]) > 0.25


def test_the_wheels_turn_is_not_the_heading_when_the_gyro_carries_it() -> None:
    """The wheels' heading drifts 0.025 rad a metre (unequal radii); with the gyro's turns
    the filter's heading does not follow it."""
    path = square_path(60.0)
    _, trace = drive(path, gyro_bias=0.0, seed=4, gps=False, start_yaw=0.0)
    assert abs(trace[-1][1]) < 0.02  # the wheels: 0.025 rad/m * ~16 m = 0.4 rad


def test_heading_from_gps_course() -> None:
    """The heading is unknown at the start (no IMU yaw; the odom frame is 40 deg off): the
    fixes along the track give it, and its variance shrinks from the prior's."""
    path = square_path(40.0, heading=math.radians(40.0))
    _, trace = drive(path, gyro_bias=0.0, seed=5)
    first_var = trace[0][2]
    assert first_var > 1.0  # pi^2/3: unknown
    after = [(abs(e), v) for t, e, v, _ in trace if t > 15.0]
    assert max(e for e, _ in after) < math.radians(5.0)
    assert max(v for _, v in after) < 0.01


@pytest.mark.parametrize('bias', [0.002, -0.0015])
def test_the_default_filter_gives_the_gyro_bias_within_its_own_sigma(bias: float) -> None:
    """With the GPS bias's share estimated (the default), white fixes give a share of 0, and
    the gyro bias learnt from them lies within two of the filter's own sigmas of the truth,
    a sigma at most half the prior's."""
    params = replace(GYRO, gps_bias_share=PoseFilterParams().gps_bias_share,
                     gps_share_window=PoseFilterParams().gps_share_window)
    assert params.gps_share_window > 0
    f, _ = drive(square_path(200.0), gyro_bias=bias, seed=3, start_yaw=0.0, params=params)
    estimate, variance = f.gyro_bias()
    assert f.gps_share() < 0.1
    assert abs(estimate - bias) < 2.0 * math.sqrt(variance)
    assert variance < (f.params.gyro_bias_sigma / 2.0) ** 2


def test_heading_covariance_grows_through_a_dropout() -> None:
    """Through 40 s without fixes the heading's variance grows every step (the gyro's noise
    and its bias's uncertainty, which grows with time squared), and the fixes shrink it again."""
    path = square_path(120.0)
    f, trace = drive(path, gyro_bias=0.001, seed=6, start_yaw=0.0, dropout=(60.0, 100.0))
    inside = [v for t, _, v, _ in trace if 60.0 <= t < 100.0]
    assert all(b > a for a, b in itertools.pairwise(inside))
    before = next(v for t, _, v, _ in trace if t >= 59.0)
    assert inside[-1] > 2.0 * before  # at least doubles
    sigma_bias = math.sqrt(f.params.gyro_bias_walk ** 2 * 40.0)  # at least the walk's part
    assert inside[-1] - inside[0] > (sigma_bias * 40.0) ** 2 / 3.0
    errors = [abs(e) for t, e, _, _ in trace if 60.0 <= t < 100.0]
    assert max(errors) < 3.0 * math.sqrt(inside[-1]) + 0.01  # honest: the error within it
    assert trace[-1][2] < 0.5 * inside[-1]


def test_a_gap_in_the_turns_hands_the_heading_to_the_wheels() -> None:
    """A turn input after a gap longer than odometry_timeout only sets the reference (the
    wheels carried the heading meanwhile); it is counted."""
    f = PoseFilter()
    assert not f.predict_turn(0.0, 0.0)
    assert f.predict_turn(0.05, 0.01)
    assert not f.predict_turn(5.0, 1.0)  # 1 rad over the gap: not applied
    assert f.state().yaw == pytest.approx(0.01)
    c = f.counters()
    assert (c.turns, c.turn_gaps) == (3, 1)
    with pytest.raises(PoseFilterError):
        f.predict_turn(6.0, math.nan)
    with pytest.raises(PoseFilterError):
        f.predict_turn(4.0, 0.0)


# -- the IMU's messages into the filter (msg_defs.assembler) --------------------------------

def _assembler(**options: Any) -> tuple[ObservationAssembler, PoseFilter]:
    f = PoseFilter()
    a = ObservationAssembler(AssemblerOptions(pose_source='fused', datum=DATUM,
                                              victim_mode='projected', **options),
                             pose_estimator=f)
    return a, f


def _imu(t: float, yaw: float | None, rate: float | None = None) -> Any:
    q = builders.yaw_to_quaternion(0.0 if yaw is None else yaw)
    msg = builders.build_imu(RCLPY, int(t * 1e9), 'imu_link', q, 1e-4,
                             angular_velocity=None if rate is None else (0.0, 0.0, rate),
                             angular_velocity_var=1e-6)
    if yaw is None:
        msg.orientation_covariance[0] = -1.0
    return msg


def test_an_imu_without_orientation_gives_its_rate() -> None:
    """orientation_covariance[0] -1: its angular_velocity.z is integrated (trapezoid), the
    choice is said once and every message counted; without a rate too it is refused."""
    a, f = _assembler(imu_mode='differential')
    for k in range(11):
        assert a.on_imu(_imu(0.1 * k, None, rate=0.5)) == []
    assert f.state().yaw == pytest.approx(0.5, abs=1e-9)  # 1 s at 0.5 rad/s
    assert a.imu_usage == {'rate': 11}
    assert len(a.notes) == 1 and 'no orientation' in a.notes[0]
    reading = parsers.parse_imu(_imu(2.0, None))
    assert isinstance(reading, Rejection) and reading.reason == 'imu_no_orientation'
    reading = parsers.parse_imu(_imu(2.0, None, rate=0.1))
    assert not isinstance(reading, Rejection)
    assert (reading.yaw, reading.rate, reading.rate_variance) == (None, 0.1, 1e-6)


def test_differential_takes_the_change_of_a_drifting_yaw() -> None:
    """'differential': the first yaw sets the heading once, then only its changes turn it
    (a yaw that jumps by 1 rad between two messages turns the heading by 1 rad, where
    'absolute' gates the jump out); 'relative' leaves the first yaw out."""
    a, f = _assembler()
    assert a.options.imu_mode == 'differential'
    a.on_imu(_imu(0.0, 0.3))
    assert f.state().yaw == pytest.approx(0.3, abs=1e-3)
    a.on_imu(_imu(0.05, 1.3))
    assert f.state().yaw == pytest.approx(1.3, abs=1e-3)
    assert a.imu_usage == {'heading_at_start': 1, 'differential': 2}
    b, g = _assembler(imu_mode='absolute')
    b.on_imu(_imu(0.0, 0.3))
    b.on_imu(_imu(0.05, 1.3))
    assert g.state().yaw == pytest.approx(0.3, abs=1e-3)
    assert b.rejections.as_dict() == {'yaw_outlier': 1}
    c, h = _assembler(imu_relative=True)
    c.on_imu(_imu(0.0, 0.3))
    c.on_imu(_imu(0.05, 0.4))
    assert h.state().yaw == pytest.approx(0.1, abs=1e-9)  # from the prior's 0
    assert 'heading_at_start' not in c.imu_usage
