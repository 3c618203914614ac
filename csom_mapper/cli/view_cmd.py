"""`csom view`: the live map in a browser, from a small web server over a ROS node.

    csom view                       # http://127.0.0.1:8765/, the mapper in namespace /
    csom view --port 0              # any free port (the first line names it)
    csom view --host 0.0.0.0        # open to the base-station network, behind a token
    csom view --host 0.0.0.0 --token-file ~/.csom/view_token
    csom view -n /robot1 --domain-id 17

The server (csom_mapper.view.server, aiohttp) binds 127.0.0.1 unless `--host` names another
address of this machine; the ROS side (csom_mapper.ros.view_node) joins the domain as
`csom map` does (`--domain-id`, else ROS_DOMAIN_ID; discovery on localhost unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise). It waits for the mapper rather than giving up:
the page says whether the mapper answers. Bound to anything but loopback it requires a token:
read from `--token-file` (its first line), else made at start (`secrets.token_urlsafe`) and
printed once, in the address to open; a request or WebSocket without it is refused
(csom_mapper/view/server.py). On loopback none is needed unless `--token-file` gives one.
SIGINT or SIGTERM stops it, exit 0; a second one
ends it at once. Exit 2: a bad --host, a port in use or refused, a token file missing or too
short, aiohttp missing (one line on stderr).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import errno
import ipaddress
import os
import secrets
import signal
import socket
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from csom_mapper.ros.ros_env import join_user_graph
from csom_mapper.view import MIN_TOKEN_LENGTH
from csom_mapper.view.model import ViewStore

if TYPE_CHECKING:  # aiohttp is the optional 'view' extra; imported when the view runs
    from aiohttp import web

__all__ = ['DEFAULT_PORT', 'ViewError', 'add_arguments', 'bind', 'check_host', 'is_loopback',
           'port_number', 'read_token', 'run', 'view_token']

DEFAULT_PORT = 8765
PROG = 'csom view'
# csom_mapper.ros.shutdown's; not imported from there, which would load rclpy for --help
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class ViewError(Exception):
    """A bad option or a socket that cannot be had: one line, exit 2."""


def _bounded(text: str, parse: Callable[[str], float], what: str, lo: float, hi: float, *,
             name: str = '', unit: str = '') -> float:
    """`text` parsed by `parse` and within lo..hi, else argparse's error naming `what`."""
    try:
        value = parse(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not {what}: {text!r}') from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(
            f'{name}{value:g}{unit} is outside {lo:g}..{hi:g}{unit}')
    return value


def port_number(text: str) -> int:
    """argparse type of a TCP port, 0..65535 (0: any free one)."""
    return int(_bounded(text, int, 'a port number', 0, 65535, name='port '))


def domain_id(text: str) -> int:
    """argparse type of a ROS_DOMAIN_ID: 0..232, what DDS allows."""
    return int(_bounded(text, int, 'a domain id', 0, 232, name='domain id '))


def _period(text: str) -> float:
    return _bounded(text, float, 'a number of seconds', 0.05, 60.0, unit=' s')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `csom view`."""
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to listen on (default 127.0.0.1, this machine only; '
                        '0.0.0.0 or an interface address opens it to a network)')
    parser.add_argument('--port', type=port_number, default=DEFAULT_PORT,
                        help=f'TCP port (default {DEFAULT_PORT}; 0 = any free port)')
    parser.add_argument('-n', '--namespace', default='/',
                        help="the mapper's namespace (default /)")
    parser.add_argument('--domain-id', type=domain_id, default=None,
                        help='ROS_DOMAIN_ID of the mapper (default: the environment, else 0)')
    parser.add_argument('--token-file', default=None, metavar='PATH',
                        help='the view token, its first line (at least 16 characters); '
                        'without it a view bound to a network address makes one and prints '
                        'it once')
    parser.add_argument('--period', type=_period, default=1.0,
                        help='seconds between two reads of the map (default 1; the markers '
                        'changing also triggers one)')


def check_host(host: str) -> str:
    """An IP address (v4 or v6) or 'localhost'; ViewError naming what is wanted otherwise.
    No name lookup: on a closed network one can hang for long."""
    if host == 'localhost':
        return '127.0.0.1'
    try:
        return str(ipaddress.ip_address(host))
    except ValueError:
        raise ViewError(f'--host {host!r} is no IP address (give one of this machine, e.g. '
                        '127.0.0.1, or 0.0.0.0 for every interface)') from None


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on host:port; ViewError with the reason when it cannot be had."""
    family = socket.AF_INET6 if ':' in host else socket.AF_INET
    try:
        return socket.create_server((host, port), family=family, reuse_port=False)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise ViewError(f'port {port} on {host} is in use (another csom view? choose '
                            'another with --port, 0 for any free one)') from None
        if exc.errno == errno.EADDRNOTAVAIL:
            raise ViewError(f'{host} is no address of this machine (--host)') from None
        if exc.errno == errno.EACCES:
            raise ViewError(f'port {port} needs privileges here (use one above 1023)') from None
        raise ViewError(f'cannot listen on {host}:{port}: {exc.strerror}') from None


def is_loopback(host: str) -> bool:
    """True for an address only this machine reaches (127.0.0.0/8, ::1)."""
    return ipaddress.ip_address(host).is_loopback


def read_token(path: str) -> str:
    """The token in the first line of `path`; ViewError when unreadable or too short."""
    try:
        with open(os.path.expanduser(path), encoding='utf-8') as f:
            token = f.readline().strip()
    except OSError as exc:
        raise ViewError(f'--token-file {path}: {exc.strerror}') from None
    except UnicodeDecodeError:
        raise ViewError(f'--token-file {path}: not UTF-8 text') from None
    if len(token) < MIN_TOKEN_LENGTH or any(c.isspace() for c in token):
        raise ViewError(f'--token-file {path}: its first line must be a token of at least '
                        f'{MIN_TOKEN_LENGTH} characters, without spaces')
    return token


def view_token(host: str, token_file: str | None) -> tuple[str | None, bool]:
    """The token the view requires (None: none, on loopback without a file) and whether it
    was made here (then it is printed once)."""
    if token_file is not None:
        return read_token(token_file), False
    if is_loopback(host):
        return None, False
    return secrets.token_urlsafe(24), True


def url_of(sock: socket.socket) -> str:
    """The page's address for a listening socket (a wildcard shown as localhost)."""
    host, port = sock.getsockname()[:2]
    if host in ('0.0.0.0', '::'):
        host = '127.0.0.1'
    return f'http://[{host}]:{port}/' if ':' in host else f'http://{host}:{port}/'


def run(args: argparse.Namespace) -> int:
    """Serve the page until SIGINT or SIGTERM; the exit codes are the module docstring's."""
    try:
        host = check_host(args.host)
        try:
            from aiohttp import web  # noqa: F401 - the optional 'view' extra: say so when absent
        except ImportError:
            raise ViewError('needs aiohttp: pip install csom_mapper[view]') from None
        token, made = view_token(host, args.token_file)
        sock = bind(host, args.port)
    except ViewError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    # Imported here: rclpy and aiohttp load only once the options are good.
    from csom_mapper.ros.view_node import ViewRos, ViewStartError
    from csom_mapper.view.server import create_app  # aiohttp, the optional 'view' extra

    domain = join_user_graph(args.domain_id)
    try:  # Fast DDS ends the process (exit 1, no reason of ours) on an id it cannot use
        domain_id(domain)
    except argparse.ArgumentTypeError as exc:
        sock.close()
        print(f'{PROG}: ROS_DOMAIN_ID: {exc}', file=sys.stderr)
        return 2
    store = ViewStore()
    store.source = {'namespace': args.namespace, 'domain_id': domain}
    try:
        ros = ViewRos(store, namespace=args.namespace, period=args.period)
    except ViewStartError as exc:
        sock.close()
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    ros.start()
    opened = '' if is_loopback(host) else f' (listening on {host}: open to the network)'
    address = url_of(sock) + (f'?token={token}' if made else '')
    guard = (', token required' if token is not None and not made else
             ', token required (printed here once)' if made else '')
    ready = (f'{PROG}: {address}{opened}{guard}, the mapper in namespace {args.namespace}, '
             f'ROS_DOMAIN_ID {domain}; Ctrl-C stops')
    code = 0
    try:
        code = asyncio.run(_serve(create_app(store, ros, token=token), sock,
                                  lambda: print(ready, flush=True), ros_failed=lambda: ros.error))
    finally:
        ros.node.fail_pending('csom view is stopping')
        ros.close(on_error=lambda text: print(f'{PROG}: {text}', file=sys.stderr))
        sock.close()
    print(f'{PROG}: stopped', flush=True)
    return code


async def _serve(app: web.Application, sock: socket.socket, ready: Callable[[], None], *,
                 ros_failed: Callable[[], BaseException | None]) -> int:
    """Run the app on `sock` until a stop signal (0) or the ROS side failing (1)."""
    from aiohttp import web  # imported in run() first, where its absence is said

    runner = web.AppRunner(app, handle_signals=False, shutdown_timeout=2.0, access_log=None)
    await runner.setup()
    await web.SockSite(runner, sock).start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()

    def on_signal() -> None:
        if stop.is_set():  # a second signal: the cleanup hangs, end now
            print(f'{PROG}: stopped at once', file=sys.stderr, flush=True)
            os._exit(130)
        stop.set()

    for sig in STOP_SIGNALS:
        loop.add_signal_handler(sig, on_signal)
    ready()
    code = 0
    try:
        while not stop.is_set():
            if ros_failed() is not None:
                code = 1
                break
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), 0.5)
    finally:
        await runner.cleanup()
        for sig in STOP_SIGNALS:
            loop.remove_signal_handler(sig)
    return code
