"""The team radio's packets as csom_msgs/TeamPacket messages, and back, to the bit.

A packet's bytes (csom_mapper/core/team_link.py) are a header, a robot, two numbers and a
body, whatever its kind (a delta, an ack, decisions); `packet_message` fills a TeamPacket
with those parts (`split_packet`) and `packet_bytes` joins them again (`join_packet`), so
the HMAC tag, computed over the bytes, verifies after the trip and a forged message is
refused by the base as a forged packet would be. A message whose parts no packet has (a
robot name of 40 bytes, a tag of 5) is a LinkError 'malformed', which the nodes count.
"""

from __future__ import annotations

from typing import Any

from csom_mapper.core.team_link import Frame, join_packet, split_packet

__all__ = ['packet_bytes', 'packet_message']


def packet_message(msg_type: Any, data: bytes) -> Any:
    """A `msg_type` (csom_msgs/TeamPacket) holding the packet `data`; LinkError for bytes that
    are no packet."""
    frame = split_packet(data)
    msg = msg_type()
    msg.version, msg.kind, msg.robot = frame.version, frame.kind, frame.robot
    msg.epoch, msg.sequence = frame.epoch, frame.sequence
    msg.payload = frame.payload  # uint8[]: bytes go in as they are
    msg.tag = frame.tag
    return msg


def packet_bytes(msg: Any) -> bytes:
    """The packet a TeamPacket message holds; LinkError 'malformed' for parts no packet has."""
    return join_packet(Frame(int(msg.version), int(msg.kind), str(msg.robot), int(msg.epoch),
                             int(msg.sequence), bytes(msg.payload), bytes(msg.tag)))
