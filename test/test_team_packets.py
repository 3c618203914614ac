"""The team radio's packets as csom_msgs/TeamPacket messages: every kind to the bit and back,
a tag that still verifies, a forged or malformed message refused, and the decisions' packets
(msg_defs/team_packets.py, csom_mapper/core/team_link.py)."""

from __future__ import annotations

import pytest
from csom_msgs.msg import TeamPacket  # built by make from msg_defs/csom_msgs

from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.team_link import (
    MAX_DECISIONS,
    DecisionInbox,
    Decisions,
    DeltaReceiver,
    DeltaSender,
    LinkError,
    decisions_packet,
    read_decisions,
)
from msg_defs.team_packets import packet_bytes, packet_message

KEY = b'a team key of thirty-two bytes!!'


def _robot_map() -> ConstructiveSOM:
    som = ConstructiveSOM(CsomParams(), datum=(47.0, 8.0, 400.0))
    for k in range(60):
        som.observe(Observation(NodeClass.WAYPOINT, (0.05 * k, 0.0, 0.0), 0.9, stamp=0.1 * k))
    return som


def test_every_kind_goes_through_a_message_to_the_bit() -> None:
    som = _robot_map()
    robot = DeltaSender('robot_1', 7, key=KEY)
    base = DeltaReceiver(['robot_1'], key=KEY)
    robot.update(som.state())
    packets = robot.due(0.0)
    assert packets
    for data in packets:
        msg = packet_message(TeamPacket, data)
        assert (msg.kind, msg.robot, msg.epoch) == (TeamPacket.KIND_DELTA, 'robot_1', 7)
        assert len(msg.tag) == 32
        assert packet_bytes(msg) == data
        receipt = base.receive(packet_bytes(msg))
        assert receipt.outcome == 'applied' and receipt.ack is not None
        ack = packet_message(TeamPacket, receipt.ack)
        assert ack.kind == TeamPacket.KIND_ACK and packet_bytes(ack) == receipt.ack
        assert robot.on_ack(packet_bytes(ack))
    assert base.mirror('robot_1') == som.state()
    d = decisions_packet(Decisions('robot_1', 0, 1, ((4, 'discard'), (9, 'confirm'))), KEY)
    msg = packet_message(TeamPacket, d)
    assert msg.kind == TeamPacket.KIND_DECISIONS and packet_bytes(msg) == d
    assert read_decisions(packet_bytes(msg), KEY).commands == ((4, 'discard'), (9, 'confirm'))


def test_a_forged_message_is_refused_and_counted() -> None:
    robot = DeltaSender('robot_1', 1, key=KEY)
    base = DeltaReceiver(['robot_1'], key=KEY)
    robot.update(_robot_map().state())
    msg = packet_message(TeamPacket, robot.due(0.0)[0])
    msg.tag = bytes(32)  # wrong HMAC
    receipt = base.receive(packet_bytes(msg))
    assert (receipt.outcome, receipt.reason) == ('rejected', 'bad_tag')
    assert base.rejected['bad_tag'] == 1 and base.mirror('robot_1') is None


@pytest.mark.parametrize(('field', 'value'), [('robot', 'x' * 33), ('robot', ''),
                                               ('tag', bytes(5))])
def test_a_message_no_packet_has_is_malformed(field: str, value: object) -> None:
    msg = packet_message(TeamPacket, decisions_packet(Decisions('robot_1', 0, 1, ()), KEY))
    setattr(msg, field, value)
    with pytest.raises(LinkError, match='malformed'):
        packet_bytes(msg)


def test_decisions_are_taken_newest_first_and_checked() -> None:
    inbox = DecisionInbox('robot_2', KEY)
    first = decisions_packet(Decisions('robot_2', 0, 1, ((3, 'discard'),)), KEY)
    second = decisions_packet(Decisions('robot_2', 0, 2, ((3, 'reset'),)), KEY)
    assert inbox.take(second) == ((3, 'reset'),)
    assert inbox.take(first) is None  # older, reordered on the radio
    assert inbox.take(decisions_packet(Decisions('robot_1', 0, 3, ()), KEY)) is None
    assert inbox.take(decisions_packet(Decisions('robot_2', 0, 4, ()), b'another key, wrong '
                                       b'one..')) is None
    assert inbox.counts == {'taken': 1, 'stale': 1, 'rejected_other_robot': 1,
                            'rejected_bad_tag': 1}
    with pytest.raises(ValueError, match='at most'):
        decisions_packet(Decisions('robot_2', 0, 5, ((1, 'confirm'),) * (MAX_DECISIONS + 1)),
                         KEY)
    big = decisions_packet(Decisions('r' * 32, 0, 5, ((1, 'confirm'),) * MAX_DECISIONS), KEY)
    assert len(big) <= 1500
