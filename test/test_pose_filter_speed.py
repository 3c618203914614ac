"""The pose EKF without odometry: the speed along the heading as a state (gps_only_speed_noise),
so that noisy fixes move a robot that drives forwards, and the GPS course corrects the
heading; with odometry nothing of it joins."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest

from csom_mapper.pipeline.pose_filter import PoseFilter, PoseFilterParams

DT = 0.05  # the IMU's turns at 20 Hz
GPS_EVERY = 4  # a fix every 4th step: 5 Hz
SPEED = 0.3
FIX_SIGMA = 1.0  # 1 m Gaussian GPS noise per axis
WALK = PoseFilterParams(gps_only_speed_noise=0.0)  # the position a random walk
COAST = PoseFilterParams()  # the default: the speed as a state


class Path(NamedTuple):
    t: list[float]
    x: list[float]
    y: list[float]
    yaw: list[float]


def legs(duration: float) -> Path:
    """True poses every DT: 12 s straight at SPEED, then a 90 deg left turn in place over 2 s,
    again and again (a robot that stops to turn, as the sim's path follower does)."""
    t, x, y, yaw = [0.0], [0.0], [0.0], [0.0]
    for k in range(1, round(duration / DT) + 1):
        phase = (k * DT) % 14.0
        v, w = (SPEED, 0.0) if phase < 12.0 else (0.0, (math.pi / 2.0) / 2.0)
        mid = yaw[-1] + 0.5 * w * DT
        t.append(k * DT)
        x.append(x[-1] + v * DT * math.cos(mid))
        y.append(y[-1] + v * DT * math.sin(mid))
        yaw.append(yaw[-1] + w * DT)
    return Path(t, x, y, yaw)


def drive(path: Path, params: PoseFilterParams, seed: int, *, yaw_error: float = 0.0,
          odometry: bool = False) -> tuple[PoseFilter, list[tuple[float, float, float]]]:
    """The gyro's turn every step (true turn, 0.5 mrad/sqrt(s) noise), fixes at 5 Hz, the
    heading at the start `yaw_error` off (an IMU's first yaw); optionally exact odometry.
    The filter and, per step, (along-track, cross-track position error, yaw error)."""
    rng = np.random.default_rng(seed)
    f = PoseFilter(params)
    f.start_at(0.0, 0.0, 0.0, 0.01)
    f.update_yaw(0.0, yaw_error, 0.02 ** 2)
    errors = []
    r = [[FIX_SIGMA ** 2, 0.0], [0.0, FIX_SIGMA ** 2]]
    for k in range(len(path.t)):
        t = path.t[k]
        if k:
            turn = path.yaw[k] - path.yaw[k - 1] + 0.0005 * math.sqrt(DT) * rng.normal()
            f.predict_turn(t, turn)
        if odometry:
            f.predict_odometry(t, path.x[k], path.y[k], path.yaw[k])
        if k and k % GPS_EVERY == 0:
            nx, ny = FIX_SIGMA * rng.normal(size=2)
            f.update_gps(t, path.x[k] + nx, path.y[k] + ny, r)
        s = f.state()
        c, sn = math.cos(path.yaw[k]), math.sin(path.yaw[k])
        ex, ey = s.x - path.x[k], s.y - path.y[k]
        errors.append((c * ex + sn * ey, c * ey - sn * ex,
                       math.remainder(s.yaw - path.yaw[k], math.tau)))
    return f, errors


def _rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_the_speed_state_follows_the_robot_closer_than_a_random_walk(seed: int) -> None:
    """1 m fixes at 5 Hz: a random walk lags behind the robot and jumps with every fix; the
    speed state carries it along its heading, with no lag and a smaller error."""
    path = legs(140.0)
    _, walk = drive(path, WALK, seed)
    f, coast = drive(path, COAST, seed)
    settled = slice(len(path.t) // 4, None)  # after the first 35 s
    walk_along = [e[0] for e in walk[settled]]
    coast_along = [e[0] for e in coast[settled]]
    walk_2d = _rms([math.hypot(a, c) for a, c, _ in walk[settled]])
    coast_2d = _rms([math.hypot(a, c) for a, c, _ in coast[settled]])
    assert coast_2d < 0.75 * walk_2d, (coast_2d, walk_2d)
    assert sum(walk_along) / len(walk_along) < -0.1  # behind the robot
    assert abs(sum(coast_along) / len(coast_along)) < 0.05
    speed = f.speed()
    assert speed is not None and speed[1] < 0.2 ** 2


def test_the_gps_course_corrects_the_heading_without_odometry() -> None:
    """The IMU's first yaw 6 degrees off: with the speed state the fixes' course brings the
    heading within 1.5 degrees; as a random walk nothing measures it, and it stays off."""
    path = legs(140.0)
    off = math.radians(6.0)
    _, walk = drive(path, WALK, 3, yaw_error=off)
    _, coast = drive(path, COAST, 3, yaw_error=off)
    last = slice(-400, None)  # the last 20 s
    assert _rms([e[2] for e in coast[last]]) < math.radians(1.5)
    assert _rms([e[2] for e in walk[last]]) > math.radians(5.0)


def test_with_odometry_the_speed_never_joins() -> None:
    """Odometry carries the position: no speed state, and the same estimate to the bit as
    with the speed model off."""
    path = legs(30.0)
    on, on_errors = drive(path, COAST, 4, odometry=True)
    off, off_errors = drive(path, WALK, 4, odometry=True)
    assert on.speed() is None
    assert len(on.state().cov) == 3 and on_errors == off_errors
    assert on.state() == off.state()


def test_late_states_keep_their_places_through_a_reset() -> None:
    """The speed joins first, the building's axis after it: each keeps its own place, and a
    re-initialisation from a fix keeps both with the heading's block."""
    path = legs(20.0)
    f, _ = drive(path, COAST, 5)
    speed = f.speed()
    assert speed is not None
    yaw_var = f.state().cov[2][2]
    f.learn_wall_axis(0.0, 1e-4)
    axis = f.wall_axis()
    assert axis is not None and axis[1] == pytest.approx(yaw_var + 1e-4)
    assert f.speed() == speed
    t = path.t[-1]
    # fixes 30 m away, agreeing, for longer than reinit_after: the position re-initialises
    for k in range(1, 40):
        result = f.update_gps(t + 0.2 * k, 30.0, 30.0, [[1.0, 0.0], [0.0, 1.0]])
        if result.reset:
            break
    assert result.reset
    assert f.wall_axis() == axis
    after = f.speed()
    assert after is not None and after[0] == speed[0]  # the rejected fixes moved nothing


def test_the_speed_starts_again_after_odometry() -> None:
    """Odometry carried the position for a while: when it stops, the speed starts from its
    prior (mean 0), not from the value it had before."""
    path = legs(10.0)
    f, _ = drive(path, COAST, 6)
    before = f.speed()
    assert before is not None and before[0] > 0.1
    t = path.t[-1]
    for k in range(1, 21):  # 1 s of odometry standing still
        f.predict_odometry(t + 0.05 * k, 0.0, 0.0, 0.0)
    t += 1.0
    f.predict_turn(t + 1.5, 0.0)  # the odometry is stale by now: GPS-only again
    f.predict_turn(t + 1.55, 0.0)
    after = f.speed()
    assert after is not None
    assert after[0] == 0.0 and after[1] > 0.9
