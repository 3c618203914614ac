"""The ROS side of `csom view`: a node that listens to the mapper and fills the view's store.

Thin, as every node here: it subscribes to the mapper's `csom/pose`, `/diagnostics`,
`csom/markers` and `csom/victims/update` and to the sim's `sim/ground_truth` (when a sim
publishes one), and hands what it hears to csom_mapper.view.model.ViewStore. Every name is
the mapper's, in its namespace (`service_name`). Pointed at a team's base (`-n /base`), the
map is the team map, served as a mapper's is; the base's /diagnostics (team_node's status)
name its robots and their links, and for each robot the view follows the base's
`team/robots/<name>/position`, which gives its trail.

The map: where csom_msgs is built here, the view follows `csom/map/graph` (transient local,
so a view started late hears the latest map at once; the mapper publishes it when the map
changed, at most `graph_rate`, 1 Hz). Each graph message is drawn as it is
(csom_mapper.view.model.graph_view), with the reported victims' support and routes from one
`csom/map/get_victims` call; while the map stands still nothing is asked or sent. Where
csom_msgs is not built here, or no mapper publishes the topic within FOLLOW_WAIT_S, it says
so once and reads the whole map every `period` seconds and at once when the markers say the
map changed: the typed `csom/map/get_map` where served, else the JSON `csom/get_graph`.
Following, a command from the page is checked on the drawn graph (ViewStore.try_command)
and seen applied in the next graph message, which the mapper sends after every command.
Downloads read the whole map when asked, over csom/map/get_map where served. A service
call unanswered is made again after RESEND_S, then after twice as long each time, the first
answer to any of its requests taken (`Resender`, csom_mapper/ros/service_client.py).

An operator's command from the page takes the road `csom victim` takes (its checks are the
web server's): `csom/map/set_victim_state` where the mapper serves it, whose answer is the
command's (a refusal: RefusedError with the mapper's reason); else the
InteractiveMarkerFeedback MENU_SELECT that RViz's menu sends
(msg_defs.victim_markers.build_menu_feedback) on `csom/victims/feedback`, published again
every RESEND_S until the map shows the command applied
(csom_mapper.core.victims.command_applied), or the command's deadline passes.

`ViewRos` runs the node in a thread of its own, in a private Context initialised without
rclpy's signal handlers (csom_mapper.ros.shutdown says why): the web server owns the main
thread and its signals, and `close()` stops the spin, fails what is still pending and shuts
the context down from the thread that made it.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from rclpy.context import Context
from rclpy.exceptions import NameValidationException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger
from visualization_msgs.msg import InteractiveMarkerFeedback, InteractiveMarkerUpdate, MarkerArray

from csom_mapper.core.errors import VictimError
from csom_mapper.core.victims import VictimState, command_applied
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.mapfile import map_to_dict
from csom_mapper.ros.mapper_client import LEVELS, service_name
from csom_mapper.ros.qos import to_rclpy_qos
from csom_mapper.ros.service_client import Resender
from csom_mapper.ros.team_topics import POSITION_QOS, robot_position_topic
from csom_mapper.view.model import BackendError, RefusedError, ViewStore, graph_view, team_links
from msg_defs import contract
from msg_defs.parsers import Rejection, parse_ground_truth_markers, quaternion_to_yaw
from msg_defs.typed_map import (
    VICTIM_COMMANDS,
    CsomTypes,
    graph_data,
    map_state,
    state_of,
    victim_extras,
)
from msg_defs.types import RclpyTypes
from msg_defs.victim_markers import build_menu_feedback

__all__ = ['COMMAND_TIMEOUT_S', 'RESEND_S', 'ViewNode', 'ViewRos', 'ViewStartError']

RESEND_S: Final = 1.0  # as csom victim (csom_mapper.ros.mapper_client.RESEND_S)
POLL_S: Final = 0.2  # how often a pending command asks for a fresh map
COMMAND_TIMEOUT_S: Final = 20.0  # a command not applied by then is answered as failed
FOLLOW_WAIT_S: Final = 3.0  # no csom/map/graph publisher by then: poll csom/get_graph
CALL_TIMEOUT_S: Final = 10.0  # a download the mapper does not answer by then fails
_MESSAGE_TYPES = RclpyTypes()


@dataclass
class _Pending:
    """A command on its way: resent until the map shows it, or its deadline."""

    node_id: int
    command: str
    future: concurrent.futures.Future[str]
    deadline: float
    next_send: float = 0.0
    sent: int = 0
    call: Any = None  # the csom/map/set_victim_state call, where the mapper serves it


@dataclass
class _Call:
    """A download in flight: the web side's future and the mapper's requests."""

    future: concurrent.futures.Future[dict[str, Any]]
    deadline: float
    asking: Resender
    decode: Callable[[Any], dict[str, Any] | None]  # the answer's dict, or None


class ViewNode(Node):
    """Subscriptions and calls to one mapper; the store gets what they bring."""

    def __init__(self, store: ViewStore, *, namespace: str = '/', period: float = 1.0,
                 context: Context | None = None) -> None:
        super().__init__('csom_view', context=context, start_parameter_services=False)
        self.store = store
        self.namespace = namespace
        ns = namespace.strip('/')
        here = f'/{ns}' if ns else ''
        # a robot's mapper, or a team's base (team_node: its robots' links beside the map)
        self._status_names = {f'csom_mapper: {here}/mapper_node': False,
                              f'csom_mapper: {here}/team_node': True}
        self._robot_subs: dict[str, Any] = {}  # a team robot's position at the base
        self._lock = threading.Lock()
        self._commands: list[_Pending] = []  # added by the web thread, served here
        self._calls: dict[str, list[_Call]] = {'graph': [], 'report': []}
        # the store's refresh in flight, and when it was first asked
        self._graph_asking: Resender | None = None
        self._graph_since = 0.0
        self._want_graph = True
        self._graph_decode: Callable[[Any], None] = lambda _future: None

        def name(spec: Any) -> str:
            return service_name(namespace, spec)

        self.graph_client = self.create_client(Trigger, name(contract.GET_GRAPH))
        self._topic = name(contract.GRAPH_TOPIC)
        self.map_client: Any = None  # csom/map/get_map, where csom_msgs here has GetMap
        self.victims_client: Any = None  # csom/map/get_victims
        self.state_client: Any = None  # csom/map/set_victim_state
        self.following: bool | None = None  # following csom/map/graph (None: not decided)
        self.graph_messages = 0  # csom/map/graph messages heard
        self._graph_msg: Any = None  # the latest of them
        try:
            types: CsomTypes | None = CsomTypes()
        except ImportError as exc:
            types = None
            self.get_logger().info(f'csom_msgs is not built here ({exc}): asking '
                                   f'{name(contract.GET_GRAPH)} every {period:g} s')
            self.following = False
        if types is not None:
            self.create_subscription(types.Graph, self._topic, self._on_graph,
                                     to_rclpy_qos(contract.GRAPH_TOPIC.sub_qos))
            self.victims_client = self.create_client(types.GetVictims, name(contract.VICTIMS))
            self.state_client = self.create_client(types.SetVictimState,
                                                   name(contract.SET_VICTIM_STATE))
            if types.GetMap is not None:
                self.map_client = self.create_client(types.GetMap, name(contract.MAP))
        self._types = types
        self._started = time.monotonic()
        self._topic_checked = 0.0
        self.report_client = self.create_client(Trigger, name(contract.GET_REPORT))
        self.feedback_pub = self.create_publisher(
            InteractiveMarkerFeedback, name(contract.VICTIMS_FEEDBACK),
            to_rclpy_qos(contract.VICTIMS_FEEDBACK.pub_qos))
        self.create_subscription(PoseWithCovarianceStamped, name(contract.POSE_ESTIMATE),
                                 self._on_pose, to_rclpy_qos(contract.POSE_ESTIMATE.sub_qos))
        self.create_subscription(MarkerArray, name(contract.GROUND_TRUTH), self._on_truth,
                                 to_rclpy_qos(contract.GROUND_TRUTH.sub_qos))
        self.create_subscription(MarkerArray, name(contract.MARKERS), self._on_change,
                                 to_rclpy_qos(contract.MARKERS.sub_qos))
        self.create_subscription(InteractiveMarkerUpdate, name(contract.VICTIMS_UPDATE),
                                 self._on_change, to_rclpy_qos(contract.VICTIMS_UPDATE.sub_qos))
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.create_timer(period, self._refresh)
        self.create_timer(0.05, self._serve)

    # ------------------------------------------------------------ what it hears

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = quaternion_to_yaw(float(q.x), float(q.y), float(q.z), float(q.w))
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if all(math.isfinite(v) for v in (p.x, p.y, yaw)):
            self.store.set_pose(float(p.x), float(p.y), yaw, stamp)

    def _on_truth(self, msg: MarkerArray) -> None:
        truth = parse_ground_truth_markers(msg)
        if isinstance(truth, Rejection):
            self.get_logger().warning(f'sim/ground_truth not drawn: {truth.detail}')
            return
        self.store.set_ground_truth(truth)

    def _on_change(self, _msg: Any) -> None:
        if not self.following:  # following, csom/map/graph says when the map changed
            self._want_graph = True  # markers or victim markers moved: ask for the map now

    def _on_graph(self, msg: Any) -> None:
        self.graph_messages += 1
        self._graph_msg = msg
        self._want_graph = True  # the map changed: draw it, with the victims' routes
        self._follow(True)

    def _follow(self, following: bool) -> None:
        """Follow csom/map/graph or poll csom/get_graph; say it when that changes."""
        if following == self.following:
            return
        self.following = following
        if following:
            self.get_logger().info(f'following {self._topic}: the map is drawn when it changed')
        else:
            self.get_logger().info(
                f'no mapper publishes {self._topic}: asking '
                f'{service_name(self.namespace, contract.GET_GRAPH)} every second')

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            base = self._status_names.get(status.name)
            if base is None:
                continue
            if self.following:
                self.store.mapper_heard()
            level = int.from_bytes(status.level, 'little') if isinstance(status.level, bytes) \
                else int(status.level)
            values = {kv.key: kv.value for kv in status.values}
            self.store.set_diagnostics(LEVELS.get(level, str(level)), status.message, values,
                                       time.monotonic())
            if base:
                links = team_links(values)
                for robot in links:
                    self._follow_robot(robot)
                self.store.set_team(links)

    def _follow_robot(self, robot: str) -> None:
        """Subscribe to a team robot's position at the base (once; none for a name that is
        no ROS name: the base publishes none either)."""
        if robot in self._robot_subs:
            return
        topic = robot_position_topic(robot)
        if topic is None:
            self._robot_subs[robot] = None
            return
        ns = self.namespace.strip('/')

        def heard(msg: PointStamped) -> None:
            self._on_robot_position(robot, msg)

        self._robot_subs[robot] = self.create_subscription(
            PointStamped, f'/{ns}/{topic}' if ns else f'/{topic}', heard, POSITION_QOS)

    def _on_robot_position(self, robot: str, msg: PointStamped) -> None:
        p = msg.point
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if math.isfinite(p.x) and math.isfinite(p.y):
            self.store.set_robot_position(robot, float(p.x), float(p.y), stamp)

    # ------------------------------------------------------------ the map

    def _refresh(self) -> None:
        if self.following is False:
            self._want_graph = True

    def _check_topic(self, now: float) -> None:
        """Follow csom/map/graph while a mapper publishes it (checked every half second)."""
        if self._types is None or now < self._topic_checked + 0.5:
            return
        self._topic_checked = now
        if self.count_publishers(self._topic):
            self._follow(True)
        elif now - self._started >= FOLLOW_WAIT_S:
            self._follow(False)  # a mapper without the topic, or none yet

    def _serve_graph(self, now: float) -> None:
        """Ask for what the map needs when wanted (again while unanswered, `Resender`): the
        victims for the latest graph message when following, else the whole map; give the
        store the first answer."""
        asking = self._graph_asking
        if asking is None:
            if not self._want_graph:
                return
            road = self._graph_road()
            if road is None:
                return
            self._want_graph = False
            if road == 'graph':  # no csom/map/get_victims: the graph alone
                self._set_typed(self._graph_msg, None)
                return
            msg = self._graph_msg
            roads: dict[str, tuple[Any, Callable[[Any], None]]] = {
                'victims': (self.victims_client, lambda f: self._set_typed(msg, f)),
                'map': (self.map_client, lambda f: self._set_map(_map_dict(f))),
                'json': (self.graph_client, lambda f: self._set_map(_trigger_json(f))),
            }
            client, self._graph_decode = roads[road]
            asking = self._graph_asking = self._resender(client)
            self._graph_since = now
        answered = asking.poll(now)
        if answered is None:
            if now - self._graph_since >= CALL_TIMEOUT_S:
                # a mapper that died with our requests: forget them, so a new mapper is asked
                asking.drop()
                self._graph_asking = None
            return
        asking.drop()
        self._graph_asking = None
        self._graph_decode(answered)

    def _graph_road(self) -> str | None:
        """How the map is read now: 'victims' (with the latest graph message), 'graph' (the
        message alone), 'map' (csom/map/get_map), 'json' (csom/get_graph); None: not yet."""
        if self.following is None:  # wait for the latched graph, FOLLOW_WAIT_S at most
            return None
        if self.following:
            if self._graph_msg is None:
                return None
            ready = self.victims_client is not None and self.victims_client.service_is_ready()
            return 'victims' if ready else 'graph'
        if self.map_client is not None and self.map_client.service_is_ready():
            return 'map'
        return 'json' if self.graph_client.service_is_ready() else None

    def _set_typed(self, msg: Any, victims: Any) -> None:
        """The store's map from a graph message and csom/map/get_victims' answer (or None)."""
        try:
            res = None if victims is None else victims.result()
        except Exception:  # the call's own failure: the graph without routes
            res = None
        try:
            extras = victim_extras(res.victims) if res is not None and res.success else {}
            self.store.set_typed_graph(graph_view(graph_data(msg), extras))
        except ValueError as exc:
            self.get_logger().warning(f'{self._topic}: a graph not drawn: {exc}')

    def _set_map(self, graph: dict[str, Any] | None) -> None:
        if graph is None:
            return
        try:
            self.store.set_graph(graph)
        except MapFileError as exc:
            self.get_logger().warning(f'the mapper answered no map: {exc}')

    # ------------------------------------------------------------ commands, downloads

    def command(self, node_id: int, command: str) -> concurrent.futures.Future[str]:
        """Send an operator's command (any thread); the future is the state after it."""
        future: concurrent.futures.Future[str] = concurrent.futures.Future()
        with self._lock:
            self._commands.append(_Pending(node_id, command, future,
                                           time.monotonic() + COMMAND_TIMEOUT_S))
        return future

    def fetch(self, what: str) -> concurrent.futures.Future[dict[str, Any]]:
        """A fresh map ('graph') or report ('report') from the mapper (any thread)."""
        future: concurrent.futures.Future[dict[str, Any]] = concurrent.futures.Future()
        client, decode = self.report_client, _trigger_json
        if what == 'graph':  # the typed whole map where the mapper serves it
            typed = self.map_client is not None and self.map_client.service_is_ready()
            client, decode = ((self.map_client, _map_dict) if typed
                              else (self.graph_client, _trigger_json))
        now = time.monotonic()
        with self._lock:
            self._calls[what].append(_Call(future, now + CALL_TIMEOUT_S,
                                           self._resender(client), decode))
        return future

    def _serve(self) -> None:
        """Every 50 ms: the map when wanted, the commands' resends and checks, the calls."""
        now = time.monotonic()
        with self._lock:
            commands = list(self._commands)
        if commands and not self.following and now - (self.store.graph_at or 0.0) >= POLL_S:
            self._want_graph = True
        self._check_topic(now)
        self._serve_graph(now)
        for pending in commands:
            self._serve_command(pending, now)
        for what in ('graph', 'report'):
            with self._lock:
                calls = list(self._calls[what])
            for call in calls:
                self._serve_call(what, call, now)

    def _serve_command(self, pending: _Pending, now: float) -> None:
        state = self.store.victim_state(pending.node_id)
        done = ''
        if pending.call is not None and pending.call.done():
            done = self._typed_answer(pending)
        elif pending.call is None and not pending.sent and self.state_client is not None \
                and self.state_client.service_is_ready():
            codes = {word: code for code, word in VICTIM_COMMANDS.items()}
            pending.call = self.state_client.call_async(self.state_client.srv_type.Request(
                victim_id=pending.node_id, command=codes[pending.command]))
        elif pending.call is not None and now < pending.deadline:
            return  # waiting for the typed answer
        elif pending.sent and state is not None and command_applied(VictimState(state),
                                                                  pending.command):
            pending.future.set_result(state)
            done = 'applied'
        elif now >= pending.deadline:
            topic = service_name(self.namespace, contract.VICTIMS_FEEDBACK)
            why = (f'nobody subscribes to {topic}' if not pending.sent else
                   f'the mapper did not apply it (sent {pending.sent} times on {topic})')
            if pending.call is not None:  # the typed call unanswered: give it up
                self.state_client.remove_pending_request(pending.call)
                why = ('the mapper did not answer '
                       f'{service_name(self.namespace, contract.SET_VICTIM_STATE)}')
            pending.future.set_exception(BackendError(
                f'victim {pending.node_id}: {pending.command} not done within '
                f'{COMMAND_TIMEOUT_S:g} s: {why}'))
            done = 'failed'
        elif now >= pending.next_send and self.feedback_pub.get_subscription_count() > 0:
            try:
                self.feedback_pub.publish(build_menu_feedback(
                    _MESSAGE_TYPES, pending.node_id, pending.command, client_id='csom view'))
            except (ValueError, VictimError) as exc:  # checked before; kept as a last guard
                pending.future.set_exception(BackendError(str(exc)))
                done = 'refused'
            pending.sent += 1
            pending.next_send = now + RESEND_S
        if done:
            self.get_logger().info(f'victim {pending.node_id} {pending.command} from the '
                                   f'page: {done}')
            with self._lock:
                self._commands.remove(pending)

    @staticmethod
    def _typed_answer(pending: _Pending) -> str:
        """Finish a command with csom/map/set_victim_state's answer; what happened."""
        try:
            res = pending.call.result()
            after = state_of(res.victim.state).value if res.success else ''
        except Exception as exc:  # the call's own failure, a state code we do not know
            pending.future.set_exception(BackendError(f'victim {pending.node_id}: '
                                                      f'{pending.command} failed: {exc}'))
            return 'failed'
        if not res.success:
            pending.future.set_exception(RefusedError(
                f'victim {pending.node_id}: {pending.command} refused: {res.reason}'))
            return 'refused'
        pending.future.set_result(after)
        return 'applied'

    @staticmethod
    def _resender(client: Any) -> Resender:
        """A call to the mapper through `client` (Trigger, GetMap, GetVictims: an empty
        request), asked again while unanswered."""
        return Resender(lambda: client.call_async(client.srv_type.Request()),
                        forget=client.remove_pending_request, ready=client.service_is_ready)

    def _serve_call(self, what: str, call: _Call, now: float) -> None:
        answered = call.asking.poll(now)
        if answered is not None:
            answer = call.decode(answered)
            if answer is None:
                call.future.set_exception(BackendError(f'the mapper answered no {what}'))
            else:
                call.future.set_result(answer)
        elif now >= call.deadline:
            call.future.set_exception(BackendError(
                f'the mapper did not answer csom/get_{what} within {CALL_TIMEOUT_S:g} s'))
        else:
            return
        call.asking.drop()
        with self._lock:
            self._calls[what].remove(call)

    def fail_pending(self, why: str) -> None:
        """Answer everything still pending with `why` (the view is stopping)."""
        with self._lock:
            futures: list[concurrent.futures.Future[Any]] = [p.future for p in self._commands]
            futures += [c.future for calls in self._calls.values() for c in calls]
            self._commands.clear()
            for calls in self._calls.values():
                calls.clear()
        for future in futures:
            if not future.done():
                future.set_exception(BackendError(why))


def _map_dict(future: Any) -> dict[str, Any] | None:
    """The map-file dict a GetMap response carries, or None (failed, no map)."""
    try:
        res = future.result()
        return map_to_dict(map_state(res.map)) if res is not None and res.success else None
    except Exception:  # the call's own failure, or a bad map: set_graph's check says why
        return None


def _trigger_json(future: Any) -> dict[str, Any] | None:
    """The JSON object a Trigger response carries, or None (failed, no JSON)."""
    try:
        res = future.result()
        data = json.loads(res.message) if res is not None and res.success else None
    except Exception:  # the call's own failure, or no JSON: the caller says it failed
        return None
    return data if isinstance(data, dict) else None


class ViewStartError(RuntimeError):
    """The view could not join the ROS graph (a bad namespace or domain): one line."""


class ViewRos:
    """The view's node spinning in a thread of its own, in a private Context."""

    def __init__(self, store: ViewStore, *, namespace: str = '/', period: float = 1.0) -> None:
        self.context = Context()
        try:
            rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
            self.node = ViewNode(store, namespace=namespace, period=period,
                                 context=self.context)
        except (RuntimeError, NameValidationException) as exc:  # RuntimeError: rclpy's RCLError
            rclpy.try_shutdown(context=self.context)
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ViewStartError(f'cannot join ROS with namespace {namespace!r}: '
                                 f'{first}') from None
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='csom_view_ros', daemon=True)
        self.error: BaseException | None = None

    def start(self) -> None:
        """Spin in the background until close()."""
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except Exception as exc:  # reported by close(), never lost
            self.error = exc

    def command(self, node_id: int, command: str) -> concurrent.futures.Future[str]:
        """The node's command (the web server's Backend)."""
        return self.node.command(node_id, command)

    def fetch(self, what: str) -> concurrent.futures.Future[dict[str, Any]]:
        """The node's fetch (the web server's Backend)."""
        return self.node.fetch(what)

    def close(self, on_error: Callable[[str], None] | None = None) -> None:
        """Stop the spin, answer what is pending, leave the graph."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.node.fail_pending('csom view is stopping')
        if self.error is not None and on_error is not None:
            on_error(f'the ROS side stopped: {self.error}')
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
