"""mapper_node's raw inputs decode to what `csom replay` decodes, and a bad buffer is counted."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message

from csom_mapper.bags.reader import typestore_for_distro
from csom_mapper.pipeline.channels import CHANNEL_TYPES
from csom_mapper.ros.raw_inputs import channel_decoder
from msg_defs.parsers import Rejection, parse_pose_stamped
from msg_defs.types import RclpyTypes

T = RclpyTypes()


def test_a_pose_decodes_as_the_replay_store_decodes_it() -> None:
    """The decoder is the Jazzy store's deserialize_cdr: the same object, field for field,
    and the same parsed reading as from the rclpy message."""
    msg = T.PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.header.frame_id = 'map'
    msg.pose.position.x, msg.pose.position.y = 1.5, -2.25
    msg.pose.orientation.z, msg.pose.orientation.w = 0.6, 0.8
    raw = serialize_message(msg)
    decoded = channel_decoder('pose')(raw)
    _, store = typestore_for_distro('jazzy', shared=True)
    assert decoded == store.deserialize_cdr(raw, CHANNEL_TYPES['pose'])
    assert parse_pose_stamped(decoded) == parse_pose_stamped(msg)


@pytest.mark.parametrize('raw', [b'', b'\x00\x01\x00\x00', b'\x07\x07\x00\x00' + bytes(80)])
def test_a_buffer_that_does_not_decode_is_a_rejection(raw: bytes) -> None:
    """Never raises: a malformed_message rejection naming the type."""
    result = channel_decoder('pose')(raw)
    assert isinstance(result, Rejection)
    assert result.reason == 'malformed_message'
    assert 'geometry_msgs/msg/PoseStamped' in result.detail


def test_every_channel_has_a_decoder() -> None:
    """One per session channel; an unknown channel is a KeyError."""
    for channel in CHANNEL_TYPES:
        assert callable(channel_decoder(channel))
    with pytest.raises(KeyError):
        channel_decoder('sonar')
