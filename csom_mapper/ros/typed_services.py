"""The map's typed services (csom_msgs): the graph, the whole map, the victims, a route, a
victim's state.

They are the contract a C++ planner or `ros2 service call` uses (docs/interfaces.md); the
JSON `std_srvs/Trigger` services stay beside them as a convenience. Each answer is built by
msg_defs.typed_map from the map as it is when the request is served. Where csom_msgs is not
built, `TypedMapServices.create` says so once and the node runs on without them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from csom_mapper.core.errors import VictimError
from csom_mapper.core.som import ConstructiveSOM
from msg_defs import contract
from msg_defs.typed_map import (
    VICTIM_COMMANDS,
    CsomTypes,
    graph_message,
    map_message,
    victim_message,
    victims_message,
)

__all__ = ['TypedMapServices']


class TypedMapServices:
    """The typed services on `node`, answering from `som()`; `changed(node_id)` runs
    after a victim command changed the map (markers, autosave). A victim command goes to
    `command(node_id, command, stamp) -> changed` (default: the map's own victim_command; a
    team base keeps it as a team decision)."""

    def __init__(self, node: Node, types: CsomTypes, som: Callable[[], ConstructiveSOM],
                 changed: Callable[[int], None],
                 command: Callable[[int, str, float], bool] | None = None) -> None:
        self._node, self._types, self._som, self._changed = node, types, som, changed
        self._command = command or (lambda i, c, stamp: self._som().victim_command(i, c, stamp))
        node.create_service(types.GetGraph, contract.GRAPH.name, self._on_graph)
        node.create_service(types.GetVictims, contract.VICTIMS.name, self._on_victims)
        node.create_service(types.PlanVictimRoute, contract.PLAN_VICTIM_ROUTE.name,
                            self._on_route)
        node.create_service(types.SetVictimState, contract.SET_VICTIM_STATE.name,
                            self._on_set_state)
        if types.GetMap is not None:  # a csom_msgs built before GetMap has none
            node.create_service(types.GetMap, contract.MAP.name, self._on_map)

    @classmethod
    def create(cls, node: Node, som: Callable[[], ConstructiveSOM],
               changed: Callable[[int], None],
               command: Callable[[int, str, float], bool] | None = None,
               ) -> TypedMapServices | None:
        """The services, or None (said once in the log) when csom_msgs is not built."""
        try:
            types = CsomTypes()
        except ImportError as exc:
            node.get_logger().warning(
                f'typed services off: csom_msgs is not built ({exc}); `make` builds it into '
                'the venv, colcon into a workspace (docs/interfaces.md)')
            return None
        return cls(node, types, som, changed, command)

    @property
    def types(self) -> CsomTypes:
        """The generated classes the services use."""
        return self._types

    def graph(self, stamp_ns: int) -> Any:
        """The typed graph of the map now (csom/map/graph, csom/map/get_graph)."""
        return graph_message(self._som(), self._types, stamp_ns)

    def _now_ns(self) -> int:
        return int(self._node.get_clock().now().nanoseconds)

    def _on_graph(self, _req: Any, res: Any) -> Any:
        res.graph = graph_message(self._som(), self._types, self._now_ns())
        res.success = True
        res.message = f'{len(res.graph.nodes)} nodes, {len(res.graph.edges)} edges'
        return res

    def _on_map(self, _req: Any, res: Any) -> Any:
        res.map = map_message(self._som(), self._types, self._now_ns())
        res.success = True
        res.message = (f'{len(res.map.graph.nodes)} nodes, {len(res.map.graph.edges)} edges, '
                       f'{len(res.map.obstacle_i)} obstacle cells')
        return res

    def _on_victims(self, _req: Any, res: Any) -> Any:
        res.victims = victims_message(self._som(), self._types, self._now_ns())
        res.success, res.message = True, f'{len(res.victims.victims)} victims'
        return res

    def _on_route(self, req: Any, res: Any) -> Any:
        som = self._som()
        victim = int(req.victim_id)
        try:
            som.victim(victim)
        except VictimError as exc:
            res.success, res.message = False, str(exc)
            return res
        if not som.is_shown(victim):
            res.success = False
            res.message = f'victim {victim} is {som.victim(victim).state.value}: not reported'
            return res
        path = som.route_to_victim(victim)
        res.path.header.frame_id = som.frame
        res.path.header.stamp = self._node.get_clock().now().to_msg()
        if path is None:
            res.success, res.message = False, f'no trusted route to victim {victim}'
            return res
        poses = []
        for node_id in path:
            pose = PoseStamped()
            pose.header = res.path.header
            x, y, z = som.node(node_id).position
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
            pose.pose.orientation.w = 1.0
            poses.append(pose)
        res.path.poses = poses
        res.node_ids = [int(i) for i in path]
        res.length = float(som.route_length(path))
        res.success = True
        res.message = f'{len(path)} nodes, {res.length:.2f} m'
        return res

    def _on_set_state(self, req: Any, res: Any) -> Any:
        victim, code = int(req.victim_id), int(req.command)
        command = VICTIM_COMMANDS.get(code)
        if command is None:
            res.success = False
            res.reason = f'unknown command {code}: CONFIRM=1, DISCARD=2, RESET=3'
            return res
        stamp = self._now_ns() * 1e-9
        try:
            changed = self._command(victim, command, stamp)
        except VictimError as exc:
            res.success, res.reason = False, str(exc)
            self._node.get_logger().warning(f'set_victim_state {command} refused: {exc}')
            return res
        som = self._som()
        state = som.victim(victim).state.value
        res.success = True
        res.reason = (f'victim {victim} now {state}' if changed
                      else f'victim {victim} {state} already, nothing changed')
        res.victim = victim_message(som, self._types, victim)
        self._node.get_logger().info(f'set_victim_state {command}: {res.reason}')
        if changed:
            self._changed(victim)
        return res
