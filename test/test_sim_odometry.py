"""Wheel odometry and GPS faults of sim_bridge: drift, covariance, frames, faults, seeds."""

from __future__ import annotations

import hashlib
import itertools
import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from csom_mapper import cli
from csom_mapper.evaluation.simulated import sim_config
from csom_mapper.evaluation.spec import GPS_FAULTS, EvalOptions
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate
from msg_defs import builders, parsers
from msg_defs.sim_messages import SimMessages
from msg_defs.types import RclpyTypes, RosbagsTypes, jazzy_typestore
from sim_bridge.errors import SimConfigError
from sim_bridge.gps_faults import GPS_FAULT_PRESETS
from sim_bridge.odometry import OdometryConfig, WheelOdometer
from sim_bridge.robot import Pose2D, wrap_angle
from sim_bridge.sensors import Gps, GpsConfig, noise_variance
from sim_bridge.sim import SensorFrame, SimConfig, Simulation, with_gps_faults, with_rates
from sim_bridge.world import WorldSpec, load_world

# sha256 of 15 s of paper-world readings (seed 3) made by the sim before odometry and GPS
# faults existed (commit 68a342a); see `_digest`. The new streams must leave it unchanged.
TODAY_DIGEST = 'afe7ba6b2f36feabcdee530be1fe9d7d0039f688933f2925eb8628b30d37b0d6'


@pytest.fixture(scope='module')
def paper() -> WorldSpec:
    return load_world('paper')


def _frames(world: WorldSpec, config: SimConfig, seed: int, seconds: float) -> list[SensorFrame]:
    with Simulation(world, config, seed) as sim:
        return list(sim.run(seconds))


def _digest(frames: list[SensorFrame]) -> str:
    """A hash of every pre-existing reading: pose, GPS, IMU yaw, IR ranges, detections (their
    fields before the measured span and top were added)."""
    h = hashlib.sha256()
    for f in frames:
        h.update(repr((f.step, f.true_pose, f.gps and tuple(f.gps.enu), f.imu and f.imu.yaw,
                       f.ir and [r.range_m for r in f.ir],
                       f.detections and [tuple(d)[:7] for d in f.detections])).encode())
    return h.hexdigest()


def _relative(start: Pose2D, pose: Pose2D) -> tuple[float, float, float]:
    """`pose` in the frame of `start` (what odom is: the start pose as origin)."""
    c, s = math.cos(start.yaw), math.sin(start.yaw)
    dx, dy = pose.x - start.x, pose.y - start.y
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose.yaw - start.yaw))


def _arc(steps: int, dt: float = 0.01, v: float = 0.3, w: float = 0.15) -> list[Pose2D]:
    """True poses of a robot on a constant arc, moved by the robot model's midpoint rule."""
    poses = [Pose2D(0.0, 0.0, 0.0)]
    for _ in range(steps):
        x, y, yaw = poses[-1]
        mid = yaw + w * dt / 2
        poses.append(Pose2D(x + v * math.cos(mid) * dt, y + v * math.sin(mid) * dt,
                            wrap_angle(yaw + w * dt)))
    return poses


# --------------------------------------------------------------------------- odometry


def test_slip_zero_odometry_is_the_true_pose(paper: WorldSpec) -> None:
    """Without slip or scale error, odom = the true pose relative to the start, to rounding."""
    cfg = replace(SimConfig(), odom=OdometryConfig(slip=0.0))
    frames = _frames(paper, with_rates(cfg, camera=0.0), 0, 40.0)
    start = frames[0].true_pose
    odoms = [f for f in frames if f.odom is not None]
    assert len(odoms) == 800
    worst = 0.0
    for f in odoms:
        assert f.odom is not None
        rx, ry, ryaw = _relative(start, f.true_pose)
        worst = max(worst, abs(f.odom.x - rx), abs(f.odom.y - ry),
                    abs(wrap_angle(f.odom.yaw - ryaw)))
        assert max(f.odom.pose_covariance) == 0.0
    assert worst < 1e-9
    assert math.hypot(odoms[-1].odom.x, odoms[-1].odom.y) > 5.0  # it did go somewhere


@pytest.mark.slow
def test_drift_grows_with_distance_and_covariance_is_honest() -> None:
    """Over many slip draws on one arc: the error spread grows with distance, and matches the
    propagated covariance; the covariance itself grows step by step."""
    steps, trials, half = 600, 300, 300
    poses = _arc(steps)
    rng = np.random.default_rng(7)
    cfg = OdometryConfig(slip=0.05)
    mid_err, end_err = [], []
    covs = []
    for trial in range(trials):
        odo = WheelOdometer(cfg, 0.16)
        for k in range(steps):
            odo.update(poses[k], poses[k + 1], 0.01, rng)
            if k + 1 == half:
                mid_err.append((odo.x - poses[half].x, odo.y - poses[half].y))
                if trial == 0:
                    covs.append(odo.reading().pose_covariance)
        end_err.append((odo.x - poses[-1].x, odo.y - poses[-1].y,
                        wrap_angle(odo.yaw - poses[-1].yaw)))
        if trial == 0:
            covs.append(odo.reading().pose_covariance)
    mid, end = np.array(mid_err), np.array(end_err)
    assert np.linalg.norm(end[:, :2], axis=1).mean() > 1.5 * np.linalg.norm(mid, axis=1).mean()
    p_mid, p_end = (np.array(c).reshape(3, 3) for c in covs)
    assert np.all(np.diag(p_end) > np.diag(p_mid)) and np.all(np.diag(p_mid) > 0)
    empirical = np.cov(end.T)
    for i in range(3):  # 300 samples: a variance within ~25 % of the truth
        assert empirical[i, i] == pytest.approx(p_end[i, i], rel=0.3), i
    assert empirical[0, 1] == pytest.approx(p_end[0, 1], abs=0.3 * math.sqrt(
        p_end[0, 0] * p_end[1, 1]))
    # Mean velocity over the interval and its variance.
    odo = WheelOdometer(OdometryConfig(slip=0.0), 0.16)
    for k in range(5):
        odo.update(poses[k], poses[k + 1], 0.01, rng)
    r = odo.reading()
    assert (r.linear, r.angular) == (pytest.approx(0.3), pytest.approx(0.15))
    assert r.twist_covariance == (0.0, 0.0, 0.0, 0.0)


def test_scale_error_is_a_bias_not_noise() -> None:
    """A 1 % scale error makes odometry travel 1 % too far, with no covariance from it."""
    poses = _arc(500, w=0.0)
    odo = WheelOdometer(OdometryConfig(slip=0.0, scale_error=0.01), 0.16)
    rng = np.random.default_rng(0)
    for a, b in itertools.pairwise(poses):
        odo.update(a, b, 0.01, rng)
    assert odo.x == pytest.approx(1.01 * poses[-1].x, rel=1e-9)
    assert odo.reading().pose_covariance == (0.0,) * 9


@pytest.mark.parametrize('world', ['rosbags', 'rclpy'])
def test_odometry_message_frames_covariance_and_parser(paper: WorldSpec, world: str) -> None:
    """nav_msgs/Odometry: odom -> base_link, REP 103 quaternion, 6x6 covariance with the
    planar block on x, y, yaw and 1e6 on the unused axes; parse_odometry reads it back."""
    T = RosbagsTypes(jazzy_typestore()) if world == 'rosbags' else RclpyTypes()
    frames = _frames(paper, with_rates(SimConfig(), camera=0.0), 1, 20.0)
    frame = [f for f in frames if f.odom is not None][-1]
    odom = frame.odom
    assert odom is not None
    msgs = {m.topic: m.msg for m in SimMessages(T).frame_messages(frame)}
    msg = msgs['odom']
    assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == frame.stamp_ns
    q = msg.pose.pose.orientation
    assert (q.x, q.y) == (0.0, 0.0) and 2 * math.atan2(q.z, q.w) == pytest.approx(odom.yaw)
    cov = np.asarray(msg.pose.covariance).reshape(6, 6)
    block = np.array(odom.pose_covariance).reshape(3, 3)
    assert cov[np.ix_((0, 1, 5), (0, 1, 5))] == pytest.approx(block)
    assert (cov[2, 2], cov[3, 3], cov[4, 4]) == (builders.UNUSED_VARIANCE,) * 3
    assert block[0, 0] > 0 and block[2, 2] > 0
    tcov = np.asarray(msg.twist.covariance).reshape(6, 6)
    assert tcov[0, 0] == odom.twist_covariance[0] and tcov[5, 5] == odom.twist_covariance[3]
    assert all(tcov[i, i] == builders.UNUSED_VARIANCE for i in (1, 2, 3, 4))
    assert msg.twist.twist.linear.x == odom.linear
    reading = parsers.parse_odometry(msg)
    assert isinstance(reading, parsers.PoseReading)
    assert (reading.x, reading.y, reading.frame_id) == (odom.x, odom.y, 'odom')
    assert reading.yaw == pytest.approx(odom.yaw)


def test_odometry_off_and_rate(paper: WorldSpec) -> None:
    """Rate 0 means no odometry; 10 Hz gives 10 readings a second; a bad rate is refused."""
    off = _frames(paper, with_rates(SimConfig(), camera=0.0, odom=0.0), 0, 1.0)
    assert all(f.odom is None for f in off)
    ten = _frames(paper, with_rates(SimConfig(), camera=0.0, odom=10.0), 0, 1.0)
    assert sum(f.odom is not None for f in ten) == 10
    with pytest.raises(SimConfigError, match=r'odom_rate_hz = 30\.0 Hz'):
        SimConfig(odom_rate_hz=30.0)
    with pytest.raises(SimConfigError, match='odometry slip must be in'):
        SimConfig.from_mapping({'odom': {'slip': -0.1}})


# --------------------------------------------------------------------------- determinism


def test_old_readings_bit_identical_and_new_streams_seeded(paper: WorldSpec) -> None:
    """Odometry on and faults off: today's GPS, IMU, IR and camera readings to the bit; the
    new streams repeat for a seed and differ across seeds."""
    frames = _frames(paper, SimConfig(), 3, 15.0)
    assert any(f.detections for f in frames)
    assert _digest(frames) == TODAY_DIGEST
    off = _frames(paper, with_gps_faults(with_rates(SimConfig(), odom=0.0), 'none'), 3, 15.0)
    assert _digest(off) == TODAY_DIGEST
    faulty = with_gps_faults(SimConfig(), 'realistic')
    a, b = _frames(paper, faulty, 3, 5.0), _frames(paper, faulty, 3, 5.0)
    assert a == b
    c = _frames(paper, faulty, 4, 5.0)
    assert [f.odom for f in a if f.odom] != [f.odom for f in c if f.odom]
    # Faults on: IMU, IR, camera and the true path are still today's.
    assert [(f.imu, f.ir, f.detections, f.true_pose) for f in a] == \
        [(f.imu, f.ir, f.detections, f.true_pose) for f in frames[:500]]


# --------------------------------------------------------------------------- GPS faults


def _fixes(config: GpsConfig, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, Gps]:
    """n fixes at the origin, 5 Hz: ENU errors and validity."""
    gps = Gps(config, period_s=0.2, fault_rng=np.random.default_rng(seed + 100))
    rng = np.random.default_rng(seed)
    pose = Pose2D(0.0, 0.0, 0.0)
    readings = [gps.read(pose, rng) for _ in range(n)]
    return (np.array([r.enu for r in readings]), np.array([r.valid for r in readings]), gps)


def test_bias_wanders_with_its_time_constant() -> None:
    """The bias is a Gauss-Markov process: sigma as set, lag-1 correlation exp(-T / tau)."""
    err, valid, _ = _fixes(GpsConfig(horizontal=0.0, vertical=0.0, bias_sigma=0.5,
                                     bias_tau=30.0), 40_000)
    assert valid.all()
    for axis in range(3):
        e = err[:, axis]
        assert e.std() == pytest.approx(0.5, rel=0.2)
        assert np.corrcoef(e[:-1], e[1:])[0, 1] == pytest.approx(math.exp(-0.2 / 30), abs=0.003)
        assert np.corrcoef(e[:-150], e[150:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.15)
    white, _, _ = _fixes(GpsConfig(), 5_000)
    assert abs(np.corrcoef(white[:-1, 0], white[1:, 0])[0, 1]) < 0.05


def test_outliers_at_their_rate_and_duration() -> None:
    """Jumps of the set magnitude, starting at about rate x time, one fix or `duration` long."""
    n, rate = 50_000, 0.05  # 10 000 s: ~500 jumps
    err, _, _ = _fixes(GpsConfig(horizontal=0.0, vertical=0.0, outlier_rate=rate,
                                 outlier_magnitude=5.0), n)
    norm = np.linalg.norm(err[:, :2], axis=1)
    jumps = norm > 1.0
    assert norm[jumps] == pytest.approx(5.0)
    assert jumps.sum() == pytest.approx(rate * n * 0.2, rel=0.15)
    assert (jumps[1:] & jumps[:-1]).sum() < 0.05 * jumps.sum()  # one fix each, mostly
    held, _, _ = _fixes(GpsConfig(horizontal=0.0, vertical=0.0, outlier_rate=rate,
                                  outlier_duration=1.0), n)
    on = np.linalg.norm(held[:, :2], axis=1) > 1.0
    starts = np.flatnonzero(on[1:] & ~on[:-1]) + 1
    lengths = [int(np.argmin(on[s:])) for s in starts[:-1]]
    assert min(lengths) >= 5 and np.median(lengths) == 5


def test_dropouts_are_no_fix_and_leave_the_noise_alone(paper: WorldSpec) -> None:
    """Dropouts last their duration, come at about their rate, go out as NO_FIX (which the
    parser refuses), and change nothing else: the positions are the fault-free ones."""
    cfg = GpsConfig(dropout_rate=0.02, dropout_duration=3.0)
    err, valid, _ = _fixes(cfg, 50_000)
    clean, _, _ = _fixes(GpsConfig(), 50_000)
    assert np.array_equal(err, clean)
    starts = np.flatnonzero(~valid[1:] & valid[:-1]) + 1
    assert len(starts) == pytest.approx(0.02 * 10_000 / (1 + 0.02 * 3.0), rel=0.2)
    runs = [int(np.argmax(valid[s:])) for s in starts[:-1]]
    assert min(runs) >= 15 and np.median(runs) == 15
    sim_cfg = replace(with_rates(SimConfig(), camera=0.0),
                      gps=replace(GpsConfig(), dropout_rate=0.2, dropout_duration=1.0))
    frames = _frames(paper, sim_cfg, 0, 20.0)
    fixes = [f for f in frames if f.gps is not None]
    bad = [f for f in fixes if not f.gps.valid]
    assert bad and len(bad) < len(fixes)
    T = RosbagsTypes(jazzy_typestore())
    for frame, want in ((bad[0], 'gps_no_fix'), (next(f for f in fixes if f.gps.valid), None)):
        msg = next(m.msg for m in SimMessages(T).frame_messages(frame) if m.topic == 'gps/fix')
        result = parsers.parse_navsatfix(msg)
        if want is None:
            assert msg.status.status == T.NavSatStatus.STATUS_FIX
            assert isinstance(result, parsers.Fix)
        else:
            assert msg.status.status == T.NavSatStatus.STATUS_NO_FIX
            assert isinstance(result, parsers.Rejection) and result.reason == want


@pytest.mark.parametrize(('model', 'scale'), [('uniform', 0.1), ('gaussian', 0.3)])
def test_fix_covariance_is_white_plus_bias_variance(model: str, scale: float) -> None:
    """NavSatFix covariance = white noise variance + the bias's stationary sigma^2, per axis."""
    cfg = replace(with_gps_faults(SimConfig(), 'realistic').gps, model=model,  # type: ignore[arg-type]
                  horizontal=scale, vertical=2 * scale)
    _, _, gps = _fixes(cfg, 1)
    sigma = GPS_FAULT_PRESETS['realistic']['bias_sigma']
    h, v = noise_variance(model, scale), noise_variance(model, 2 * scale)
    assert gps.covariance_diag == pytest.approx((h + sigma**2, h + sigma**2, v + sigma**2))
    msg = builders.build_navsatfix(RosbagsTypes(jazzy_typestore()), 0, 'gps_link', 46.5, 6.5,
                                   400.0, gps.covariance_diag)
    assert msg.position_covariance[[0, 4, 8]] == pytest.approx(gps.covariance_diag)
    assert Gps(GpsConfig(model=model, horizontal=scale)).covariance_diag[0] == \
        pytest.approx(h)


def test_presets_and_knobs() -> None:
    """A preset sets the knobs, explicit keys override it; bad names and values are refused."""
    cfg = SimConfig.from_mapping({'gps': {'faults': 'realistic', 'bias_sigma': 1.5}})
    assert cfg.gps.bias_sigma == 1.5
    assert cfg.gps.outlier_rate == GPS_FAULT_PRESETS['realistic']['outlier_rate'] > 0
    assert SimConfig.from_mapping({'gps': {'faults': 'none'}}).gps == GpsConfig()
    assert tuple(GPS_FAULT_PRESETS) == GPS_FAULTS
    with pytest.raises(SimConfigError, match="unknown GPS fault preset 'bogus'"):
        SimConfig.from_mapping({'gps': {'faults': 'bogus'}})
    with pytest.raises(SimConfigError, match='GPS bias_tau must be > 0'):
        GpsConfig(bias_tau=0.0)
    with pytest.raises(SimConfigError, match='GPS outlier_rate must be a finite number'):
        GpsConfig(outlier_rate=-1.0)
    with pytest.raises(SimConfigError, match='unknown GPS fault knob'):
        with_gps_faults(SimConfig(), 'none', wobble=1.0)
    e = sim_config(EvalOptions(gps_faults='realistic', odometry=False, odom_slip=0.1))
    assert e.gps.dropout_rate > 0 and e.odom_rate_hz == 0.0 and e.odom.slip == 0.1


# --------------------------------------------------------------------------- tools


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    out = tmp_path_factory.mktemp('odom') / 'run'
    simulate(out, SimulateOptions(duration=2.0, seed=0, gps_faults='realistic'))
    yield out


def test_simulated_bag_has_decodable_odom(run_dir: Path) -> None:
    """`csom simulate` records /odom at 20 Hz; each message decodes and parses."""
    with AnyReader([run_dir / BAG_DIR], default_typestore=jazzy_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == '/odom']
        assert [c.msgtype for c in conns] == ['nav_msgs/msg/Odometry']
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert len(msgs) == 40
    assert {(m.header.frame_id, m.child_frame_id) for m in msgs} == {('odom', 'base_link')}
    assert (msgs[0].pose.pose.position.x, msgs[0].pose.pose.position.y) == (0.0, 0.0)
    assert msgs[-1].pose.pose.position.x > 0.2  # the robot drove ahead along its start yaw
    assert msgs[-1].pose.covariance[0] > msgs[10].pose.covariance[0] > 0.0
    assert all(isinstance(parsers.parse_odometry(m), parsers.PoseReading) for m in msgs)


def test_cli_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--no-odometry drops /odom; bad slip or preset values: one line, exit 2, no bag."""
    assert cli.main(['simulate', '--duration', '0.3', '--quiet', '--no-odometry',
                     '--out', str(tmp_path / 'a')]) == 0
    with AnyReader([tmp_path / 'a' / BAG_DIR], default_typestore=jazzy_typestore()) as reader:
        assert '/odom' not in {c.topic for c in reader.connections}
    capsys.readouterr()
    assert cli.main(['simulate', '--duration', '0.3', '--odom-slip', '0.9',
                     '--out', str(tmp_path / 'b')]) == 2
    err = capsys.readouterr().err
    assert 'odometry slip must be in [0, 0.5]' in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'b' / BAG_DIR).exists()
    with pytest.raises(SystemExit) as exc:
        cli.main(['simulate', '--gps-faults', 'bogus', '--out', str(tmp_path / 'c')])
    assert exc.value.code == 2
    assert "invalid choice: 'bogus'" in capsys.readouterr().err
    assert cli.main(['eval', '--odom-slip', '0.9', '--seeds', '0',
                     '--out', str(tmp_path / 'e')]) == 2
    assert 'odometry slip must be in' in capsys.readouterr().err
