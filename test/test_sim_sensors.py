"""Camera, IR, GPS and IMU of sim_bridge, each in a small hand-made room."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.physics import PhysicsWorld
from sim_bridge.robot import Pose2D
from sim_bridge.sensors import (
    Camera,
    CameraConfig,
    Gps,
    GpsConfig,
    Imu,
    ImuConfig,
    IrArray,
    IrConfig,
    victim_mask,
)
from sim_bridge.world_spec import Box, Victim, WorldSpec


def room() -> WorldSpec:
    """A 4 m x 2 m walled room with a short inner wall at x = 1 and a victim behind it."""
    t, h = 0.05, 0.2
    walls = (
        Box((1.0, -1.0 + t, h), (2.0, t, h)), Box((1.0, 1.0 - t, h), (2.0, t, h)),
        Box((-1.0 + t, 0.0, h), (t, 1.0, h)), Box((3.0 - t, 0.0, h), (t, 1.0, h)),
        Box((1.0, 0.0, h), (t, 0.5, h)),
    )
    rubble = (Box((2.5, -0.7, 0.05), (0.1, 0.1, 0.05), 0.3),
              Box((2.5, 0.7, 0.1), (0.2, 0.12, 0.02), 0.5, 0.5))
    return WorldSpec(name='room', bounds=(-1.0, -1.0, 3.0, 1.0), cell_size=1.0,
                     entrance=(0.0, 0.0), walls=walls, rubble=rubble,
                     victims=(Victim(1.6, 0.0),))


@pytest.fixture(scope='module')
def physics() -> Iterator[PhysicsWorld]:
    with PhysicsWorld(room()) as ph:
        yield ph


def test_camera_victim_behind_wall_is_not_seen(physics: PhysicsWorld) -> None:
    """Behind the inner wall: nobody; from the other side: one clearly confident detection."""
    cam = Camera(physics, CameraConfig(), 0.1)
    rng = np.random.default_rng(0)
    assert cam.detect(Pose2D(0.0, 0.0, 0.0), rng) == []
    dets = cam.detect(Pose2D(2.3, 0.0, math.pi), rng)
    assert len(dets) == 1
    d = dets[0]
    assert d.confidence > 0.5
    # The point is in the robot frame: straight ahead, at the victim's near surface.
    assert d.x == pytest.approx(0.7 - 0.1, abs=0.12)
    assert d.y == pytest.approx(0.0, abs=0.05)
    assert 0.0 < d.z < 0.25
    # To the robot's left (victim at +y in base_link) when turned right by 30 degrees.
    left = cam.detect(Pose2D(2.3, 0.0, math.pi - math.radians(20)), rng)
    assert len(left) == 1 and left[0].bearing > 0.2 and left[0].y > 0


def test_camera_colours_only_victims_are_grey(physics: PhysicsWorld) -> None:
    """Walls, rubble, floor and the empty background are never victim-coloured."""
    cfg = CameraConfig()
    cam = Camera(physics, cfg, 0.1)
    for pose in (Pose2D(0.0, 0.0, 0.0), Pose2D(2.0, 0.0, 0.0), Pose2D(0.0, 0.0, 2.5),
                 Pose2D(2.0, 0.3, -1.2), Pose2D(2.0, -0.3, 1.2)):
        rgb, depth = cam.render(pose)
        assert rgb.shape == (cfg.height, cfg.width, 3)
        assert depth.min() > 0
        assert not victim_mask(rgb, cfg).any(), pose


def test_ir_close_wall_and_open_space(physics: PhysicsWorld) -> None:
    """Facing the inner wall at min range the front IR reads ~1; in the open all read 0/+inf."""
    cfg = IrConfig()
    ir = IrArray(physics, cfg, 0.1)
    rng = np.random.default_rng(1)
    face = 1.0 - 0.05
    near = ir.read(Pose2D(face - 0.1 - cfg.min_range, 0.0, 0.0), rng)
    assert len(near) == 4
    front = [r for r in near if abs(r.angle) < math.radians(30)]
    assert all(r.value > 0.95 for r in front)
    assert np.mean([r.value for r in near]) > 0.8
    assert all(r.range_m == -math.inf or r.min_range <= r.range_m <= r.max_range for r in near)
    far = ir.read(Pose2D(0.0, 0.0, 0.0), rng)
    assert all(r.value == 0.0 and r.range_m == math.inf for r in far)
    mid = ir.read(Pose2D(face - 0.1 - 0.2, 0.0, 0.0), rng)
    assert 0.3 < max(r.value for r in mid) < 0.7


def test_gps_uniform_noise_bound_and_mean() -> None:
    """Uniform GPS noise stays within +-a, averages to the truth, variance a^2/3."""
    a = 0.2
    gps = Gps(GpsConfig(model='uniform', horizontal=a, vertical=a))
    rng = np.random.default_rng(2)
    pose = Pose2D(3.0, -2.0, 0.4)
    fixes = np.array([gps.read(pose, rng).enu for _ in range(4000)])
    err = fixes - np.array([3.0, -2.0, 0.0])
    assert np.abs(err).max() <= a
    assert np.abs(err.mean(axis=0)).max() < 0.01
    assert gps.read(pose, rng).covariance_diag == pytest.approx((a * a / 3,) * 3)
    assert err.var(axis=0) == pytest.approx([a * a / 3] * 3, rel=0.1)
    g = Gps(GpsConfig(model='gaussian', horizontal=0.3, vertical=0.5))
    assert g.read(pose, rng).covariance_diag == pytest.approx((0.09, 0.09, 0.25))


def test_imu_orientation_quaternion() -> None:
    """The quaternion encodes the (noisy) yaw; the variance matches the noise model."""
    imu = Imu(ImuConfig(yaw_noise=0.0))
    r = imu.read(Pose2D(0.0, 0.0, 1.0), 0.5, np.random.default_rng(3))
    x, y, z, w = r.orientation
    assert (x, y) == (0.0, 0.0)
    assert 2 * math.atan2(z, w) == pytest.approx(1.0)
    assert r.angular_velocity_z == 0.5
    assert Imu(replace(ImuConfig(), model='uniform', yaw_noise=0.3)).yaw_variance == \
        pytest.approx(0.03)
