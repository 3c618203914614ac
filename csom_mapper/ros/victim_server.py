"""The interactive marker server of the operator's victim controls, on a node of ours.

The protocol's messages and conventions are msg_defs.victim_markers'; this class holds the
server's state (the markers clients have, the sequence number) and its three endpoints in
namespace `csom/victims`. `sync(som)` makes the markers those of the map's reported victims,
sending one UPDATE with what changed (nothing changed, nothing sent); each MENU_SELECT
feedback that names a victim and a menu entry goes to `on_command`, which applies it (the
node: ConstructiveSOM.victim_command) and syncs. Feedback that carries no command (RViz also
sends pose updates and mouse events) is ignored, as the interactive_markers server does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from visualization_msgs.msg import InteractiveMarkerFeedback, InteractiveMarkerUpdate
from visualization_msgs.srv import GetInteractiveMarkers

from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.ros.qos import to_rclpy_qos
from msg_defs import contract
from msg_defs.types import RclpyTypes
from msg_defs.victim_markers import (
    VictimCommand,
    build_marker_update,
    build_victim_marker,
    marker_name,
    parse_feedback,
)

__all__ = ['VictimMarkerServer']

_MESSAGE_TYPES = RclpyTypes()
# What a marker shows, at the precision it shows it: a change below it sends no update.
_Shown = tuple[tuple[float, float, float], str, float, float]


class VictimMarkerServer:
    """One interactive marker per reported victim; feedback to `on_command(cmd, client_id)`."""

    def __init__(self, node: Node, on_command: Callable[[VictimCommand, str], None]) -> None:
        self.node = node
        self.on_command = on_command
        self.server_id = node.get_fully_qualified_name()
        self.seq_num = 0
        self._markers: dict[str, Any] = {}  # name -> the InteractiveMarker clients have
        self._shown: dict[str, _Shown] = {}
        self.update_pub = node.create_publisher(
            InteractiveMarkerUpdate, contract.VICTIMS_UPDATE.name,
            to_rclpy_qos(contract.VICTIMS_UPDATE.pub_qos))
        node.create_subscription(
            InteractiveMarkerFeedback, contract.VICTIMS_FEEDBACK.name, self._on_feedback,
            to_rclpy_qos(contract.VICTIMS_FEEDBACK.sub_qos))
        node.create_service(GetInteractiveMarkers, contract.GET_INTERACTIVE_MARKERS.name,
                            self._on_get)

    def sync(self, som: ConstructiveSOM) -> bool:
        """Markers for the reported victims of `som`; True when an UPDATE went out. Their
        headers have stamp 0, 'the latest transform' to RViz: a victim does not move with
        time, and a stamped marker outside another fixed frame's TF buffer stops drawing."""
        wanted: dict[str, tuple[int, _Shown]] = {}
        for i in som.shown_victims():
            node, record = som.node(i), som.victim(i)
            x, y, z = (round(v, 3) for v in node.position)
            wanted[marker_name(i)] = (i, ((x, y, z), record.state.value,
                                          round(node.confidence, 2), round(record.support, 1)))
        changed = [(name, i, shown) for name, (i, shown) in wanted.items()
                   if self._shown.get(name) != shown]
        erases = sorted(set(self._markers) - set(wanted))
        if not changed and not erases:
            return False
        markers = []
        for name, i, (position, state, confidence, support) in changed:
            marker = build_victim_marker(_MESSAGE_TYPES, 0, som.frame, node_id=i,
                                         position=position, state=state,
                                         confidence=confidence, support=support)
            self._markers[name], self._shown[name] = marker, (position, state, confidence,
                                                              support)
            markers.append(marker)
        for name in erases:
            del self._markers[name], self._shown[name]
        self.seq_num += 1
        self.update_pub.publish(build_marker_update(_MESSAGE_TYPES, self.server_id, self.seq_num,
                                                    markers, erases))
        return True

    def _on_feedback(self, msg: InteractiveMarkerFeedback) -> None:
        command = parse_feedback(msg)
        if isinstance(command, str):
            return  # a pose update, a mouse event: nothing for the map
        self.on_command(command, str(msg.client_id))

    def _on_get(self, _req: GetInteractiveMarkers.Request,
                res: GetInteractiveMarkers.Response) -> GetInteractiveMarkers.Response:
        res.sequence_number = self.seq_num
        res.markers = list(self._markers.values())
        return res
