"""The simulation loop of sim_bridge: time, rates, determinism, collisions, controllers."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sim_bridge.errors import SimConfigError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.robot import RobotConfig
from sim_bridge.sim import SimConfig, Simulation, with_rates
from sim_bridge.world import WorldSpec, load_world

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def paper() -> WorldSpec:
    return load_world('paper')


def test_time_and_rates(paper: WorldSpec) -> None:
    """Integer stamps from the step counter; each sensor on its own period."""
    with Simulation(paper, with_rates(SimConfig(), camera=0.0), seed=0) as sim:
        frames = list(sim.run(1.0))
    assert [f.step for f in frames] == list(range(100))
    assert all(f.stamp_ns == f.step * 10_000_000 for f in frames)
    counts = {k: sum(getattr(f, k) is not None for f in frames)
              for k in ('gps', 'imu', 'ir', 'detections')}
    assert counts == {'gps': 5, 'imu': 20, 'ir': 10, 'detections': 0}
    assert frames[0].gps is not None and frames[0].ir is not None


def test_bad_rate_rejected() -> None:
    """A rate that is not a whole number of steps is refused."""
    with pytest.raises(SimConfigError, match=r'gps_rate_hz = 3\.0 Hz'):
        SimConfig(gps_rate_hz=3.0)
    with pytest.raises(SimConfigError, match="unknown simulation parameter 'foo'"):
        SimConfig.from_mapping({'foo': 1})
    cfg = SimConfig.from_mapping({'gps': {'model': 'gaussian'}, 'ir_rate_hz': 20.0})
    assert cfg.gps.model == 'gaussian' and cfg.ir_rate_hz == 20.0


def test_same_seed_same_frames(paper: WorldSpec) -> None:
    """Two interleaved simulations with one seed give identical frames; another seed differs."""
    cfg = SimConfig()
    with Simulation(paper, cfg, seed=4) as a, Simulation(paper, cfg, seed=4) as b, \
            Simulation(paper, cfg, seed=5) as c:
        fa, fb, fc = [], [], []
        for _ in range(1500):
            fa.append(a.step())
            fb.append(b.step())
            fc.append(c.step())
    assert fa == fb
    assert fa != fc
    assert any(f.detections for f in fa), 'the first victim should come into view'


def test_robot_never_inside_an_obstacle(paper: WorldSpec) -> None:
    """Random wheel commands for two minutes: the body never overlaps any obstacle."""
    gt = GroundTruth(paper)
    cfg = replace(with_rates(SimConfig(), camera=0.0, ir=0.0, gps=0.0, imu=0.0),
                  controller='random')
    radius = cfg.robot.radius
    worst = math.inf
    moved = 0.0
    with Simulation(paper, cfg, seed=11) as sim:
        last = None
        for f in sim.run(120.0):
            x, y, _ = f.true_pose
            worst = min(worst, gt.clearance(x, y) - radius)
            if last is not None:
                moved += math.dist(last, (x, y))
            last = (x, y)
    assert worst >= -1e-6
    assert moved > 10.0


def test_explorer_uses_ir_and_stays_clear(paper: WorldSpec) -> None:
    """The reactive explorer moves, stops at its time limit, and never enters an obstacle."""
    gt = GroundTruth(paper)
    cfg = replace(with_rates(SimConfig(), camera=0.0), controller='explore', time_limit=40.0)
    with Simulation(paper, cfg, seed=2) as sim:
        poses = [f.true_pose for f in sim.run(60.0, stop_when_done=True)]
        assert sim.done
    assert len(poses) == pytest.approx(4000, abs=2)
    assert min(gt.clearance(p.x, p.y) for p in poses) >= cfg.robot.radius - 1e-6
    assert max(math.dist(poses[0][:2], p[:2]) for p in poses) > 1.0


def test_scripted_path_reaches_its_end_and_sees_every_victim(paper: WorldSpec) -> None:
    """Pure pursuit along paper.yaml's path arrives in time, keeps clear of obstacles, and
    the camera sees each of the five victims (and nothing that is not a victim)."""
    gt = GroundTruth(paper)
    cfg = with_rates(SimConfig(), ir=0.0, gps=0.0, imu=0.0)
    seen = [0] * len(paper.victims)
    with Simulation(paper, cfg, seed=0) as sim:
        frames = list(sim.run(200.0, stop_when_done=True))
        assert sim.done
    last = frames[-1]
    assert last.stamp_ns < 150 * 10**9
    assert math.dist(last.true_pose[:2], paper.path[-1]) < 0.15
    assert min(gt.clearance(f.true_pose.x, f.true_pose.y) for f in frames[::5]) > 0.12
    for f in frames:
        x, y, yaw = f.true_pose
        for d in f.detections or ():
            px = x + math.cos(yaw) * d.x - math.sin(yaw) * d.y
            py = y + math.sin(yaw) * d.x + math.cos(yaw) * d.y
            dist = [math.hypot(px - v.x, py - v.y) for v in paper.victims]
            k = dist.index(min(dist))
            assert dist[k] < 0.4, f'detection at ({px:.2f}, {py:.2f}) is no victim'
            seen[k] += 1
    assert min(seen) >= 3, seen


def test_robot_config_checked() -> None:
    """Nonsense robot parameters are refused."""
    with pytest.raises(SimConfigError):
        RobotConfig(radius=0.0)
