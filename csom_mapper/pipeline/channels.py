"""Which topic feeds which `MappingSession` channel: one mapping for the mapper node, `csom
replay` and `csom eval`.

A channel names how a message is parsed (`session.CHANNELS`); the 'range' channel also
takes the IR sensor's key, the last element of its topic ('ir/front_2' -> 'front_2',
`session.ir_keys_from`). The contract's names are relative ('gps/fix'), so a node's
namespace applies to them; a bag stores absolute ones ('/gps/fix'): `absolute_topic`. A
team's bag (`csom simulate --robots N`) holds each robot's under its namespace
('/robot_2/gps/fix': `namespaced`, `bag_namespaces`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

from csom_mapper.pipeline.session import ir_keys_from
from msg_defs import contract
from msg_defs.assembler import POSE_SOURCES

__all__ = ['CHANNEL_TYPES', 'DEFAULT_TOPICS', 'FUSED_CHANNELS', 'IR_TOPICS', 'absolute_topic',
           'bag_namespaces', 'check_namespace', 'namespaced', 'topic_routes']

#: The message type each session channel parses.
CHANNEL_TYPES: Final[dict[str, str]] = {
    'gps': contract.GPS_FIX.msg_type,
    'odometry': contract.ODOMETRY.msg_type,
    'pose': contract.POSE.msg_type,
    'imu': contract.IMU.msg_type,
    'heading': contract.HEADING.msg_type,
    'range': contract.IR_TOPICS[0].msg_type,
    'detections': contract.DETECTIONS.msg_type,
    'camera_info': contract.CAMERA_INFO.msg_type,
}
#: The contract's topic of every channel but 'range' (whose topics are IR_TOPICS).
DEFAULT_TOPICS: Final[dict[str, str]] = {
    'gps': contract.GPS_FIX.name,
    'odometry': contract.ODOMETRY.name,
    'pose': contract.POSE.name,
    'imu': contract.IMU.name,
    'heading': contract.HEADING.name,
    'detections': contract.DETECTIONS.name,
    'camera_info': contract.CAMERA_INFO.name,
}
#: The channels the 'fused' pose source reads besides the IMU.
FUSED_CHANNELS: Final = ('gps', 'odometry')
#: The contract's IR Range topics, front_0 .. front_3.
IR_TOPICS: Final[tuple[str, ...]] = tuple(t.name for t in contract.IR_TOPICS)


def absolute_topic(name: str) -> str:
    """The absolute form of a topic name, as a bag stores it ('gps/fix' -> '/gps/fix')."""
    return name if name.startswith('/') else f'/{name}'


def check_namespace(namespace: str) -> str:
    """A robot namespace as given ('robot_2', '/robot_2/'), bare ('robot_2'); ValueError when
    it is no ROS name (letters, digits, '_' and '/' between them, no leading digit)."""
    bare = namespace.strip('/')
    parts = bare.split('/')
    if not bare or not all(p and (p[0].isalpha() or p[0] == '_') and
                           all(c.isalnum() or c == '_' for c in p) for p in parts):
        raise ValueError(f'namespace {namespace!r} is no ROS namespace (e.g. robot_2)')
    return bare


def namespaced(namespace: str, name: str) -> str:
    """The absolute name of a relative topic under a namespace ('' for none):
    ('robot_2', 'gps/fix') -> '/robot_2/gps/fix'; a global name ('/clock') stays."""
    if name.startswith('/') or not namespace:
        return absolute_topic(name)
    return f'/{namespace.strip("/")}/{name}'


def bag_namespaces(topics: Sequence[str]) -> list[str]:
    """The namespaces of a bag's topics under which a contract GPS fix or IR range is
    recorded ('/robot_2/gps/fix' -> 'robot_2'), sorted by name and number."""
    marks = (DEFAULT_TOPICS['gps'], IR_TOPICS[0])
    found = {t.strip('/')[:-len(m) - 1] for t in topics for m in marks
             if t.startswith('/') and t.endswith('/' + m) and len(t.strip('/')) > len(m) + 1}

    def key(ns: str) -> tuple[str, int]:
        head, _, tail = ns.rpartition('_')
        return (head, int(tail)) if tail.isdigit() else (ns, -1)
    return sorted(found, key=key)


def topic_routes(pose_source: str = 'gps', ir_topics: Sequence[str] = IR_TOPICS, *,
                 imu: bool) -> dict[str, tuple[str, str | None]]:
    """topic -> (channel, IR key or None): what the mapper reads with these settings.

    In this order: the IMU (with `imu`, or always for 'fused', which fuses its yaw;
    otherwise its yaw serves the projected victim mode alone), the magnetometer's heading
    ('fused': imu/heading, fused gated when a robot publishes it), the detections and the
    camera's CameraInfo (the views of negative evidence), the pose
    source's topics ('fused': the fixes and the odometry) and every IR topic (names as
    given). ValueError for an unknown pose source.
    """
    if pose_source not in POSE_SOURCES:
        raise ValueError(f'pose_source must be one of {POSE_SOURCES}, got {pose_source!r}')
    routes: dict[str, tuple[str, str | None]] = {}
    if imu or pose_source == 'fused':
        routes[DEFAULT_TOPICS['imu']] = ('imu', None)
    if pose_source == 'fused':
        routes[DEFAULT_TOPICS['heading']] = ('heading', None)
    routes[DEFAULT_TOPICS['detections']] = ('detections', None)
    routes[DEFAULT_TOPICS['camera_info']] = ('camera_info', None)
    for channel in FUSED_CHANNELS if pose_source == 'fused' else (pose_source,):
        routes[DEFAULT_TOPICS[channel]] = (channel, None)
    for topic, key in zip(ir_topics, ir_keys_from(ir_topics), strict=True):
        routes[topic] = ('range', key)
    return routes
