"""sim_node: the PyBullet debris world as a ROS 2 node (a thin adapter over sim_bridge.sim).

Steps the simulation on a steady-clock timer, `real_time_factor` times real time (0 = as
fast as the machine goes), and publishes every contract topic through
msg_defs.sim_messages (the same messages `csom simulate` writes to bags), /clock from
its integer step counter, and sim/ground_truth once, transient local.

With `robots` N > 1 it steps N robots in one world (sim_bridge.team): robot K's topics are
under the relative namespace robot_K/ (in a node namespace /ns: /ns/robot_2/gps/fix), its
frame ids and TF frames prefixed robot_K/ (robot_2/odom -> robot_2/base_link on /tf, its
sensor frames on /tf_static with every other robot's); /clock and sim/ground_truth are
published once for the team. `robots` 1 publishes what it always did.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Sequence
from typing import Any, Final

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.publisher import Publisher

from csom_mapper.core.param_spec import ParamSpec, param_spec
from csom_mapper.ros.live_goals import LiveGoals
from csom_mapper.ros.node_cli import node_parser, split_ros_args
from csom_mapper.ros.node_params import declare
from csom_mapper.ros.qos import to_rclpy_qos
from csom_mapper.ros.shutdown import run_node
from msg_defs import contract
from msg_defs.sim_messages import DEFAULT_DATUM, SimMessages
from msg_defs.transforms import build_transform, static_transforms
from msg_defs.types import RclpyTypes
from sim_bridge import TIME_STARTS_LOG
from sim_bridge.controllers import FrontierExplorer
from sim_bridge.errors import SimError
from sim_bridge.gps_faults import FAULT_FIELDS, GPS_FAULT_PRESETS
from sim_bridge.imu_faults import IMU_FAULT_FIELDS, IMU_FAULT_PRESETS, IMU_FAULT_SPECS
from sim_bridge.odom_faults import ODOM_FAULT_FIELDS, ODOM_FAULT_PRESETS, ODOM_FAULT_SPECS
from sim_bridge.sim import SimConfig
from sim_bridge.team import MAX_ROBOTS, START_DELAY_S, TeamSimulation, robot_name
from sim_bridge.world import load_world

_BATCH_WALL_S = 0.02  # at most this much wall time stepping per timer callback


def _param(name: str, default: Any, text: str, **facts: Any) -> ParamSpec:
    """A read-only sim_node parameter (`param_spec`'s facts: its range, or its type when the
    default is None)."""
    return param_spec(name, default, text, read_only=True, scope='sim', **facts)


def _knobs(prefix: str, specs: tuple[ParamSpec, ...], preset: str) -> tuple[ParamSpec, ...]:
    """A knob per fault field, unset unless given (then it overrides the preset's value),
    with the field's range."""
    return tuple(_param(f'{prefix}_{s.name}', None, f'{s.description}; overrides the {preset} '
                        'preset when set', kind=float, low=s.low, high=s.high,
                        low_open=s.low_open) for s in specs)


_RATES: Final = (('gps', 5.0), ('imu', 20.0), ('ir', 10.0), ('camera', 10.0))

# Every parameter sim_node declares (config/sim.yaml sets them), in declaration order. The
# descriptors' ranges are enforced by ROS when they are declared.
PARAMETERS: Final[tuple[ParamSpec, ...]] = (
    _param('world_file', 'paper', 'world YAML path, or a name in config/worlds'),
    _param('seed', 0, 'seed of all sensor noise and the controller', low=0, high=2**31 - 1),
    _param('controller', 'path', "'path' (scripted), 'explore' (IR only), 'frontier' (to a "
           "live mapper's goals, its explore on: csom_mapper/ros/live_goals.py), 'random' or "
           "'idle'"),
    _param('real_time_factor', 1.0, '1 = real time, 0 = as fast as possible',
           low=0.0, high=1000.0),
    *(_param(f'{name}_rate', default, f'{name} rate (Hz, 0 = off)', low=0.0, high=100.0)
      for name, default in _RATES),
    _param('gps_model', 'uniform', "'uniform' (the paper) or 'gaussian'"),
    _param('gps_noise', 0.1, 'GPS noise: uniform half-width or sigma (m)', low=0.0, high=100.0),
    _param('ir_noise', 0.005, 'IR range noise amplitude (m)', low=0.0, high=1.0),
    _param('detection_range', 8.0, "victim detector's range limit (m): blobs deeper than this "
           'along the optical axis are not reported; at most the far clip plane, 8 m',
           low=0.05, high=8.0),
    _param('detections', 'pointcloud', "the message of victim/detections: 'pointcloud' "
           "(sensor_msgs/PointCloud2) or 'detection3d' (vision_msgs/Detection3DArray of the "
           'same float32 values: the same map)', choices=tuple(contract.DETECTION_FORMS)),
    _param('gps_faults', 'none',
           'GPS fault preset: ' + ', '.join(f"'{k}'" for k in GPS_FAULT_PRESETS)),
    *(_param(f'gps_{name}', None, f'GPS fault knob {name}, overrides the gps_faults preset '
             'when set', kind=float)
      for name in FAULT_FIELDS),
    _param('odometry', True, 'publish wheel odometry on odom'),
    _param('publish_tf', True, 'broadcast odom -> base_link on /tf (with the odometry) and the '
           'sensor frames on /tf_static'),
    _param('odom_rate', 20.0, 'odometry rate (Hz)', low=0.0, high=100.0),
    _param('odom_slip', 0.02, "wheel slip: std of each wheel's travel per step, as a fraction "
           'of it', low=0.0, high=0.5),
    _param('odom_faults', 'none', 'odometry fault preset (unequal wheel radii, slip bursts): '
           + ', '.join(f"'{k}'" for k in ODOM_FAULT_PRESETS)),
    *_knobs('odom', ODOM_FAULT_SPECS, 'odom_faults'),
    _param('imu_faults', 'none', "IMU fault preset (an integrated gyro's drift): "
           + ', '.join(f"'{k}'" for k in IMU_FAULT_PRESETS)),
    *_knobs('imu', IMU_FAULT_SPECS, 'imu_faults'),
    _param('magnetometer', False, "publish a 9-axis IMU's magnetometer heading on imu/heading, "
           'disturbed near walls and debris (sim_bridge/magnetometer.py)'),
    _param('magnetometer_rate', 10.0, 'magnetometer heading rate (Hz)', low=0.0, high=100.0),
    _param('magnetometer_noise', math.radians(2.0), "the heading's white noise and reported "
           'standard deviation (rad)', low=0.0, high=1.0, low_open=True),
    _param('magnetometer_disturbance_range', 0.2, "the distance (m) at which one obstacle's "
           "field equals the Earth's; 0 = no disturbance", low=0.0, high=5.0),
    _param('datum', tuple(DEFAULT_DATUM), '[lat, lon, alt] of the entrance'),
    _param('robots', 1, 'robots in the one world, each under robot_K/ with frames robot_K/... '
           '(sim_bridge/team.py); 1 = the bare contract names', low=1, high=MAX_ROBOTS),
    _param('start_delay', START_DELAY_S, "s between two robots' earliest entries at the "
           'entrance (robots > 1)', low=0.0, high=3600.0),
    _param('return_home', False, "robots > 1 on the path controller: each robot's tour ends "
           'with the way back to the entrance (sim_bridge/team.py)'),
    _param('duration', 0.0, 'sim seconds to run (0 = no limit)', low=0.0, high=1e9),
    _param('exit_at_path_end', False, 'shut down when the controller is done'),
    _param('clock_every', 1, 'publish /clock every this many steps', low=1, high=1000),
    _param('wait_for_subscribers', False, 'hold time still until the GPS, IR and detection '
           'topics have a subscriber, and every other sensor topic a subscriber is seen on '
           'has its match (so a mapper started alongside misses nothing)'),
    _param('wait_for_nodes', None, 'hold time still until each of these nodes (a name, or '
           "/namespace/name) subscribes to every sensor topic, e.g. ['bag_record'] so a "
           'recording starts with the first message; they do not count for '
           'wait_for_subscribers', kind=list, item=str),
    _param('wait_for_topics', None, 'with wait_for_nodes: hold time still until each of those '
           'nodes also subscribes to each of these topics (absolute names), e.g. the '
           "mapper's outputs, so a recorder that found their publishers late misses none",
           kind=list, item=str),
)
# What wait_for_subscribers waits for: the inputs a mapper reads whatever its pose source.
_ALWAYS_READ: Final = (contract.GPS_FIX.name, *(t.name for t in contract.IR_TOPICS),
                       contract.DETECTIONS.name)
_WAIT_CHECK_S = 0.05  # how often (wall) the graph is asked while time is held
# controller 'frontier': sim seconds without a route from the mapper before a warning
NO_ROUTE_WARN_S: Final = 10.0
_ACK_WAIT_S = 2.0  # at most this long for the subscribers to acknowledge the last messages
# The history the sim's publishers keep for DDS to resend from (keep last, reliable): the
# contract's 10 is a driver's; a recorder that falls behind the sim, a process stalled on a
# busy machine, would lose what a short history overwrote. 1,000 is 10 s of /clock (every
# 10 ms step) and 100 s of a 10 Hz sensor: a recorder stalled 1 s at 8x real time loses
# nothing. Latched topics keep their depth (the last message is what they promise).
_SIM_HISTORY_DEPTH: Final = 1000


class SimNode(Node):
    """Publishers, one steady timer, and the Simulation it steps."""

    def __init__(self) -> None:
        super().__init__('sim_node')
        v = {spec.name: declare(self, spec) for spec in PARAMETERS}
        world_file, seed, controller = v['world_file'], v['seed'], v['controller']
        self.rtf = float(v['real_time_factor'])
        rates = {name: float(v[f'{name}_rate']) for name, _ in _RATES}
        gps_model, gps_faults = v['gps_model'], v['gps_faults']
        gps_noise, ir_noise = float(v['gps_noise']), float(v['ir_noise'])
        detection_range = float(v['detection_range'])
        fault_knobs = {name: float(v[f'gps_{name}']) for name in FAULT_FIELDS
                       if v[f'gps_{name}'] is not None}
        odometry = bool(v['odometry'])
        odom_rate, odom_slip = float(v['odom_rate']), float(v['odom_slip'])
        odom_faults, imu_faults = v['odom_faults'], v['imu_faults']
        odom_knobs = {name: float(v[f'odom_{name}']) for name in ODOM_FAULT_FIELDS
                      if v[f'odom_{name}'] is not None}
        imu_knobs = {name: float(v[f'imu_{name}']) for name in IMU_FAULT_FIELDS
                     if v[f'imu_{name}'] is not None}
        datum = [float(x) for x in v['datum']]
        magnetometer = bool(v['magnetometer'])
        self.duration = float(v['duration'])
        self.exit_at_path_end = bool(v['exit_at_path_end'])
        clock_every = int(v['clock_every'])
        self.wait_for_subscribers = bool(v['wait_for_subscribers'])
        self.wait_for_nodes: tuple[str, ...] = tuple(v['wait_for_nodes'] or ())
        self.wait_for_topics: tuple[str, ...] = tuple(v['wait_for_topics'] or ())
        self._holding = self.wait_for_subscribers or bool(self.wait_for_nodes)
        self._next_check = 0.0
        self._waiting_for: list[str] | None = None  # what was last said to be missing
        self._last_wait_report = -math.inf
        if len(datum) != 3:
            raise SimError(f'datum must be [lat, lon, alt], got {datum}')
        world = load_world(world_file)
        config = SimConfig.from_mapping({
            'controller': controller,
            **{f'{k}_rate_hz': v for k, v in rates.items()},
            'odom_rate_hz': odom_rate if odometry else 0.0,
            'heading_rate_hz': float(v['magnetometer_rate']) if magnetometer else 0.0,
            'magnetometer': {'noise': float(v['magnetometer_noise']),
                             'disturbance_range': float(v['magnetometer_disturbance_range'])},
            'gps': {'model': gps_model, 'horizontal': gps_noise, 'vertical': gps_noise,
                    'faults': gps_faults, **fault_knobs},
            'ir': {'noise': ir_noise},
            'odom': {'slip': odom_slip, 'faults': odom_faults, **odom_knobs},
            'imu': {'faults': imu_faults, **imu_knobs},
            'camera': {'detection_range': detection_range},
        })
        self.robots = int(v['robots'])
        self.goals: LiveGoals | None = None
        self._said_no_route = False
        explorer = None
        if controller == 'frontier':
            if self.robots != 1:
                raise SimError("controller 'frontier' drives one robot here: a team's "
                               'frontiers are shared out in csom eval --robots N, not over '
                               'DDS yet (give robots 1)')
            self.goals = LiveGoals(self)
            explorer = FrontierExplorer(config.robot, self.goals, speed=config.speed,
                                        time_limit=config.time_limit)
        self.sim = TeamSimulation(world, config, seed, robots=self.robots,
                                  start_delay=float(v['start_delay']),
                                  return_home=bool(v['return_home']), controller=explorer)
        detections = contract.DETECTION_FORMS[str(v['detections'])]
        # each robot's relative topic and frame prefix: '' alone, 'robot_K/' in a team
        self.prefixes = [''] if self.robots == 1 else [
            f'{robot_name(k + 1)}/' for k in range(self.robots)]
        self.robot_messages = [
            SimMessages(RclpyTypes(), datum=(datum[0], datum[1], datum[2]),
                        clock_every=clock_every, camera=config.camera,
                        detections=str(v['detections']), frame_prefix=prefix)
            for prefix in self.prefixes]
        self.messages = self.robot_messages[0]
        self.pubs: dict[str, Publisher] = {}
        odom = (contract.ODOMETRY,) if config.odom_rate_hz > 0 else ()
        heading = (contract.HEADING,) if config.heading_rate_hz > 0 else ()
        for spec in (contract.CLOCK, contract.GPS_FIX, *odom, contract.IMU, *heading,
                     *contract.IR_TOPICS, contract.CAMERA_INFO, detections,
                     contract.GROUND_TRUTH):
            try:
                msg_type = self.messages.T.get(spec.msg_type)
            except KeyError:  # vision_msgs: built by make where no ROS install has it
                raise SimError(f"detections {v['detections']!r}: no {spec.msg_type} is "
                               'installed (make builds vision_msgs into the venv)') from None
            qos = spec.pub_qos
            if qos.durability is contract.Durability.VOLATILE:
                qos = dataclasses.replace(qos, depth=max(qos.depth, _SIM_HISTORY_DEPTH))
            shared = spec.name.startswith('/') or spec is contract.GROUND_TRUTH
            for prefix in [''] if shared else self.prefixes:
                self.pubs[prefix + spec.name] = self.create_publisher(
                    msg_type, prefix + spec.name, to_rclpy_qos(qos))
        gt = self.messages.ground_truth(world)
        self.pubs[gt.topic].publish(gt.msg)
        self._tf = self._tf_publishers(bool(v['publish_tf']))
        self.finished = False
        self._t0 = time.monotonic()
        self._last_report = self._t0
        period = 0.001 if self.rtf == 0.0 else min(self.sim.dt / self.rtf, 0.01)
        self.create_timer(period, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        odom_text = f'{config.odom_rate_hz:g} Hz' if config.odom_rate_hz > 0 else 'off'
        self.get_logger().info(
            f'world {world.name!r} ({len(world.victims)} victims, {len(world.decoys)} decoys), '
            f'seed {seed}, controller '
            f'{controller}, real_time_factor {self.rtf:g}, GPS faults {gps_faults!r}, '
            f'odometry {odom_text}, odometry faults {odom_faults!r}, IMU faults {imu_faults!r}'
            + (f', magnetometer {config.heading_rate_hz:g} Hz' if heading else ''))

    def _tf_publishers(self, wanted: bool) -> tuple[Publisher, Any] | None:
        """/tf's publisher and TFMessage, the sensor frames sent on /tf_static; None when
        off or when no tf2_msgs is installed (said once)."""
        if not wanted:
            return None
        try:  # tf2_msgs is built by make where no ROS install has it; without it, no TF
            from tf2_msgs.msg import TFMessage
        except ImportError as exc:
            self.get_logger().warning(f'publish_tf: no tf2_msgs ({exc}); `make` builds one')
            return None
        T = self.messages.T
        static = self.create_publisher(TFMessage, contract.TF_STATIC.name,
                                       to_rclpy_qos(contract.TF_STATIC.pub_qos))
        static.publish(TFMessage(transforms=[
            t for prefix in self.prefixes for t in static_transforms(T, 0, prefix=prefix)]))
        self._static_tf_pub = static  # kept: transient local serves late joiners from it
        return self.create_publisher(TFMessage, contract.TF.name,
                                     to_rclpy_qos(contract.TF.pub_qos)), TFMessage

    def _broadcast_odometry(self, odom: Any) -> None:
        """odom -> base_link of an odometry message (its frames, a team robot's prefixed),
        with its stamp, on /tf."""
        assert self._tf is not None
        pub, tf_message = self._tf
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        t = build_transform(self.messages.T, 0, odom.header.frame_id, odom.child_frame_id,
                            (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
        t.header.stamp = odom.header.stamp
        pub.publish(tf_message(transforms=[t]))

    def _tick(self) -> None:
        """Step until sim time catches up with rtf x wall time (or a wall-time batch ends)."""
        if self.finished or not self._started():
            return
        start = time.monotonic()
        if self.rtf > 0.0:
            target = int((start - self._t0) * self.rtf / self.sim.dt)
        else:
            target = self.sim.step_count + 1_000_000
        while self.sim.step_count < target and time.monotonic() - start < _BATCH_WALL_S:
            if self._end_reached():
                return
            for k, frame in enumerate(self.sim.step()):
                if frame is None:  # a team robot still waiting to enter
                    continue
                prefix = self.prefixes[k]
                for m in self.robot_messages[k].frame_messages(frame):
                    if m.topic == contract.CLOCK.name:
                        if k > 0:
                            continue  # one clock: robot 1's, which runs from step 0
                        self.pubs[m.topic].publish(m.msg)
                        continue
                    self.pubs[prefix + m.topic].publish(m.msg)
                    if m.topic == contract.ODOMETRY.name and self._tf is not None:
                        self._broadcast_odometry(m.msg)
        now = time.monotonic()
        if now - self._last_report >= 5.0:
            sim_s = self.sim.step_count * self.sim.dt
            self.get_logger().info(f'sim time {sim_s:.1f} s ({sim_s / (now - self._t0):.1f}x '
                                   'real time)')
            self._last_report = now
            self._warn_no_route(sim_s)

    def _started(self) -> bool:
        """Whether time runs: at once, or once every subscriber waited for is there."""
        if not self._holding:
            return True
        now = time.monotonic()
        if now < self._next_check:
            return False
        self._next_check = now + _WAIT_CHECK_S
        missing = self.missing_subscribers()
        if missing:
            if missing != self._waiting_for and now - self._last_wait_report >= 1.0:
                self.get_logger().info(f'holding time: waiting for {", ".join(missing)}')
                self._waiting_for, self._last_wait_report = missing, now
            return False
        self._holding = False
        self._t0 = time.monotonic()
        self.get_logger().info(TIME_STARTS_LOG)
        return True

    def missing_subscribers(self) -> list[str]:
        """'NODE on TOPIC' or 'a subscriber on TOPIC' for each one time still waits for."""
        missing = []
        for name, pub in self.pubs.items():
            if name in (contract.CLOCK.name, contract.GROUND_TRUTH.name):
                continue
            infos = self.get_subscriptions_info_by_topic(pub.topic_name)
            named = [i for i in infos if self._waited_node(i.node_namespace, i.node_name)]
            present = {self._waited_node(i.node_namespace, i.node_name) for i in named}
            missing += [f'{n} on {name}' for n in self.wait_for_nodes if n not in present]
            bare = name.split('/', 1)[1] if name.startswith('robot_') else name
            others = self.wait_for_subscribers and bare in _ALWAYS_READ
            # another topic a subscriber already reads (a fused mapper's odometry and IMU,
            # subscribed before its fix: csom_mapper/ros/mapper_node.py) is matched first too
            listed = self.wait_for_subscribers and len(infos) > len(named)
            if others and len(infos) == len(named):
                missing.append(f'a subscriber on {name}')
            # the graph may list a subscription before the publisher has matched it
            elif pub.get_subscription_count() < len(named) + int(others or listed):
                missing.append(f'a match on {name}')
        for topic in self.wait_for_topics:  # another node's topics: its subscribers only
            present = {self._waited_node(i.node_namespace, i.node_name)
                       for i in self.get_subscriptions_info_by_topic(topic)}
            missing += [f'{n} on {topic}' for n in self.wait_for_nodes if n not in present]
        return missing

    def _waited_node(self, namespace: str, name: str) -> str | None:
        """The wait_for_nodes entry that names this node ('name' or '/ns/name'), if any."""
        full = f'{namespace.rstrip("/")}/{name}'
        return next((n for n in self.wait_for_nodes if n in (name, full)), None)

    def _end_reached(self) -> bool:
        sim_s = self.sim.step_count * self.sim.dt
        if (self.duration > 0.0 and sim_s >= self.duration) or (
                self.exit_at_path_end and self.sim.done):
            self.finished = True
            why = 'controller done' if self.sim.done else 'duration reached'
            self.get_logger().info(f'{why} at sim time {sim_s:.2f} s; stopping')
            self.log_goals()
            return True
        return False

    def _warn_no_route(self, sim_s: float) -> None:
        """With controller 'frontier': say once that no route came in NO_ROUTE_WARN_S of sim
        time (the robot stands still without one)."""
        if self.goals is None or self._said_no_route or self.goals.routes \
                or sim_s < NO_ROUTE_WARN_S:
            return
        self._said_no_route = True
        self.get_logger().warning(
            f"controller 'frontier': no route from the mapper in {sim_s:.0f} s of sim time, so "
            'the robot stands still: does a mapper_node run with explore on and the fused pose '
            '(csom launch --controller frontier sets both)?')

    def log_goals(self) -> None:
        """With controller 'frontier': what the mapper sent and what the robot made of it."""
        if self.goals is None:
            return
        g = self.goals
        self.get_logger().info(f'frontier: {g.poses} pose estimates and {g.routes} routes '
                               f'from the mapper, {g.drops} goals found closed, exploration '
                               f'{"finished" if g.finished else "not finished"}')

    def wait_acknowledged(self, timeout_s: float = _ACK_WAIT_S) -> bool:
        """Wait (bounded) until every reliable subscriber acknowledged what was published, so
        a mapper and a recorder stopped after the sim still get its last messages."""
        end = time.monotonic() + timeout_s
        acked = [pub.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic())))
                 for pub in self.pubs.values()]
        return all(acked)

    def close(self) -> None:
        """Release the PyBullet client (a run stopped by a signal says what its goals were)."""
        if not self.finished:
            self.log_goals()
        self.sim.close()


def main(args: Sequence[str] | None = None) -> int:
    """Console script `sim_node` (ros2 run csom_mapper sim_node); `--help` lists the
    parameters. SIGINT or SIGTERM stops it cleanly (csom_mapper.ros.shutdown), exit 0."""
    own, ros_args = split_ros_args(sys.argv if args is None else args)
    node_parser('sim_node', __doc__.splitlines()[0], PARAMETERS).parse_args(own)
    return run_node('sim_node', ros_args, SimNode, errors=(SimError, ParameterException),
                    done=lambda node: node.finished,
                    stopping=lambda executor, node: node.wait_acknowledged(),
                    close=lambda node: node.close)


if __name__ == '__main__':
    raise SystemExit(main())
