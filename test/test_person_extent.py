"""The detector's size of a person against a wall with another grey object farther along it:
measured on the person's own points (`object_pixels`, the Euclidean clustering of a depth
detector), and the cluttered tour's leg straight at each person."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.cluttered import generate_cluttered_world, larger_than_a_person
from sim_bridge.decoys import FACE_LENGTH
from sim_bridge.errors import SimConfigError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.physics import PhysicsWorld
from sim_bridge.robot import Pose2D
from sim_bridge.sensors import Camera, CameraConfig, object_pixels
from sim_bridge.world import victim_view
from sim_bridge.world_spec import Box, Decoy, Victim, WorldSpec

#: A pixel's footprint (m) 1 m from the sim's camera (80 px over a 60 degree view).
PIXEL_AT_1M = 2.0 * math.tan(math.radians(30.0)) / 80.0


def _strip(depths: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One image row of pixels with these depths, 0.01 m apart across: rows, cols, points."""
    n = len(depths)
    cols = np.arange(n)
    points = np.array([(d, 0.01 * k, 0.1) for k, d in enumerate(depths)])
    return np.zeros(n, dtype=int), cols, points


def test_a_depth_step_splits_a_blob_and_a_slope_does_not() -> None:
    """Four pixels at 1 m beside three at 3 m: the seed's four, or the seed's three; a surface
    sloping 5 cm a pixel stays one; an infinite tolerance takes every pixel."""
    rows, cols, points = _strip([1.0, 1.0, 1.0, 1.0, 3.0, 3.0, 3.0])
    assert object_pixels(rows, cols, points, 1, 0.12).tolist() == [True] * 4 + [False] * 3
    assert object_pixels(rows, cols, points, 5, 0.12).tolist() == [False] * 4 + [True] * 3
    assert object_pixels(rows, cols, points, 1, math.inf).all()
    rows, cols, points = _strip([1.0 + 0.05 * k for k in range(7)])
    assert object_pixels(rows, cols, points, 0, 0.12).all()


def test_pixels_linked_only_through_a_far_gap_are_apart() -> None:
    """Two columns of pixels side by side in the image, the second 0.5 m deeper: the seed's
    column; one pixel alone is its own object."""
    rows = np.array([0, 1, 2, 0, 1, 2])
    cols = np.array([0, 0, 0, 1, 1, 1])
    points = np.array([(1.0, 0.0, 0.01 * r) for r in range(3)]
                      + [(1.5, 0.01, 0.01 * r) for r in range(3)])
    assert object_pixels(rows, cols, points, 4, 0.12).tolist() == [False] * 3 + [True] * 3
    one = object_pixels(np.array([3]), np.array([7]), np.array([(2.0, 0.0, 0.0)]), 0, 0.12)
    assert one.tolist() == [True]


def test_a_tolerance_must_be_positive() -> None:
    with pytest.raises(SimConfigError, match='cluster_tolerance'):
        CameraConfig(cluster_tolerance=0.0)


def test_the_limb_of_a_person_stays_with_them() -> None:
    """Neighbouring pixels on a 0.1 m cylinder, one at its limb: within 0.12 m of each other
    up to 4 m away (a pixel's footprint and the depth step at the limb)."""
    r = 0.1
    for distance in (0.5, 1.0, 2.0, 3.0, 4.0):
        s = distance * PIXEL_AT_1M
        step = math.sqrt(max(0.0, 2.0 * r * s - s * s))
        assert math.hypot(s, step) <= 0.12, distance


def corridor() -> WorldSpec:
    """A corridor with two persons against its left wall, 1.07 m apart (cluttered seed 6's
    persons as the robot saw them coming down it)."""
    walls = (Box((1.5, 0.44, 0.2), (2.5, 0.05, 0.2)), Box((1.5, -0.5, 0.2), (2.5, 0.05, 0.2)))
    return WorldSpec(name='corridor', bounds=(-1.0, -0.6, 4.0, 0.6), cell_size=1.0,
                     entrance=(0.0, 0.0), walls=walls,
                     victims=(Victim(1.06, 0.26), Victim(2.13, 0.27)))


def test_a_person_against_a_wall_with_another_behind_measures_as_one() -> None:
    """The two persons touch in the image, one blob: measured whole it is 0.4 m across (a
    decoy's size), measured on the near person's points at most a person and a pixel; the
    detection itself (point, confidence, pixels) is the same either way."""
    with PhysicsWorld(corridor()) as ph:
        for yaw in (-0.08, 0.0, 0.05):
            pose = Pose2D(0.0, 0.0, yaw)
            ph.robot_clearance(pose.x, pose.y)
            (one,) = Camera(ph, CameraConfig(), 0.1).detect(pose, np.random.default_rng(1))
            (whole,) = Camera(ph, CameraConfig(cluster_tolerance=math.inf), 0.1).detect(
                pose, np.random.default_rng(1))
            assert whole.span > 0.4, (yaw, whole)
            assert 0.15 < one.span <= 0.2 + one.range * PIXEL_AT_1M, (yaw, one)
            assert one.top <= 0.25 + one.range * PIXEL_AT_1M
            assert one[:7] == whole[:7]


def test_the_cluttered_tour_drives_straight_at_each_person() -> None:
    """A small cluttered world's tour has, for every person, a leg FACE_LENGTH long on the
    line to the person that ends 0.45 m from them; its decoys are larger than a person."""
    world = generate_cluttered_world(0, (6, 6), n_victims=4, n_decoys=2)
    assert len(world.decoys) == 2 and all(larger_than_a_person(d) for d in world.decoys)
    legs = list(zip(world.path, world.path[1:], strict=False))
    for k, v in enumerate(world.victims):
        def at(a: tuple[float, float], b: tuple[float, float], v: Victim = v) -> bool:
            ua = (a[0] - v.x, a[1] - v.y)
            ub = (b[0] - v.x, b[1] - v.y)
            cross = ua[0] * ub[1] - ua[1] * ub[0]
            return (abs(math.hypot(*ua) - 0.45 - FACE_LENGTH) < 0.01
                    and abs(math.hypot(*ub) - 0.45) < 0.01 and abs(cross) < 0.01)
        assert any(at(a, b) for a, b in legs), k


def test_no_leg_fits_a_person_boxed_in() -> None:
    """A person in a box 0.8 m square has no 0.8 m leg at them: None (the tour falls back to
    its plain approach point)."""
    t, h = 0.05, 0.2
    walls = (Box((0.0, -0.45, h), (0.5, t, h)), Box((0.0, 0.45, h), (0.5, t, h)),
             Box((-0.45, 0.0, h), (t, 0.5, h)), Box((0.45, 0.0, h), (t, 0.5, h)))
    world = WorldSpec(name='box', bounds=(-0.5, -0.5, 0.5, 0.5), cell_size=1.0,
                      entrance=(0.0, 0.0), walls=walls, victims=(Victim(0.2, 0.2),))
    gt = GroundTruth(world, resolution=0.02)
    assert victim_view(gt, world.victims[0], 0.45, FACE_LENGTH, 0.16) is None


def test_a_person_sized_view_counts_its_weight_however_small() -> None:
    """A clear view of a person's size, one of half of it and one of a crate's end (0.2 m x
    0.18 m) each count their weight for a person, the confidence here: one unit at most, the
    smaller no more; a view beyond a person's size counts against by its excess."""
    from msg_defs.parsers import Detection
    from msg_defs.person import DEFAULT_PERSON

    f = 40.0 / math.tan(math.radians(30.0))
    views = [(0.18, 0.25), (0.09, 0.12), (0.2, 0.18)]
    amounts = [DEFAULT_PERSON.evidence(Detection(1.0, 0.0, 0.1, 0.9, span, top), 1.0, f, 20.0)
               .amount for span, top in views]
    assert amounts == [0.9, 0.9, 0.9]
    whole = DEFAULT_PERSON.evidence(Detection(0.5, 0.0, 0.1, 1.0, 0.30, 0.18), 0.5, f, 20.0)
    assert -2.0 < whole.amount < -1.5 and whole.excess > 1.5


def test_a_crate_seen_end_on_then_whole_then_in_part_stays_refuted() -> None:
    """Cluttered seed 5's crate in one place: 20 views of its end (0.2 m x 0.18 m) make an
    active node, four whole views from 0.5 m (0.30 m across) refute it, and two partial views
    of it after them (0.125 m across) do not bring it back: each counts one unit, not the 2.3
    that 1 - excess gave (the second would have revived it)."""
    from csom_mapper.core.victims import VictimState
    from csom_mapper.pipeline.session import MappingSession, SessionOptions
    from msg_defs import builders, contract
    from msg_defs.types import RosbagsTypes, jazzy_typestore

    types = RosbagsTypes(jazzy_typestore())
    cov = (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4)
    mount = contract.CAMERA_MOUNT[0]
    session = MappingSession(options=SessionOptions(pose_source='odometry',
                                                    free_space_from='pose',
                                                    reorder_window=0.0))

    def frame(k: int, ahead: float, span: float, top: float) -> None:
        stamp = 1_000_000_000 + k * 100_000_000
        session.handle('odometry', builders.build_odometry(
            types, stamp, 'odom', 'base_link', 4.0 - ahead - mount, 0.0, 0.0, cov, 0.0, 0.0,
            (1e-4, 0, 0, 1e-4)))
        session.handle('camera_info', builders.build_camera_info(
            types, stamp, contract.CAMERA_FRAME, 80, 60, math.radians(60.0)))
        session.handle('detections', builders.build_detections(
            types, stamp, contract.BASE_FRAME, [(ahead + mount, 0.0, 0.1, 1.0, span, top)]))

    for k in range(20):
        frame(k, 1.0, 0.2, 0.18)
    (v,) = session.som.shown_victims()
    for k in range(20, 24):
        frame(k, 0.5, 0.30, 0.18)
    assert session.som.victim(v).state is VictimState.INACTIVE
    for k in range(24, 26):
        frame(k, 0.5, 0.125, 0.18)
    assert session.som.victim(v).state is VictimState.INACTIVE
    assert session.som.shown_victims() == []


def test_a_decoy_no_larger_than_a_person_is_no_cluttered_decoy() -> None:
    """cluttered-large seed 1's box (0.14 m x 0.19 m x 0.19 m, 0.24 m across its diagonal) is
    a person's size from every side; a crate 0.3 m long, a drum 0.26 m across and a post
    0.4 m high are larger than a person in some view."""
    small = Decoy('box', (0.0, 0.0, 0.094), (0.0689, 0.0959, 0.094), -0.0047)
    assert not larger_than_a_person(small)
    assert larger_than_a_person(Decoy('box', (0.0, 0.0, 0.1), (0.15, 0.1, 0.1)))
    assert larger_than_a_person(Decoy('cylinder', (0.0, 0.0, 0.1), (0.13, 0.13, 0.1)))
    assert larger_than_a_person(Decoy('box', (0.0, 0.0, 0.2), (0.06, 0.06, 0.2)))
