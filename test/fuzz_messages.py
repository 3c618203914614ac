"""The run the message fuzz tests start from, and the checks every fuzzed session must pass."""

from __future__ import annotations

import json
import math
from typing import Any

from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.params import CsomParams
from csom_mapper.formats.mapfile import encode_map, som_to_dict
from csom_mapper.pipeline.channels import DEFAULT_TOPICS, IR_TOPICS, absolute_topic
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from msg_defs import builders
from msg_defs.parsers import REASONS
from msg_defs.types import RosbagsTypes, jazzy_typestore

T = RosbagsTypes(jazzy_typestore())
DATUM = (29.6, -82.3, 10.0)
_FRAME = EnuFrame(*DATUM)
_DIAG3 = (1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4)


def _pose_stamped(stamp_ns: int, x: float, y: float, yaw: float) -> Any:
    q = builders.yaw_to_quaternion(yaw)
    return T.PoseStamped(header=builders.build_header(T, stamp_ns, 'map'),
                         pose=T.Pose(position=T.Point(x=x, y=y, z=0.0),
                                     orientation=T.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))


def base_stream(steps: int = 8) -> list[tuple[str, str | None, Any]]:
    """(channel, IR key, message) of a robot driving a straight line, 10 Hz, every input."""
    out: list[tuple[str, str | None, Any]] = []
    for k in range(steps):
        t = 1_000_000_000 + k * 100_000_000
        x, y, yaw = 0.05 * k, 0.02 * k, 0.4
        lat, lon, alt = _FRAME.to_geodetic(x, y, 0.0)
        out.append(('gps', None, builders.build_navsatfix(T, t, 'gps_link', lat, lon, alt,
                                                          (0.09, 0.09, 0.25))))
        out.append(('odometry', None, builders.build_odometry(
            T, t, 'odom', 'base_link', x, y, yaw, _DIAG3, 0.5, 0.0, (1e-3, 0.0, 0.0, 1e-3))))
        out.append(('pose', None, _pose_stamped(t, x, y, yaw)))
        out.append(('imu', None, builders.build_imu(T, t, 'imu_link',
                                                    builders.yaw_to_quaternion(yaw), 0.01)))
        for i in range(4):
            value = math.inf if i % 2 else 0.05 + 0.02 * (k % 5)
            out.append(('range', f'front_{i}', builders.build_range(
                T, t, f'ir_front_{i}_link', value, 0.02, 0.3, 0.26)))
        if k % 4 == 1:
            out.append(('detections', None, builders.build_detections(
                T, t, 'base_link', [(0.6, 0.1, 0.0, 0.9), (1.2, -0.3, 0.1, 0.5)])))
    return out


BASE = base_stream()


def check_session(session: MappingSession, fed: int) -> None:
    """Every message counted, every rejection known, the map and the pose estimate finite."""
    session.flush()
    assert sum(session.received.values()) == fed and session.held == 0
    assert set(session.rejections) <= set(REASONS), session.rejections
    encode_map(som_to_dict(session.som))  # allow_nan=False: no NaN or inf reached the map
    estimate = session.pose_estimate()
    if estimate is not None:
        assert all(math.isfinite(v) for v in (estimate.x, estimate.y, estimate.yaw))
    json.dumps(session.summary(), allow_nan=False)


def new_session(pose_source: str, mode: str, datum: bool, *, free_space_from: str = 'ir',
                clamp_ranges: bool = False) -> MappingSession:
    """A session as mapper_node and csom replay make one (the contract's IR sensors)."""
    options = SessionOptions(pose_source=pose_source, datum=DATUM if datum else None,
                             free_space_from=free_space_from, clamp_ranges=clamp_ranges)
    return MappingSession(CsomParams(victim_position_mode=mode), options)


#: The channels a session reads for each pose source (as mapper_node subscribes).
READS = {'fused': ('gps', 'odometry', 'imu', 'range', 'detections'),
         'gps': ('gps', 'imu', 'range', 'detections'),
         'odometry': ('odometry', 'imu', 'range', 'detections'),
         'pose': ('pose', 'imu', 'range', 'detections')}



def topic_of(channel: str, key: str | None) -> str:
    """The bag topic of a channel (and IR key), the contract's name."""
    if channel == 'range':
        return absolute_topic(next(t for t in IR_TOPICS if t.endswith(f'/{key}')))
    return absolute_topic(DEFAULT_TOPICS[channel])
