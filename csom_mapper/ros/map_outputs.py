"""What a node holding a map shows and answers (`MapOutputs`): the RViz markers, the typed
graph, the csom/* services, the victim menu, the map file with its route graph and autosave.

mapper_node (a robot's map) and team_node (the base's team map) are both such nodes: the
map comes from a callable, so each serves the map it has now, and an operator's command on
a victim (the csom/victims menu, `csom victim`, csom/map/set_victim_state) goes to the
node's own `command(node_id, command, stamp) -> changed`: the mapper applies it to its map,
the base keeps it as a team decision (csom_mapper/core/team_decisions.py). A command that
changed anything is shown at once and saved to map_file at once (an operator's word must
survive a crash before the next autosave); a bad one (no such victim, a waypoint, a merged
node) is logged as a warning and changes nothing.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from csom_mapper.core.errors import CsomError, VictimError
from csom_mapper.core.planning import plan_to_victim
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.mapfile import save_som, som_to_dict
from csom_mapper.formats.report import victim_report
from csom_mapper.formats.route_graph import export_route_graph
from csom_mapper.ros.qos import to_rclpy_qos
from csom_mapper.ros.typed_services import TypedMapServices
from csom_mapper.ros.victim_server import VictimMarkerServer
from msg_defs import contract
from msg_defs.markers import build_map_markers
from msg_defs.types import RclpyTypes
from msg_defs.victim_markers import VictimCommand

__all__ = ['MapOutputs', 'VictimCommandFn']

_MESSAGE_TYPES = RclpyTypes()
#: An operator's command on a victim: (node id, command, stamp s) -> whether it changed the
#: map; VictimError for one refused.
VictimCommandFn = Callable[[int, str, float], bool]


class MapOutputs:
    """The markers, services, victim menu and map file of the map `som()` on `node`."""

    def __init__(self, node: Node, som: Callable[[], ConstructiveSOM], *,
                 command: VictimCommandFn | None = None, marker_rate: float, graph_rate: float,
                 map_file: str, autosave_period: float,
                 missed_note: Callable[[], str] = lambda: '') -> None:
        self.node, self._som = node, som
        self._command: VictimCommandFn = command or (
            lambda i, c, stamp: self._som().victim_command(i, c, stamp))
        self.map_file, self.autosave_period = map_file, autosave_period
        self._missed_note = missed_note
        self._autosave_failures = 0  # in a row: the current episode of a failing disk
        latched = to_rclpy_qos(contract.LATCHED_QOS)
        self.markers_pub = node.create_publisher(MarkerArray, contract.MARKERS.name, latched)
        node.create_service(Trigger, contract.GET_GRAPH.name, self._on_get_graph)
        node.create_service(GetPlan, contract.PLAN_TO_VICTIM.name, self._on_plan)
        node.create_service(Trigger, contract.SAVE_MAP.name, self._on_save_map)
        node.create_service(Trigger, contract.GET_REPORT.name, self._on_get_report)
        self.victim_markers = VictimMarkerServer(node, self._on_victim_command)
        self.typed = TypedMapServices.create(node, som, self.after_victim_change,
                                             command=self._command)
        self.graph_pub = (node.create_publisher(self.typed.types.Graph,
                                                contract.GRAPH_TOPIC.name, latched)
                          if self.typed is not None and graph_rate > 0.0 else None)
        self._graph_due = True
        self._published_version: tuple[int, ...] | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.graph_pub is not None:
            node.create_timer(1.0 / graph_rate, self._publish_graph, clock=steady)
        node.create_timer(1.0 / marker_rate, self.publish_markers, clock=steady)
        if map_file:
            node.create_timer(autosave_period, self.autosave, clock=steady)

    # ------------------------------------------------------------ markers

    def _version(self) -> tuple[int, ...]:
        s = self._som().stats
        return (s['inserted'], s['updated'], s['nodes'], s['edges'], s['trusted_edges'],
                s['shown_victims'])

    def publish_markers(self, *, force: bool = False) -> None:
        """The map's markers when it changed (`force`: now); the victim menu every time: a
        victim's state and support change without the map's sizes changing."""
        som = self._som()
        self.victim_markers.sync(som)
        version = self._version()
        if version == self._published_version and not force:
            return
        stamp = self.node.get_clock().now().nanoseconds
        # a victim not reported (candidate, inactive, discarded, merged) is no marker
        nodes = [n for n in som.nodes if som.is_shown(n.id)]
        shown = {n.id for n in nodes}
        edges = [e for e in som.edges if e.a in shown and e.b in shown]
        self.markers_pub.publish(build_map_markers(_MESSAGE_TYPES, stamp, nodes, edges,
                                                   frame_id=som.frame))
        self._published_version = version
        self._graph_due = True

    def _publish_graph(self) -> None:
        """The typed graph on csom/map/graph once the map changed, at most graph_rate."""
        if self.typed is None or self.graph_pub is None or not self._graph_due:
            return
        self._graph_due = False
        self.graph_pub.publish(self.typed.graph(self.node.get_clock().now().nanoseconds))

    # ------------------------------------------------------------ map file

    def save_map(self) -> str:
        """Write the map file and its Nav2 route graph next to it, atomically; the paths."""
        path = Path(self.map_file)
        path.parent.mkdir(parents=True, exist_ok=True)
        som = self._som()
        save_som(som, path)
        geojson = export_route_graph(som, path.with_suffix('.geojson'))
        return f'{path} {geojson}'

    def autosave(self) -> None:
        """Save every autosave_period; a failing disk (full, read-only, gone) is one error
        per episode, the node goes on in memory and retries, and says when it saves again
        (write_atomic leaves the last good file as it was)."""
        try:
            self.save_map()
        except (OSError, CsomError) as exc:
            if not self._autosave_failures:
                self.node.get_logger().error(
                    f'autosave failed: {exc}; mapping on in memory, retrying every '
                    f'{self.autosave_period:g} s (the last saved map file is intact)')
            self._autosave_failures += 1
            return
        if self._autosave_failures:
            self.node.get_logger().info(f'autosave works again after {self._autosave_failures} '
                                        f'failed attempt(s): {self.map_file}')
            self._autosave_failures = 0

    # ------------------------------------------------------------ services

    def _on_get_graph(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success = True
        res.message = json.dumps(som_to_dict(self._som()), allow_nan=False)
        return res

    def _on_plan(self, req: GetPlan.Request, res: GetPlan.Response) -> GetPlan.Response:
        som = self._som()
        log = self.node.get_logger()
        res.plan.header.frame_id = som.frame
        res.plan.header.stamp = self.node.get_clock().now().to_msg()
        start = self._request_point(req.start, 'start', som.frame)
        goal = self._request_point(req.goal, 'goal', som.frame)
        if isinstance(start, str) or isinstance(goal, str):
            refused = start if isinstance(start, str) else goal
            log.warning(f'plan_to_victim refused: {refused}')
            return res
        plan = plan_to_victim(som, start=start, goal=goal, tolerance=float(req.tolerance))
        if not plan.node_ids:
            log.warning(f'plan_to_victim: empty plan: {plan.reason}')
            return res
        for node_id in plan.node_ids:
            pose = PoseStamped()
            pose.header = res.plan.header
            x, y, z = som.node(node_id).position
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
            pose.pose.orientation.w = 1.0
            res.plan.poses.append(pose)
        log.info(f'plan_to_victim: {plan.reason}')
        return res

    @staticmethod
    def _request_point(pose: PoseStamped, what: str,
                       map_frame: str) -> tuple[float, float, float] | str | None:
        """None for an empty pose (no frame, all zeros), the point, or why it is refused."""
        p = pose.pose.position
        xyz = (float(p.x), float(p.y), float(p.z))
        frame = pose.header.frame_id
        if not frame and xyz == (0.0, 0.0, 0.0):
            return None
        if frame and frame.lstrip('/') != map_frame:
            return f'{what} is in frame {frame!r}, the map is in {map_frame!r}'
        if not all(math.isfinite(v) for v in xyz):
            return f'{what} position is not finite: {xyz}'
        return xyz

    def _on_get_report(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success = True
        res.message = json.dumps(victim_report(self._som()), allow_nan=False)
        return res

    def _on_save_map(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self.map_file:
            res.success, res.message = False, "no map_file parameter set ('' = none)"
            return res
        try:
            res.message = self.save_map() + self._missed_note()
            res.success = True
        except (OSError, CsomError) as exc:
            res.success, res.message = False, f'save failed: {exc}'
        return res

    # ------------------------------------------------------------ victims

    def _on_victim_command(self, cmd: VictimCommand, client_id: str) -> None:
        """An operator's command from the csom/victims menu (module docstring)."""
        log = self.node.get_logger()
        who = f' from {client_id}' if client_id else ''
        stamp = self.node.get_clock().now().nanoseconds * 1e-9
        try:
            changed = self._command(cmd.node_id, cmd.command, stamp)
        except VictimError as exc:
            log.warning(f'victim {cmd.command}{who} refused: {exc}')
            return
        state = self._som().victim(cmd.node_id).state.value
        if not changed:
            log.info(f'victim {cmd.node_id} {cmd.command}{who}: {state} already, nothing '
                     'changed')
            return
        log.info(f'victim {cmd.node_id} {cmd.command}{who}: now {state}')
        self.after_victim_change(cmd.node_id)

    def after_victim_change(self, _node_id: int) -> None:
        """An operator's command changed a victim: the markers now, and the map file."""
        self.publish_markers(force=True)
        if self.map_file:
            self.autosave()
