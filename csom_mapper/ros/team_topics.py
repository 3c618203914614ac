"""The team radio's topics, their QoS, and a robot's end of the radio (`RobotRadio`).

Every robot's mapper in team mode publishes its packets on `team/out` and reads `team/ack`
and `team/decisions`, relative names, so that its namespace (`/robot_K`) applies; the base
(team_node) reads every robot's packets on `team/in` and answers every robot on `team/ack`
and `team/decisions`, each packet naming its robot. Between them the sim's relay
(sim_bridge/team_relay.py) carries the packets through a link model; without one,
remappings join them (a robot's `team/out:=/base/team/in`, `team/ack:=/base/team/ack`,
`team/decisions:=/base/team/decisions`), and a robot leaves the packets that name another
robot. All are csom_msgs/TeamPacket (msg_defs/team_packets.py), reliable: the protocol
resends what a radio loses, and DDS on one machine should not lose more.
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Callable
from typing import Any, Final

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from csom_mapper.core.errors import VictimError
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.team_link import DecisionInbox, DeltaSender, LinkError
from msg_defs.team_packets import packet_bytes, packet_message

__all__ = ['BASE_IN', 'HEARTBEAT_S', 'LAST_DELTA_WAIT_S', 'POSITION_QOS', 'TEAM_ACK',
           'TEAM_DECISIONS', 'TEAM_OUT', 'TEAM_QOS', 'RobotRadio', 'robot_position_topic',
           'team_packet_type']

TEAM_OUT: Final = 'team/out'  # a robot's packets (relative: under its namespace)
TEAM_ACK: Final = 'team/ack'  # the base's acks
TEAM_DECISIONS: Final = 'team/decisions'  # the operator's decisions
BASE_IN: Final = 'team/in'  # every robot's packets, at the base
#: Reliable, a few seconds of packets deep (a delta a second, a few packets each).
TEAM_QOS: Final = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST)
#: A team robot's position at the base: the latest one, kept for a view that joins late.
POSITION_QOS: Final = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                 history=HistoryPolicy.KEEP_LAST)
#: A robot that sent nothing for this long sends a packet it sent before again (s, steady
#: clock; the smallest of this boot: 465 bytes signed, against 1,497 for the largest, over a
#: 20 s paper run of csom simulate --robots 2): the base takes it as a duplicate, applies
#: nothing and acks, and hears the link up. A robot whose map stands still has no
#: delta to send, and the base could not tell its silence from a link down; 2 s is well
#: within team_node's `silent_after` (5 s).
HEARTBEAT_S: Final = 2.0
#: How long a stopping robot waits for the base's DDS reader to acknowledge its last delta
#: (s): a reliable writer's data is acknowledged at its next heartbeat, and Fast DDS's
#: heartbeat period is 3 s by default (here a 1 s wait ended before the acknowledgement of a
#: delta the base had taken). Bounded: the stop must not hang on a base that is gone.
LAST_DELTA_WAIT_S: Final = 4.0
_NAME_TOKEN: Final = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


def robot_position_topic(robot: str) -> str | None:
    """The base's topic of a robot's position (relative: under the base's namespace), None
    for a robot name that is no ROS name token."""
    if not _NAME_TOKEN.fullmatch(robot) or '__' in robot:
        return None
    return f'team/robots/{robot}/position'


def team_packet_type() -> Any:
    """csom_msgs/TeamPacket (ImportError naming the build when csom_msgs lacks it)."""
    try:
        from csom_msgs.msg import TeamPacket  # built by make: a node without it says so
    except ImportError as exc:
        raise ImportError(f'csom_msgs/TeamPacket is not built ({exc}); `make` builds csom_msgs '
                          'into the venv, colcon into a workspace (docs/interfaces.md)') from None
    return TeamPacket


class RobotRadio:
    """A mapper's end of the team radio: its map's delta every `period` s through a
    DeltaSender, the base's acks, and the operator's decisions applied to its map."""

    def __init__(self, node: Node, som: Callable[[], ConstructiveSOM],
                 changed: Callable[[int], None], *, robot: str, epoch: int,
                 key: bytes | None, period: float) -> None:
        self.node, self._som, self._changed = node, som, changed
        self.robot = robot
        self.packet = team_packet_type()
        self.sender = DeltaSender(robot, epoch, key=key)
        self.inbox = DecisionInbox(robot, key)
        self.counts: Counter[str] = Counter()  # malformed messages, decisions applied/refused
        self._heartbeat: bytes | None = None  # the smallest packet published this boot
        self._last_sent = 0.0  # when the last packet was published
        self.pub = node.create_publisher(self.packet, TEAM_OUT, TEAM_QOS)
        node.create_subscription(self.packet, TEAM_ACK, self._on_ack, TEAM_QOS)
        node.create_subscription(self.packet, TEAM_DECISIONS, self._on_decisions, TEAM_QOS)
        node.create_timer(period, self.tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def tick(self) -> None:
        """The delta since the last one, queued, and what is due sent; a packet sent before
        again after HEARTBEAT_S of silence (a heartbeat)."""
        self.sender.update(self._som().state())
        self._send()
        now = time.monotonic()
        if self._heartbeat is not None and now - self._last_sent >= HEARTBEAT_S:
            self.counts['heartbeats'] += 1
            self._publish(self._heartbeat, now)

    def last_delta(self, wait_s: float = LAST_DELTA_WAIT_S) -> str:
        """On a clean stop: the map's delta since the last tick sent now (and what else is
        due), then up to `wait_s` for DDS to deliver it; what happened, in words."""
        self.sender.update(self._som().state())
        before = self.sender.counts['sent'] + self.sender.counts['resent']
        self._send()
        sent = self.sender.counts['sent'] + self.sender.counts['resent'] - before
        if not sent:
            return 'nothing new to send'
        self.counts['last_delta_packets'] += sent
        readers = self.pub.get_subscription_count()
        delivered = self.pub.wait_for_all_acked(Duration(nanoseconds=round(wait_s * 1e9)))
        return (f'{sent} packets to {readers} reader(s), '
                f'{"delivered" if delivered else f"not delivered within {wait_s:g} s"}')

    def _send(self) -> None:
        now = time.monotonic()
        for data in self.sender.due(now):
            self._publish(data, now)

    def _publish(self, data: bytes, now: float) -> None:
        self.pub.publish(packet_message(self.packet, data))
        self._last_sent = now
        if self._heartbeat is None or len(data) < len(self._heartbeat):
            self._heartbeat = data

    def _bytes(self, msg: Any) -> bytes | None:
        """The packet of a message for this robot (None: another robot's, or malformed)."""
        if msg.robot != self.robot:
            return None  # the base answers every robot on one topic
        try:
            return packet_bytes(msg)
        except LinkError:
            self.counts['malformed'] += 1
            return None

    def _on_ack(self, msg: Any) -> None:
        data = self._bytes(msg)
        if data is not None and self.sender.on_ack(data):
            self._send()  # a snapshot the ack asked for, or resends it made due

    def _on_decisions(self, msg: Any) -> None:
        data = self._bytes(msg)
        commands = None if data is None else self.inbox.take(data)
        som = self._som()
        log = self.node.get_logger()
        stamp = self.node.get_clock().now().nanoseconds * 1e-9
        for node_id, command in commands or ():
            try:
                changed = som.victim_command(node_id, command, stamp)
            except VictimError as exc:
                self.counts['decisions_refused'] += 1
                log.warning(f"the base's {command} of victim {node_id} refused: {exc}")
                continue
            if changed:
                self.counts['decisions_applied'] += 1
                log.info(f"victim {node_id} {command} (the base's operator): now "
                         f'{som.victim(node_id).state.value}')
                self._changed(node_id)

    def diagnostics(self) -> list[tuple[str, str]]:
        """(key, value) pairs for /diagnostics: the radio's counters."""
        out = [(f'team.{k}', str(v)) for k, v in sorted(self.sender.counts.items())]
        out += [(f'team.decisions.{k}', str(v)) for k, v in sorted(self.inbox.counts.items())]
        out += [(f'team.{k}', str(v)) for k, v in sorted(self.counts.items())]
        out += [('team.epoch', str(self.sender.epoch)),
                ('team.outbox_bytes', str(self.sender.outbox_bytes)),
                ('team.readers', str(self.pub.get_subscription_count()))]
        return out
