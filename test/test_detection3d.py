"""vision_msgs/Detection3DArray detections (msg_defs/detection3d.py): read as the cloud they
stand for, bad input a counted rejection, and a sim run in either form the same map to the
bit, simulated and replayed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from csom_mapper.bags.reader import open_bag
from csom_mapper.pipeline.replay import ReplayConfig, replay
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from csom_mapper.pipeline.simulate import SimulateOptions, simulate
from msg_defs import builders, contract
from msg_defs.detection3d import build_detection3d_array, parse_detection3d_array
from msg_defs.parsers import Rejection, parse_detections
from msg_defs.transforms import OPTICAL_ROTATION
from msg_defs.types import MessageTypes, RosbagsTypes, jazzy_typestore

ROSBAGS = RosbagsTypes(jazzy_typestore())
MOUNT = contract.CAMERA_MOUNT
V = 'vision_msgs/msg/'


def _worlds() -> list[MessageTypes]:
    """rosbags' messages, and rclpy's where vision_msgs is built (make builds it)."""
    try:
        from msg_defs.types import RclpyTypes

        rclpy = RclpyTypes()
        rclpy.get(f'{V}Detection3DArray')
    except (ImportError, KeyError):
        return [ROSBAGS]
    return [ROSBAGS, rclpy]


def _points(rng: np.random.Generator, n: int) -> list[tuple[float, ...]]:
    """(x, y, z, confidence, span, top) as the sim's detector gives them: spans of 0 and tops
    below the point (the sim's highest point may lie below its blob's centre) included."""
    return [(float(rng.uniform(-1.0, 8.0)), float(rng.uniform(-4.0, 4.0)),
             float(rng.uniform(-0.3, 0.5)), float(rng.uniform(0.0, 1.0)),
             float(rng.uniform(0.0, 1.0)) * bool(rng.integers(0, 5)),
             float(rng.uniform(-0.1, 0.6))) for _ in range(n)]


@pytest.mark.parametrize('T', _worlds(), ids=lambda t: t.world)
def test_the_sims_array_reads_as_its_cloud_to_the_bit(T: MessageTypes) -> None:
    rng = np.random.default_rng(7)
    for n in [0, 1, 2, 5] * 100:
        pts = _points(rng, n)
        cloud = parse_detections(builders.build_detections(T, 1_500_000_000, 'base_link', pts))
        array = parse_detection3d_array(build_detection3d_array(T, 1_500_000_000, 'base_link',
                                                                pts))
        assert array == cloud
        assert not isinstance(array, Rejection) and len(array.points) == n


def _box_detection(T: MessageTypes, frame: str, point: tuple[float, float, float],
                   centre: tuple[float, float, float], size: tuple[float, float, float],
                   q: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0),
                   hypotheses: tuple[tuple[str, float], ...] = (('person', 0.5),),
                   own_frame: str = '') -> Any:
    results = [T.get(f'{V}ObjectHypothesisWithPose')(
        hypothesis=T.get(f'{V}ObjectHypothesis')(class_id=c, score=s),
        pose=T.PoseWithCovariance(pose=T.Pose(position=builders.build_point(T, point),
                                              orientation=builders.build_quaternion(
                                                  T, (0.0, 0.0, 0.0, 1.0))),
                                  covariance=T.float64_array([0.0] * 36)))
        for c, s in hypotheses]
    return T.get(f'{V}Detection3D')(
        header=builders.build_header(T, 0, own_frame), results=results,
        bbox=T.get(f'{V}BoundingBox3D')(
            center=T.Pose(position=builders.build_point(T, centre),
                          orientation=builders.build_quaternion(T, q)),
            size=builders.build_vector3(T, size)),
        id='')


def _array(T: MessageTypes, frame: str, *detections: Any) -> Any:
    return T.get(f'{V}Detection3DArray')(header=builders.build_header(T, 2_000_000_000, frame),
                                         detections=list(detections))


def test_span_and_top_of_a_box_in_base_link_and_the_optical_frame() -> None:
    """A 0.4 x 0.2 x 0.3 box 2 m ahead, its long side along the ray: span 0.2, top 0.3 + z0.
    The same box in camera_optical_frame (z forward, x right, y down) reads the same."""
    T = ROSBAGS
    mx, my, mz = MOUNT
    base = parse_detection3d_array(_array(T, 'base_link', _box_detection(
        T, 'base_link', (2.0, 0.0, 0.1), (mx + 2.0, my, 0.15), (0.4, 0.2, 0.3))))
    assert not isinstance(base, Rejection)
    d = base.points[0]
    assert (d.x, d.y, d.z, d.confidence) == (2.0, 0.0, 0.1, 0.5)
    assert (d.span, d.top) == (float(np.float32(0.2)), float(np.float32(0.3)))
    # the box turned 90 degrees about z: its 0.4 m side now lies across the ray
    turned = parse_detection3d_array(_array(T, 'base_link', _box_detection(
        T, 'base_link', (2.0, 0.0, 0.1), (mx + 2.0, my, 0.15), (0.4, 0.2, 0.3),
        q=(0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))))
    assert not isinstance(turned, Rejection)
    assert turned.points[0].span == pytest.approx(0.4, abs=1e-6)
    # optical: base (x, y, z) = mount + (z_o, -x_o, -y_o); the box's axes turn with it
    point_o = (my - 0.0, mz - 0.1, 2.0 - mx)
    centre_o = (0.0, mz - 0.15, 2.0)
    optical = parse_detection3d_array(_array(T, 'camera_optical_frame', _box_detection(
        T, '', point_o, centre_o, (0.2, 0.3, 0.4))))  # x right, y down, z along the ray
    assert not isinstance(optical, Rejection)
    o = optical.points[0]
    assert (o.x, o.y, o.z) == pytest.approx((2.0, 0.0, 0.1), abs=1e-12)
    assert (o.span, o.top) == pytest.approx((0.2, 0.3), abs=1e-6)
    assert optical.frame_id == 'camera_optical_frame'
    body = parse_detection3d_array(_array(T, 'camera_link', _box_detection(
        T, 'camera_link', (2.0 - mx, -my, 0.1 - mz), (2.0, 0.0, 0.15 - mz), (0.4, 0.2, 0.3))))
    assert not isinstance(body, Rejection)
    assert (body.points[0].x, body.points[0].z) == pytest.approx((2.0, 0.1), abs=1e-12)
    assert OPTICAL_ROTATION == (-0.5, 0.5, -0.5, 0.5)  # the rotation the frames above use


def test_only_the_person_class_counts_with_its_best_score() -> None:
    T = ROSBAGS
    box = ((3.0, 1.0, 0.1), (3.0, 1.0, 0.1), (0.2, 0.2, 0.2))
    mixed = _box_detection(T, '', *box, hypotheses=(('crate', 0.9), ('person', 0.25),
                                                     ('person', 0.75), ('person', 0.75)))
    crate = _box_detection(T, '', *box, hypotheses=(('crate', 0.9),))
    cloud = parse_detection3d_array(_array(T, 'base_link', mixed, crate))
    assert not isinstance(cloud, Rejection)
    assert [d.confidence for d in cloud.points] == [0.75]
    other = parse_detection3d_array(_array(T, 'base_link', mixed), person_class='human')
    assert not isinstance(other, Rejection) and other.points == ()
    # nobody (no detection, or none of the person class): a frame that looked and saw nobody
    for msg in (_array(T, 'base_link'), _array(T, 'base_link', crate)):
        empty = parse_detection3d_array(msg)
        assert not isinstance(empty, Rejection) and empty.points == ()
        assert empty.stamp == 2.0


@pytest.mark.parametrize(('change', 'reason'), [
    ({'frame': 'map'}, 'detection_frame'),
    ({'frame': ''}, 'detection_frame'),
    ({'own_frame': 'camera_optical_frame'}, 'detection_frame'),
    ({'hypotheses': ()}, 'detection_invalid'),
    ({'point': (math.nan, 0.0, 0.0)}, 'detection_invalid'),
    ({'centre': (1.0, math.inf, 0.0)}, 'detection_invalid'),
    ({'size': (0.2, -0.1, 0.2)}, 'detection_invalid'),
    ({'size': (0.2, math.nan, 0.2)}, 'detection_invalid'),
    ({'size': (0.2, 1e39, 0.2)}, 'detection_invalid'),
    ({'q': (0.0, 0.0, 0.0, 0.0)}, 'detection_invalid'),
    ({'hypotheses': (('person', math.nan),)}, 'detection_invalid'),
    ({'hypotheses': (('person', 1.5),)}, 'confidence_out_of_range'),
])
def test_bad_input_is_a_rejection(change: dict[str, Any], reason: str) -> None:
    T = ROSBAGS
    given = {'point': (2.0, 0.0, 0.1), 'centre': (2.0, 0.0, 0.1), 'size': (0.2, 0.2, 0.2),
             'q': (0.0, 0.0, 0.0, 1.0), 'hypotheses': (('person', 0.5),), 'own_frame': '',
             'frame': 'base_link', **change}
    frame = given.pop('frame')
    good = _box_detection(T, 'base_link', (1.0, 0.0, 0.1), (1.0, 0.0, 0.1), (0.2, 0.2, 0.2))
    got = parse_detection3d_array(_array(T, frame, good, _box_detection(T, frame, **given)))
    assert isinstance(got, Rejection) and got.reason == reason, got


def test_a_message_that_is_none_is_malformed_and_a_session_counts_it() -> None:
    got = parse_detection3d_array(object())
    assert isinstance(got, Rejection) and got.reason == 'malformed_message'
    session = MappingSession(options=SessionOptions(reorder_window=0.0))
    bad = _array(ROSBAGS, 'map')
    assert session.handle('detections', bad) == 0
    assert session.rejections == {'detection_frame': 1}


def test_damaged_arrays_never_raise() -> None:
    """Random bytes changed in, or cut from, an array's CDR: what decodes goes through a
    session without an exception, each refusal a known reason."""
    from msg_defs.parsers import REASONS

    rng = np.random.default_rng(3)
    msgtype = f'{V}Detection3DArray'
    store = ROSBAGS.typestore
    raw = bytearray(store.serialize_cdr(build_detection3d_array(
        ROSBAGS, 5_000_000_000, 'base_link', _points(rng, 3)), msgtype))
    session = MappingSession(options=SessionOptions(reorder_window=0.0))
    decoded = 0
    for _ in range(400):
        data = bytearray(raw)
        for i in rng.integers(4, len(data), size=int(rng.integers(1, 6))):
            data[i] = int(rng.integers(0, 256))
        if rng.random() < 0.2:
            data = data[:int(rng.integers(4, len(data)))]
        try:
            msg = store.deserialize_cdr(bytes(data), msgtype)
        except Exception:  # what mapper_node's decoder counts as malformed_message
            continue
        decoded += 1
        session.handle('detections', msg)
    assert decoded > 100 and set(session.rejections) <= set(REASONS), session.rejections


def test_a_team_robots_prefixed_frame_reads_as_its_own() -> None:
    """'robot_2/base_link' (a team's TF prefix, sim_bridge.team) reads as base_link, and
    'robot_2/camera_optical_frame' as the optical frame; 'robot_2/map' stays refused."""
    T = ROSBAGS
    plain = parse_detection3d_array(build_detection3d_array(
        T, 0, 'base_link', [(2.0, 0.1, 0.1, 0.5, 0.2, 0.3)]))
    team = parse_detection3d_array(build_detection3d_array(
        T, 0, 'robot_2/base_link', [(2.0, 0.1, 0.1, 0.5, 0.2, 0.3)]))
    assert not isinstance(plain, Rejection) and not isinstance(team, Rejection)
    assert team.points == plain.points
    mx, my, mz = MOUNT
    optical = parse_detection3d_array(_array(T, 'robot_2/camera_optical_frame', _box_detection(
        T, '', (my, mz - 0.1, 2.0 - mx), (0.0, mz - 0.15, 2.0), (0.2, 0.3, 0.4))))
    assert not isinstance(optical, Rejection)
    assert (optical.points[0].x, optical.points[0].y) == pytest.approx((2.0, 0.0), abs=1e-12)
    good = _box_detection(T, 'robot_2/base_link', (1.0, 0.0, 0.1), (1.0, 0.0, 0.1),
                          (0.2, 0.2, 0.2))
    refused = parse_detection3d_array(_array(T, 'robot_2/map', good))
    assert isinstance(refused, Rejection) and refused.reason == 'detection_frame'


def test_the_sim_builds_only_base_link_detections() -> None:
    with pytest.raises(ValueError, match='base_link'):
        build_detection3d_array(ROSBAGS, 0, 'camera_link', [])
    with pytest.raises(ValueError, match='span >= 0'):
        build_detection3d_array(ROSBAGS, 0, 'base_link', [(1.0, 0.0, 0.0, 0.5, -0.1, 0.2)])


def _run(tmp_path: Path, detections: str) -> bytes:
    """`csom simulate`'s run of the decoys world (a victim node and detections the person
    model refuses, within 10 s) in one detection form, replayed; its map file's bytes."""
    out = tmp_path / detections
    simulate(out, SimulateOptions(world='decoys', seed=0, duration=10.0,
                                  detections=detections))
    result = replay(out, out / 'replay', ReplayConfig())
    assert result.status == 0
    return (out / 'replay' / 'map.json').read_bytes()


def _eval_maps(run: Path) -> list[dict[str, Any]]:
    """The maps `csom eval --bags` makes of a run's bag (its CSOM modes), as map dicts."""
    from csom_mapper.core.params import CsomParams
    from csom_mapper.evaluation.recorded import _bag_messages
    from csom_mapper.evaluation.scoring import map_messages
    from csom_mapper.formats.mapfile import som_to_dict

    params = [CsomParams().replace(victim_position_mode=m) for m in ('projected', 'robot')]
    with open_bag(run / 'bag') as bag:
        return [som_to_dict(som) for som in map_messages(_bag_messages(bag), params,
                                                         datum=None)]


def test_a_run_in_either_form_gives_the_same_map_file(tmp_path: Path) -> None:
    """Same seed, the sim's Detection3DArray filled from its cloud's float32 values: the map
    file `csom replay` writes is the same to the bit (a victim node and the person model's
    refusals included), and so are the maps `csom eval --bags` makes."""
    cloud = _run(tmp_path, 'pointcloud')
    array = _run(tmp_path, 'detection3d')
    assert array == cloud
    assert _eval_maps(tmp_path / 'detection3d') == _eval_maps(tmp_path / 'pointcloud')
    with open_bag(tmp_path / 'detection3d' / 'bag') as bag:
        assert bag.topics['/victim/detections'].msgtype == 'vision_msgs/msg/Detection3DArray'
    report = json.loads((tmp_path / 'detection3d' / 'replay' / 'replay.json').read_text())
    assert report['victims'] == 1 and report['rejected']['not_a_person'] > 0, report


@pytest.mark.ros
def test_without_vision_msgs_detection3d_is_a_clear_start_up_error(tmp_path: Path) -> None:
    """Where vision_msgs cannot be imported (a shadow package that refuses on PYTHONPATH),
    mapper_node with detections_type 'detection3d' stops at once with one line naming it."""
    import subprocess
    import sys

    from ros_harness import ros_env

    shadow = tmp_path / 'shadow' / 'vision_msgs'
    shadow.mkdir(parents=True)
    (shadow / '__init__.py').write_text("raise ImportError('vision_msgs hidden by the test')\n")
    env = ros_env()
    env['PYTHONPATH'] = f'{env.get("PYTHONPATH", "")}:{shadow.parent}'.lstrip(':')
    run = subprocess.run([str(Path(sys.executable).with_name('mapper_node')), '--ros-args',
                          '-p', 'detections_type:=detection3d', '-r', '__ns:=/novision'],
                         env=env, text=True, capture_output=True, timeout=60, check=False)
    assert run.returncode == 2, run.stdout + run.stderr
    assert run.stdout.strip().splitlines() == [
        "mapper_node: detections_type 'detection3d': vision_msgs is not installed (vision_msgs "
        'hidden by the test); `make` builds it into the venv, a ROS install has '
        'ros-jazzy-vision-msgs'], run.stdout + run.stderr
