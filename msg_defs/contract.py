"""The topic and service contract as code: names, types, QoS, frames, rates (docs/interfaces.md).

One place; the nodes, the sim, the bag tools and the tests import it. Names are relative
(no leading slash, so a node namespace applies) except `/clock`, which ROS defines as
global. Nothing here imports rclpy: `csom_mapper.ros.qos` turns a QosSpec into an rclpy profile.

QoS choices (the reason for each is in `TopicSpec`'s docstring):

- sensor topics (`gps/fix`, `imu/data`, `ir/front_*`, `victim/detections`,
  `camera/camera_info`, the optional pose sources): publishers RELIABLE / VOLATILE,
  subscribers BEST_EFFORT / VOLATILE, keep last 10. A reliable publisher serves both
  reliable and best-effort subscribers, and a best-effort subscriber matches any publisher,
  so nothing on the graph is ever incompatible (the same idea as
  `rclpy.qos.qos_profile_sensor_data` on the reading side).
- `sim/ground_truth`, `csom/markers`: RELIABLE / TRANSIENT_LOCAL, keep last 1 on both
  sides, so RViz or the evaluator joining late still gets the last message.
- `/clock`: publisher RELIABLE / VOLATILE depth 10; subscribers BEST_EFFORT depth 1,
  which is what rclpy's own TimeSource subscribes with.
- `csom/victims/update` and `csom/victims/feedback` (the interactive marker protocol of the
  operator's victim controls, msg_defs.victim_markers): RELIABLE / VOLATILE, keep last 100
  for updates and 10 for feedback, as the interactive_markers library's server and client
  use (a client that joins late asks `csom/victims/get_interactive_markers` instead).
- `csom/pose` (the mapper's pose estimate, pose_source 'fused'): RELIABLE / VOLATILE keep
  last 10 on both sides, like a sensor publisher; a pose that is stale is worth nothing to
  a late joiner, so it is not latched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Final

__all__ = [
    'BASE_FRAME',
    'CAMERA_FRAME',
    'CAMERA_INFO',
    'CAMERA_MOUNT',
    'CAMERA_OPTICAL_FRAME',
    'CLOCK',
    'CLOCK_PUB_QOS',
    'CLOCK_SUB_QOS',
    'DETECTIONS',
    'DETECTIONS_3D',
    'DETECTION_FORMS',
    'DROP_GOAL',
    'EXPLORATION_FINISH',
    'EXPLORATION_TOPICS',
    'GET_GRAPH',
    'GET_INTERACTIVE_MARKERS',
    'GET_NEXT_GOAL',
    'GET_REPORT',
    'GPS_FIX',
    'GPS_FRAME',
    'GRAPH',
    'GRAPH_TOPIC',
    'GROUND_TRUTH',
    'HEADING',
    'IMU',
    'IMU_FRAME',
    'IR_ANGLES',
    'IR_COUNT',
    'IR_KEYS',
    'IR_OFFSET',
    'IR_TOPICS',
    'LATCHED_QOS',
    'MAP',
    'MAP_FRAME',
    'MARKERS',
    'NEXT_GOAL',
    'NEXT_GOAL_PATH',
    'ODOMETRY',
    'ODOM_FRAME',
    'PLAN_TO_VICTIM',
    'PLAN_VICTIM_ROUTE',
    'POSE',
    'POSE_ESTIMATE',
    'POSE_ESTIMATE_QOS',
    'RESET',
    'SAVE_MAP',
    'SENSOR_PUB_QOS',
    'SENSOR_SUB_QOS',
    'SERVICES',
    'SET_VICTIM_STATE',
    'TF',
    'TF_QOS',
    'TF_STATIC',
    'TF_STATIC_QOS',
    'TOPICS',
    'TYPED_SERVICES',
    'VICTIMS',
    'VICTIMS_FEEDBACK',
    'VICTIMS_UPDATE',
    'VICTIM_FEEDBACK_QOS',
    'VICTIM_UPDATE_QOS',
    'Durability',
    'History',
    'QosSpec',
    'Reliability',
    'ServiceSpec',
    'TopicSpec',
    'ir_frame',
    'ir_key',
    'ir_topic',
    'topic_by_name',
]


class Reliability(str, Enum):
    """DDS reliability kind."""

    RELIABLE = 'reliable'
    BEST_EFFORT = 'best_effort'


class Durability(str, Enum):
    """DDS durability kind."""

    VOLATILE = 'volatile'
    TRANSIENT_LOCAL = 'transient_local'


class History(str, Enum):
    """DDS history kind."""

    KEEP_LAST = 'keep_last'
    KEEP_ALL = 'keep_all'


@dataclass(frozen=True, slots=True)
class QosSpec:
    """A ROS-free QoS profile: reliability, durability, history and its depth."""

    reliability: Reliability
    durability: Durability
    depth: int
    history: History = History.KEEP_LAST

    def __post_init__(self) -> None:
        if self.history is History.KEEP_LAST and self.depth < 1:
            raise ValueError(f'keep-last history needs a depth >= 1, got {self.depth}')


SENSOR_PUB_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 10)
"""Sensor publishers: reliable, so both reliable and best-effort subscribers match."""
SENSOR_SUB_QOS: Final = QosSpec(Reliability.BEST_EFFORT, Durability.VOLATILE, 10)
"""Sensor subscribers: best effort, so they match any publisher (sim, bag_play, real robot)."""
LATCHED_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 1)
"""Markers and ground truth: the last message waits for late joiners (RViz, the evaluator)."""
CLOCK_PUB_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 10)
CLOCK_SUB_QOS: Final = QosSpec(Reliability.BEST_EFFORT, Durability.VOLATILE, 1)
POSE_ESTIMATE_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 10)
"""The mapper's pose estimate, both sides: every pose delivered, none kept for late joiners."""
VICTIM_UPDATE_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 100)
"""Interactive marker updates, both sides (the interactive_markers library's default)."""
VICTIM_FEEDBACK_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 10)
"""Interactive marker feedback, both sides: RViz's clicks and `csom victim`'s commands."""

# Frames, REP 105 (coordinate frames for mobile platforms) and REP 103 (ENU, x forward).
MAP_FRAME: Final = 'map'
"""The CSOM's frame: local ENU metres around the datum (GPS) or the odometry frame."""
ODOM_FRAME: Final = 'odom'
BASE_FRAME: Final = 'base_link'
GPS_FRAME: Final = 'gps_link'
IMU_FRAME: Final = 'imu_link'
CAMERA_FRAME: Final = 'camera_link'
"""The camera's body frame (REP 103: x forward, y left, z up), at CAMERA_MOUNT in base_link
with base_link's axes."""
CAMERA_OPTICAL_FRAME: Final = 'camera_optical_frame'
"""The camera's optical frame, a child of camera_link at its origin, and the header frame of
`camera/camera_info`. As sensor_msgs/CameraInfo asks of its frame (REP 103's optical
convention): z along the optical axis, x right and y down in the image. Its optical axis is
base_link's x axis: a point p of base_link is (m_y - p_y, m_z - p_z, p_x - m_x) in it,
m = CAMERA_MOUNT. Older sim bags name this frame camera_link (the mapper reads only
CameraInfo's pinhole, not its frame). Detections stay in base_link (their topic's frame)."""
#: Where camera_link's origin sits in base_link (m: x forward, y left, z up). With no TF on a
#: pip install the mapper takes this as a setting, like IR_ANGLES; these are the sim robot's
#: (0.01 m outside its 0.1 m body, 0.08 m up: sim_bridge.sensors.Camera).
CAMERA_MOUNT: Final = (0.11, 0.0, 0.08)

IR_COUNT: Final = 4
IR_KEYS: Final = tuple(f'front_{i}' for i in range(IR_COUNT))
#: Where the IR sensors look (rad, about +z from base_link's x axis, left positive; REP 103)
#: and how far from base_link their ranges start (m: the body's surface). With no TF on a pip
#: install, the mapper takes this geometry as settings; these are the sim robot's.
IR_ANGLES: Final = (math.radians(45.0), math.radians(15.0), math.radians(-15.0),
                    math.radians(-45.0))
IR_OFFSET: Final = 0.1
"""The keys of the four front IR sensors, in order: 'front_0' .. 'front_3'."""


def ir_key(index: int) -> str:
    """The key of IR sensor `index` ('front_0' for 0)."""
    if index < 0:
        raise ValueError(f'IR index must be >= 0, got {index}')
    return f'front_{index}'


def ir_topic(index: int) -> str:
    """The relative topic name of IR sensor `index` ('ir/front_0' for 0)."""
    return f'ir/{ir_key(index)}'


def ir_frame(index: int) -> str:
    """The frame id of IR sensor `index` ('ir_front_0_link' for 0)."""
    return f'ir_{ir_key(index)}_link'


@dataclass(frozen=True, slots=True)
class TopicSpec:
    """One row of the contract.

    `name` is relative unless ROS defines it as global (`/clock`); `msg_type` is the
    'pkg/msg/Name' form both rosbags and rosbag2 use; `frame_id` is the header frame the
    publisher stamps ('' when the message has no header); `rate_hz` is the default
    publishing rate (None: on change or once). `pub_qos` / `sub_qos` are the profiles the
    publishers and subscribers of this project use.
    """

    name: str
    msg_type: str
    pub_qos: QosSpec
    sub_qos: QosSpec
    frame_id: str
    rate_hz: float | None
    description: str


@dataclass(frozen=True, slots=True)
class ServiceSpec:
    """A service of the mapper: relative name, 'pkg/srv/Name' type, what it does."""

    name: str
    srv_type: str
    description: str


CLOCK: Final = TopicSpec(
    '/clock',
    'rosgraph_msgs/msg/Clock',
    CLOCK_PUB_QOS,
    CLOCK_SUB_QOS,
    '',
    None,
    'sim time, one message per sim step; every node honours use_sim_time',
)
GPS_FIX: Final = TopicSpec(
    'gps/fix',
    'sensor_msgs/msg/NavSatFix',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    GPS_FRAME,
    5.0,
    'lat/lon/alt of the robot (local ENU + noise around the datum); NO_FIX when invalid',
)
IMU: Final = TopicSpec(
    'imu/data',
    'sensor_msgs/msg/Imu',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    IMU_FRAME,
    50.0,
    'orientation (yaw with noise), for the projected victim mode',
)
IR_TOPICS: Final = tuple(
    TopicSpec(
        ir_topic(i),
        'sensor_msgs/msg/Range',
        SENSOR_PUB_QOS,
        SENSOR_SUB_QOS,
        ir_frame(i),
        10.0,
        f'front IR sensor {i}: INFRARED; REP 117: +inf nothing in range, -inf too close',
    )
    for i in range(IR_COUNT)
)
DETECTIONS: Final = TopicSpec(
    'victim/detections',
    'sensor_msgs/msg/PointCloud2',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    BASE_FRAME,
    10.0,
    'fields x, y, z, confidence (float32) in the robot frame, one point per detected person,'
    " optionally span and top (float32, m: the detection's measured size, msg_defs.person);"
    ' an empty cloud = looked and saw nobody',
)
DETECTIONS_3D: Final = TopicSpec(
    'victim/detections',
    'vision_msgs/msg/Detection3DArray',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    BASE_FRAME,
    10.0,
    "the same topic as the ecosystem's 3D detection message (detections_type 'detection3d'):"
    " per detection a hypothesis of the person class, its pose the person's point and its"
    ' score the confidence, its box the measured size (msg_defs/detection3d.py); no person'
    ' detection = looked and saw nobody',
)
#: The forms of `victim/detections`, by the mapper's `detections_type` and the sim's
#: `detections` parameter.
DETECTION_FORMS: Final = {'pointcloud': DETECTIONS, 'detection3d': DETECTIONS_3D}
CAMERA_INFO: Final = TopicSpec(
    'camera/camera_info',
    'sensor_msgs/msg/CameraInfo',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    CAMERA_OPTICAL_FRAME,
    10.0,
    "the detector's camera: width, height, K and P of a distortion-free pinhole from its"
    ' horizontal field of view; one per camera frame, with the stamp of its detections',
)
ODOMETRY: Final = TopicSpec(
    'odom',
    'nav_msgs/msg/Odometry',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    ODOM_FRAME,
    20.0,
    'wheel odometry (pose in odom, twist in base_link, covariances); the sim publishes it;'
    ' optional pose source for robots without GPS (pose_source=odometry)',
)
POSE: Final = TopicSpec(
    'pose',
    'geometry_msgs/msg/PoseStamped',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    MAP_FRAME,
    None,
    'optional pose source (pose_source=pose)',
)
HEADING: Final = TopicSpec(
    'imu/heading',
    'sensor_msgs/msg/Imu',
    SENSOR_PUB_QOS,
    SENSOR_SUB_QOS,
    IMU_FRAME,
    10.0,
    "optional absolute heading (a 9-axis IMU's magnetometer yaw): orientation only, angular"
    ' velocity and acceleration covariance[0] -1; fused gated (pose_source=fused)',
)
GROUND_TRUTH: Final = TopicSpec(
    'sim/ground_truth',
    'visualization_msgs/msg/MarkerArray',
    LATCHED_QOS,
    LATCHED_QOS,
    MAP_FRAME,
    None,
    'obstacles, victims, decoys, entrance; for evaluation and RViz only, never used by the'
    ' mapper',
)
MARKERS: Final = TopicSpec(
    'csom/markers',
    'visualization_msgs/msg/MarkerArray',
    LATCHED_QOS,
    LATCHED_QOS,
    MAP_FRAME,
    2.0,
    'the map: waypoints light grey, victims dark grey, variable sphere, fixed cube,'
    ' edges one LINE_LIST, victim labels',
)
POSE_ESTIMATE: Final = TopicSpec(
    'csom/pose',
    'geometry_msgs/msg/PoseWithCovarianceStamped',
    POSE_ESTIMATE_QOS,
    POSE_ESTIMATE_QOS,
    MAP_FRAME,
    10.0,
    "the mapper's fused pose estimate (pose_source=fused, once initialised), covariance of"
    ' x, y, yaw; after an applied pose input, at most rate_hz by header time',
)

VICTIMS_UPDATE: Final = TopicSpec(
    'csom/victims/update',
    'visualization_msgs/msg/InteractiveMarkerUpdate',
    VICTIM_UPDATE_QOS,
    VICTIM_UPDATE_QOS,
    MAP_FRAME,
    None,
    'interactive marker server (namespace csom/victims): one marker victim_<id> per reported'
    ' victim with the menu Confirm, Discard, Reset; an UPDATE (seq_num + 1) on every change',
)
VICTIMS_FEEDBACK: Final = TopicSpec(
    'csom/victims/feedback',
    'visualization_msgs/msg/InteractiveMarkerFeedback',
    VICTIM_FEEDBACK_QOS,
    VICTIM_FEEDBACK_QOS,
    '',
    None,
    "the operator's clicks (RViz) and commands (csom victim): MENU_SELECT on victim_<id>",
)

NEXT_GOAL: Final = TopicSpec(
    'csom/next_goal',
    'geometry_msgs/msg/PoseStamped',
    LATCHED_QOS,
    LATCHED_QOS,
    MAP_FRAME,
    1.0,
    "the exploring robot's next goal (explore on): the map's cheapest frontier, facing along "
    "its route's last leg, stamped with the pose estimate's stamp; a NavigateToPose goal",
)
NEXT_GOAL_PATH: Final = TopicSpec(
    'csom/next_goal_path',
    'nav_msgs/msg/Path',
    LATCHED_QOS,
    LATCHED_QOS,
    MAP_FRAME,
    1.0,
    "the route to csom/next_goal over the map's trusted graph, from the robot (explore on)",
)
EXPLORATION_FINISH: Final = TopicSpec(
    'csom/exploration_finish',
    'std_msgs/msg/Bool',
    LATCHED_QOS,
    LATCHED_QOS,
    '',
    None,
    'true once the map has no frontier left, false while it has (explore on); on change',
)
EXPLORATION_TOPICS: Final = (NEXT_GOAL, NEXT_GOAL_PATH, EXPLORATION_FINISH)
"""What mapper_node publishes with explore on (and only then)."""

TF_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, 100)
"""/tf, both sides (tf2's broadcaster and listener)."""
TF_STATIC_QOS: Final = QosSpec(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 1)
"""/tf_static, both sides: one message with every static transform, kept for late joiners."""
TF: Final = TopicSpec(
    '/tf',
    'tf2_msgs/msg/TFMessage',
    TF_QOS,
    TF_QOS,
    '',
    None,
    "what moves: map -> odom (the mapper's publish_tf), odom -> base_link (the sim's wheels)",
)
TF_STATIC: Final = TopicSpec(
    '/tf_static',
    'tf2_msgs/msg/TFMessage',
    TF_STATIC_QOS,
    TF_STATIC_QOS,
    '',
    None,
    "the sim's sensor frames under base_link, all in one message, transient local",
)
GRAPH_TOPIC: Final = TopicSpec(
    'csom/map/graph',
    'csom_msgs/msg/Graph',
    LATCHED_QOS,
    LATCHED_QOS,
    MAP_FRAME,
    1.0,
    'the typed graph (as csom/map/get_graph answers), transient local: when the map changed, '
    'at most graph_rate; a late joiner gets the last one',
)

TOPICS: Final = (CLOCK, GPS_FIX, IMU, *IR_TOPICS, DETECTIONS, CAMERA_INFO, GROUND_TRUTH,
                 MARKERS, POSE_ESTIMATE, VICTIMS_UPDATE, VICTIMS_FEEDBACK)
"""Every topic the sim and the mapper publish, and the feedback the mapper takes (the
optional pose sources are not here)."""

GET_GRAPH: Final = ServiceSpec(
    'csom/get_graph', 'std_srvs/srv/Trigger', 'message = the graph as JSON (map file schema)'
)
PLAN_TO_VICTIM: Final = ServiceSpec(
    'csom/plan_to_victim',
    'nav_msgs/srv/GetPlan',
    'path through waypoint nodes from start (or the entrance) to goal (or the nearest victim)',
)
SAVE_MAP: Final = ServiceSpec(
    'csom/save_map', 'std_srvs/srv/Trigger', 'atomic write of the map JSON and its GeoJSON'
)
RESET: Final = ServiceSpec(
    'csom/reset', 'std_srvs/srv/Trigger', 'back to the single fixed entrance node'
)
GET_INTERACTIVE_MARKERS: Final = ServiceSpec(
    'csom/victims/get_interactive_markers',
    'visualization_msgs/srv/GetInteractiveMarkers',
    "the interactive marker server's markers now and the sequence number they are as of",
)
GET_REPORT: Final = ServiceSpec(
    'csom/get_report', 'std_srvs/srv/Trigger',
    'message = the report for responders as JSON (csom_mapper.formats.report)',
)
GRAPH: Final = ServiceSpec(
    'csom/map/get_graph', 'csom_msgs/srv/GetGraph',
    'the typed graph: nodes, edges, datum and frame')
MAP: Final = ServiceSpec(
    'csom/map/get_map', 'csom_msgs/srv/GetMap',
    'the whole map as its map file holds it: graph, parameters, learning state, evidence '
    'grid, victim records')
VICTIMS: Final = ServiceSpec(
    'csom/map/get_victims', 'csom_msgs/srv/GetVictims',
    'the reported victims: state, position, confidence, support, geodetic position, route')
PLAN_VICTIM_ROUTE: Final = ServiceSpec(
    'csom/map/plan_victim_route', 'csom_msgs/srv/PlanVictimRoute',
    'the route over the trusted graph from the entrance to a victim, by its id')
SET_VICTIM_STATE: Final = ServiceSpec(
    'csom/map/set_victim_state', 'csom_msgs/srv/SetVictimState',
    "the operator's confirm, discard or reset of a victim, with success and reason")
TYPED_SERVICES: Final = (GRAPH, MAP, VICTIMS, PLAN_VICTIM_ROUTE, SET_VICTIM_STATE)
"""The typed contract (csom_msgs, msg_defs/csom_msgs); served where the package is built."""
GET_NEXT_GOAL: Final = ServiceSpec(
    'csom/get_next_goal', 'std_srvs/srv/Trigger',
    "the exploring robot's next goal asked now (explore on): success and message = the goal, "
    'its route and exploration_finish as JSON (csom_mapper.pipeline.goals.goal_reply)')
DROP_GOAL: Final = ServiceSpec(
    'csom/drop_goal', 'std_srvs/srv/Trigger',
    'the exploring robot found its goal closed (explore on): the planner drops it for good and '
    'chooses the next; success false, with the reason, when it has no goal')
SERVICES: Final = (GET_GRAPH, PLAN_TO_VICTIM, SAVE_MAP, RESET, GET_INTERACTIVE_MARKERS,
                   GET_REPORT, *TYPED_SERVICES, GET_NEXT_GOAL, DROP_GOAL)


def topic_by_name(name: str) -> TopicSpec:
    """The contract row of a topic, by its name with or without a leading slash."""
    bare = name.lstrip('/')
    for spec in (*TOPICS, ODOMETRY, POSE, HEADING):
        if spec.name.lstrip('/') == bare:
            return spec
    known = ', '.join(s.name for s in (*TOPICS, ODOMETRY, POSE, HEADING))
    raise KeyError(f'topic {name!r} is not in the contract (known: {known})')
