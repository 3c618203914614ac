"""`csom view` on a team's base, without a browser and without DDS: the base's /diagnostics
read as each robot's link, each robot's trail sent to a tab a piece at a time, and the
`team` message a tab gets beside the live one only when the view is on a base."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from aiohttp import WSMsgType
from aiohttp.test_utils import TestClient, TestServer
from test_view_web import Unreachable, store_with_map

from csom_mapper.view.model import ViewStore, team_links
from csom_mapper.view.server import create_app

#: What team_node's status holds of two robots: one heard 0.4 s ago, one silent for 12 s,
#: one never heard (the values of csom_mapper/ros/team_node.py's _publish_diagnostics).
BASE_VALUES = {
    'received.applied': '31', 'nodes': '40', 'victims': '3', 'shown_victims': '3',
    'edges': '52', 'robot.robot_1.nodes': '25', 'robot.robot_1.epoch': '2',
    'robot.robot_1.applied': '17', 'robot.robot_1.link': 'connected',
    'robot.robot_1.silent_s': '0.4', 'robot.robot_2.nodes': '20',
    'robot.robot_2.link': 'silent', 'robot.robot_2.silent_s': '12.03',
    'robot.robot_3.nodes': '0', 'robot.robot_3.link': 'never heard',
    'robot.robot_3.silent_s': ''}


def test_the_bases_status_is_each_robots_link() -> None:
    assert team_links(BASE_VALUES) == {
        'robot_1': {'link': 'connected', 'silent_s': 0.4, 'nodes': 25},
        'robot_2': {'link': 'silent', 'silent_s': 12.0, 'nodes': 20},
        'robot_3': {'link': 'never heard', 'silent_s': None, 'nodes': 0}}
    # a robot's own mapper names no robots: no team, the single-robot view
    assert team_links({'nodes': '4', 'received.range': '10', 'held': '0'}) == {}


def test_a_base_status_keeps_the_size_the_page_counts_itself() -> None:
    """The base counts no waypoints: the page then counts the map it draws (no half size)."""
    store = ViewStore()
    store.set_diagnostics('OK', 'team map', BASE_VALUES, 1.0)
    assert store.status['size'] == {}
    store.set_diagnostics('OK', 'a robot', {'nodes': '4', 'waypoints': '3', 'victims': '1',
                                            'edges': '3', 'trusted_edges': '2'}, 2.0)
    assert store.status['size'] == {'nodes': 4, 'waypoints': 3, 'victims': 1, 'edges': 3,
                                    'trusted_edges': 2}


def test_each_robots_trail_goes_to_a_tab_a_piece_at_a_time() -> None:
    store = ViewStore()
    assert not store.has_team()
    store.set_team(team_links(BASE_VALUES))
    for k, x in enumerate((0.0, 0.02, 1.0)):
        store.set_robot_position('robot_1', x, 0.0, float(k))
    store.set_robot_position('robot_2', 5.0, 1.0, 0.0)
    message, sent = store.team_message()
    robots = {r['robot']: r for r in message['robots']}
    assert [r['robot'] for r in message['robots']] == ['robot_1', 'robot_2', 'robot_3']
    assert robots['robot_1']['trail'] == {'epoch': 0, 'from': 0,
                                          'points': [[0.0, 0.0], [1.0, 0.0]]}
    assert robots['robot_1']['position'] == {'x': 1.0, 'y': 0.0}
    assert robots['robot_2']['link'] == 'silent' and robots['robot_2']['silent_s'] == 12.0
    assert robots['robot_3']['position'] is None and robots['robot_3']['trail']['points'] == []
    assert sent == {'robot_1': (0, 2), 'robot_2': (0, 1), 'robot_3': (0, 0)}
    store.set_robot_position('robot_1', 2.0, 0.0, 3.0)
    message, sent = store.team_message(sent)
    robots = {r['robot']: r for r in message['robots']}
    assert robots['robot_1']['trail'] == {'epoch': 0, 'from': 2, 'points': [[2.0, 0.0]]}
    assert robots['robot_2']['trail'] == {'epoch': 0, 'from': 1, 'points': []}
    store.set_robot_position('robot_1', 0.0, 0.0, 1.0)  # time went back: a restarted sim
    message, _ = store.team_message(sent)
    assert message['robots'][0]['trail'] == {'epoch': 1, 'from': 0, 'points': [[0.0, 0.0]]}


async def _kinds(client: TestClient[Any, Any], until: set[str]) -> dict[str, dict[str, Any]]:
    """The first message of each kind a new tab gets, until it has those of `until`."""
    ws = await client.ws_connect('/api/ws')
    first: dict[str, dict[str, Any]] = {}
    try:
        while not until <= set(first):
            msg = await asyncio.wait_for(ws.receive(), 30.0)
            assert msg.type == WSMsgType.TEXT, msg
            data = json.loads(msg.data)
            first.setdefault(data['type'], data)
    finally:
        await ws.close()
    return first


def _serve(store: ViewStore, test: Any) -> None:
    async def main() -> None:
        async with TestClient(TestServer(create_app(store, Unreachable()),
                                         host='127.0.0.1')) as client:
            await test(client)

    asyncio.run(main())


def test_a_tab_on_a_base_gets_the_team_and_a_tab_on_a_robot_does_not() -> None:
    store = store_with_map()
    store.set_team(team_links(BASE_VALUES))
    store.set_robot_position('robot_2', 5.0, 1.0, 0.0)

    async def on_base(client: TestClient[Any, Any]) -> None:
        first = await _kinds(client, {'map', 'live', 'team'})
        robots = {r['robot']: r for r in first['team']['robots']}
        assert robots['robot_2']['trail']['points'] == [[5.0, 1.0]]
        assert robots['robot_1']['link'] == 'connected'
        state = await (await client.get('/api/state')).json()
        assert [r['robot'] for r in state['team']['robots']] == ['robot_1', 'robot_2',
                                                                  'robot_3']

    _serve(store, on_base)

    single = store_with_map()

    async def on_robot(client: TestClient[Any, Any]) -> None:
        ws = await client.ws_connect('/api/ws')
        kinds = []
        while len(kinds) < 2:  # the map and the live state, as before
            msg = await asyncio.wait_for(ws.receive(), 30.0)
            kinds.append(json.loads(msg.data)['type'])
        single.set_pose(1.0, 0.0, 0.0, 1.0)  # another live message: still no team one
        kinds.append(json.loads((await asyncio.wait_for(ws.receive(), 30.0)).data)['type'])
        await ws.close()
        assert kinds == ['map', 'live', 'live']
        state = await (await client.get('/api/state')).json()
        assert state['team']['robots'] == []

    _serve(single, on_robot)
