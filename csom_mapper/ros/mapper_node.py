"""mapper_node: the CSOM as a ROS 2 node (a thin adapter over csom_mapper.pipeline.session).

Subscribes to the contract's sensor topics, feeds every message to a `MappingSession`
(the same code `csom replay` runs offline), publishes the map as RViz markers and
/diagnostics, answers the csom/* services, and keeps the map file saved. With
pose_source 'fused' it publishes the pose filter's estimate on csom/pose: after a message
the estimate has taken (checked after every input and every flush of the reorder window),
at most at the contract's rate by header time, stamped with the estimate's own stamp.

Input QoS ('input_qos' parameter): 'auto' (default) subscribes once a topic has a
publisher, reliable when every publisher is reliable (no message lost under load) and
best effort otherwise (so a best-effort sensor driver still matches); 'best_effort'
matches any publisher from the start; 'reliable' only reliable ones.

The GPS fix is subscribed last: once every other input it is read with has a publisher (the
magnetometer's heading, which a robot may not have, aside), or _GPS_LAST_WAIT_S after the
fix's own publisher appeared. A sim that holds its time until the fix has a subscriber
(sim_node's wait_for_subscribers) then finds the odometry and the IMU subscribed too, since
the endpoints of one participant are announced, and heard, in the order they are made;
subscribed as their publishers appeared, they could come seconds after the fix on a busy
machine, and their first seconds were lost (a launch on a busy machine mapped nothing).

What DDS reports the subscriptions missed (csom_mapper.ros.qos_events: samples lost,
publishers with incompatible QoS) is counted per topic and published on /diagnostics beside
the rejections (`lost.<topic>`, `incompatible_qos.<topic>`, level WARN when any), and the
csom/save_map answer and the last save on shutdown say that the map misses them. In 'auto',
a best-effort publisher joining a reliable subscription counts once as incompatible before
the subscription is replaced by a best-effort one (its messages in between are missed).

The operator's controls: the node is the interactive marker server of
namespace csom/victims (csom_mapper.ros.victim_server), one marker per reported victim with
the menu Confirm, Discard, Reset. A command from that menu (RViz, or `csom victim`, which
publishes the same feedback) is applied with ConstructiveSOM.victim_command at the node's
clock, logged, and, when it changed anything, saved to map_file at once (an operator's word
must survive a crash before the next autosave); a bad one (no such victim, a waypoint, a
merged node) is logged as a warning and changes nothing. csom/get_report answers the report
for responders (csom_mapper.formats.report) as JSON. With `explore` on (and pose_source fused)
it publishes the exploring robot's next goal, its route and exploration_finish
(csom_mapper.ros.goal_outputs). The markers, the services, the menu and
the map file are csom_mapper.ros.map_outputs, which the team's base (team_node) serves too.

Team mode (`team`, off by default: then no team topic exists): every `team_period` s the
map's delta goes to the team's base on team/out through a DeltaSender, the base's acks come
on team/ack, and the operator's decisions at the base on team/decisions are applied to this
map as the robot's own operator's would be (csom_mapper.ros.team_topics, docs/team.md). On a
clean stop (SIGINT, SIGTERM), once the inputs DDS delivered are taken, the map's last delta
goes out before the node does (up to a second for DDS to deliver it), so a base that hears
it holds the map this robot saves.

Inputs are taken raw and decoded by the rosbags type store that `csom replay` decodes bags
with (csom_mapper.ros.raw_inputs: a third of rclpy's cost, and the same objects offline and
live); each callback also takes what is already queued on its subscription (_TAKE_BATCH).

The executor is rclpy's SingleThreadedExecutor. Jazzy's EventsExecutor (rclpy.experimental)
was measured here: below saturation it spent half the CPU per message (80-100
against 150-200 µs at 5,000 poses/s; at saturation the take batch makes them equal), and it
stops on SIGINT/SIGTERM with csom_mapper.ros.shutdown's flag (why it hangs under rclpy's own
handlers: that module). It is not used, for two faults of Jazzy's stack seen with it:
- a deadlock: under a flood that made DDS report lost samples, the node hung for good, its
  executor in rmw_take_event (MESSAGE_LOST) waiting for the DataReader's mutex while a
  Fast DDS receive thread, holding that mutex in on_sample_lost, waited for the rmw event's
  mutex (gdb; once among some 30 floods run with it): the lock-order inversion that
  ros2/rmw_fastrtps#890 fixes upstream (these wheels: rmw_fastrtps_cpp 8.4.3);
- losses it does not report: a KEEP_LAST 10 publisher flooding the node for 6 s, 3 runs
  each, DDS reported 84,000-100,000 lost samples to the SingleThreadedExecutor's node and
  0 to the EventsExecutor's, so /diagnostics would have said a lossy map was whole.
"""

from __future__ import annotations

import gc
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Imu, NavSatFix, PointCloud2, Range
from std_srvs.srv import Trigger

from csom_mapper.core.errors import CsomError
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.mapfile import load_som
from csom_mapper.formats.team_files import TeamFileError, next_boot_epoch, read_team_key
from csom_mapper.pipeline.channels import DEFAULT_TOPICS, topic_routes
from csom_mapper.pipeline.health import RejectionRate
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from csom_mapper.pipeline.settings import SETTINGS, check_settings, settings_of
from csom_mapper.ros.echoes import EchoPublisher
from csom_mapper.ros.goal_outputs import GoalOutputs
from csom_mapper.ros.map_outputs import MapOutputs
from csom_mapper.ros.node_cli import node_parser, split_ros_args
from csom_mapper.ros.node_params import StartupError, declare
from csom_mapper.ros.qos import to_rclpy_qos
from csom_mapper.ros.qos_events import DdsLosses
from csom_mapper.ros.raw_inputs import channel_decoder
from csom_mapper.ros.rclpy_compat import take_queued
from csom_mapper.ros.shutdown import drain, run_node
from csom_mapper.ros.team_topics import TEAM_OUT, RobotRadio
from msg_defs import contract
from msg_defs.builders import build_pose_with_covariance
from msg_defs.parsers import Rejection
from msg_defs.transforms import map_odom_transform
from msg_defs.types import RclpyTypes

_MESSAGE_TYPES = RclpyTypes()
_STEADY = ClockType.STEADY_TIME
# One executor round trip per message tops out near 2,000-3,000 msg/s in Jazzy's Python
# executor; a callback that also takes what is already queued on its subscription (as the
# executor itself takes: see csom_mapper.ros.rclpy_compat) keeps up far beyond.
_TAKE_BATCH = 50  # fixed for a run: see MappingSession.set_params
# Input history: 0.5 s at 10,000 msgs/s. A reliable KEEP_LAST reader that falls its depth
# behind drops the oldest unread sample, and DDS reports nothing (qos_events); a pause of the
# node (an autosave's fsync, a full collection of the garbage collector, another process on
# the core) must not cost messages. And main() freezes what start-up allocated (rclpy,
# numpy, the rosbags type store, a loaded map: most of the heap; the one full collection
# seen in a run here, at start-up, took 21-58 ms), so a full collection in a long run scans
# only what came after.
_INPUT_DEPTH = 5000
# The rclpy message type of each session channel (pipeline.channels.CHANNEL_TYPES's names).
# csom/pose at most at the contract's rate by header time (None: every change); the slack
# absorbs the rounding of float seconds, so a 10 Hz input is published every time.
_POSE_PERIOD_NS = round(1e9 / (contract.POSE_ESTIMATE.rate_hz or math.inf))
_POSE_SLACK_NS = 1_000
# How long the GPS fix waits for the other inputs' publishers (module docstring): the 3 s of
# Fast DDS's heartbeat period, after which a lost announcement is sent again.
_GPS_LAST_WAIT_S = 3.0
_OPTIONAL_INPUTS: Final = frozenset({DEFAULT_TOPICS['heading']})  # not waited for by the fix
_MSG_TYPES: dict[str, type] = {'gps': NavSatFix, 'odometry': Odometry, 'pose': PoseStamped,
                               'imu': Imu, 'heading': Imu, 'range': Range,
                               'detections': PointCloud2, 'camera_info': CameraInfo}


class MapperNode(Node):
    """Subscriptions -> MappingSession -> markers, diagnostics, services, map file."""

    def __init__(self) -> None:
        super().__init__('mapper_node')
        for spec in CsomParams.specs():
            declare(self, spec)
        try:
            settings = check_settings({s.name: declare(self, s) for s in SETTINGS})
            options = SessionOptions.from_settings(
                {s.name: settings[s.name] for s in settings_of('session')})
            params = self._csom_params()
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        self.pose_source: str = settings['pose_source']
        self.free_space_from: str = settings['free_space_from']
        self.ir_topics: tuple[str, ...] = settings['ir_topics']
        self.input_qos: str = settings['input_qos']
        self.marker_rate: float = settings['marker_rate']
        self.map_file: str = settings['map_file']
        self.autosave_period: float = settings['autosave_period']
        self.idle_flush: float = settings['idle_flush']
        self.echo_every: int = settings['echo_every']
        self._reported_rejections: dict[str, int] = {}  # as of the last rejection warning
        self._said_choices: set[str] = set()  # the session's input choices logged so far
        self.taken = 0  # messages taken from the subscriptions (the stop's drain watches it)
        try:  # a loaded map keeps its victim mode: another one is refused
            self.session = MappingSession(params, options, som=self._load_map())
        except ValueError as exc:
            raise StartupError(f'map file {self.map_file}: {exc}') from None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._subs: dict[str, tuple[Any, bool, type, Any]] = {}
        self._pending: dict[str, tuple[type, Any]] = {}
        self._gps_seen_at: float | None = None  # when the fix first had a publisher (monotonic)
        self.losses = DdsLosses(self.get_logger())
        self._rejection_rate = RejectionRate()  # /diagnostics' level (csom_mapper.pipeline.health)
        routes = topic_routes(self.pose_source, self.ir_topics,
                              imu=params.victim_position_mode == 'projected')
        detections = self._detections_type(settings['detections_type'])
        for topic, (channel, key) in routes.items():
            if channel == 'detections' and detections is not None:
                self._want(topic, detections, self._feeder(channel, key,
                                                           contract.DETECTIONS_3D.msg_type))
                continue
            self._want(topic, _MSG_TYPES[channel], self._feeder(channel, key))

        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.pose_pub = (self.create_publisher(
            PoseWithCovarianceStamped, contract.POSE_ESTIMATE.name,
            to_rclpy_qos(contract.POSE_ESTIMATE.pub_qos)) if self.pose_source == 'fused'
            else None)
        self._pose_published_ns: int | None = None
        self.tf_pub, self._tf_message = self._tf_publisher(bool(settings['publish_tf']))
        self.echoes = EchoPublisher(self, self.echo_every) if self.echo_every > 0 else None
        self.create_service(Trigger, contract.RESET.name, self._on_reset)
        self.outputs = MapOutputs(self, lambda: self.session.som, marker_rate=self.marker_rate,
                                  graph_rate=settings['graph_rate'], map_file=self.map_file,
                                  autosave_period=self.autosave_period,
                                  missed_note=self._missed_note)
        self.radio = self._team_radio(settings) if settings['team'] else None
        steady = Clock(clock_type=_STEADY)
        self.goal_outputs = self._exploration(settings['explore_period'], steady) \
            if settings['explore'] else None
        self.create_timer(0.2, self._subscribe_pending, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.create_timer(0.1, self._flush_if_idle, clock=steady)
        self._last_input = time.monotonic()
        self._subscribe_pending()
        self.outputs.publish_markers()
        self.get_logger().info(
            f'mapping from {self.pose_source} ({self.free_space_from} free space, victims '
            f'{self.session.som.params.victim_position_mode}); map: '
            f'{self.map_file or "(no file)"} with {len(self.session.som)} nodes')

    def _team_radio(self, settings: dict[str, Any]) -> RobotRadio:
        """Team mode's radio (csom_mapper/ros/team_topics.py): the robot's name, key and
        boot epoch from the settings; StartupError saying what is wrong."""
        robot = settings['team_robot'] or self.get_namespace().strip('/').replace('/', '_')
        if not robot:
            raise StartupError("team mode needs the robot's name: team_robot, or a namespace "
                               '(-r __ns:=/robot_1)')
        epoch_file = settings['team_epoch_file'] or (
            str(Path(self.map_file).with_suffix('.epoch')) if self.map_file else '')
        try:
            key = read_team_key(settings['team_key_file']) if settings['team_key_file'] \
                else None
            # without a file: the wall clock's seconds, which a restart does not repeat
            epoch = (next_boot_epoch(epoch_file, make_folder=True) if epoch_file
                     else int(time.time()) % 2 ** 32)
            radio = RobotRadio(self, lambda: self.session.som, self.outputs.after_victim_change,
                               robot=robot, epoch=epoch, key=key,
                               period=settings['team_period'])
        except (TeamFileError, ImportError, ValueError) as exc:
            raise StartupError(f'team mode: {exc}') from None
        self.get_logger().info(f'team mode: robot {robot!r}, boot epoch {epoch}, a delta every '
                               f"{settings['team_period']:g} s on "
                               f'{self.resolve_topic_name(TEAM_OUT)}'
                               f"{', signed' if key is not None else ', unsigned'}")
        return radio

    def _exploration(self, period: float, clock: Clock) -> GoalOutputs | None:
        """explore's outputs and their timer (csom_mapper/ros/goal_outputs.py); None, said
        once, without the fused pose the goals start from."""
        if self.pose_source != 'fused':
            self.get_logger().warning(f'explore needs pose_source fused (not '
                                      f'{self.pose_source!r}): no goals published')
            return None
        outputs = GoalOutputs(self, self.session)
        self.create_timer(period, outputs.update, clock=clock)
        topic = self.resolve_topic_name(contract.NEXT_GOAL.name)
        self.get_logger().info(f'explore: the next goal on {topic} every {period:g} s')
        return outputs

    # ------------------------------------------------------------ parameters

    def _csom_params(self) -> CsomParams:
        return CsomParams.from_dict({s.name: self.get_parameter(s.name).value
                                     for s in CsomParams.specs()})

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a live change of CSOM parameters as a whole; refuse with the reason."""
        names = {s.name for s in CsomParams.specs()}
        changes = {p.name: p.value for p in params if p.name in names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            new = self.session.som.params.replace(**changes)
            self.session.set_params(new)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.get_logger().info(f'parameters changed: {changes}')
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------- map file

    def _load_map(self) -> ConstructiveSOM | None:
        if not self.map_file or not Path(self.map_file).exists():
            return None
        try:
            som = load_som(self.map_file)
        except (MapFileError, OSError) as exc:
            raise StartupError(f'cannot load map file {self.map_file}: {exc}; refusing to '
                               'start rather than overwrite it (move it away or fix it)') from None
        self.get_logger().info(f'loaded {self.map_file}: {len(som)} nodes')
        return som

    def _missed_note(self) -> str:
        """'' when DDS reported nothing missed, else a sentence saying what the map lacks."""
        losses = self.losses
        if not losses.total_lost and not losses.total_incompatible:
            return ''
        topics = ', '.join(f'{t} {losses.lost[t]} lost, {losses.incompatible[t]} incompatible'
                           for t in sorted(losses.lost)
                           if losses.lost[t] or losses.incompatible[t])
        return f'; inputs incomplete: DDS reported {losses.describe()} ({topics})'

    # ------------------------------------------------------------- inputs

    def _want(self, topic: str, msg_type: type, callback: Any) -> None:
        self._pending[topic] = (msg_type, callback)

    def _subscribe_pending(self) -> None:
        """Create subscriptions whose QoS suits the publishers seen (see module docstring), the
        GPS fix's last."""
        gps = DEFAULT_TOPICS['gps']
        for topic, (msg_type, callback) in list(self._pending.items()):
            if topic != gps:
                self._subscribe_seen(topic, msg_type, callback)
        if gps in self._pending and not self._gps_waits(gps):
            self._subscribe_seen(gps, *self._pending[gps])
        if self.input_qos != 'auto':
            return
        for topic, (sub, reliable, msg_type, callback) in list(self._subs.items()):
            if not reliable:
                continue
            infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))
            if any(i.qos_profile.reliability != ReliabilityPolicy.RELIABLE for i in infos):
                self.get_logger().warning(f'{topic}: a best-effort publisher appeared; '
                                          'subscribing best effort from now on')
                self.destroy_subscription(sub)
                self._subscribe(topic, msg_type, callback, reliable=False)

    def _subscribe_seen(self, topic: str, msg_type: type, callback: Any) -> None:
        """Subscribe to a pending topic; in 'auto' once it has a publisher (reliable if all are)."""
        infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))
        if self.input_qos == 'auto' and not infos:
            return
        reliable = self.input_qos == 'reliable' or (self.input_qos == 'auto' and all(
            i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos))
        self._subscribe(topic, msg_type, callback, reliable=reliable)
        del self._pending[topic]

    def _gps_waits(self, gps: str) -> bool:
        """Whether the fix's subscription still waits for the other inputs' (module docstring)."""
        others = [t for t in self._pending if t != gps and t not in _OPTIONAL_INPUTS]
        if not others:
            return False
        if self._gps_seen_at is None:
            if not self.get_publishers_info_by_topic(self.resolve_topic_name(gps)) \
                    and self.input_qos == 'auto':
                return True  # its own publisher first: subscribing then waits for nothing
            self._gps_seen_at = time.monotonic()
        return time.monotonic() - self._gps_seen_at < _GPS_LAST_WAIT_S

    def _subscribe(self, topic: str, msg_type: type, callback: Any, *, reliable: bool) -> None:
        """Subscribe raw; each callback also takes the topic's queued backlog (_TAKE_BATCH)."""
        policy = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
        qos = QoSProfile(depth=_INPUT_DEPTH, reliability=policy)
        subs: list[Any] = []

        def on_message(raw: bytes) -> None:
            callback(raw)
            for queued in take_queued(subs[0], _TAKE_BATCH):
                callback(queued)

        events = self.losses.watch(self.resolve_topic_name(topic))
        subs.append(self.create_subscription(msg_type, topic, on_message, qos,
                                             event_callbacks=events, raw=True))
        self._subs[topic] = (subs[0], reliable, msg_type, callback)

    def _flush_if_idle(self) -> None:
        """The input went quiet (end of a run or a bag): apply what the window holds."""
        if self.session.held and time.monotonic() - self._last_input >= self.idle_flush:
            self.session.flush()
            self._publish_pose()

    def _detections_type(self, form: str) -> type | None:
        """vision_msgs' Detection3DArray for detections_type 'detection3d', None for
        'pointcloud'. Without vision_msgs that is said once, and 'detection3d' is a
        StartupError."""
        try:  # make builds vision_msgs where no ROS install has it
            from vision_msgs.msg import Detection3DArray
        except ImportError as exc:
            if form == 'detection3d':
                raise StartupError(f"detections_type 'detection3d': vision_msgs is not "
                                   f'installed ({exc}); `make` builds it into the venv, a ROS '
                                   'install has ros-jazzy-vision-msgs') from None
            self.get_logger().info('no vision_msgs installed: victim/detections is read as '
                                   "PointCloud2 only (detections_type 'detection3d' needs it)")
            return None
        return Detection3DArray if form == 'detection3d' else None

    def _feeder(self, channel: str, key: str | None, msgtype: str | None = None) -> Any:
        """The callback of one input topic: raw CDR -> decoded (as `msgtype`, default the
        channel's) -> `_feed`."""
        decode = channel_decoder(channel, msgtype)
        feed = self._feed

        def on_raw(raw: bytes) -> None:
            msg = decode(raw)
            if isinstance(msg, Rejection):
                self.taken += 1
                self.session.assembler.rejections.add(msg)
                self._warn_rejections()
                return
            feed(channel, msg, key)

        return on_raw

    def _feed(self, channel: str, msg: Any, key: str | None = None) -> None:
        self._last_input = time.monotonic()
        self.taken += 1
        session = self.session
        before = session.assembler.rejections.total
        jumps = len(session.time_jumps)
        session.handle(channel, msg, key)
        if len(session.time_jumps) != jumps:
            jump = session.time_jumps[-1]
            kept = 'reset' if self.session.options.on_time_jump == 'reset' else 'kept'
            self.get_logger().warning(
                f"header time went back on {jump['input']} ({jump['from_s']:.3f} s -> "
                f"{jump['to_s']:.3f} s: a restarted sim or a looping bag); reorder window and "
                f'pose estimate restarted, map {kept}')
            if self.goal_outputs is not None:  # the goals' progress clock went back too
                self.goal_outputs.reset()
        if self.pose_pub is not None:
            self._publish_pose()
        if self.echoes is not None and not session.held:
            self.echoes.applied(msg.header.stamp)
        if session.assembler.rejections.total != before:
            self._warn_rejections()
        choices = session.input_choices()
        if len(choices) > len(self._said_choices):
            self._log_input_choices(choices)

    def _log_input_choices(self, choices: list[str]) -> None:
        """Each choice about the inputs, once: the Odometry's fields
        (pipeline/twist_odometry.py), the IMU's mode (msg_defs/assembler.py)."""
        for text in choices:
            if text not in self._said_choices:
                self.get_logger().info(text)
                self._said_choices.add(text)

    def _warn_rejections(self) -> None:
        """Log the reasons that grew since the last report (throttled), not the channel fed:
        a message can release held ones of other topics (the reorder window) then rejected."""
        counts = self.session.rejections
        seen = self._reported_rejections
        grew = ', '.join(f'{r} +{n - seen.get(r, 0)}' for r, n in counts.items()
                         if n != seen.get(r, 0))
        if self.get_logger().warning(f'rejected message(s): {grew}; so far {counts}',
                                     throttle_duration_sec=5.0):
            self._reported_rejections = counts

    # ------------------------------------------------------------- outputs

    def _tf_publisher(self, wanted: bool) -> tuple[Any, Any]:
        """/tf's publisher and TFMessage for map -> odom (publish_tf, fused only), or Nones."""
        if not wanted:
            return None, None
        if self.pose_pub is None:
            self.get_logger().warning('publish_tf needs pose_source fused: no map -> odom')
            return None, None
        try:  # tf2_msgs is built by make where no ROS install has it; without it, no TF
            from tf2_msgs.msg import TFMessage
        except ImportError as exc:
            self.get_logger().warning(f'publish_tf: no tf2_msgs ({exc}); `make` builds one')
            return None, None
        pub = self.create_publisher(TFMessage, contract.TF.name, to_rclpy_qos(contract.TF.pub_qos))
        return pub, TFMessage

    def _publish_pose(self) -> None:
        """The estimate on csom/pose when it moved on by a period of header time (or back)."""
        if self.pose_pub is None:
            return
        est = self.session.pose_estimate()
        if est is None or est.stamp is None:
            return
        stamp = round(est.stamp * 1e9)
        last = self._pose_published_ns
        if last is not None and last <= stamp < last + _POSE_PERIOD_NS - _POSE_SLACK_NS:
            return
        self.pose_pub.publish(build_pose_with_covariance(
            _MESSAGE_TYPES, stamp, contract.POSE_ESTIMATE.frame_id, est.x, est.y, est.yaw, est.cov))
        self._pose_published_ns = stamp
        if self.tf_pub is not None and (odom := self.session.map_from_odom()) is not None:
            self.tf_pub.publish(self._tf_message(
                transforms=[map_odom_transform(_MESSAGE_TYPES, stamp, *odom)]))

    def _publish_diagnostics(self) -> None:
        summary = self.session.summary()
        values = [KeyValue(key=f'{group}.{k}', value=str(v))
                  for group in ('received', 'used', 'rejected', 'observations')
                  for k, v in summary[group].items()]
        values.append(KeyValue(key='held', value=str(summary['held'])))  # in the reorder window
        if self.radio is not None:
            values += [KeyValue(key=k, value=v) for k, v in self.radio.diagnostics()]
        if self.goal_outputs is not None:
            values += [KeyValue(key=k, value=str(v)) for k, v in self.goal_outputs.diagnostics()]
        values += [KeyValue(key=k, value=str(summary[k]))
                   for k in ('nodes', 'waypoints', 'victims', 'edges', 'trusted_edges')]
        # which Odometry fields the fused pose uses, and the messages used so
        values += [KeyValue(key=f'odometry.{k}', value=str(v).lower() if isinstance(v, bool)
                            else str(v)) for k, v in summary['odometry'].items()]
        # how the fused pose takes the IMU, and the messages taken so
        values += [KeyValue(key=f'imu.{k}', value=str(v)) for k, v in summary['imu'].items()]
        # the magnetometer headings the fused pose took and refused (its gate)
        values += [KeyValue(key=f'heading.{k}', value=str(v))
                   for k, v in summary['heading'].items()]
        # the wall heading: walls seen, headings taken and refused, the building's axes
        values += [KeyValue(key=f'walls.{k}', value=str(v))
                   for k, v in summary['walls'].items()]
        losses = self.losses
        values += [KeyValue(key=f'{group}.{topic}', value=str(n))
                   for group, counts in (('lost', losses.lost),
                                         ('incompatible_qos', losses.incompatible))
                   for topic, n in sorted(counts.items())]
        rejected = sum(summary['rejected'].values())
        missed = losses.total_lost + losses.total_incompatible
        # a rejection rate that means something is wrong warns; lost input always does
        rate = self._rejection_rate.update(time.monotonic(), sum(summary['received'].values()),
                                           rejected)
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if rate.warn or missed else DiagnosticStatus.OK,
            name=f'csom_mapper: {self.get_fully_qualified_name()}', hardware_id='csom_mapper',
            message=f'{summary["nodes"]} nodes, {rejected} messages rejected ({rate.text}), '
                    f'DDS: {losses.describe()}', values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    # ------------------------------------------------------------- services

    def _on_reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        self.session.reset()
        self.losses.clear()  # as the session's counts: what the new map misses
        self._reported_rejections = {}
        self._said_choices = set()
        self._pose_published_ns = None
        if self.goal_outputs is not None:
            self.goal_outputs.reset()
        self.outputs.publish_markers(force=True)
        res.success, res.message = True, 'map reset to the fixed entrance node'
        self.get_logger().info('map reset')
        return res

    def send_last_delta(self) -> None:
        """Team mode, on a clean stop (the inputs DDS delivered taken): the map's last delta
        to the base before the node goes, so the base holds the map this robot saves."""
        if self.radio is None:
            return
        self.session.flush()
        self.get_logger().info(f'team mode: the last delta: {self.radio.last_delta()}')

    def shutdown(self) -> None:
        """Last save on the way out (Ctrl-C, SIGTERM), so nothing since the autosave is lost."""
        self.session.flush()
        if not self.map_file:
            return
        try:  # the ROS context may be gone (Ctrl-C): say it on stdout, not /rosout
            print(f'[mapper_node] saved {self.outputs.save_map()}{self._missed_note()}',
                  flush=True)
        except (OSError, CsomError) as exc:
            print(f'[mapper_node] final save failed: {exc}', flush=True)


def _stopping(executor: Executor, node: MapperNode) -> None:
    """On a clean stop: what DDS already delivered goes into the last save (a sim that just
    ended), and in team mode the map's last delta to the base."""
    drain(executor, lambda: node.taken)
    node.send_last_delta()


def main(args: Sequence[str] | None = None) -> int:
    """Console script `mapper_node` (ros2 run csom_mapper mapper_node); `--help` lists the
    parameters. SIGINT or SIGTERM stops it cleanly (csom_mapper.ros.shutdown), exit 0."""
    own, ros_args = split_ros_args(sys.argv if args is None else args)
    node_parser('mapper_node', __doc__.splitlines()[0],
                (*CsomParams.specs(), *SETTINGS)).parse_args(own)
    return run_node('mapper_node', ros_args, MapperNode, errors=(StartupError, ParameterException),
                    # what start-up made is not scanned again (see _INPUT_DEPTH)
                    started=lambda node: gc.freeze(),
                    stopping=_stopping,
                    close=lambda node: node.shutdown)


if __name__ == '__main__':
    raise SystemExit(main())
