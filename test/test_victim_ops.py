"""The operator's victim controls over DDS: interactive markers, `csom victim`, restart, report."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ros_harness import NodeProcess, TestClient, ros_env
from std_srvs.srv import Trigger
from visualization_msgs.msg import (
    InteractiveMarkerControl,
    InteractiveMarkerFeedback,
    InteractiveMarkerUpdate,
    Marker,
)
from visualization_msgs.srv import GetInteractiveMarkers

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation, load_som, save_som
from csom_mapper.cli import main
from csom_mapper.formats.report import REPORT_FILES, victim_report
from csom_mapper.ros.qos import to_rclpy_qos
from msg_defs import contract
from msg_defs.types import RclpyTypes
from msg_defs.victim_markers import build_menu_feedback

pytestmark = pytest.mark.ros

T = RclpyTypes()
CSOM = str(Path(sys.executable).with_name('csom'))
NS = '/victimops'
WAIT = ['--timeout', '20']  # discovery on a loaded machine
DATUM = (46.5, 6.5, 400.0)
# Four victims, each more than the merge radius (1 m) from the others: 4 and 5 for the
# marker tests, 6 and 7 for the terminal's.
VICTIMS = ((2.0, 1.0), (0.5, -1.0), (2.0, -1.2), (0.8, 1.2))


def four_victims() -> ConstructiveSOM:
    """A 2 m walk east from the entrance (waypoints 0-3), then victims 4-7 (all active)."""
    som = ConstructiveSOM(CsomParams(), datum=DATUM)
    for k in range(21):
        som.observe(Observation(NodeClass.WAYPOINT, (0.1 * k, 0.0, 0.0), 0.9, stamp=0.1 * k))
    for j, (x, y) in enumerate(VICTIMS):
        som.observe(Observation(NodeClass.VICTIM, (x, y, 0.0), 0.9, stamp=2.1 + 0.1 * j))
    assert som.shown_victims() == [4, 5, 6, 7]
    return som


def start_mapper(folder: Path, ns: str = NS) -> NodeProcess:
    return NodeProcess('mapper_node', ['--ros-args', '-r', f'__ns:={ns}',
                                       '-p', f'map_file:={folder / "map.json"}'],
                       folder / 'mapper.log')


class Operator:
    """RViz's side of the protocol: the updates it hears, its clicks, its initial request."""

    def __init__(self, client: TestClient, ns: str = NS) -> None:
        self.client = client
        self.ns = ns
        self.updates: list[InteractiveMarkerUpdate] = []
        qos = to_rclpy_qos(contract.VICTIMS_UPDATE.sub_qos)
        client.node.create_subscription(InteractiveMarkerUpdate, f'{ns}/csom/victims/update',
                                        self.updates.append, qos)
        self.feedback = client.node.create_publisher(
            InteractiveMarkerFeedback, f'{ns}/csom/victims/feedback',
            to_rclpy_qos(contract.VICTIMS_FEEDBACK.pub_qos))

    def markers(self) -> tuple[int, dict[str, Any]]:
        """GetInteractiveMarkers: the sequence number and the markers by name."""
        res = self.client.call(GetInteractiveMarkers,
                               f'{self.ns}/csom/victims/get_interactive_markers',
                               GetInteractiveMarkers.Request())
        return int(res.sequence_number), {m.name: m for m in res.markers}

    def click(self, node_id: int, command: str) -> None:
        self.client.require(lambda: self.feedback.get_subscription_count() > 0, 20.0,
                            'the mapper to subscribe to the feedback')
        self.feedback.publish(build_menu_feedback(T, node_id, command, client_id='test'))

    def click_until(self, node_id: int, command: str, seq: int) -> InteractiveMarkerUpdate:
        """Click (again every 2 s: the first message of a new publisher may be lost to
        discovery, and a command is idempotent) until the update numbered `seq` arrives."""
        def arrived() -> bool:
            return any(u.seq_num == seq for u in self.updates)

        for _ in range(10):
            self.click(node_id, command)
            if self.client.spin_until(arrived, 2.0):
                return next(u for u in self.updates if u.seq_num == seq)
        raise AssertionError(f'no update {seq} after {command} {node_id}; got '
                             f'{[u.seq_num for u in self.updates]}')

    def wait_update(self, seq: int) -> InteractiveMarkerUpdate:
        self.client.require(lambda: any(u.seq_num == seq for u in self.updates), 30.0,
                            f'update {seq}')
        return next(u for u in self.updates if u.seq_num == seq)


def label(marker: Any) -> str:
    return next(m.text for m in marker.controls[0].markers
                if m.type == Marker.TEXT_VIEW_FACING)


def shape(marker: Any) -> Marker:
    return next(m for m in marker.controls[0].markers if m.type != Marker.TEXT_VIEW_FACING)


def states(client: TestClient, ns: str = NS) -> dict[int, str]:
    res = client.call(Trigger, f'{ns}/csom/get_graph', Trigger.Request())
    return {v['id']: v['state'] for v in json.loads(res.message)['victims']}


@pytest.fixture(scope='module')
def mapper(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """A mapper_node in NS that loaded four_victims(); a test client beside it."""
    folder = tmp_path_factory.mktemp('victimops')
    save_som(four_victims(), folder / 'map.json')
    node = start_mapper(folder)
    client = TestClient('victim_ops_test')
    yield client
    client.close()
    assert node.stop() == 0, node.output()


def test_one_menu_marker_per_reported_victim(mapper: TestClient) -> None:
    """GetInteractiveMarkers: victim_4 .. victim_7 in the map frame at their nodes, each with
    the menu Confirm, Discard, Reset and a label with id, state and confidence."""
    seq, markers = Operator(mapper).markers()
    assert seq >= 1 and sorted(markers) == [f'victim_{i}' for i in range(4, 8)]
    m = markers['victim_4']
    assert m.header.frame_id == 'map'
    assert (m.pose.position.x, m.pose.position.y) == pytest.approx(VICTIMS[0], abs=1e-3)
    assert [(e.id, e.parent_id, e.title) for e in m.menu_entries] == [
        (1, 0, 'Confirm'), (2, 0, 'Discard'), (3, 0, 'Reset')]
    assert m.controls[0].interaction_mode == InteractiveMarkerControl.MENU
    assert m.controls[0].always_visible
    assert label(m).startswith('victim 4: active\nconf 0.90')
    assert shape(m).type == Marker.SPHERE


def test_menu_feedback_confirms_discards_and_resets(mapper: TestClient) -> None:
    """Confirm victim_4 and Discard victim_5 from the menu: one UPDATE each, numbered on
    from the initial request; a repeated Confirm, a waypoint, an unknown id and a pose update
    send none (the next update is numbered one on); Reset brings victim_4 back to active."""
    op = Operator(mapper)
    seq, _ = op.markers()
    confirmed = op.click_until(4, 'confirm', seq + 1)
    assert confirmed.type == InteractiveMarkerUpdate.UPDATE and not confirmed.erases
    [m] = confirmed.markers
    assert m.name == 'victim_4' and label(m).startswith('victim 4: confirmed')
    assert shape(m).type == Marker.CUBE
    assert states(mapper)[4] == 'confirmed'

    op.click(4, 'confirm')  # a repeat: nothing changes, nothing is sent
    pose = build_menu_feedback(T, 6, 'discard')
    pose.event_type = InteractiveMarkerFeedback.POSE_UPDATE
    op.feedback.publish(pose)
    for bad in (1, 99):  # a waypoint and no node: refused, logged
        op.click(bad, 'discard')
    op.click(5, 'discard')  # the same writer, so after the others (reliable, in order)
    discarded = op.wait_update(seq + 2)
    assert discarded.erases == ['victim_5'] and not discarded.markers
    assert [u.seq_num for u in op.updates] == [seq + 1, seq + 2]
    now, markers = op.markers()
    assert now == seq + 2 and sorted(markers) == ['victim_4', 'victim_6', 'victim_7']
    assert states(mapper) == {4: 'confirmed', 5: 'discarded', 6: 'active', 7: 'active'}

    op.click(4, 'reset')
    op.click(5, 'reset')  # a discarded victim has no marker; its name still reaches it
    op.wait_update(seq + 4)
    now, markers = op.markers()
    assert now == seq + 4 and sorted(markers) == [f'victim_{i}' for i in range(4, 8)]
    assert label(markers['victim_4']).startswith('victim 4: active')
    assert states(mapper) == {i: 'active' for i in range(4, 8)}


def test_csom_victim_list_confirm_discard_reset(mapper: TestClient,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """The terminal: list as JSON, confirm, the repeat says nothing changed, discard hides
    the victim from the markers, reset brings it back; every one exit 0."""
    assert main(['victim', 'list', '-n', NS, '--json', *WAIT]) == 0
    rows = json.loads(capsys.readouterr().out.splitlines()[-1])
    row = next(r for r in rows if r['id'] == 6)
    assert row['state'] == 'active' and row['shown'] is True
    assert row['position'] == pytest.approx([*VICTIMS[2], 0.0])
    assert row['confidence'] == pytest.approx(0.9) and row['support'] == pytest.approx(0.9)

    assert main(['victim', 'confirm', '6', '-n', NS, *WAIT]) == 0
    assert capsys.readouterr().out == 'victim 6: confirmed, active -> confirmed\n'
    assert main(['victim', 'confirm', '6', '-n', NS, *WAIT]) == 0
    assert 'nothing changed' in capsys.readouterr().out
    assert main(['victim', 'discard', '7', '-n', NS, *WAIT]) == 0
    assert capsys.readouterr().out == 'victim 7: discarded, active -> discarded\n'
    assert main(['victim', 'discard', '7', '-n', NS, *WAIT]) == 0
    assert 'victim 7 is discarded already: nothing changed' in capsys.readouterr().out
    _, markers = Operator(mapper).markers()
    assert 'victim_7' not in markers and label(markers['victim_6']).startswith(
        'victim 6: confirmed')
    assert main(['victim', 'list', '-n', NS, *WAIT]) == 0
    assert 'victim 7 at (0.80, 1.20, 0.00): discarded (not reported)' in \
        capsys.readouterr().out

    for node_id in (6, 7):
        assert main(['victim', 'reset', str(node_id), '-n', NS, *WAIT]) == 0
    out = capsys.readouterr().out
    assert 'victim 6: reset, confirmed -> active' in out
    assert 'victim 7: reset, discarded -> active' in out
    assert main(['victim', 'reset', '7', '-n', NS, *WAIT]) == 0
    assert 'nothing changed' in capsys.readouterr().out


@pytest.mark.parametrize(('node_id', 'message'), [
    ('1', 'node 1 is a waypoint, not a victim'),
    ('99', 'no node with id 99'),
])
def test_a_bad_id_is_one_line_and_exit_2(mapper: TestClient, node_id: str, message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A waypoint or an id the map does not have: the core's reason in one line, exit 2."""
    assert main(['victim', 'confirm', node_id, '-n', NS, *WAIT]) == 2
    captured = capsys.readouterr()
    assert captured.out == '' and captured.err == f'csom victim: {message}\n'


def test_without_csom_msgs_a_command_goes_as_menu_feedback(mapper: TestClient,
                                                            tmp_path: Path) -> None:
    """Where csom_msgs cannot be imported (a shadow package that refuses on PYTHONPATH), the
    console script sends RViz's menu feedback instead of the typed service, and it applies."""
    shadow = tmp_path / 'shadow' / 'csom_msgs'
    shadow.mkdir(parents=True)
    (shadow / '__init__.py').write_text("raise ImportError('csom_msgs hidden by the test')\n")
    env = dict(ros_env(), PYTHONPATH=str(shadow.parent))
    for command, line in (('confirm', 'victim 5: confirmed, active -> confirmed'),
                          ('reset', 'victim 5: reset, confirmed -> active')):
        run = subprocess.run([CSOM, 'victim', command, '5', '-n', NS, *WAIT], env=env,
                             text=True, capture_output=True, timeout=120, check=False)
        assert (run.returncode, run.stdout.strip()) == (0, line), run.stderr

def test_no_mapper_answering_is_one_line_and_exit_2(mapper: TestClient) -> None:
    """The console script against a namespace without a mapper: one line, exit 2."""
    # 5 s: longer than Fast DDS's 3 s heartbeat period, after which a lost discovery sample
    # is sent again (within 3 s a busy machine may not have heard of the mapper yet)
    run = subprocess.run([CSOM, 'victim', 'confirm', '4', '-n', '/nobody', '--timeout', '5'],
                         env=ros_env(), text=True, capture_output=True, timeout=60,
                         check=False)
    assert run.returncode == 2, run.stdout + run.stderr
    assert run.stdout == '' and len(run.stderr.splitlines()) == 1, run.stderr
    assert 'no service /nobody/csom/get_graph within 5 s' in run.stderr
    assert f'mappers seen in namespaces: {NS}' in run.stderr


def test_states_survive_a_killed_mapper_and_the_report_is_the_files(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A command is saved when it is applied: after a SIGKILL (no last save) the restarted
    mapper has the confirmed and discarded victims, its markers show them, and csom/get_report
    gives the report of its map file."""
    ns = '/victimrestart'
    save_som(four_victims(), tmp_path / 'map.json')
    node = start_mapper(tmp_path, ns)
    assert main(['victim', 'confirm', '4', '-n', ns, *WAIT]) == 0
    assert main(['victim', 'discard', '5', '-n', ns, *WAIT]) == 0
    capsys.readouterr()
    node.stop(signal.SIGKILL)
    saved = load_som(tmp_path / 'map.json')
    assert (saved.victim(4).state.value, saved.victim(5).state.value) == ('confirmed',
                                                                         'discarded')

    node = start_mapper(tmp_path, ns)
    client = TestClient('victim_restart_test')
    try:
        assert states(client, ns) == {4: 'confirmed', 5: 'discarded', 6: 'active',
                                      7: 'active'}
        _, markers = Operator(client, ns).markers()
        assert sorted(markers) == ['victim_4', 'victim_6', 'victim_7']
        assert label(markers['victim_4']).startswith('victim 4: confirmed')
        live = json.loads(client.call(Trigger, f'{ns}/csom/get_report',
                                      Trigger.Request()).message)
    finally:
        client.close()
    assert live == json.loads(json.dumps(victim_report(load_som(tmp_path / 'map.json'))))
    assert [v['id'] for v in live['victims']] == [4, 6, 7]

    assert main(['report', '--live', '-n', ns, '--out', str(tmp_path / 'live'), *WAIT]) == 0
    assert main(['report', str(tmp_path / 'map.json'), '--out', str(tmp_path / 'file')]) == 0
    assert '3 victim(s) to attend' in capsys.readouterr().out
    for name in REPORT_FILES:
        assert (tmp_path / 'live' / name).read_text() == (tmp_path / 'file' / name).read_text()
    assert node.stop() == 0, node.output()
