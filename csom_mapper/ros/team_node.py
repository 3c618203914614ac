"""team_node: a team's base station, merging its robots' maps into one team map live.

Every robot's mapper in team mode sends its map's deltas (csom_msgs/TeamPacket, through a
relay or remapped straight to `team/in`, csom_mapper/ros/team_topics.py); this node keeps a
DeltaReceiver (csom_mapper/core/team_link.py) with a mirror of every robot of its team
(`robots`), answers each packet with its ack on `team/ack`, and every `ack_period` s acks
every robot (a base restarted from its autosave asks so for what it lacks) and sends each
robot the operator's decisions on its nodes that its map does not show done yet
(`team/decisions`). Every `merge_period` s, once a mirror changed, the mirrors are merged
into the team map (csom_mapper/core/team_merge.py) with the operator's decisions laid over
it (csom_mapper/core/team_decisions.py).

The team map is served as a robot's map is (csom_mapper/ros/map_outputs.py: csom/markers,
csom/map/graph, the csom/* and csom/map/* services, the victims' menu, `map_file` with its
route graph and autosave), so `csom map`, `csom victim`, `csom report --live` and `csom view`
work on it with `-n` for the base's namespace. An operator's command on a team victim
becomes a team decision: shown at once, saved, and sent to the robots that saw the person.
There is no csom/reset: the team map is the robots' maps.

With `team_key_file` every packet must carry a valid HMAC tag; a forged, unsigned, foreign
or malformed packet is refused and counted by its reason, never reaching a mirror.
/diagnostics has the counters: `received.<outcome>`, `rejected.<reason>`, `forged` (tags
that do not verify and unsigned packets), `lost` (what DDS reported lost on team/in) and
each robot's mirror and link: `robot.<name>.link` is `connected` while a packet of it came
within `silent_after` s, else `silent` (WARN), or `never heard`, and `.silent_s` the seconds
since its last packet. The link is health, so it goes where ROS puts health (REP 107's
/diagnostics, which rqt_robot_monitor and the diagnostic aggregator show as they are, and
`csom view` reads already), not on a topic of its own. Each robot's last position its map
holds (the map's last waypoint observation, re-expressed in the team frame) is a
geometry_msgs/PointStamped on `team/robots/<name>/position` (transient local), published
after a merge when it moved: what the base knows of the robot over the radio, not the
robot's own pose topic, which stays on the robot. `base_file` autosaves the receiver (each
mirror at its last whole delta) and the operator's decisions atomically (at once after a
decision), and a restarted base continues from it under a new boot epoch: the same
decisions over the same mirrors, and sent on to the robots that have not taken them.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from csom_mapper.core.errors import CsomError, VictimError
from csom_mapper.core.param_spec import ParamSpec, param_spec
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.team_decisions import TeamDecisions
from csom_mapper.core.team_link import (
    MAX_DECISIONS,
    Decisions,
    DeltaReceiver,
    LinkError,
    decisions_packet,
)
from csom_mapper.core.team_merge import TeamMap, TeamMergeError
from csom_mapper.formats.team_files import (
    TeamFileError,
    load_base_decisions,
    next_boot_epoch,
    read_team_key,
    save_base,
)
from csom_mapper.pipeline.settings import datum_from, setting
from csom_mapper.ros.map_outputs import MapOutputs
from csom_mapper.ros.node_cli import node_parser, split_ros_args
from csom_mapper.ros.node_params import StartupError, declare
from csom_mapper.ros.qos_events import DdsLosses
from csom_mapper.ros.shutdown import run_node
from csom_mapper.ros.team_topics import (
    BASE_IN,
    POSITION_QOS,
    TEAM_ACK,
    TEAM_DECISIONS,
    TEAM_QOS,
    robot_position_topic,
    team_packet_type,
)
from msg_defs.team_packets import packet_bytes, packet_message

__all__ = ['TEAM_NODE_PARAMETERS', 'TeamNode', 'main']


def _spec(name: str, default: Any, text: str, **facts: Any) -> ParamSpec:
    return param_spec(name, default, text, read_only=True, scope='node', **facts)


#: The base's parameters; those it shares with mapper_node are mapper_node's own specs.
TEAM_NODE_PARAMETERS: Final[tuple[ParamSpec, ...]] = (
    _spec('robots', ('',), "the team's robot names (each its mapper's team_robot, by default "
          'its namespace: robot_1, robot_2, ...); packets from any other are refused'),
    _spec('team_key_file', '', "the team key's file: every packet must carry a valid HMAC "
          "tag, and the base signs its own ('' = unsigned)"),
    setting('datum')._replace(description="the team datum [lat, lon, alt]; [0.0] = the first "
                              "robot's datum"),
    setting('map_file')._replace(description="the team map's file, autosaved with its route "
                                 "graph ('' = none)"),
    setting('autosave_period'),
    _spec('base_file', '', "the base's autosave (each robot's mirror, its epoch and sequence): "
          "restored at start when it exists ('' = map_file's stem + .base.json; none without "
          'a map_file)'),
    _spec('epoch_file', '', "the base's boot epoch file, counted up at each start ('' = "
          "map_file's stem + .base_epoch; without a map_file the wall clock in seconds)"),
    _spec('merge_period', 0.5, 'seconds (steady clock) between merges of the mirrors, when '
          'one changed', low=0.0, low_open=True),
    _spec('ack_period', 2.0, "seconds (steady clock) between acks to every robot and the "
          "operator's decisions each robot's map does not show yet", low=0.0, low_open=True),
    _spec('silent_after', 5.0, "seconds (steady clock) without a packet from a robot after "
          "which its link is reported silent (Swarm-SLAM drops a peer after 5 s)", low=0.0,
          low_open=True),
    setting('marker_rate'),
    setting('graph_rate'),
)
_STEADY = Clock(clock_type=ClockType.STEADY_TIME)
_FORGED: Final = ('bad_tag', 'unsigned')


class TeamNode(Node):
    """Team packets -> DeltaReceiver -> merge -> the team map's markers, services, file."""

    def __init__(self) -> None:
        super().__init__('team_node')
        try:
            v = {s.name: s.check(declare(self, s)) for s in TEAM_NODE_PARAMETERS}
            self.team_datum = datum_from(v['datum'])
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        self.robots = tuple(r for r in v['robots'] if r)
        if not self.robots:
            raise StartupError("robots: name the team's robots (-p robots:=[robot_1,robot_2])")
        stem = Path(v['map_file']) if v['map_file'] else None
        self.base_file = v['base_file'] or (str(stem.with_suffix('.base.json')) if stem else '')
        epoch_file = v['epoch_file'] or (str(stem.with_suffix('.base_epoch')) if stem else '')
        try:
            self.key = read_team_key(v['team_key_file']) if v['team_key_file'] else None
            epoch = (next_boot_epoch(epoch_file, make_folder=True) if epoch_file
                     else int(time.time()) % 2 ** 32)
            self.decisions = TeamDecisions()
            if self.base_file and Path(self.base_file).exists():
                self.receiver, self.decisions = load_base_decisions(
                    self.base_file, self.robots, key=self.key, base_epoch=epoch)
                self.get_logger().info(f'restored the base from {self.base_file} '
                                       f'({len(self.decisions)} decided sightings)')
            else:
                self.receiver = DeltaReceiver(self.robots, key=self.key, base_epoch=epoch)
        except (TeamFileError, ValueError) as exc:
            raise StartupError(str(exc)) from None
        self.team: TeamMap | None = None
        self.som = ConstructiveSOM(CsomParams(), datum=self.team_datum)
        self._dirty = any(self.receiver.mirror(r) is not None for r in self.robots)
        self._decisions_sent = 0
        self._said_refused: set[str] = set()
        self._base_save_failed = False
        self.packet = team_packet_type()
        self.losses = DdsLosses(self.get_logger())
        self.create_subscription(self.packet, BASE_IN, self._on_packet, TEAM_QOS,
                                 event_callbacks=self.losses.watch(
                                     self.resolve_topic_name(BASE_IN)))
        self.ack_pub = self.create_publisher(self.packet, TEAM_ACK, TEAM_QOS)
        self.decisions_pub = self.create_publisher(self.packet, TEAM_DECISIONS, TEAM_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.silent_after = v['silent_after']
        self._heard: dict[str, float] = {}  # robot -> steady time of its last packet
        self._positions: dict[str, tuple[float, float, float]] = {}  # the last published
        self.position_pubs: dict[str, Any] = {}
        for robot in self.robots:
            topic = robot_position_topic(robot)
            if topic is None:
                self.get_logger().warning(f'robot {robot!r}: no ROS name, its position is '
                                          'not published')
                continue
            self.position_pubs[robot] = self.create_publisher(PointStamped, topic,
                                                              POSITION_QOS)
        self.outputs = MapOutputs(self, lambda: self.som, command=self._command,
                                  marker_rate=v['marker_rate'], graph_rate=v['graph_rate'],
                                  map_file=v['map_file'], autosave_period=v['autosave_period'])
        self.create_timer(v['merge_period'], self._merge, clock=_STEADY)
        self.create_timer(v['ack_period'], self._answer_all, clock=_STEADY)
        self.create_timer(1.0, self._publish_diagnostics, clock=_STEADY)
        if self.base_file:
            self.create_timer(v['autosave_period'], self._save_base, clock=_STEADY)
        self._merge()
        self.get_logger().info(
            f"base of {', '.join(self.robots)} (boot epoch {epoch}, "
            f"{'signed' if self.key is not None else 'unsigned'}) on "
            f'{self.resolve_topic_name(BASE_IN)}; team map: {v["map_file"] or "(no file)"}')

    # ------------------------------------------------------------ the radio

    def _on_packet(self, msg: Any) -> None:
        """One robot's packet: applied exactly once, in order, or refused and counted."""
        try:
            data = packet_bytes(msg)
        except LinkError as exc:
            self.receiver.rejected[exc.reason] += 1
            self._warn_rejected(str(msg.robot)[:40], exc.reason, str(exc))
            return
        receipt = self.receiver.receive(data)
        if receipt.robot is not None:  # it passed the tag check: the robot's link is up
            self._heard[receipt.robot] = _STEADY.now().nanoseconds * 1e-9
        if receipt.outcome == 'rejected':
            self._warn_rejected(receipt.robot, receipt.reason, receipt.detail)
        if receipt.ack is not None:
            self.ack_pub.publish(packet_message(self.packet, receipt.ack))
        if receipt.outcome == 'applied':
            self._dirty = True

    def _warn_rejected(self, robot: str | None, reason: str, detail: str) -> None:
        self.get_logger().warning(
            f'team packet refused ({reason}) from {robot or "?"}: {detail}; so far '
            f'{dict(self.receiver.rejected)}', throttle_duration_sec=5.0)

    def _answer_all(self) -> None:
        """An ack to every robot, and each robot's pending decisions."""
        for data in self.receiver.acks().values():
            self.ack_pub.publish(packet_message(self.packet, data))
        self._send_decisions()

    def _send_decisions(self) -> None:
        for robot in self.robots:
            commands = self.decisions.for_robot(robot, self.receiver.mirror(robot))
            if not commands:
                continue
            self._decisions_sent += 1
            packet = decisions_packet(Decisions(robot, self.receiver.base_epoch,
                                                self._decisions_sent,
                                                tuple(commands[:MAX_DECISIONS])), self.key)
            self.decisions_pub.publish(packet_message(self.packet, packet))

    # ------------------------------------------------------------ the team map

    def _merge(self) -> None:
        """The team map anew from the mirrors, once one changed, the decisions over it."""
        if not self._dirty:
            return
        self._dirty = False
        try:
            team = self.receiver.team_map(datum=self.team_datum)
        except TeamMergeError as exc:
            self.get_logger().warning(f'no team map: {exc}', throttle_duration_sec=10.0)
            return
        if team is None:
            return
        for robot, why in team.refused:
            if robot not in self._said_refused:
                self._said_refused.add(robot)
                self.get_logger().warning(f'robot {robot} left out of the team map: {why}')
        self.team = team
        self.som = ConstructiveSOM.from_state(self.decisions.apply(team))
        self._publish_positions(team)

    def _publish_positions(self, team: TeamMap) -> None:
        """Each robot's last position its map holds, in the team frame, when it moved."""
        stamp = self.get_clock().now().to_msg()
        for robot, pub in self.position_pubs.items():
            mirror = self.receiver.mirror(robot)
            offset = team.offsets.get(robot)
            if mirror is None or mirror.last_position is None or offset is None:
                continue
            (px, py, pz), (ox, oy, oz) = mirror.last_position, offset
            at = (px + ox, py + oy, pz + oz)
            if self._positions.get(robot) == at:
                continue
            self._positions[robot] = at
            msg = PointStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = team.state.frame
            msg.point.x, msg.point.y, msg.point.z = at
            pub.publish(msg)

    def _command(self, victim: int, command: str, stamp: float) -> bool:
        """An operator's command on a team victim: a team decision, shown now, sent on."""
        if self.team is None:
            raise VictimError('no team map yet: no robot has sent a map with a datum')
        self.decisions.decide(self.team, victim, command, stamp)
        changed = self.som.victim_command(victim, command, stamp)
        self._send_decisions()
        if self.base_file:  # kept at once: a decision is rare, and an operator's word
            self._save_base()
        return changed

    # ------------------------------------------------------------ files, diagnostics

    def _save_base(self) -> None:
        try:
            save_base(self.base_file, self.receiver, self.decisions)
        except TeamFileError as exc:
            if not self._base_save_failed:
                self.get_logger().error(f'{exc}; retrying every autosave')
            self._base_save_failed = True
            return
        self._base_save_failed = False

    def _publish_diagnostics(self) -> None:
        r = self.receiver
        forged = sum(r.rejected[k] for k in _FORGED)
        rejected = sum(r.rejected.values())
        lost = self.losses.total_lost
        values = [KeyValue(key=f'received.{k}', value=str(n)) for k, n in sorted(r.counts.items())]
        values += [KeyValue(key=f'rejected.{k}', value=str(n))
                   for k, n in sorted(r.rejected.items())]
        values += [KeyValue(key='rejected', value=str(rejected)),
                   KeyValue(key='forged', value=str(forged)),
                   KeyValue(key='lost', value=str(lost)),
                   KeyValue(key='incompatible_qos', value=str(self.losses.total_incompatible))]
        now = _STEADY.now().nanoseconds * 1e-9
        silent = []
        for robot in self.robots:
            mirror = r.mirror(robot)
            st = r.streams[robot]
            heard = self._heard.get(robot)
            quiet = None if heard is None else now - heard
            link = ('never heard' if quiet is None else
                    'connected' if quiet < self.silent_after else 'silent')
            if link != 'connected':
                silent.append(robot)
            values += [KeyValue(key=f'robot.{robot}.nodes',
                                value=str(0 if mirror is None else len(mirror.nodes))),
                       KeyValue(key=f'robot.{robot}.epoch', value=str(st.epoch)),
                       KeyValue(key=f'robot.{robot}.applied', value=str(st.expected - 1)),
                       KeyValue(key=f'robot.{robot}.link', value=link),
                       KeyValue(key=f'robot.{robot}.silent_s',
                                value='' if quiet is None else f'{quiet:.1f}')]
        stats = self.som.stats
        values += [KeyValue(key=k, value=str(stats[k]))
                   for k in ('nodes', 'victims', 'shown_victims', 'edges')]
        values.append(KeyValue(key='decisions', value=str(len(self.decisions))))
        links = f'{len(self.robots) - len(silent)} of {len(self.robots)} links up'
        if silent:
            links += f' ({", ".join(silent)} not)'
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if forged or lost or silent else DiagnosticStatus.OK,
            name=f'csom_mapper: {self.get_fully_qualified_name()}', hardware_id='csom_mapper',
            message=f'team map of {len(self.robots)} robots: {stats["nodes"]} nodes, '
                    f'{stats["shown_victims"]} victims; {links}; {rejected} packets rejected '
                    f'({forged} forged), DDS: {self.losses.describe()}', values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def shutdown(self) -> None:
        """The last saves on the way out: the base, then the team map."""
        self._dirty = True
        self._merge()
        if self.base_file:
            self._save_base()
        if self.outputs.map_file:
            try:  # the ROS context may be gone (Ctrl-C): say it on stdout, not /rosout
                print(f'[team_node] saved {self.outputs.save_map()}', flush=True)
            except (OSError, CsomError) as exc:
                print(f'[team_node] final save failed: {exc}', flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Console script `team_node` (ros2 run csom_mapper team_node); `--help` lists the
    parameters. SIGINT or SIGTERM stops it cleanly, exit 0; a bad parameter exits 2."""
    own, ros_args = split_ros_args(sys.argv if args is None else args)
    node_parser('team_node', __doc__.splitlines()[0], TEAM_NODE_PARAMETERS).parse_args(own)
    return run_node('team_node', ros_args, TeamNode, errors=(StartupError, ParameterException),
                    close=lambda node: node.shutdown)


if __name__ == '__main__':
    raise SystemExit(main())
