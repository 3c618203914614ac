"""`csom view` without a browser and without DDS: the page's JSON, its assets, the server's
answers to bad commands, several WebSocket tabs, and the command line's refusals."""

from __future__ import annotations

import asyncio
import json
import math
import re
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import pytest
from aiohttp import WSMsgType
from aiohttp.test_utils import TestClient, TestServer
from ros_harness import ros_env
from test_victim_ops import DATUM, four_victims

from csom_mapper.core.errors import VictimError
from csom_mapper.core.victims import VictimState, command_applied
from csom_mapper.formats.mapfile import som_to_dict
from csom_mapper.view.model import DiagnosticRates, ViewStore, ground_truth_view, map_view
from csom_mapper.view.server import ASSETS, create_app
from msg_defs.markers import Box, VictimShape, build_ground_truth_markers
from msg_defs.parsers import parse_ground_truth_markers
from msg_defs.types import RosbagsTypes, jazzy_typestore

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
STATIC = REPO / 'csom_mapper' / 'view' / 'static'
SVG_NS = 'http://www.w3.org/2000/svg'


class Unreachable:
    """The backend of a server whose requests must never reach the mapper: a call fails the
    test (a bad id is refused before anything is sent)."""

    def command(self, node_id: int, command: str) -> Any:
        raise AssertionError(f'{command} {node_id} reached the backend')

    def fetch(self, what: str) -> Any:
        raise AssertionError(f'fetch {what} reached the backend')


def store_with_map(*, discard: int | None = None) -> ViewStore:
    som = four_victims()
    if discard is not None:
        som.victim_command(discard, 'discard')
    store = ViewStore()
    store.set_graph(som_to_dict(som))
    return store


def serve(store: ViewStore, test: Callable[[TestClient[Any, Any]], Awaitable[None]]) -> None:
    """Run `test` against the app over `store` on a real socket of 127.0.0.1."""
    async def main() -> None:
        async with TestClient(TestServer(create_app(store, Unreachable()),
                                         host='127.0.0.1')) as client:
            await test(client)

    asyncio.run(main())


# ------------------------------------------------------------------------- the model


def test_map_view_has_every_node_edge_and_victim_with_its_route() -> None:
    """Nodes, edges (trusted flagged) and each victim with its state and its route from the
    entrance, as the core computes it."""
    som = four_victims()
    som.victim_command(5, 'discard')
    view = map_view(som)
    assert [n[0] for n in view['nodes']] == [n.id for n in som.nodes]
    assert {n[0]: n[1] for n in view['nodes']} == {**{i: 'w' for i in range(4)},
                                                   **{i: 'v' for i in range(4, 8)}}
    assert len(view['edges']) == len(som.edges)
    assert sum(trusted for *_, trusted in view['edges']) == len(som.trusted_edges())
    victims = {v['id']: v for v in view['victims']}
    assert sorted(victims) == [4, 5, 6, 7]
    assert victims[5]['state'] == 'discarded' and victims[5]['route'] is None
    route = som.route_to_victim(4)
    assert route is not None and victims[4]['route'] == route
    assert victims[4]['route_m'] == pytest.approx(som.route_length(route), abs=0.01)
    assert view['counts']['nodes'] == 8 and view['datum'] == list(DATUM)


def test_ground_truth_view_draws_rotated_footprints() -> None:
    """The sim's MarkerArray, parsed as the node parses it: a box turned 90 degrees has its
    long side along y; victims, decoys and the entrance come through."""
    T = RosbagsTypes(jazzy_typestore())
    msg = build_ground_truth_markers(
        T, 0, [Box((1.0, 2.0, 0.5), (2.0, 0.2, 1.0), math.pi / 2)],
        [VictimShape((3.0, 1.0, 0.25), 0.1, 0.5)], (0.0, 0.0, 0.0),
        decoys=[VictimShape((5.0, 5.0, 0.2), 0.15, 0.4)])
    view = ground_truth_view(parse_ground_truth_markers(msg))
    [corners] = view['obstacles']
    xs, ys = [c[0] for c in corners], [c[1] for c in corners]
    assert max(xs) - min(xs) == pytest.approx(0.2, abs=1e-3)
    assert max(ys) - min(ys) == pytest.approx(2.0, abs=1e-3)
    assert view['victims'] == [[3.0, 1.0, 0.1]]
    assert view['decoys'] == [{'circle': [5.0, 5.0, 0.15]}]
    assert view['entrance'] == [0.0, 0.0]


def test_rates_are_messages_per_second_between_two_statuses() -> None:
    """100 more range messages in 2 s is 50/s; a channel that did not move is 0."""
    rates = DiagnosticRates()
    assert rates.update({'received.range': '10', 'received.gps': '4', 'nodes': '3'}, 1.0) == {}
    assert rates.update({'received.range': '110', 'received.gps': '4'}, 3.0) == {
        'gps': 0.0, 'range': 50.0}


def test_trail_grows_by_steps_and_restarts_when_time_goes_back() -> None:
    """A pose closer than the step to the last point adds none; an older stamp starts a new
    trail (a new epoch, so every tab takes it whole)."""
    store = ViewStore()
    for k in range(10):
        store.set_pose(0.01 * k, 0.0, 0.0, float(k))  # 9 cm in all: points at 0, 5 cm
    store.set_pose(1.0, 0.0, 0.0, 10.0)
    live, sent = store.live_message()
    assert live['trail']['points'] == [[0.0, 0.0], [0.05, 0.0], [1.0, 0.0]] and sent == (0, 3)
    store.set_pose(2.0, 0.0, 0.0, 11.0)
    live, sent = store.live_message(sent)
    assert live['trail'] == {'epoch': 0, 'from': 3, 'points': [[2.0, 0.0]]}
    store.set_pose(0.0, 0.0, 0.0, 0.5)  # the sim started again
    live, _ = store.live_message(sent)
    assert live['trail'] == {'epoch': 1, 'from': 0, 'points': [[0.0, 0.0]]}


def test_command_applied_is_what_csom_victim_waits_for() -> None:
    """confirm: confirmed; discard: discarded; reset: neither; an unknown command: refused."""
    assert command_applied(VictimState.CONFIRMED, 'confirm')
    assert not command_applied(VictimState.ACTIVE, 'confirm')
    assert command_applied(VictimState.DISCARDED, 'discard')
    assert command_applied(VictimState.INACTIVE, 'reset')
    assert not command_applied(VictimState.CONFIRMED, 'reset')
    with pytest.raises(VictimError, match='unknown victim command'):
        command_applied(VictimState.ACTIVE, 'promote')


# ------------------------------------------------------------------------- the server


def test_state_endpoint_is_the_map_and_the_live_state() -> None:
    """GET /api/state: the map message (victims with routes) and the live one."""
    async def check(client: TestClient[Any, Any]) -> None:
        res = await client.get('/api/state')
        assert res.status == 200
        state = await res.json()
        victims = {v['id']: v for v in state['map']['map']['victims']}
        assert sorted(victims) == [4, 5, 6, 7] and victims[6]['state'] == 'active'
        assert state['map']['truth'] is None and state['live']['pose'] is None
        assert state['live']['mapper']['answering'] is True

    serve(store_with_map(), check)


def test_every_asset_the_page_names_is_served_from_the_package() -> None:
    """The page's script and style come from the server; nothing names another host (no
    CDN: the view works with no internet); an unknown asset is 404."""
    texts = {name: (STATIC / name).read_text() for name in ASSETS}
    for name, text in texts.items():
        external = [u for u in re.findall(r'(?:https?:)?//[\w.-]+[^\s\'"`)]*', text)
                    if u != SVG_NS]
        assert not external, f'{name} names {external}'
    local = re.findall(r'(?:src|href)="([^"]+)"', texts['index.html'])
    assert '/static/view.js' in local and '/static/view.css' in local
    assert sorted(p.name for p in STATIC.iterdir()) == sorted(ASSETS)

    async def check(client: TestClient[Any, Any]) -> None:
        for path in [p for p in local if p.startswith('/static/')] + ['/']:
            res = await client.get(path)
            assert res.status == 200, path
            body = await res.text()
            name = path.rsplit('/', 1)[-1] or 'index.html'
            assert body == texts[name]
            assert res.content_type == ASSETS[name]
        assert (await client.get('/static/secret.py')).status == 404
        assert (await client.get('/static/..%2Fserver.py')).status == 404

    serve(store_with_map(), check)


@pytest.mark.parametrize(('path', 'status', 'error'), [
    ('/api/victims/99/discard', 404, 'no node with id 99'),
    ('/api/victims/1/discard', 404, 'node 1 is a waypoint, not a victim'),
    ('/api/victims/v4/discard', 404, "no node with id 'v4'"),
    ('/api/victims/4/promote', 400, "unknown victim command 'promote'"),
])
def test_a_bad_command_is_refused_with_the_cores_reason(path: str, status: int,
                                                        error: str) -> None:
    """An id that is no victim or an unknown command: one line in JSON, nothing sent."""
    async def check(client: TestClient[Any, Any]) -> None:
        res = await client.post(path)
        assert res.status == status
        answer = await res.json()
        assert answer['ok'] is False and answer['error'].startswith(error)

    serve(store_with_map(), check)


def test_a_repeated_command_changes_nothing_and_sends_nothing() -> None:
    """Discarding a discarded victim: 200, 'nothing changed', as csom victim says it."""
    async def check(client: TestClient[Any, Any]) -> None:
        res = await client.post('/api/victims/5/discard')
        assert res.status == 200
        assert await res.json() == {
            'ok': True, 'changed': False, 'id': 5, 'state': 'discarded',
            'text': 'victim 5 is discarded already: nothing changed'}

    serve(store_with_map(discard=5), check)


def test_another_sites_page_cannot_command_or_listen() -> None:
    """A command or a WebSocket with the Origin of another site: 403, nothing sent; the
    page's own origin passes."""
    async def check(client: TestClient[Any, Any]) -> None:
        evil = {'Origin': 'http://attacker.example'}
        res = await client.post('/api/victims/4/discard', headers=evil)
        assert res.status == 403 and 'attacker.example' in (await res.json())['error']
        assert (await client.get('/api/ws', headers=evil)).status == 403
        own = {'Origin': f'http://{client.host}:{client.port}'}
        res = await client.post('/api/victims/99/discard', headers=own)
        assert res.status == 404  # past the origin check, refused as no victim

    serve(store_with_map(), check)


def test_a_token_guards_every_request_and_websocket() -> None:
    """With a token: the page, the state, a command and a WebSocket without it are refused
    (401, one line saying so, nothing sent); a wrong token is refused; the token in the
    address sets the cookie (named by the port) and sends the browser on to the address
    without it, whose page, requests and WebSocket the cookie then carries; a Bearer header
    is served."""
    token = 'T0ken-for-the-base-station'

    async def main() -> None:
        app = create_app(store_with_map(), Unreachable(), token=token)
        async with TestClient(TestServer(app, host='127.0.0.1')) as client:
            for path in ('/', '/api/state', '/static/view.js', '/download/map.json'):
                res = await client.get(path)
                assert res.status == 401, path
                assert (await res.text()).count('\n') == 1
                assert res.headers['WWW-Authenticate'].startswith('Bearer')
            assert (await client.post('/api/victims/99/discard')).status == 401
            assert (await client.get('/api/ws')).status == 401
            assert (await client.get('/api/state?token=' + token[:-1] + 'x')).status == 401
            bad = {'Authorization': 'Bearer ' + token.upper()}
            assert (await client.get('/api/state', headers=bad)).status == 401
            good = {'Authorization': f'Bearer {token}'}
            assert (await client.get('/api/state', headers=good)).status == 200
            cookie = f'csom_view_token_{client.port}'
            assert cookie not in client.session.cookie_jar.filter_cookies(client.make_url('/'))
            res = await client.get('/?token=' + token + '&x=1', allow_redirects=False)
            assert res.status == 303 and res.headers['Location'] == '/?x=1'
            assert res.headers['Set-Cookie'].startswith(f'{cookie}=')
            assert 'HttpOnly' in res.headers['Set-Cookie']
            assert 'SameSite=Strict' in res.headers['Set-Cookie']
            assert (await client.get('/')).status == 200  # the cookie now
            assert (await client.get('/api/state')).status == 200
            res = await client.post('/api/victims/99/discard')
            assert res.status == 404  # past the token, refused as no victim
            ws = await client.ws_connect('/api/ws')
            first = await ws.receive(timeout=10)
            assert first.type is WSMsgType.TEXT and json.loads(first.data)['type'] == 'map'
            await ws.close()

    asyncio.run(main())


def test_a_view_open_to_the_network_makes_its_token_and_a_bad_token_file_is_refused(
        tmp_path: Path) -> None:
    """Bound to a network address without a token file the view makes a token (printed once,
    in the address); on loopback it needs none; a token file that is missing, empty, short or
    spaced is one line, exit 2, before anything is bound."""
    from csom_mapper.cli.view_cmd import ViewError, view_token

    made, fresh = view_token('0.0.0.0', None)
    assert fresh and made is not None and len(made) >= 32
    assert view_token('0.0.0.0', None)[0] != made
    assert view_token('127.0.0.1', None) == (None, False)
    assert view_token('::1', None) == (None, False)
    (tmp_path / 'short').write_text('abc\n', encoding='utf-8')
    (tmp_path / 'spaced').write_text('a token with spaces in it\n', encoding='utf-8')
    (tmp_path / 'empty').write_text('', encoding='utf-8')
    for name in ('short', 'spaced', 'empty', 'missing'):
        with pytest.raises(ViewError, match='--token-file'):
            view_token('0.0.0.0', str(tmp_path / name))
    one_line_error(view_cli('--port', '0', '--token-file', str(tmp_path / 'short')),
                   'must be a token of at least 16 characters')


def test_a_command_before_any_map_is_503() -> None:
    """No map from the mapper yet: the page is told so."""
    async def check(client: TestClient[Any, Any]) -> None:
        res = await client.post('/api/victims/4/confirm')
        assert res.status == 503
        assert (await res.json())['error'] == 'no map from the mapper yet'

    serve(ViewStore(), check)


def test_every_tab_gets_the_map_and_each_change() -> None:
    """Three WebSockets at once: each gets the map and the live state first, and the next map
    when it changes."""
    store = store_with_map()

    async def next_of(ws: Any, kind: str) -> dict[str, Any]:
        while True:
            msg = await asyncio.wait_for(ws.receive(), 30.0)
            assert msg.type == WSMsgType.TEXT, msg
            data = json.loads(msg.data)
            if data['type'] == kind:
                return dict(data)

    async def check(client: TestClient[Any, Any]) -> None:
        tabs = [await client.ws_connect('/api/ws') for _ in range(3)]
        firsts = [await next_of(ws, 'map') for ws in tabs]
        assert {m['version'] for m in firsts} == {store.map_version}
        assert all(len(m['map']['victims']) == 4 for m in firsts)
        for ws in tabs:
            assert (await next_of(ws, 'live'))['mapper']['answering'] is True
        som = four_victims()
        som.victim_command(6, 'confirm')
        store.set_graph(som_to_dict(som))
        for ws in tabs:
            update = await next_of(ws, 'map')
            states = {v['id']: v['state'] for v in update['map']['victims']}
            assert states[6] == 'confirmed'
        for ws in tabs:
            await ws.close()

    serve(store, check)


# ------------------------------------------------------------------------- the command line


def view_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'csom_mapper.cli', 'view', *args],
                          capture_output=True, text=True, timeout=60, check=False)


def one_line_error(result: subprocess.CompletedProcess[str], text: str) -> None:
    assert result.returncode == 2, result
    assert 'Traceback' not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert text in lines[-1], result.stderr
    # argparse's usage may come first; the error itself is one line
    assert len([line for line in lines if line.startswith('csom view:')]) == 1, result.stderr


@pytest.mark.parametrize(('args', 'text'), [
    (['--host', 'base-station.example'], "--host 'base-station.example' is no IP address"),
    (['--host', '192.0.2.1', '--port', '0'], '192.0.2.1 is no address of this machine'),
    (['--port', '70000'], 'port 70000 is outside 0..65535'),
    (['--port', 'http'], "not a port number: 'http'"),
    (['--period', '0'], '0 s is outside 0.05..60 s'),
    (['--domain-id', '300'], 'domain id 300 is outside 0..232'),
    (['--port', '0', '-n', 'not a name!'], "cannot join ROS with namespace 'not a name!'"),
])
def test_bad_options_are_one_line_and_exit_2(args: list[str], text: str) -> None:
    """A name, an address of another machine, a port out of range, a namespace or domain
    ROS cannot use: one line, no traceback."""
    one_line_error(view_cli(*args), text)


def test_a_domain_id_dds_cannot_use_is_one_line_and_exit_2() -> None:
    """ROS_DOMAIN_ID=250 in the environment: said before Fast DDS would end the process."""
    result = subprocess.run([sys.executable, '-m', 'csom_mapper.cli', 'view', '--port', '0'],
                            capture_output=True, text=True, timeout=60, check=False,
                            env={**ros_env(), 'ROS_DOMAIN_ID': '250'})
    one_line_error(result, 'ROS_DOMAIN_ID: domain id 250 is outside 0..232')


def test_a_port_in_use_is_one_line_and_exit_2() -> None:
    """Another server on the port: said so, with the way out."""
    with socket.create_server(('127.0.0.1', 0)) as taken:
        port = taken.getsockname()[1]
        result = view_cli('--port', str(port))
    one_line_error(result, f'port {port} on 127.0.0.1 is in use')


def test_launch_refuses_a_view_port_in_use_before_starting_nodes() -> None:
    """`csom launch --view` checks the view's port first: no node starts."""
    with socket.create_server(('127.0.0.1', 0)) as taken:
        port = taken.getsockname()[1]
        result = subprocess.run([sys.executable, '-m', 'csom_mapper.cli', 'launch', '--view',
                                 '--view-port', str(port)], capture_output=True, text=True,
                                timeout=60, check=False)
    assert result.returncode != 0 and 'Traceback' not in result.stderr
    assert f'csom launch: port {port} on 127.0.0.1 is in use' in result.stderr
    assert '--view-port' in result.stderr and 'ROS_DOMAIN_ID' not in result.stdout


def test_sigterm_stops_the_view_cleanly_with_no_mapper_around(tmp_path: Path) -> None:
    """The one test here that joins DDS (this run's domain, no mapper in NS): the view serves
    behind the token of its --token-file (refused without it, served with it) and says the
    mapper is not heard; SIGTERM stops it with exit 0, no traceback."""
    from test_view_browser import start, url_in  # its child-output reader

    token = 'k' * 20 + '-view'
    (tmp_path / 'token').write_text(token + '\n', encoding='utf-8')
    view = start(['view', '-n', '/nobody_here', '--port', '0', '--token-file',
                  str(tmp_path / 'token')], ros_env())
    try:
        line = view.wait_for('csom view: http://127.0.0.1:', 60.0)
        assert ', token required,' in line and token not in line
        url = url_in(line)
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(url + 'api/state', timeout=30)
        assert refused.value.code == 401
        assert b'needs its token' in refused.value.read()
        ask = urllib.request.Request(url + 'api/state',
                                     headers={'Authorization': f'Bearer {token}'})
        with urllib.request.urlopen(ask, timeout=30) as res:
            state = json.load(res)
        assert state['live']['mapper'] == {'answering': False, 'last_answer_s': None}
        assert state['live']['source']['namespace'] == '/nobody_here'
        view.proc.send_signal(signal.SIGTERM)
        assert view.proc.wait(30) == 0
    finally:
        view.stop()
    assert view.lines[-1] == 'csom view: stopped' and 'Traceback' not in view.text()
