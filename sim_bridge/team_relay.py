"""team_relay: the team radio for the sim, a node between the robots and their base that
drops, delays and caps the team traffic by a link model (csom_mapper/core/team_radio.py).

It takes every robot's packets on `/<robot>/team/out` and hands them to a seeded `Relay`
(`preset`: perfect, building, rendezvous with its `schedule_file`, lossy); what arrives goes
to the base on `<base_namespace>/team/in`. The base's acks and decisions
(`<base_namespace>/team/ack`, `team/decisions`) go back the same way, each to the robot it
names, on `/<robot>/team/ack` and `/<robot>/team/decisions`. Packets are carried as their
bytes (msg_defs/team_packets.py): the relay reads no payload and holds no key.

Time is the node's clock (sim time under `use_sim_time`, as `csom launch` runs it), so a
schedule's intervals are sim seconds. The range model (`building`) needs the robots'
positions: each robot's fused pose (`/<robot>/csom/pose`), in its map frame, whose origin is
its first fix at the entrance; with `world_file` the walls between a robot and the base at
the entrance are counted from the world's footprints (as `csom eval --robots N` counts them,
csom_mapper/evaluation/team.py), else none. On a real team there is no relay: the outages
are real. /diagnostics counts what the model did (`sent`, `delivered`, `lost`, `no_link`,
`dropped_queue`) and the messages that were no packet (`malformed`).
"""

from __future__ import annotations

import functools
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, Final

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from csom_mapper.core.param_spec import ParamSpec, param_spec
from csom_mapper.core.team_link import ACK_KIND, LinkError, split_packet
from csom_mapper.core.team_radio import PRESETS, LinkModel, Relay
from csom_mapper.formats.team_files import TeamFileError, read_link_schedule
from csom_mapper.ros.node_cli import node_parser, split_ros_args
from csom_mapper.ros.node_params import StartupError, declare
from csom_mapper.ros.qos import to_rclpy_qos
from csom_mapper.ros.shutdown import run_node
from csom_mapper.ros.team_topics import (
    BASE_IN,
    TEAM_ACK,
    TEAM_DECISIONS,
    TEAM_OUT,
    TEAM_QOS,
    team_packet_type,
)
from msg_defs import contract
from msg_defs.team_packets import packet_bytes, packet_message
from sim_bridge.errors import SimError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.team import wall_counter
from sim_bridge.world import load_world

__all__ = ['RELAY_PARAMETERS', 'TeamRelayNode', 'main']

Vec3 = tuple[float, float, float]


def _spec(name: str, default: Any, text: str, **facts: Any) -> ParamSpec:
    return param_spec(name, default, text, read_only=True, scope='node', **facts)


RELAY_PARAMETERS: Final[tuple[ParamSpec, ...]] = (
    _spec('robots', ('',), "the team's robot names, each the namespace of its mapper"),
    _spec('base_namespace', '/base', "the base's namespace (its team/in, team/ack, "
          'team/decisions)'),
    _spec('preset', 'perfect', 'the link model (csom_mapper/core/team_radio.py)',
          choices=tuple(PRESETS)),
    _spec('seed', 0, "the link model's draws (losses, duplicates, delays)", low=0),
    _spec('schedule_file', '', "rendezvous: each robot's up intervals, sim seconds (YAML or "
          'JSON, docs/team.md)'),
    _spec('world_file', '', "building: the world whose walls stand between a robot and the "
          "base at its entrance ('' = no walls)"),
    _spec('tick', 0.02, 'seconds (steady clock) between deliveries', low=0.0, low_open=True),
)


class TeamRelayNode(Node):
    """/<robot>/team/out -> Relay -> <base>/team/in, and the base's answers back."""

    def __init__(self) -> None:
        super().__init__('team_relay')
        try:
            v = {s.name: s.check(declare(self, s)) for s in RELAY_PARAMETERS}
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        self.robots = tuple(r for r in v['robots'] if r)
        if not self.robots:
            raise StartupError("robots: name the team's robots (-p robots:=[robot_1,robot_2])")
        model = self._model(v['preset'], v['schedule_file'])
        self.entrance: Vec3 = (0.0, 0.0, 0.0)
        walls = None
        if v['world_file']:
            try:
                world = load_world(v['world_file'])
            except SimError as exc:
                raise StartupError(f'world_file: {exc}') from None
            walls = wall_counter(GroundTruth(world))
            self.entrance = (float(world.entrance[0]), float(world.entrance[1]), 0.0)

        self.positions: dict[str, Vec3] = dict.fromkeys(self.robots, self.entrance)
        self.relay = Relay(model, seed=v['seed'], position=lambda r, _t: self.positions[r],
                           base=self.entrance, walls=walls)
        self.malformed: Counter[str] = Counter()
        packet = self.packet = team_packet_type()
        base = v['base_namespace'].rstrip('/')
        self.to_base = self.create_publisher(packet, f'{base}/{BASE_IN}', TEAM_QOS)
        self.to_robot = {r: {ACK_KIND: self.create_publisher(packet, f'/{r}/{TEAM_ACK}',
                                                             TEAM_QOS),
                             'decisions': self.create_publisher(
                                 packet, f'/{r}/{TEAM_DECISIONS}', TEAM_QOS)}
                         for r in self.robots}
        for r in self.robots:
            self.create_subscription(packet, f'/{r}/{TEAM_OUT}',
                                     functools.partial(self._up, r), TEAM_QOS)
            if model.range_m is not None:
                self.create_subscription(
                    PoseWithCovarianceStamped, f'/{r}/{contract.POSE_ESTIMATE.name}',
                    functools.partial(self._pose, r),
                    to_rclpy_qos(contract.POSE_ESTIMATE.sub_qos))
        for name in (TEAM_ACK, TEAM_DECISIONS):
            self.create_subscription(packet, f'{base}/{name}', self._down, TEAM_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(v['tick'], self._deliver, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(f"relaying {', '.join(self.robots)} <-> {base} through the "
                               f"{v['preset']!r} link model, seed {v['seed']}")

    @staticmethod
    def _model(preset: str, schedule_file: str) -> LinkModel:
        if preset != 'rendezvous':
            return PRESETS[preset]
        if not schedule_file:
            raise StartupError('preset rendezvous needs its schedule_file (docs/team.md)')
        try:
            return replace(PRESETS['rendezvous'], schedule=read_link_schedule(schedule_file))
        except (TeamFileError, ValueError) as exc:
            raise StartupError(f'schedule_file: {exc}') from None

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _bytes(self, msg: Any) -> bytes | None:
        try:
            return packet_bytes(msg)
        except LinkError:
            self.malformed['malformed'] += 1
            return None

    def _up(self, robot: str, msg: Any) -> None:
        data = self._bytes(msg)
        if data is not None:
            self.relay.send(self._now(), robot, data)

    def _down(self, msg: Any) -> None:
        data = self._bytes(msg)
        if data is None:
            return
        if msg.robot not in self.to_robot:
            self.malformed['unknown_robot'] += 1
            return
        self.relay.send(self._now(), str(msg.robot), data, uplink=False)

    def _pose(self, robot: str, msg: PoseWithCovarianceStamped) -> None:
        p = msg.pose.pose.position
        ex, ey, _ = self.entrance
        self.positions[robot] = (ex + float(p.x), ey + float(p.y), 0.0)

    def _deliver(self) -> None:
        for d in self.relay.deliver(self._now()):
            msg = packet_message(self.packet, d.data)
            if d.uplink:
                self.to_base.publish(msg)
            else:
                kind = split_packet(d.data).kind
                self.to_robot[d.robot][ACK_KIND if kind == ACK_KIND else 'decisions'].publish(msg)

    def _publish_diagnostics(self) -> None:
        counts = {**self.relay.counts, **self.malformed}
        values = [KeyValue(key=k, value=str(n)) for k, n in sorted(counts.items())]
        values.append(KeyValue(key='pending', value=str(self.relay.pending())))
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK, name=f'csom_mapper: {self.get_fully_qualified_name()}',
            hardware_id='csom_mapper', values=values,
            message=f"{counts.get('delivered', 0)} of {counts.get('sent', 0)} packets delivered")
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Console script `team_relay` (ros2 run csom_mapper team_relay); `--help` lists the
    parameters. SIGINT or SIGTERM stops it cleanly, exit 0; a bad parameter exits 2."""
    own, ros_args = split_ros_args(sys.argv if args is None else args)
    node_parser('team_relay', __doc__.splitlines()[0], RELAY_PARAMETERS).parse_args(own)
    return run_node('team_relay', ros_args, TeamRelayNode,
                    errors=(StartupError, ParameterException), close=lambda node: lambda: None)


if __name__ == '__main__':
    raise SystemExit(main())
