"""`csom view` in a real browser: Debian's chromium, driven by playwright, over a live mapper
(and its downloads, which need no browser).

The browser is the system's (`/usr/bin/chromium`, playwright's own download cannot reach the
network here), headless, with a fresh profile and no background networking; `make test`
installs it with apt when it runs as root. Without it these tests skip and say how to enable
them, unless CSOM_BROWSER_TESTS=require (CI), where a missing browser fails.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ros_harness import TestClient, ros_env
from std_srvs.srv import Trigger
from test_victim_ops import four_victims, start_mapper, states

from csom_mapper import save_som
from csom_mapper.formats.mapfile import encode_map
from csom_mapper.formats.report import report_csv

pytestmark = [pytest.mark.ros, pytest.mark.browser]

CHROMIUM = Path('/usr/bin/chromium')
# Without the background-networking flags this machine's closed network refuses chromium's
# own connections noisily; --disable-quic and a fresh profile keep it to the test's pages.
CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                 '--no-first-run', '--disable-background-networking',
                 '--disable-component-update', '--disable-sync']
NS = '/viewtest'
WAIT_MS = 30_000  # what a page may take to show a change on a loaded machine


def browser_missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    if not CHROMIUM.is_file():
        return (f'{CHROMIUM} is missing: apt-get install chromium (make test does it when run '
                'as root)')
    try:
        import playwright.sync_api  # noqa: F401 - the test extra; only its presence matters
    except ImportError:
        return 'playwright is missing: pip install playwright (the test extra)'
    return None


class Lines:
    """A child's output, read by a thread, so a test can wait for a line with a deadline."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    def wait_for(self, text: str, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = next((line for line in self.lines if text in line), None)
            if found is not None:
                return found
            if self.proc.poll() is not None and not self._thread.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f'no line with {text!r} within {timeout} s; output:\n'
                             + '\n'.join(self.lines))

    def stop(self, timeout: float = 60.0) -> int:
        """SIGINT, as Ctrl-C; the exit code (killed after `timeout`: the test then fails)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._thread.join(timeout=10)
        return self.proc.returncode

    def text(self) -> str:
        return '\n'.join(self.lines)


def start(argv: list[str], env: dict[str, str]) -> Lines:
    return Lines(subprocess.Popen([sys.executable, '-m', 'csom_mapper.cli', *argv], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  bufsize=1))


def url_in(line: str) -> str:
    return line.split('csom view: ', 1)[1].split(',', 1)[0]


@pytest.fixture(scope='module')
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A headless chromium with a fresh, empty profile."""
    missing = browser_missing()
    if missing is not None:
        if os.environ.get('CSOM_BROWSER_TESTS') == 'require':
            pytest.fail(f'the browser tests must run here: {missing}')
        pytest.skip(f'browser tests skipped: {missing}')
    from playwright.sync_api import sync_playwright  # the test extra, checked above

    profile = tmp_path_factory.mktemp('chromium_profile')
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(profile), executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True,
            viewport={'width': 1200, 'height': 800})
        try:
            yield context
        finally:
            context.close()


@pytest.fixture(scope='module')
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, TestClient]]:
    """A mapper in NS that loaded four_victims() (victims 4-7), `csom view` on it (any free
    port of 127.0.0.1), and a test client beside them; the view's URL."""
    folder = tmp_path_factory.mktemp('view')
    save_som(four_victims(), folder / 'map.json')
    mapper = start_mapper(folder, NS)
    view = start(['view', '-n', NS, '--port', '0'], ros_env())
    client = TestClient('view_browser_test')
    try:
        url = url_in(view.wait_for('csom view: http://127.0.0.1:', 60.0))
        yield url, client
    finally:
        client.close()
        code = view.stop()
        assert mapper.stop() == 0, mapper.output()
    assert code == 0 and 'csom view: stopped' in view.text(), view.text()
    assert 'Traceback' not in view.text(), view.text()


def open_page(browser: Any, url: str) -> tuple[Any, list[str]]:
    """A new tab on the view; the list collects its errors (console and script)."""
    page = browser.new_page()
    errors: list[str] = []
    page.on('pageerror', lambda exc: errors.append(f'page error: {exc}'))
    page.on('console', lambda msg: errors.append(f'console: {msg.text}')
            if msg.type == 'error' else None)
    page.goto(url)
    page.wait_for_selector('#connection.ok', timeout=WAIT_MS)
    return page, errors


def row_state(page: Any, node_id: int) -> str:
    return str(page.inner_text(f'#victims tr[data-id="{node_id}"] td.state'))


def wait_row_state(page: Any, node_id: int, state: str) -> None:
    page.wait_for_function(
        '([id, state]) => { const c = document.querySelector('
        '`#victims tr[data-id="${id}"] td.state`); return c && c.textContent === state; }',
        arg=[node_id, state], timeout=WAIT_MS)


def test_the_page_loads_and_shows_the_map_from_the_view_alone(browser: Any,
                                                               live: tuple[str, Any]) -> None:
    """Every request goes to the view (no CDN); the victim list, the map size from
    /diagnostics; selecting a victim draws its route from the entrance; an id that is no
    victim, sent from the page, is answered with one line."""
    url, _ = live
    page = browser.new_page()
    requests: list[str] = []
    page.on('request', lambda req: requests.append(req.url))
    page.goto(url)
    page.wait_for_selector('#connection.ok', timeout=WAIT_MS)
    page.wait_for_selector('#victims tr[data-id="7"]', timeout=WAIT_MS)
    assert page.title() == 'csom view'
    assert [row_state(page, i) for i in range(4, 8)] == ['active'] * 4
    page.wait_for_function("document.getElementById('node-count').textContent === '8'",
                           timeout=WAIT_MS)
    page.wait_for_function("document.getElementById('mapper').textContent.includes("
                           "'answering')", timeout=WAIT_MS)
    page.click('#victims tr[data-id="4"] td.state')
    points = page.get_attribute('#route', 'points')
    assert points is not None and len(points.split()) == 5  # entrance, waypoints 1-3, victim
    assert 'selected' in (page.get_attribute('#victim-node-4', 'class') or '')
    answer = page.evaluate("fetch('/api/victims/99/discard', {method: 'POST'})"
                           '.then(async (r) => [r.status, await r.json()])')
    assert answer == [404, {'ok': False, 'error': 'no node with id 99'}]
    assert requests and all(r.startswith(url) or r.startswith('data:') for r in requests), \
        requests
    page.close()


def test_a_map_that_stands_still_is_sent_to_the_page_once(browser: Any,
                                                           live: tuple[str, Any]) -> None:
    """The page's WebSocket carries the map once, then only live messages while the map does
    not change (the view follows csom/map/graph, the server sends a map on a new version);
    after 6 s the mapper is still shown answering (its /diagnostics, not a map answer)."""
    url, _ = live
    page = browser.new_page()
    frames: list[str] = []
    page.on('websocket', lambda ws: ws.on(
        'framereceived', lambda payload: frames.append(
            payload if isinstance(payload, str) else payload.decode())))
    page.goto(url)
    page.wait_for_selector('#victims tr[data-id="7"]', timeout=WAIT_MS)
    page.wait_for_timeout(6_000)
    kinds = [json.loads(f)['type'] for f in frames]
    assert kinds.count('map') == 1 and kinds.count('live') >= 3, kinds
    assert 'answering' in page.inner_text('#mapper')
    page.close()


def test_a_discard_click_reaches_the_mapper_and_a_second_tab_sees_it(
        browser: Any, live: tuple[str, TestClient]) -> None:
    """Tab A discards victim 7: the mapper's map says discarded, and tab B shows it; tab B's
    reset brings it back, and tab A shows that."""
    url, client = live
    tab_a, errors_a = open_page(browser, url)
    tab_b, errors_b = open_page(browser, url)
    for tab in (tab_a, tab_b):
        wait_row_state(tab, 7, 'active')
    tab_a.click('#victims tr[data-id="7"] button[data-command="discard"]')
    tab_a.wait_for_function(
        "document.getElementById('command-result').textContent === "
        "'victim 7: discarded, active -> discarded'", timeout=WAIT_MS)
    assert states(client, NS)[7] == 'discarded'
    wait_row_state(tab_b, 7, 'discarded')
    assert 'state-discarded' in (tab_b.get_attribute('#victim-node-7', 'class') or '')

    tab_b.click('#victims tr[data-id="7"] button[data-command="reset"]')
    tab_b.wait_for_function(
        "document.getElementById('command-result').textContent === "
        "'victim 7: reset, discarded -> active'", timeout=WAIT_MS)
    wait_row_state(tab_a, 7, 'active')
    assert states(client, NS)[7] == 'active'
    assert not errors_a and not errors_b, errors_a + errors_b
    tab_a.close()
    tab_b.close()


def test_the_node_count_grows_during_a_sim_run(browser: Any, tmp_path: Path) -> None:
    """`csom launch --view`: the page the launch prints shows the ground truth, the pose and
    its trail, and a node count that grows while the robot drives; Ctrl-C ends all, exit 0."""
    env = ros_env()
    del env['ROS_DOMAIN_ID']  # the launch takes a domain of its own, away from the module's
    launch = start(['launch', '--view', '--view-port', '0', '--real-time-factor', '2',
                    '--out', str(tmp_path / 'out')], env)
    try:
        url = url_in(launch.wait_for('[view] csom view: http://127.0.0.1:', 90.0))
        page, errors = open_page(browser, url)
        page.wait_for_function("/^[0-9]+$/.test(document.getElementById('node-count')"
                               '.textContent)', timeout=60_000)
        first = int(page.inner_text('#node-count'))
        page.wait_for_function(
            "(n) => Number(document.getElementById('node-count').textContent) >= n",
            arg=first + 5, timeout=90_000)
        page.wait_for_function("document.querySelectorAll('#truth polygon').length > 0",
                               timeout=WAIT_MS)
        page.wait_for_function("document.getElementById('robot').getAttribute('visibility')"
                               " === 'visible'", timeout=WAIT_MS)
        page.wait_for_function("document.getElementById('trail').getAttribute('points')"
                               ".split(' ').length >= 3", timeout=WAIT_MS)
        page.wait_for_function("document.querySelectorAll('#rates tr').length >= 3",
                               timeout=WAIT_MS)
        assert not errors, errors
        page.close()
    finally:
        code = launch.stop()
    assert code == 0, launch.text()
    assert 'Traceback' not in launch.text(), launch.text()
    assert '[view] csom view: stopped' in launch.text()


def test_the_downloads_are_what_the_mapper_answers(live: tuple[str, TestClient]) -> None:
    """map.json is the map file of csom/get_graph, report.json the answer of csom/get_report,
    victims.csv its CSV; each an attachment; an unknown file is 404 (no browser needed)."""
    url, client = live

    def get(name: str) -> tuple[bytes, str]:
        with urllib.request.urlopen(f'{url}download/{name}', timeout=30) as res:
            return res.read(), res.headers['Content-Disposition']

    graph = json.loads(client.call(Trigger, f'{NS}/csom/get_graph', Trigger.Request()).message)
    body, disposition = get('map.json')
    assert body == encode_map(graph) and disposition == 'attachment; filename="map.json"'
    report = json.loads(client.call(Trigger, f'{NS}/csom/get_report', Trigger.Request()).message)
    assert json.loads(get('report.json')[0]) == report
    assert get('victims.csv')[0].decode() == report_csv(report)
    route_graph = json.loads(get('map.geojson')[0])
    assert route_graph['type'] == 'FeatureCollection' and route_graph['features']
    try:
        urllib.request.urlopen(f'{url}download/secrets.txt', timeout=30)
    except urllib.error.HTTPError as exc:
        assert exc.code == 404
    else:
        raise AssertionError('an unknown download was served')


@pytest.fixture
def base_page_url() -> Iterator[str]:
    """The view's server over a store as a team's base fills it (no DDS: test_view_team's
    status of three robots, two with a position), on a free port of 127.0.0.1."""
    import asyncio

    from aiohttp import web
    from test_view_team import BASE_VALUES
    from test_view_web import Unreachable, store_with_map

    from csom_mapper.view.model import team_links
    from csom_mapper.view.server import create_app

    store = store_with_map()
    store.set_diagnostics('WARN', 'team map of 3 robots', BASE_VALUES, 1.0)
    store.set_team(team_links(BASE_VALUES))
    for k, x in enumerate((0.0, 0.5, 1.0)):
        store.set_robot_position('robot_1', x, 0.0, float(k))
    store.set_robot_position('robot_2', 2.0, 0.5, 0.0)
    # the server's loop in a thread of its own: playwright's sync API holds this thread's
    loop = asyncio.new_event_loop()
    runner = web.AppRunner(create_app(store, Unreachable()))
    ready = threading.Event()

    def serve() -> None:
        asyncio.set_event_loop(loop)
        loop.run_until_complete(runner.setup())
        loop.run_until_complete(web.TCPSite(runner, '127.0.0.1', 0).start())
        ready.set()
        loop.run_forever()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    assert ready.wait(30)
    try:
        yield f'http://127.0.0.1:{runner.addresses[0][1]}/'
    finally:
        asyncio.run_coroutine_threadsafe(runner.cleanup(), loop).result(10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(10)
        loop.close()


def test_a_bases_page_draws_each_robots_trail_and_link(browser: Any,
                                                       base_page_url: str) -> None:
    """On a team's base the page lists every robot with its link (connected, silent since
    N s, never heard) and draws each one's trail and position in its own colour."""
    page, errors = open_page(browser, base_page_url)
    page.wait_for_selector('#team tr[data-robot="robot_3"]', timeout=WAIT_MS)
    links = {r: page.inner_text(f'#team tr[data-robot="{r}"] td.link')
             for r in ('robot_1', 'robot_2', 'robot_3')}
    assert links == {'robot_1': 'connected', 'robot_2': 'silent since 12 s',
                     'robot_3': 'never heard'}
    assert page.is_visible('#team-panel')
    trails = page.eval_on_selector_all(
        '#team-layer .team-trail', 'els => els.map(e => [e.getAttribute("stroke"), '
        'e.getAttribute("points")])')
    assert trails[0][1] == '0,0 0.5,0 1,0' and trails[1][1] == '2,0.5' and trails[2][1] == ''
    assert len({stroke for stroke, _ in trails}) == 3  # a colour each
    assert page.locator('#team-layer .team-position').count() == 2
    page.close()
    assert errors == []
