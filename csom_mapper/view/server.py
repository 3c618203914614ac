"""The web server of `csom view`: the page, its assets, the live state, commands, downloads.

aiohttp (a well-kept asyncio HTTP server with WebSockets built in, one dependency, no
framework around it) serves:

- `/` the page and `/static/<file>` its script and style, read from the package (package
  data: `csom_mapper/view/static/`), so the page works with no internet;
- `/api/state` everything the page shows, as JSON (what the tests without a browser read);
- `/api/ws` a WebSocket per tab: a `map` message whenever the map or the ground truth
  changed, a `live` message (pose, the new trail points, the mapper's status) at most every
  `PUSH_S`, and beside it, on a team's base, a `team` message (each robot's link, position
  and the new points of its trail). A WebSocket, not an EventSource: browsers hold at most
  six HTTP/1.1 connections per host, and an EventSource per tab would use them up at six
  tabs, while WebSockets have a pool of their own;
- `POST /api/victims/<id>/<command>` the operator's confirm, discard, reset: tried on the
  map's copy first (ViewStore.try_command; 404 with the core's reason for an id that is no
  victim, 400 for an unknown command, 200 'nothing changed' for a repeat), then handed to the
  backend, which sends it the way `csom victim` does and answers once the mapper shows it
  (409 with the mapper's reason when it refuses);
- `/download/<file>` the map file (map.json), its Nav2 route graph (map.geojson) and the
  report for responders (report.json, victims.csv, victims.geojson, victims.md), fetched
  from the mapper when asked (csom/map/get_map where served, else csom/get_graph;
  csom/get_report).

On 127.0.0.1 there is no login: only this machine reaches the port. Bound to any other
address (the base station's laptop on the team's network) the view requires a token
(`create_app(..., token=...)`; `csom view` makes one at start and prints it once, or reads it
from `--token-file`): every request and every WebSocket without it is refused (401, with one
line saying so). The token comes as `?token=...` in the address the operator opens (the
answer sets it as a cookie named by the port, HttpOnly and SameSite=Strict, and sends the
browser on to the address without it, so the page's own requests and its WebSocket carry it
and the address bar does not), as the cookie, or as `Authorization: Bearer ...` for scripts;
it is compared in constant time. Over plain HTTP the token crosses the network in clear: on
an untrusted network put the view behind TLS (a reverse proxy). A command or a WebSocket
whose Origin header names another site is refused (403) too, so a web page open in the
operator's browser cannot use the view.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import hmac
import json
from collections.abc import Awaitable, Callable
from importlib import resources
from typing import Any, Final, Protocol
from urllib.parse import urlsplit

from aiohttp import WSCloseCode, web

from csom_mapper.core.errors import VictimError
from csom_mapper.core.victims import COMMANDS
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.mapfile import encode_map, som_from_dict
from csom_mapper.formats.report import report_csv, report_geojson, report_markdown
from csom_mapper.formats.route_graph import route_graph_dict
from csom_mapper.view import MIN_TOKEN_LENGTH
from csom_mapper.view.model import BackendError, RefusedError, TeamTrails, ViewStore

__all__ = ['ASSETS', 'MIN_TOKEN_LENGTH', 'PUSH_S', 'TOKEN_COOKIE', 'Backend', 'BackendError',
           'cookie_name', 'create_app']

PUSH_S: Final = 0.2  # the shortest time between two messages to one tab
KEEPALIVE_S: Final = 10.0  # a live message at least this often, so a tab sees the view is up
#: The page's files: name -> content type. Nothing else is served from the package.
ASSETS: Final = {'index.html': 'text/html', 'view.js': 'text/javascript',
                 'view.css': 'text/css'}
TOKEN_COOKIE: Final = 'csom_view_token'
_DONE: Final = {'confirm': 'confirmed', 'discard': 'discarded', 'reset': 'reset'}
_DOWNLOADS: Final = {'map.json': 'application/json', 'map.geojson': 'application/geo+json',
                     'report.json': 'application/json', 'victims.csv': 'text/csv',
                     'victims.geojson': 'application/geo+json', 'victims.md': 'text/markdown'}


class Backend(Protocol):
    """What the server asks of the ROS side; the futures finish in the ROS thread."""

    def command(self, node_id: int, command: str) -> concurrent.futures.Future[str]:
        """Send an operator's command; the future's result is the node's state after it."""

    def fetch(self, what: str) -> concurrent.futures.Future[dict[str, Any]]:
        """A fresh 'graph' (csom/get_graph) or 'report' (csom/get_report) from the mapper."""


class _Pusher:
    """Wakes every tab's WebSocket task when the store changes (from any thread)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.event = asyncio.Event()

    def poke(self) -> None:
        """Called by the store's writer, in its thread."""
        if not self.loop.is_closed():
            self.loop.call_soon_threadsafe(self._wake)

    def _wake(self) -> None:
        self.event.set()
        self.event = asyncio.Event()


_STORE: Final = web.AppKey('store', ViewStore)
_BACKEND: Final = web.AppKey('backend', Backend)
_PUSHER: Final = web.AppKey('pusher', _Pusher)
_SOCKETS: Final[web.AppKey[set[web.WebSocketResponse]]] = web.AppKey('sockets')


def create_app(store: ViewStore, backend: Backend, *,
               token: str | None = None) -> web.Application:
    """The application over `store`, sending commands and fetching downloads via `backend`;
    with `token`, every request must carry it (the module docstring says how)."""
    if token is not None and len(token) < MIN_TOKEN_LENGTH:
        raise ValueError(f'a view token must have at least {MIN_TOKEN_LENGTH} characters')
    app = web.Application(middlewares=[_token_check(token)] if token is not None else [])
    app[_STORE] = store
    app[_BACKEND] = backend
    app[_SOCKETS] = set()
    app.router.add_get('/', _index)
    app.router.add_get('/static/{name}', _asset)
    app.router.add_get('/api/state', _state)
    app.router.add_get('/api/ws', _websocket)
    app.router.add_post('/api/victims/{node_id}/{command}', _command)
    app.router.add_get('/download/{name}', _download)
    app.on_startup.append(_start_pusher)
    app.on_shutdown.append(_close_sockets)
    return app


Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]


def cookie_name(request: web.Request) -> str:
    """The token's cookie for this server: named by its port, as browsers keep one cookie
    jar per host whatever the port (two views on one laptop must not share one)."""
    return f'{TOKEN_COOKIE}_{request.url.port or 0}'


def _token_check(token: str) -> Any:
    """The middleware that refuses a request without `token` (401); the token in the
    address of a GET is set as the cookie and the browser sent on to the address without it
    (303), so that it stays out of the address bar and the history."""
    expected = token.encode()

    def matches(given: str | None) -> bool:
        """Whether `given` is the token (compared in constant time)."""
        try:
            return given is not None and hmac.compare_digest(given.encode(), expected)
        except UnicodeEncodeError:  # a lone surrogate from a garbled header
            return False

    @web.middleware
    async def check(request: web.Request, handler: Handler) -> web.StreamResponse:
        """Let a request with the token through; refuse every other."""
        bearer = request.headers.get('Authorization', '')
        in_query = matches(request.query.get('token'))
        if not (in_query or matches(request.cookies.get(cookie_name(request)))
                or (bearer.startswith('Bearer ') and matches(bearer[7:].strip()))):
            raise web.HTTPUnauthorized(
                text='csom view: this view needs its token: open the address csom view '
                     'printed at start (with ?token=...), or send Authorization: Bearer TOKEN\n',
                headers={'WWW-Authenticate': 'Bearer realm="csom view"'})
        if in_query and request.method == 'GET':
            query = {k: v for k, v in request.query.items() if k != 'token'}
            away = web.HTTPSeeOther(location=str(request.rel_url.with_query(query)))
            away.set_cookie(cookie_name(request), token, httponly=True, samesite='Strict',
                            path='/')
            raise away
        return await handler(request)

    return check


async def _start_pusher(app: web.Application) -> None:
    pusher = _Pusher(asyncio.get_running_loop())
    app[_PUSHER] = pusher
    app[_STORE].listen(pusher.poke)


async def _close_sockets(app: web.Application) -> None:
    sockets = app[_SOCKETS]
    for ws in list(sockets):
        await ws.close(code=WSCloseCode.GOING_AWAY, message=b'csom view stopped')


def _read_asset(name: str) -> bytes:
    return (resources.files('csom_mapper.view') / 'static' / name).read_bytes()


async def _index(_request: web.Request) -> web.Response:
    return web.Response(body=_read_asset('index.html'), content_type='text/html',
                        charset='utf-8', headers={'Cache-Control': 'no-cache'})


async def _asset(request: web.Request) -> web.Response:
    name = request.match_info['name']
    if name not in ASSETS:
        raise web.HTTPNotFound(text=f'no asset {name!r}')
    return web.Response(body=_read_asset(name), content_type=ASSETS[name], charset='utf-8',
                        headers={'Cache-Control': 'no-cache'})


async def _state(request: web.Request) -> web.Response:
    return web.json_response(request.app[_STORE].snapshot())


def _same_origin(request: web.Request) -> None:
    """403 for a request that another site's page makes (its Origin is not this server)."""
    origin = request.headers.get('Origin')
    if origin is not None and urlsplit(origin).netloc != request.host:
        raise _error(web.HTTPForbidden, f'requests from {origin} are refused (open the '
                     'page from this server)')


async def _websocket(request: web.Request) -> web.WebSocketResponse:
    """One tab: the map when it changes, the live state when it changes (throttled)."""
    _same_origin(request)
    ws = web.WebSocketResponse(heartbeat=20.0)
    await ws.prepare(request)
    app = request.app
    app[_SOCKETS].add(ws)
    sender = asyncio.create_task(_push(ws, app[_STORE], app[_PUSHER]))
    try:
        async for _ in ws:  # the page sends nothing; this waits for the tab to close
            pass
    finally:
        sender.cancel()
        app[_SOCKETS].discard(ws)
    return ws


async def _push(ws: web.WebSocketResponse, store: ViewStore, pusher: _Pusher) -> None:
    sent_map, sent_live, trail = -1, -1, None
    team_trails: TeamTrails | None = None
    loop = asyncio.get_running_loop()
    last_live = 0.0
    while not ws.closed:
        wake = pusher.event
        map_version, live_version = store.versions()
        stale = loop.time() - last_live >= KEEPALIVE_S
        try:
            if map_version != sent_map:
                await ws.send_str(json.dumps(store.map_message(), allow_nan=False))
                sent_map = map_version
            if live_version != sent_live or stale:
                message, trail = store.live_message(trail)
                await ws.send_str(json.dumps(message, allow_nan=False))
                if store.has_team():  # a base's view: its robots and links beside it
                    team, team_trails = store.team_message(team_trails)
                    await ws.send_str(json.dumps(team, allow_nan=False))
                sent_live, last_live = live_version, loop.time()
        except ConnectionError:  # the tab went away between two messages
            return
        await asyncio.sleep(PUSH_S)
        if store.versions() == (sent_map, sent_live):
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(wake.wait(), KEEPALIVE_S)


def _error(status: type[web.HTTPException], text: str) -> web.HTTPException:
    return status(text=json.dumps({'ok': False, 'error': text}),
                  content_type='application/json')


async def _command(request: web.Request) -> web.Response:
    """The operator's command from the page (the module docstring says the answers)."""
    _same_origin(request)
    store = request.app[_STORE]
    raw_id, command = request.match_info['node_id'], request.match_info['command']
    if not raw_id.isdigit():
        raise _error(web.HTTPNotFound, f'no node with id {raw_id!r}')
    if command not in COMMANDS:
        raise _error(web.HTTPBadRequest, f'unknown victim command {command!r} (use one of '
                     f'{", ".join(COMMANDS)})')
    node_id = int(raw_id)
    try:
        check = store.try_command(node_id, command)
    except VictimError as exc:  # no such node, a waypoint, a merged node: the core's reason
        raise _error(web.HTTPNotFound, str(exc)) from None
    except LookupError as exc:
        raise _error(web.HTTPServiceUnavailable, str(exc)) from None
    if not check.changes:
        return web.json_response({'ok': True, 'changed': False, 'id': node_id,
                                  'state': check.before,
                                  'text': f'victim {node_id} is {check.before} already: '
                                          'nothing changed'})
    backend = request.app[_BACKEND]
    try:
        after = await asyncio.wrap_future(backend.command(node_id, command))
    except RefusedError as exc:  # the mapper's reason (a merged node)
        raise _error(web.HTTPConflict, str(exc)) from None
    except BackendError as exc:
        raise _error(web.HTTPGatewayTimeout, str(exc)) from None
    return web.json_response({'ok': True, 'changed': True, 'id': node_id, 'state': after,
                              'text': f'victim {node_id}: {_DONE[command]}, {check.before} '
                                      f'-> {after}'})


async def _download(request: web.Request) -> web.Response:
    """A file made from what the mapper answers now."""
    name = request.match_info['name']
    if name not in _DOWNLOADS:
        raise web.HTTPNotFound(text=f'no download {name!r} (there are: '
                                    f'{", ".join(_DOWNLOADS)})')
    backend = request.app[_BACKEND]
    what = 'graph' if name.startswith('map.') else 'report'
    try:
        data = await asyncio.wrap_future(backend.fetch(what))
    except BackendError as exc:
        raise web.HTTPGatewayTimeout(text=str(exc)) from None
    try:
        return _file(name, data)
    except MapFileError as exc:
        raise web.HTTPBadGateway(text=f'the mapper answered no map: {exc}') from None


def _file(name: str, data: dict[str, Any]) -> web.Response:
    body: str | bytes
    if name == 'map.json':
        body = encode_map(data)
    elif name == 'map.geojson':
        body = json.dumps(route_graph_dict(som_from_dict(data, source='csom/get_graph')),
                          indent=1)
    elif name == 'report.json':
        body = json.dumps(data, indent=1, allow_nan=False)
    elif name == 'victims.csv':
        body = report_csv(data)
    elif name == 'victims.geojson':
        body = json.dumps(report_geojson(data), indent=1, allow_nan=False)
    else:
        body = report_markdown(data)
    return web.Response(body=body.encode() if isinstance(body, str) else body,
                        content_type=_DOWNLOADS[name], charset='utf-8',
                        headers={'Content-Disposition': f'attachment; filename="{name}"'})
