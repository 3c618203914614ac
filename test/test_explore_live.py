"""mapper_node's exploration outputs over real DDS: fed a short sim's bag with explore on, it
publishes a goal in the map frame with its route and exploration_finish false, and
csom/get_next_goal answers with that goal; before any pose it answers why not; without
explore it has no such topic or service."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from ros_harness import BIN, NodeProcess, TestClient, ros_env
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from csom_mapper.core.frontiers import FrontierParams
from csom_mapper.pipeline.goals import NO_POSE
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate
from csom_mapper.ros.qos import to_rclpy_qos
from msg_defs import contract

pytestmark = pytest.mark.ros

NS = '/explorer'
MAPPER_YAML = Path(__file__).resolve().parents[1] / 'config' / 'mapper.yaml'
INPUTS = ('/gps/fix', '/odom', '/imu/data', '/ir/front_0', '/ir/front_1', '/ir/front_2',
          '/ir/front_3', '/victim/detections', '/camera/camera_info')


def _mapper(tmp_path: Path, ns: str, *params: str) -> NodeProcess:
    extra = [a for p in params for a in ('-p', p)]
    return NodeProcess('mapper_node', ['--ros-args', '--params-file', str(MAPPER_YAML), *extra,
                                       '-r', f'__ns:={ns}'], tmp_path / f'{ns.strip("/")}.log')


def test_a_mapper_fed_a_short_sim_publishes_its_next_goal(tmp_path: Path) -> None:
    """4 s of the paper world played into a mapper with explore on: a PoseStamped goal in
    'map', finite, published with a Path from near the robot to it, exploration_finish
    false."""
    simulate(tmp_path / 'run', SimulateOptions(duration=4.0, seed=0))
    mapper = _mapper(tmp_path, NS, 'explore:=true', 'explore_period:=0.2')
    client = TestClient()
    goals: list[PoseStamped] = []
    paths: list[PathMsg] = []
    finish: list[Bool] = []
    node = client.node
    node.create_subscription(PoseStamped, f'{NS}/{contract.NEXT_GOAL.name}', goals.append,
                             to_rclpy_qos(contract.NEXT_GOAL.sub_qos))
    node.create_subscription(PathMsg, f'{NS}/{contract.NEXT_GOAL_PATH.name}', paths.append,
                             to_rclpy_qos(contract.NEXT_GOAL_PATH.sub_qos))
    node.create_subscription(Bool, f'{NS}/{contract.EXPLORATION_FINISH.name}', finish.append,
                             to_rclpy_qos(contract.EXPLORATION_FINISH.sub_qos))
    try:
        # the client must have matched the mapper's goal publishers before the first goal
        # and its route go out (0.6 s into the bag): a route is published with its goal and
        # again as the map moves, and a late match would see only a later route
        topics = [f'{NS}/{t.name}' for t in (contract.NEXT_GOAL, contract.NEXT_GOAL_PATH,
                                              contract.EXPLORATION_FINISH)]
        client.require(lambda: all(node.count_publishers(t) > 0 for t in topics), 20.0,
                       "the mapper's goal topics")
        # spun while the bag plays: the topics keep one message each (latched, depth 1)
        play = subprocess.Popen(
            [str(BIN / 'bag_play'), str(tmp_path / 'run' / BAG_DIR), '--rate', '4',
             '--wait-for-subscribers', '--topics', *INPUTS,
             '--remap', *(f'{t}:={NS}{t}' for t in INPUTS)],
            env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        client.spin_until(lambda: play.poll() is not None, 120.0)
        out = play.communicate(timeout=10)[0]
        assert play.returncode == 0, out[-3000:]
        def paired() -> list[tuple[PoseStamped, PathMsg]]:
            """Each goal with the route published with it (the same stamp). The two topics
            arrive on their own: the last goal's route may not be in yet when the goal is."""
            return [(g, r) for g in goals for r in paths if r.header.stamp == g.header.stamp]

        client.require(lambda: bool(paired()) and bool(finish), 20.0,
                       f'a goal, its route and exploration_finish; mapper log:\n'
                       f'{mapper.output()[-3000:]}')
        goal, route = paired()[-1]
        assert goal.header.frame_id == route.header.frame_id == 'map'
        p = goal.pose.position
        assert math.isfinite(p.x) and math.isfinite(p.y) and p.z == 0.0
        q = goal.pose.orientation
        assert q.x == q.y == 0.0 and q.z ** 2 + q.w ** 2 == pytest.approx(1.0)
        # the route published with the goal (later ones follow the map's nodes as they move)
        end = route.poses[-1].pose.position
        assert (end.x, end.y) == (p.x, p.y)
        assert len(route.poses) >= 2 and all(r.header.frame_id == 'map' for r in paths)
        assert finish[0].data is False  # 4 s into a building: far from explored
        # the paper world's run starts at the entrance (0, 0) and drives 4 s at 0.3 m/s
        start = route.poses[0].pose.position
        assert math.hypot(start.x, start.y) < 2.0
        # asked for now: a goal the topic published, as the planner holds it now (a goal
        # kept is the frontier within merge_radius of it, which moves as the map learns; the
        # PoseStamped goes out when chosen and again when it moved farther than that), with
        # a route the path topic published (the request publishes what changed, as the
        # timer does)
        res = client.call(Trigger, f'{NS}/{contract.GET_NEXT_GOAL.name}', Trigger.Request())
        assert res.success, res.message
        reply = json.loads(res.message)
        assert reply['frame_id'] == 'map' and reply['finished'] is False
        asked = (reply['goal']['x'], reply['goal']['y'])
        assert all(math.isfinite(v) for v in asked) and reply['path'][-1] == list(asked)
        client.require(lambda: any([[r.pose.position.x, r.pose.position.y] for r in route.poses]
                                   == reply['path'] for route in paths), 10.0,
                       'the route the service gave, on csom/next_goal_path')
        # a goal the request chose anew goes out on csom/next_goal as it did on the path
        # topic, each on its own: wait for it as for the route, do not read it at once
        radius = FrontierParams().merge_radius
        client.require(lambda: any(math.dist(asked, (g.pose.position.x, g.pose.position.y))
                                   <= radius for g in goals), 10.0,
                       f'a goal within {radius} m of the one the service gave, on '
                       f'csom/next_goal')
        # the robot found it closed: dropped for good, the next goal is elsewhere
        res = client.call(Trigger, f'{NS}/{contract.DROP_GOAL.name}', Trigger.Request())
        assert res.success and res.message.startswith('goal dropped; '), res.message
        res = client.call(Trigger, f'{NS}/{contract.GET_NEXT_GOAL.name}', Trigger.Request())
        after = json.loads(res.message)['goal']
        assert after is None or math.dist(asked, (after['x'], after['y'])) > radius, after
    finally:
        client.close()
        assert mapper.stop() == 0, mapper.output()


def test_the_goal_service_says_why_there_is_no_goal_before_a_pose(tmp_path: Path) -> None:
    """A mapper with explore on and no input yet: csom/get_next_goal answers success false,
    goal null, not finished, and the reason (no pose estimate); csom/drop_goal has nothing to
    drop."""
    ns = '/waiting'
    mapper = _mapper(tmp_path, ns, 'explore:=true')
    client = TestClient()
    try:
        res = client.call(Trigger, f'{ns}/{contract.GET_NEXT_GOAL.name}', Trigger.Request())
        reply = json.loads(res.message)
        assert res.success is False
        assert reply['goal'] is None and reply['path'] == [] and reply['finished'] is False
        assert reply['reason'] == NO_POSE and reply['stamp'] is None
        res = client.call(Trigger, f'{ns}/{contract.DROP_GOAL.name}', Trigger.Request())
        assert (res.success, res.message) == (False, 'no goal is held: nothing to drop')
    finally:
        client.close()
        assert mapper.stop() == 0, mapper.output()


def test_without_explore_there_is_no_goal_topic(tmp_path: Path) -> None:
    """The default (explore off) publishes none of the exploration topics and serves no
    csom/get_next_goal."""
    ns = '/quiet'
    mapper = _mapper(tmp_path, ns)
    client = TestClient()
    try:
        assert client.call(Trigger, f'{ns}/csom/get_graph', Trigger.Request()).success
        for spec in contract.EXPLORATION_TOPICS:
            assert client.node.get_publishers_info_by_topic(f'{ns}/{spec.name}') == []
        # the control: the node's own outputs are seen by the same query
        assert client.node.get_publishers_info_by_topic(f'{ns}/{contract.MARKERS.name}')
        services = {name for name, _ in client.node.get_service_names_and_types()}
        assert f'{ns}/{contract.GET_GRAPH.name}' in services
        assert f'{ns}/{contract.GET_NEXT_GOAL.name}' not in services
    finally:
        client.close()
        assert mapper.stop() == 0, mapper.output()


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-q']))
