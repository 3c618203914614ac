"""mapper_node over real DDS (loopback): inputs, markers, services, parameters, crash recovery."""

from __future__ import annotations

import itertools
import json
import math
import re
import shutil
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import MapperStatus, NodeProcess, TestClient
from sensor_msgs.msg import Imu, NavSatFix, PointCloud2, Range
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass
from csom_mapper.core.geodesy import enu_to_geodetic
from csom_mapper.formats.mapfile import encode_map, load_som, som_to_dict
from msg_defs import builders, contract
from msg_defs.parsers import stamp_ns
from msg_defs.types import RclpyTypes

pytestmark = pytest.mark.ros

T = RclpyTypes()
NS = '/mapped/'  # the module's mapper lives in a namespace, apart from other tests' nodes
DATUM = (47.0, 8.0, 400.0)
VICTIM_AT = (2.5, 0.0)
# KEEP_ALL: a KEEP_LAST writer may overwrite unacknowledged samples in a burst.
RELIABLE = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Robot:
    """Publishes a synthetic run: GPS fixes, wheel odometry and IMU yaw (what the default
    fused pose reads), four IR ranges and victim detections, all with one stamp a step."""

    def __init__(self, client: TestClient, ns: str = NS) -> None:
        node = client.node
        self.client = client
        self.gps = node.create_publisher(NavSatFix, f'{ns}gps/fix', RELIABLE)
        self.odom = node.create_publisher(Odometry, f'{ns}odom', RELIABLE)
        self.imu = node.create_publisher(Imu, f'{ns}imu/data', RELIABLE)
        self.ir = [node.create_publisher(Range, f'{ns}ir/front_{i}', RELIABLE)
                   for i in range(4)]
        self.det = node.create_publisher(PointCloud2, f'{ns}victim/detections', RELIABLE)
        self.ns = ns
        self.status = MapperStatus(client, ns)
        self.stamp = 0

    def step(self, x: float, victim_confidence: float | None) -> int:
        """One step at (x, 0): a fix, four IR ranges, a detection cloud; observations due."""
        self.stamp += 100_000_000
        stamp = self.stamp
        lat, lon, alt = enu_to_geodetic(x, 0.0, 0.0, *DATUM)
        self.gps.publish(builders.build_navsatfix(T, stamp, 'gps_link', lat, lon, alt,
                                                  (0.01, 0.01, 0.04)))
        self.odom.publish(builders.build_odometry(
            T, stamp, 'odom', 'base_link', x, 0.0, 0.0, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4],
            0.0, 0.0, [0.0] * 4))
        self.imu.publish(builders.build_imu(T, stamp, 'imu_link',
                                            builders.yaw_to_quaternion(0.0), 0.01))
        for i, pub in enumerate(self.ir):
            pub.publish(builders.build_range(T, stamp, f'ir_front_{i}_link', 0.6, 0.02, 1.0,
                                             0.2))
        points = [] if victim_confidence is None else [
            (VICTIM_AT[0] - x, 0.0, 0.0, victim_confidence)]
        self.det.publish(builders.build_detections(T, stamp, 'base_link', points))
        self.client.executor.spin_once(timeout_sec=0.0)
        return 1 + len(points)

    def wait_for_mapper(self, timeout: float = 30.0) -> int:
        """Steps at the entrance until the mapper has heard every topic; its observation count.

        A publisher seeing a subscriber does not mean the subscriber already accepts its
        data (discovery runs both ways), so the first messages of a run could be lost; a
        warm-up that must come through (a free-space observation, and a detection too weak
        to make a victim) proves every topic is connected before the counted run.
        """
        pubs = [self.gps, self.odom, self.imu, self.det, *self.ir]
        assert self.client.spin_until(
            lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout), \
            'mapper_node did not subscribe to every input'
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.step(0.0, 0.1)
            if self.client.spin_until(lambda: _heard_everything(self.client, self.ns), 1.0):
                break
        assert _heard_everything(self.client, self.ns), 'the warm-up never came through'
        self.status.settled()
        return int(get_graph(self.client, self.ns)['state']['observations'])

    def walk(self, passes: int = 2, step: float = 0.1, length: float = 5.0) -> int:
        """Back and forth along +x; sees the victim from within 0.6 m.

        Returns the number of observations the mapper must make of it: one free-space
        observation per step (its four IR readings) plus one per victim sighting.
        """
        n = round(length / step)
        xs = [k * step for k in range(n + 1)]
        observations = 0
        for p in range(passes):
            for x in xs if p % 2 == 0 else xs[::-1]:
                seen = abs(x - VICTIM_AT[0]) < 0.6
                observations += self.step(x, 0.9 if seen else None)
        return observations


def get_graph(client: TestClient, ns: str = NS) -> dict[str, Any]:
    res = client.call(Trigger, f'{ns}csom/get_graph', Trigger.Request())
    assert res.success
    return json.loads(res.message)


def _heard_everything(client: TestClient, ns: str) -> bool:
    state = get_graph(client, ns)['state']
    return state['observations'] > state['ignored_low_confidence'] > 0


def wait_observed(client: TestClient, proc: NodeProcess, expected: int, ns: str = NS) -> bool:
    """Wait until the mapper has made `expected` observations (all sent, reliable QoS)."""
    def done() -> bool:
        return proc.proc.poll() is not None or (
            get_graph(client, ns)['state']['observations'] >= expected)
    client.spin_until(done, 30.0)
    state = get_graph(client, ns)['state']
    made = state['observations']
    assert made == expected, (f'{made} observations made of {expected} sent; state {state}; '
                              f'mapper log:\n{proc.output()[-3000:]}')
    return proc.proc.poll() is None


def start_mapper(tmp_path: Path, name: str, *extra: str, ns: str = NS) -> NodeProcess:
    """A mapper_node with the package's config, a map file in tmp_path, in namespace ns."""
    remap = ['-r', f'__ns:=/{ns.strip("/")}']
    return NodeProcess('mapper_node', [
        '--ros-args', '--params-file', str(Path(__file__).parents[1] / 'config' / 'mapper.yaml'),
        '-p', f'map_file:={tmp_path / "map.json"}', '-p', 'autosave_period:=0.5',
        '-p', 'marker_rate:=5.0', *remap, *extra], tmp_path / f'{name}.log')


Mapped = tuple[TestClient, Path, NodeProcess]


@pytest.fixture(scope='module')
def mapped(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Mapped]:
    """One mapper that has learned the synthetic run, and a client talking to it."""
    tmp = tmp_path_factory.mktemp('mapper')
    proc = start_mapper(tmp, 'mapper')
    client = TestClient()
    try:
        robot = Robot(client)
        baseline = robot.wait_for_mapper()
        expected = baseline + robot.walk(passes=4)
        assert wait_observed(client, proc, expected), proc.output()
        yield client, tmp, proc
    finally:
        client.close()
        code = proc.stop()
        assert code == 0, proc.output()


def test_markers_arrive_and_match_the_graph(mapped: tuple[TestClient, Path, NodeProcess]) -> None:
    """csom/markers (transient local) holds one marker per node, as get_graph has them."""
    client, _, _ = mapped
    got: list[MarkerArray] = []
    sub = client.node.create_subscription(MarkerArray, f'{NS}csom/markers', got.append, LATCHED)
    graph = get_graph(client)

    def node_markers() -> dict[int, Marker]:
        return {m.id: m for m in got[-1].markers if m.ns in ('csom_waypoints', 'csom_victims')}

    def matches() -> bool:  # the map is settled; the next marker publication shows it
        return bool(got) and {
            i: (m.pose.position.x, m.pose.position.y) for i, m in node_markers().items()
        } == {n['id']: tuple(n['position'][:2]) for n in graph['nodes']}

    assert client.spin_until(matches, 15.0), 'no marker array matching the graph arrived'
    client.node.destroy_subscription(sub)
    markers = got[-1].markers
    assert markers[0].action == Marker.DELETEALL
    for n in graph['nodes']:
        m = node_markers()[n['id']]
        assert m.type == (Marker.CUBE if n['fixed'] else Marker.SPHERE)
        assert m.ns == ('csom_victims' if n['kind'] == 'victim' else 'csom_waypoints')
    assert any(m.type == Marker.LINE_LIST for m in markers)
    labels = [m for m in markers if m.type == Marker.TEXT_VIEW_FACING]
    assert len(labels) == sum(n['kind'] == 'victim' for n in graph['nodes'])


def test_the_victim_is_near_where_it_was_seen(mapped: tuple[TestClient, Path, NodeProcess]) -> None:
    """Robot mode: the victim node lies on the stretch it was seen from, near the truth."""
    client, _, _ = mapped
    victims = [n for n in get_graph(client)['nodes'] if n['kind'] == 'victim']
    assert len(victims) == 1
    assert math.dist(victims[0]['position'][:2], VICTIM_AT) < 0.7


def test_plan_to_victim_starts_at_the_entrance_and_is_connected(
        mapped: tuple[TestClient, Path, NodeProcess]) -> None:
    """An empty request plans from the entrance to the nearest victim over trusted edges."""
    client, _, _ = mapped
    graph = get_graph(client)
    res = client.call(GetPlan, f'{NS}csom/plan_to_victim', GetPlan.Request())
    poses = [(p.pose.position.x, p.pose.position.y) for p in res.plan.poses]
    assert len(poses) >= 2, 'empty plan'
    assert poses[0] == pytest.approx((0.0, 0.0))
    assert res.plan.header.frame_id == 'map'
    by_pos = {tuple(round(c, 6) for c in n['position'][:2]): n for n in graph['nodes']}
    kinds = [by_pos[tuple(round(c, 6) for c in p)]['kind'] for p in poses]
    assert kinds[:-1] == ['waypoint'] * (len(kinds) - 1) and kinds[-1] == 'victim'
    trusted = {tuple(sorted((e['a'], e['b']))) for e in graph['edges']
               if e['evidence'] >= graph['params']['min_edge_evidence']}
    ids = [by_pos[tuple(round(c, 6) for c in p)]['id'] for p in poses]
    for a, b in itertools.pairwise(ids):
        assert tuple(sorted((a, b))) in trusted, f'plan uses an untrusted or missing edge {a}-{b}'


def test_plan_with_a_goal_in_another_frame_is_refused(
        mapped: tuple[TestClient, Path, NodeProcess]) -> None:
    """A goal in 'odom' (the map is in 'map') gets an empty plan, not a wrong one."""
    client, _, proc = mapped
    req = GetPlan.Request()
    req.goal.header.frame_id = 'odom'
    req.goal.pose.position.x = 2.5
    res = client.call(GetPlan, f'{NS}csom/plan_to_victim', req)
    assert res.plan.poses == []
    assert client.spin_until(lambda: "frame 'odom'" in proc.output(), 10.0)


def test_save_map_writes_files_that_load(mapped: tuple[TestClient, Path, NodeProcess]) -> None:
    """csom/save_map: the JSON loads with load_som, the GeoJSON is next to it."""
    client, tmp, _ = mapped
    res = client.call(Trigger, f'{NS}csom/save_map', Trigger.Request())
    assert res.success, res.message
    som = load_som(tmp / 'map.json')
    assert (tmp / 'map.geojson').is_file()
    assert [n.id for n in som.nodes] == [n['id'] for n in get_graph(client)['nodes']]
    assert som.datum == pytest.approx(DATUM)


def test_the_typed_graph_is_the_json_graph(mapped: Mapped) -> None:
    """csom/map/get_graph (csom_msgs/GetGraph) holds every node and edge get_graph has."""
    from csom_msgs.msg import GraphNode
    from csom_msgs.srv import GetGraph

    client, _, _ = mapped
    res = client.call(GetGraph, f'{NS}csom/map/get_graph', GetGraph.Request())
    graph = get_graph(client)
    assert res.success, res.message
    typed = res.graph
    assert typed.header.frame_id == graph['frame'] == 'map'
    assert typed.has_datum and (typed.datum_latitude, typed.datum_longitude,
                                typed.datum_altitude) == pytest.approx(DATUM)
    kinds = {'waypoint': GraphNode.KIND_WAYPOINT, 'victim': GraphNode.KIND_VICTIM}
    assert [(n.id, n.kind, (n.position.x, n.position.y, n.position.z), n.hits, n.confidence,
             n.fixed) for n in typed.nodes] == [
        (n['id'], kinds[n['kind']], tuple(n['position']), n['hits'], n['confidence'],
         n['fixed']) for n in graph['nodes']]
    states = {v['id']: v['state'] for v in graph['victims']}
    for n in typed.nodes:
        expected = GraphNode.STATE_NONE if n.kind == GraphNode.KIND_WAYPOINT else {
            'active': GraphNode.STATE_ACTIVE, 'candidate': GraphNode.STATE_CANDIDATE,
            'confirmed': GraphNode.STATE_CONFIRMED}[states[n.id]]
        assert n.victim_state == expected
    least = graph['params']['min_edge_evidence']
    assert sorted((e.a, e.b, e.evidence, e.trusted) for e in typed.edges) == sorted(
        (min(e['a'], e['b']), max(e['a'], e['b']), e['evidence'], e['evidence'] >= least)
        for e in graph['edges'])


def test_the_graph_topic_holds_the_map_for_a_late_joiner(mapped: Mapped) -> None:
    """csom/map/graph is transient local: a subscriber joining now gets the last graph at
    once, and within a publish period (1 s) the one of the settled map get_graph serves."""
    from csom_msgs.msg import Graph
    from csom_msgs.srv import GetGraph

    client, _, _ = mapped
    served = client.call(GetGraph, f'{NS}csom/map/get_graph', GetGraph.Request()).graph

    def key(graph: Any) -> tuple[list[Any], list[Any]]:
        return ([(n.id, n.position.x, n.position.y, n.hits) for n in graph.nodes],
                [(e.a, e.b, e.evidence) for e in graph.edges])

    got: list[Any] = []
    sub = client.node.create_subscription(Graph, f'{NS}csom/map/graph', got.append, LATCHED)
    client.require(lambda: bool(got), 15.0, 'the latched graph')
    client.require(lambda: key(got[-1]) == key(served), 15.0, 'the graph of the settled map')
    client.node.destroy_subscription(sub)
    assert got[-1].header.frame_id == 'map' and len(got[-1].nodes) == len(served.nodes) > 1

def test_typed_victims_and_their_route(mapped: Mapped) -> None:
    """csom/map/get_victims lists the victim with its route; plan_victim_route gives the
    same route as a nav_msgs/Path; an unknown id is refused with a reason."""
    from csom_msgs.msg import GraphNode
    from csom_msgs.srv import GetVictims, PlanVictimRoute

    client, _, _ = mapped
    res = client.call(GetVictims, f'{NS}csom/map/get_victims', GetVictims.Request())
    assert res.success, res.message
    (victim,) = res.victims.victims
    assert victim.state == GraphNode.STATE_ACTIVE
    assert math.dist((victim.position.x, victim.position.y), VICTIM_AT) < 0.7
    assert victim.has_geodetic and abs(victim.latitude - DATUM[0]) < 1e-3
    assert victim.has_route and victim.route_node_ids[0] == 0
    assert victim.route_node_ids[-1] == victim.id and victim.route_length > 2.0
    route = client.call(PlanVictimRoute, f'{NS}csom/map/plan_victim_route',
                        PlanVictimRoute.Request(victim_id=victim.id))
    assert route.success, route.message
    assert list(route.node_ids) == list(victim.route_node_ids)
    assert route.length == pytest.approx(victim.route_length)
    assert route.path.header.frame_id == 'map' and len(route.path.poses) == len(route.node_ids)
    assert (route.path.poses[-1].pose.position.x, route.path.poses[-1].pose.position.y) == (
        pytest.approx((victim.position.x, victim.position.y)))
    missing = client.call(PlanVictimRoute, f'{NS}csom/map/plan_victim_route',
                          PlanVictimRoute.Request(victim_id=99999))
    assert not missing.success and '99999' in missing.message


def test_set_victim_state_confirms_refuses_and_resets(mapped: Mapped) -> None:
    """csom/map/set_victim_state: CONFIRM changes the map (the JSON graph says confirmed), a
    repeat changes nothing, a bad command or id is refused with a reason; RESET puts it back."""
    from csom_msgs.msg import GraphNode
    from csom_msgs.srv import SetVictimState

    client, _, _ = mapped
    name, srv = f'{NS}csom/map/set_victim_state', SetVictimState
    (vid,) = [n['id'] for n in get_graph(client)['nodes'] if n['kind'] == 'victim']
    done = client.call(srv, name, srv.Request(victim_id=vid, command=srv.Request.CONFIRM))
    assert done.success and 'now confirmed' in done.reason
    assert done.victim.id == vid and done.victim.state == GraphNode.STATE_CONFIRMED
    assert {v['id']: v['state'] for v in get_graph(client)['victims']}[vid] == 'confirmed'
    again = client.call(srv, name, srv.Request(victim_id=vid, command=srv.Request.CONFIRM))
    assert again.success and 'nothing changed' in again.reason
    bad = client.call(srv, name, srv.Request(victim_id=vid, command=9))
    assert not bad.success and 'unknown command 9' in bad.reason
    nobody = client.call(srv, name, srv.Request(victim_id=0, command=srv.Request.DISCARD))
    assert not nobody.success and nobody.reason
    back = client.call(srv, name, srv.Request(victim_id=vid, command=srv.Request.RESET))
    assert back.success and back.victim.state == GraphNode.STATE_ACTIVE

def _set(client: TestClient, name: str, value: float) -> Any:
    param = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                      double_value=value))
    req = SetParameters.Request(parameters=[param])
    return client.call(SetParameters, f'{NS}mapper_node/set_parameters', req).results[0]


def test_a_bad_parameter_is_refused_and_a_good_one_taken(
        mapped: tuple[TestClient, Path, NodeProcess]) -> None:
    """learning_rate 2 is out of range; link_radius under the insertion distance is refused.

    The module's mapper gets its learning rate back, whatever happens here.
    """
    client, _, _ = mapped
    before = get_graph(client)['params']['learning_rate']
    try:
        assert not _set(client, 'learning_rate', 2.0).successful
        bad = _set(client, 'link_radius', 0.2)
        assert not bad.successful and 'waypoint_insertion_distance' in bad.reason
        assert _set(client, 'learning_rate', 0.2).successful
        assert get_graph(client)['params']['learning_rate'] == 0.2
    finally:
        assert _set(client, 'learning_rate', before).successful


def test_malformed_messages_are_counted_and_the_node_keeps_running(
        mapped: tuple[TestClient, Path, NodeProcess]) -> None:
    """A flood of NaN fixes, broken clouds and out-of-limit ranges: counted, not fatal."""
    client, _, proc = mapped
    robot = Robot(client)
    robot.wait_for_mapper()
    before = len(get_graph(client)['nodes'])
    for k in range(300):
        nan_fix = builders.build_navsatfix(T, k, 'gps_link', 0.0, 0.0, 0.0, (1.0, 1.0, 1.0))
        nan_fix.latitude = math.nan
        robot.gps.publish(nan_fix)
        cloud = builders.build_detections(T, k, 'base_link', [(1.0, 0.0, 0.0, 0.9)])
        cloud.row_step = 7
        robot.det.publish(cloud)
        bad_range = builders.build_range(T, k, 'ir_front_0_link', 0.5, 0.02, 1.0, 0.2)
        bad_range.range = 5.0
        robot.ir[0].publish(bad_range)
    diags: list[DiagnosticArray] = []
    client.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)

    def counted() -> bool:
        if not diags:
            return False
        mine = [st for d in diags for st in d.status if st.name.endswith(f'{NS}mapper_node')]
        if not mine:
            return False
        values = {v.key: v.value for v in mine[-1].values}
        return (int(values.get('rejected.gps_nan', 0)) >= 300
                and int(values.get('rejected.cloud_layout', 0)) >= 300
                and int(values.get('rejected.range_outside_limits', 0)) >= 300)

    assert client.spin_until(counted, 30.0), diags[-1] if diags else 'no diagnostics'
    mine = [st for d in diags for st in d.status if st.name.endswith(f'{NS}mapper_node')]
    values = {v.key: v.value for v in mine[-1].values}
    # the odometry's pose moves: 'auto' keeps it, said once in the log and on /diagnostics
    # (the flood's fixes, stamped at 0 s, restarted the stream: it decides again when
    # odometry comes, so it has not yet)
    assert (values['odometry.setting'], values['odometry.fields'],
            values['odometry.decided']) == ('auto', 'pose', 'false')
    assert int(values['odometry.pose']) >= 4 * 51  # the walk's odometry at least
    # the IMU's mode, fixed at its first message: on /diagnostics and in the log once
    assert values['imu.mode'] == 'differential'
    assert proc.output().count("IMU: imu_mode 'differential'") == 1
    assert proc.output().count("odometry fields: pose (x, y, yaw), auto: the pose's position "
                               'moved') == 1
    assert proc.proc.poll() is None
    assert len(get_graph(client)['nodes']) == before
    assert 'Traceback' not in proc.output()
    # the warning names the reasons that grew (a held message of another topic may be the
    # one rejected), not the channel of the message that released it (throttled: the first
    # may be a warm-up message that came late, so any reason)
    assert re.search(r'rejected message\(s\): [a-z_]+ \+\d+', proc.output()), \
        proc.output()[-2000:]


def test_reset_leaves_one_fixed_node(mapped: tuple[TestClient, Path, NodeProcess],
                                     tmp_path: Path) -> None:
    """csom/reset: back to the single fixed entrance at the origin.

    On a mapper of its own, started from the module's map (saved now), which stays as it is.
    """
    client, module_tmp, _ = mapped
    assert client.call(Trigger, f'{NS}csom/save_map', Trigger.Request()).success
    shutil.copy(module_tmp / 'map.json', tmp_path / 'map.json')
    ns = '/reset/'
    proc = start_mapper(tmp_path, 'reset', ns=ns)
    try:
        assert len(get_graph(client, ns)['nodes']) > 1
        assert client.call(Trigger, f'{ns}csom/reset', Trigger.Request()).success
        nodes = get_graph(client, ns)['nodes']
        assert len(nodes) == 1 and nodes[0]['fixed'] and nodes[0]['position'] == [0.0, 0.0, 0.0]
    finally:
        assert proc.stop() == 0, proc.output()
    assert len(get_graph(client)['nodes']) > 1


def test_a_best_effort_publisher_makes_the_input_best_effort(tmp_path: Path) -> None:
    """input_qos auto: a reliable GPS is read reliably; a best-effort driver joining makes the
    mapper subscribe best effort (a reliable reader never matches a best-effort writer), and
    then its fixes, and the reliable publisher's, reach the session."""
    ns = '/qos/'
    proc = start_mapper(tmp_path, 'qos', ns=ns)
    client = TestClient()
    try:
        status = MapperStatus(client, ns)
        reliable = client.node.create_publisher(NavSatFix, f'{ns}gps/fix', RELIABLE)
        client.require(lambda: reliable.get_subscription_count() == 1, 30,
                       'a subscription to the reliable GPS')
        best_effort = client.node.create_publisher(
            NavSatFix, f'{ns}gps/fix', QoSProfile(depth=10,
                                                  reliability=ReliabilityPolicy.BEST_EFFORT))
        client.require(lambda: best_effort.get_subscription_count() == 1, 30,
                       'a subscription that matches the best-effort publisher')
        client.require(lambda: 'a best-effort publisher appeared' in proc.output(), 10,
                       'the warning that the subscription changed')
        client.require(lambda: reliable.get_subscription_count() == 1, 10,
                       'the new subscription matching the reliable publisher too')
        lat, lon, alt = enu_to_geodetic(0.0, 0.0, 0.0, *DATUM)
        sent = {'best': 0, 'reliable': 0}

        def fixes_arrive() -> bool:  # best effort may drop some: keep sending until counted
            for key, pub in (('best', best_effort), ('reliable', reliable)):
                sent[key] += 1
                pub.publish(builders.build_navsatfix(T, sum(sent.values()) * 1_000_000,
                                                     'gps_link', lat, lon, alt, (0.01,) * 3))
            client.spin_until(lambda: False, 0.1)
            return int(status.values.get('received.gps', 0)) > sent['reliable']

        client.require(fixes_arrive, 30, 'more fixes than the reliable publisher sent')
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()


def test_sigkill_and_restart_restore_the_autosaved_map(tmp_path: Path) -> None:
    """Killed with SIGKILL, the mapper comes back with the map of its last autosave.

    In a namespace of its own (relative names at work), apart from the module's mapper.
    """
    ns = '/crash/'
    proc = start_mapper(tmp_path, 'first', ns=ns)
    client = TestClient()
    try:
        robot = Robot(client, ns)
        baseline = robot.wait_for_mapper()
        assert wait_observed(client, proc, baseline + robot.walk(passes=2), ns), proc.output()
        final = get_graph(client, ns)
        assert any(n['kind'] == NodeClass.VICTIM.value for n in final['nodes'])
        path = tmp_path / 'map.json'

        def autosaved_final() -> bool:  # os.replace: the file is the old one or the new one
            data = json.loads(path.read_text()) if path.exists() else {}
            return (data.get('nodes'), data.get('edges')) == (final['nodes'], final['edges'])

        client.require(autosaved_final, 30.0, 'an autosave of the final map')
        saved = json.loads(path.read_text())
        proc.proc.send_signal(signal.SIGKILL)
        proc.proc.wait(10)
        restarted = start_mapper(tmp_path, 'second', ns=ns)
        try:
            graph = get_graph(client, ns)
            assert graph['nodes'] == saved['nodes']
            assert graph['edges'] == saved['edges']
        finally:
            assert restarted.stop() == 0, restarted.output()
    finally:
        client.close()
        proc.stop()


def _robot_mode_map() -> str:
    """A map file built in the paper's robot mode (the node's default is projected)."""
    return encode_map(som_to_dict(ConstructiveSOM(CsomParams(victim_position_mode='robot'))))\
        .decode()


@pytest.mark.parametrize(('content', 'message'), [
    ('{"schema": "csom_map", "nodes": [', 'refusing to start'),
    (_robot_mode_map(), "victim_position_mode cannot change from 'robot' to 'projected'"),
])
def test_a_map_file_it_cannot_continue_stops_the_node_and_is_left_alone(
        tmp_path: Path, content: str, message: str) -> None:
    """Truncated, or built in another victim mode: a clear error, exit 2, the file untouched."""
    path = tmp_path / 'map.json'
    path.write_text(content)
    proc = start_mapper(tmp_path, 'corrupt', ns='/corrupt/')
    proc.proc.wait(30)
    assert proc.stop() == 2
    assert message in proc.output()
    assert 'Traceback' not in proc.output()
    assert path.read_text() == content


def test_the_fused_pose_estimate_is_published_at_most_at_its_rate(tmp_path: Path) -> None:
    """Odometry at 20 Hz and fixes at 5 Hz: csom/pose in 'map', finite, 10 Hz by header time.

    reorder_window 0 applies each message on arrival (no window flush in bursts), so every
    applied odometry is a chance to publish and only the rate cap thins them out.
    """
    ns = '/posed/'
    proc = start_mapper(tmp_path, 'pose', '-p', 'reorder_window:=0.0', ns=ns)
    client = TestClient()
    try:
        node = client.node
        odom_pub = node.create_publisher(Odometry, f'{ns}odom', RELIABLE)
        gps_pub = node.create_publisher(NavSatFix, f'{ns}gps/fix', RELIABLE)
        got: list[PoseWithCovarianceStamped] = []
        node.create_subscription(PoseWithCovarianceStamped, f'{ns}{contract.POSE_ESTIMATE.name}',
                                 got.append, RELIABLE)
        sent: list[int] = []
        period = 50_000_000  # 20 Hz odometry

        def step(x: float) -> None:
            stamp = (len(sent) + 1) * period
            sent.append(stamp)
            odom_pub.publish(builders.build_odometry(
                T, stamp, 'odom', 'base_link', x, 0.0, 0.0,
                (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4), 0.5, 0.0, (1e-3, 0, 0, 1e-3)))
            if len(sent) % 4 == 0:  # 5 Hz fixes
                lat, lon, alt = enu_to_geodetic(x, 0.0, 0.0, *DATUM)
                gps_pub.publish(builders.build_navsatfix(T, stamp, 'gps_link', lat, lon, alt,
                                                         (0.04, 0.04, 0.1)))
            client.spin_until(lambda: False, 0.01)

        client.require(lambda: odom_pub.get_subscription_count() > 0
                       and gps_pub.get_subscription_count() > 0, 30.0, 'the mapper subscribing')
        end = time.monotonic() + 30.0  # warm-up at the entrance until an estimate comes back
        while not got and time.monotonic() < end:
            step(0.0)
        client.require(lambda: bool(got), 5.0, 'a first csom/pose')
        first = len(sent)
        for k in range(1, 41):  # 2 s of header time at 0.5 m/s
            step(0.025 * k)
        client.require(lambda: stamp_ns(got[-1].header) >= sent[-1] - 2 * period, 20.0,
                       'the pose of the last steps')
        run = [m for m in got if stamp_ns(m.header) > sent[first - 1]]
        stamps = [stamp_ns(m.header) for m in got]
        assert set(stamps) <= set(sent)  # the estimate's stamp: that of an input it took
        gaps = [b - a for a, b in itertools.pairwise(stamps)]
        assert min(gaps) >= 100_000_000 - 1_000, gaps  # never above 10 Hz of header time
        assert len(run) >= 15, stamps  # and not much below: 2 s of odometry gives ~20
        for m in got:
            assert m.header.frame_id == 'map'
            cov = list(m.pose.covariance)
            assert all(math.isfinite(v) for v in cov)
            assert cov[0] > 0.0 and cov[7] > 0.0 and cov[35] > 0.0
            assert cov[14] == builders.UNUSED_VARIANCE
        assert got[-1].pose.pose.position.x == pytest.approx(1.0, abs=0.3)
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize(('param', 'message'), [
    ('learning_rate:=5.0', 'out of range'),
    ('link_radius:=0.1', 'must exceed waypoint_insertion_distance'),
    ('pose_source:=sonar', "pose_source must be one of 'fused', 'gps', 'odometry', 'pose'"),
    ('autosave_period:=0.0', 'autosave_period must be > 0'),
])
def test_a_bad_start_parameter_is_one_clear_line(tmp_path: Path, param: str, message: str) -> None:
    """A bad value on the command line: exit 2 and the reason, never a traceback."""
    proc = start_mapper(tmp_path, 'bad', '-p', param, ns='/bad/')
    proc.proc.wait(30)
    assert proc.stop() == 2
    assert message in proc.output()
    assert 'Traceback' not in proc.output()


def test_an_integer_for_a_float_parameter_is_taken(tmp_path: Path) -> None:
    """`-p marker_rate:=1` (what ros2 launch passes for 1) starts the node as 1.0 Hz."""
    proc = start_mapper(tmp_path, 'int', '-p', 'marker_rate:=1', '-p', 'learning_rate:=1',
                        ns='/int/')
    client = TestClient()
    try:
        assert get_graph(client, '/int/')['params']['learning_rate'] == 1.0
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()
