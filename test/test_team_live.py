"""The team live: two mappers in team mode, each in its robot's namespace, team_node merging
them over signed csom_msgs/TeamPacket topics, and team_relay between them (the `building`
link model: 2 % loss, a delay, a bandwidth cap; no world, so no walls). Each mapper starts
from its robot's map file (a corridor both walked, three persons: A seen by robot 1, B by
both, C by robot 2), so the run is seconds long and what it asserts the same every time:
the base's team map holds A, B and C, one node each; the operator's discard of C at the base
reaches robot 2's map and stays in the team map; a forged packet (a wrong HMAC) is refused
and counted on the live base; `csom view` on the base shows the team map, each robot's
position and its link, connected, and silent once its mapper stopped.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from csom_msgs.msg import TeamPacket  # built by make from msg_defs/csom_msgs
from csom_msgs.srv import SetVictimState
from ros_harness import MapperStatus, NodeProcess, TestClient
from std_srvs.srv import Trigger

from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.team_link import DecisionInbox, DeltaSender
from csom_mapper.evaluation.metrics import duplicate_reports
from csom_mapper.formats.mapfile import save_som
from csom_mapper.ros.team_topics import TEAM_QOS
from csom_mapper.ros.view_node import ViewRos
from csom_mapper.view.model import ViewStore
from msg_defs.team_packets import packet_bytes, packet_message

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
ROBOTS = ('robot_1', 'robot_2')
BASE = '/base'
MATCH_RADIUS = 1.0  # m, the evaluation's victim matching (csom_mapper/evaluation/spec.py)
DATUM = (47.0, 8.0, 400.0)
PERSONS = np.array([(1.0, -0.1), (3.0, -0.1), (5.5, -0.1)])  # A, B, C
SEEN = {'robot_1': (0, 1), 'robot_2': (1, 2)}  # who saw whom


def _robot_map(noise: float, length: float, persons: tuple[int, ...]) -> ConstructiveSOM:
    """A walk east along a corridor (a wall 0.5 m north) of `length` m, the `persons` seen
    from it; `noise` shifts it north (two robots' GPS disagreeing)."""
    som = ConstructiveSOM(CsomParams(), datum=DATUM)
    som.see_obstacles([(0.1 * k, 0.5 + noise) for k in range(-5, round(length * 10) + 5)])
    for k in range(round(length * 10) + 1):
        som.observe(Observation(NodeClass.WAYPOINT, (0.1 * k, noise, 0.0), 0.9, stamp=0.1 * k))
    for j, p in enumerate(persons):
        x, y = PERSONS[p]
        for k in range(6):
            t = 10.0 + 10.0 * j + k
            som.observe(Observation(NodeClass.VICTIM, (x, y + noise, 0.12), 0.9, stamp=t,
                                    frame=t))
    return som


def _start(tmp: Path, key: Path) -> list[NodeProcess]:
    """The base, the two mappers (each from its map file) and the relay between them."""
    base = NodeProcess(Path(sys.executable).name, [
        '-m', 'csom_mapper.ros.team_node', '--ros-args', '-r', f'__ns:={BASE}',
        '-p', f'robots:=[{",".join(ROBOTS)}]', '-p', f'team_key_file:={key}',
        '-p', f'map_file:={tmp / "team.json"}', '-p', 'ack_period:=0.5',
        '-p', 'silent_after:=3.0'], tmp / 'base.log')
    nodes = [base]
    for robot, (noise, length) in zip(ROBOTS, ((0.0, 4.0), (0.05, 6.0)), strict=True):
        map_file = tmp / f'{robot}.json'
        save_som(_robot_map(noise, length, SEEN[robot]), map_file)
        nodes.append(NodeProcess('mapper_node', [
            '--ros-args', '--params-file', str(REPO / 'config' / 'mapper.yaml'),
            '-r', f'__ns:=/{robot}', '-p', f'map_file:={map_file}', '-p', 'team:=true',
            '-p', f'team_key_file:={key}', '-p', 'team_period:=0.5'], tmp / f'{robot}.log'))
    nodes.append(NodeProcess(Path(sys.executable).name, [
        '-m', 'sim_bridge.team_relay', '--ros-args', '-p', f'robots:=[{",".join(ROBOTS)}]',
        '-p', f'base_namespace:={BASE}', '-p', 'preset:=building', '-p', 'seed:=1'],
        tmp / 'relay.log'))
    return nodes


def _graph(client: TestClient, ns: str) -> dict:
    res = client.call(Trigger, f'{ns}/csom/get_graph', Trigger.Request(), timeout=30.0)
    assert res.success, res.message
    return json.loads(res.message)


def _reported(graph: dict) -> np.ndarray:
    """The xy of the map's reported victims (active or confirmed)."""
    states = {v['id']: v['state'] for v in graph['victims']}
    return np.array([n['position'][:2] for n in graph['nodes']
                     if n['kind'] == 'victim' and states.get(n['id']) in ('active', 'confirmed')],
                    dtype=float).reshape(-1, 2)


def _found(points: np.ndarray, truth: np.ndarray) -> set[int]:
    """The true victims with a reported node within MATCH_RADIUS."""
    if not len(points):
        return set()
    cost = np.linalg.norm(points[:, None, :] - truth[None, :, :], axis=2)
    return {int(j) for i, j in enumerate(np.argmin(cost, axis=1))
            if cost[i, j] <= MATCH_RADIUS}


def _victim_at(graph: dict, person: int) -> tuple[int, str]:
    """The id and state of the map's victim node nearest the person."""
    states = {v['id']: v['state'] for v in graph['victims']}
    victims = [n for n in graph['nodes'] if n['kind'] == 'victim' and n['id'] in states]
    nearest = min(victims, key=lambda n: float(np.hypot(*(np.array(n['position'][:2])
                                                          - PERSONS[person]))))
    return nearest['id'], states[nearest['id']]


def _view_team(view: ViewRos) -> dict[str, tuple[str, bool]]:
    """What the view shows of each team robot: its link, and whether it has a position."""
    message, _ = view.node.store.team_message()
    return {r['robot']: (r['link'], r['position'] is not None) for r in message['robots']}


def test_two_robots_one_team_map_decisions_back_and_a_forged_packet_refused(
        tmp_path: Path) -> None:
    key = tmp_path / 'team.key'
    key.write_bytes(b'the team key of this test: 32 b!')
    nodes = _start(tmp_path, key)
    client = TestClient()
    base = MapperStatus(client, BASE)
    base.name = f'{BASE}/team_node'
    team: dict = {}
    views: list[ViewRos] = []

    def team_holds(persons: set[int]) -> bool:
        for n in nodes:  # a node that died says why at once, not at the timeout
            assert n.proc.poll() is None, n.output()[-3000:]
        team.clear()
        team.update(_graph(client, BASE))
        return _found(_reported(team), PERSONS) == persons

    try:
        # every person either robot found, one node each (B, seen by both, once)
        assert client.spin_until(lambda: team_holds({0, 1, 2}), 60.0), _reported(team)
        assert len(_reported(team)) == 3
        assert duplicate_reports(_reported(team), PERSONS, radius=MATCH_RADIUS) == 1.0
        base.wait(lambda st: st.values.get('forged') == '0'
                  and st.values.get('robot.robot_2.nodes', '0') != '0', 10.0,
                  'the base reporting both robots and no forgery')

        # csom view on the base: the team map, each robot's position and link
        view = ViewRos(ViewStore(), namespace=BASE)
        view.start()
        views.append(view)
        def drawn() -> int:
            shown = view.node.store.map_message()['map']
            return -1 if shown is None else len(shown['nodes'])

        assert client.spin_until(lambda: _view_team(view) == {
            'robot_1': ('connected', True), 'robot_2': ('connected', True)}
            and drawn() == len(team['nodes']), 20.0), (_view_team(view), drawn())
        robot_2 = next(r for r in view.node.store.team_message()[0]['robots']
                       if r['robot'] == 'robot_2')
        assert 5.5 <= robot_2['position']['x'] <= 6.5, robot_2  # its walk ended at 6 m

        # the operator discards C at the base: robot 2's map takes it, the team map keeps it
        c_team, _ = _victim_at(team, 2)
        res = client.call(SetVictimState, f'{BASE}/csom/map/set_victim_state',
                          SetVictimState.Request(victim_id=c_team, command=2))
        assert res.success, res.reason
        assert client.spin_until(lambda: _victim_at(_graph(client, '/robot_2'), 2)[1]
                                 == 'discarded', 30.0), 'robot 2 never took the discard'
        assert _victim_at(_graph(client, '/robot_1'), 1)[1] == 'active'  # robot 1 untouched
        assert client.spin_until(lambda: team_holds({0, 1}), 30.0), _reported(team)

        # a packet signed with another key, in robot_1's name: refused, counted, not applied
        forger = DeltaSender('robot_1', 4000, key=b'not the team key, but 32 bytes!!')
        forger.update(ConstructiveSOM(CsomParams(), datum=DATUM).state())
        pub = client.node.create_publisher(TeamPacket, f'{BASE}/team/in', TEAM_QOS)
        client.require(lambda: pub.get_subscription_count() >= 1, 10.0, 'the base to match')
        pub.publish(packet_message(TeamPacket, forger.due(0.0)[0]))
        base.wait(lambda st: st.values.get('forged') == '1'
                  and st.values.get('rejected.bad_tag') == '1', 20.0, 'the forgery counted')
        assert base.values['robot.robot_1.epoch'] != '4000'
        assert team_holds({0, 1})

        # robot 1 goes: the view says its link is silent, robot 2's (idle, its heartbeat)
        # stays connected
        nodes[1].stop()
        assert client.spin_until(lambda: _view_team(view) == {
            'robot_1': ('silent', True), 'robot_2': ('connected', True)}, 20.0), \
            _view_team(view)
    finally:
        for view in views:
            view.close()
        client.close()
        codes = {n.log.stem: n.stop() for n in reversed(nodes)}
    assert codes == dict.fromkeys(codes, 0), {n.log.stem: n.output()[-2000:] for n in nodes}


def _base(tmp: Path, log: str) -> NodeProcess:
    """A base of robot_1 alone, unsigned, with its map file (and so its autosave) in `tmp`."""
    return NodeProcess(Path(sys.executable).name, [
        '-m', 'csom_mapper.ros.team_node', '--ros-args', '-r', f'__ns:={BASE}',
        '-p', 'robots:=[robot_1]', '-p', f'map_file:={tmp / "team.json"}',
        '-p', 'ack_period:=0.5'], tmp / log)


def test_a_restarted_base_still_shows_a_discarded_victim_discarded(tmp_path: Path) -> None:
    """Robot 1 (this test, sending its map's deltas) reports A and B, then goes out of reach;
    the operator discards A at the base, and the base restarts: from its autosave it shows A
    discarded still, and sends the discard on to robot 1, whose map never took it."""
    client = TestClient()
    base = _base(tmp_path, 'base.log')
    decisions: list[tuple[int, str]] = []
    inbox = DecisionInbox('robot_1', None)

    def on_decisions(msg: TeamPacket) -> None:
        decisions.extend(inbox.take(packet_bytes(msg)) or ())

    client.node.create_subscription(TeamPacket, f'{BASE}/team/decisions', on_decisions,
                                    TEAM_QOS)
    pub = client.node.create_publisher(TeamPacket, f'{BASE}/team/in', TEAM_QOS)
    robot = _robot_map(0.0, 4.0, (0, 1))
    sender = DeltaSender('robot_1', 1)
    sender.update(robot.state())
    try:
        client.require(lambda: pub.get_subscription_count() >= 1, 20.0, 'the base to match')
        for packet in sender.due(0.0):
            pub.publish(packet_message(TeamPacket, packet))
        assert client.spin_until(lambda: _found(_reported(_graph(client, BASE)), PERSONS)
                                 == {0, 1}, 30.0)
        a_team, _ = _victim_at(_graph(client, BASE), 0)
        res = client.call(SetVictimState, f'{BASE}/csom/map/set_victim_state',
                          SetVictimState.Request(victim_id=a_team, command=2))
        assert res.success, res.reason
        assert client.spin_until(lambda: decisions, 10.0), 'the base never sent the discard'
        assert base.stop() == 0, base.output()
        decisions.clear()

        base = _base(tmp_path, 'base_again.log')
        assert client.spin_until(lambda: _found(_reported(_graph(client, BASE)), PERSONS)
                                 == {1}, 30.0), _reported(_graph(client, BASE))
        assert _victim_at(_graph(client, BASE), 0)[1] == 'discarded'
        assert 'restored the base from' in base.output()
        a_robot = min(robot.shown_victims(), key=lambda i: float(np.hypot(
            *(np.array(robot.node(i).position[:2]) - PERSONS[0]))))
        assert client.spin_until(lambda: (a_robot, 'discard') in decisions, 10.0), decisions
        assert robot.victim(a_robot).state.value == 'active'  # robot 1 never took it
    finally:
        client.close()
        code = base.stop()
    assert code == 0, base.output()


def test_a_robot_stopping_sends_its_last_delta(tmp_path: Path) -> None:
    """A mapper in team mode whose next delta is ten minutes away: stopped cleanly, it sends
    its map's last delta before it goes, and the base holds its map (A and B)."""
    client = TestClient()
    base = _base(tmp_path, 'base.log')
    status = MapperStatus(client, BASE)
    status.name = f'{BASE}/team_node'
    robot = _robot_map(0.0, 4.0, (0, 1))
    save_som(robot, tmp_path / 'robot_1.json')
    mapper = NodeProcess('mapper_node', [
        '--ros-args', '--params-file', str(REPO / 'config' / 'mapper.yaml'),
        '-r', '__ns:=/robot_1', '-p', f'map_file:={tmp_path / "robot_1.json"}',
        '-p', 'team:=true', '-p', 'team_period:=600.0',
        '-r', f'team/out:={BASE}/team/in', '-r', f'team/ack:={BASE}/team/ack',
        '-r', f'team/decisions:={BASE}/team/decisions'], tmp_path / 'robot_1.log')
    try:
        status.wait(lambda st: st.values.get('robot.robot_1.link') == 'never heard', 20.0,
                    'the base up, robot 1 never heard')
        robot_status = MapperStatus(client, '/robot_1')
        robot_status.wait(lambda st: st.values.get('team.readers') == '1', 20.0,
                          "robot 1's packets matched with the base's reader")
        assert mapper.stop() == 0, mapper.output()
        assert 'the last delta: ' in mapper.output()
        status.wait(lambda st: st.values.get('robot.robot_1.nodes') == str(len(robot)), 20.0,
                    "robot 1's map at the base")
        assert _found(_reported(_graph(client, BASE)), PERSONS) == {0, 1}
    finally:
        client.close()
        codes = (mapper.stop(), base.stop())
    assert codes == (0, 0), base.output()[-2000:] + mapper.output()[-2000:]
