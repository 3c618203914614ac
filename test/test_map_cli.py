"""`csom map` and `csom param` against a real mapper_node over DDS, and `csom map plot`."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from ros_harness import NodeProcess, ros_env

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation, load_som, save_som
from csom_mapper.cli import main
from csom_mapper.formats.mapfile import som_to_dict

pytestmark = pytest.mark.ros

CSOM = str(Path(sys.executable).with_name('csom'))
NS = '/mapcli'
WAIT = ['--timeout', '20']  # discovery on a loaded machine; a missing node is tested apart
NOBODY_WAIT = '5'  # how long the missing node is waited for (the commands' default)


def _walk_and_victim() -> ConstructiveSOM:
    """A 2 m walk east from the entrance, then a victim seen 1 m north of its end."""
    som = ConstructiveSOM(CsomParams(), datum=(46.5, 6.5, 400.0))
    for k in range(21):
        som.observe(Observation(NodeClass.WAYPOINT, (0.1 * k, 0.0, 0.0), 0.9, stamp=0.1 * k))
    som.observe(Observation(NodeClass.VICTIM, (2.0, 1.0, 0.0), 0.8, stamp=2.1))
    return som


@pytest.fixture(scope='module')
def mapper(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A mapper_node in NS that loaded the walk's map; its map file."""
    folder = tmp_path_factory.mktemp('mapcli')
    map_file = folder / 'map.json'
    save_som(_walk_and_victim(), map_file)
    node = NodeProcess('mapper_node', ['--ros-args', '-r', f'__ns:={NS}',
                                       '-p', f'map_file:={map_file}'], folder / 'mapper.log')
    yield map_file
    assert node.stop() == 0, node.output()


def test_summary_get_and_route_come_from_the_live_mapper(
        mapper: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """summary names the victim and its route; get prints the map file; route the path."""
    expected = _walk_and_victim()
    assert main(['map', 'summary', '-n', NS, *WAIT]) == 0
    text = capsys.readouterr().out
    assert 'map: 5 nodes (4 waypoints, 1 victims' in text
    assert 'victim 4 at (2.00, 1.00)' in text and 'route 2.91 m over 5 nodes' in text

    assert main(['map', 'get', '-n', NS, *WAIT]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(som_to_dict(expected)))

    assert main(['map', 'route', '-n', NS, '--victim', '4', '--json', *WAIT]) == 0
    route = json.loads(capsys.readouterr().out)
    path = expected.route_to_victim(4)
    assert path is not None
    assert route['victim'] == 4 and route['node_ids'] == path
    assert route['length_m'] == pytest.approx(expected.route_length(path), abs=1e-9)
    assert main(['map', 'route', '-n', NS, *WAIT]) == 0
    assert capsys.readouterr().out.startswith('victim 4 at (2.00, 1.00): route 2.91 m')
    assert main(['map', 'route', '-n', NS, '--victim', '1', *WAIT]) == 1
    assert 'node 1 is not a victim (victims: 4)' in capsys.readouterr().err


def test_diagnostics_shows_what_the_mapper_counts(
        mapper: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The mapper's own /diagnostics status: its name, level, and the map's size."""
    assert main(['map', 'diagnostics', '-n', NS, '--json', *WAIT]) == 0
    status = json.loads(capsys.readouterr().out)
    assert status['name'] == f'{NS}/mapper_node' and status['level'] == 'OK'
    assert status['values']['nodes'] == '5' and status['values']['victims'] == '1'


def test_param_lists_gets_sets_and_describes_over_the_parameter_services(
        mapper: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The rcl_interfaces services: a valid change is taken, a bad one refused with the
    node's reason, a misspelt name answered with the nearest one."""
    node = f'{NS}/mapper_node'
    assert main(['param', 'list', node, *WAIT]) == 0
    assert 'learning_rate' in capsys.readouterr().out.split()
    assert main(['param', 'set', node, 'learning_rate', '0.2', *WAIT]) == 0
    assert 'learning_rate set to 0.2' in capsys.readouterr().out
    assert main(['param', 'get', node, 'learning_rate', '--json', *WAIT]) == 0
    assert json.loads(capsys.readouterr().out) == 0.2
    assert main(['param', 'set', node, 'link_radius', '0.3', *WAIT]) == 1
    assert 'must exceed waypoint_insertion_distance' in capsys.readouterr().err
    assert main(['param', 'get', node, 'learnig_rate', *WAIT]) == 1
    assert "did you mean 'learning_rate'?" in capsys.readouterr().err
    assert main(['param', 'describe', node, 'learning_rate', *WAIT]) == 0
    assert 'learning_rate: double' in capsys.readouterr().out


def test_no_node_answering_is_one_line_and_exit_2(
        mapper: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A namespace without a mapper, a node that is not there: one line each naming what is
    there, exit 2 (the console script once, in-process once)."""
    # Longer than Fast DDS's 3 s heartbeat period, after which a lost discovery sample is
    # sent again: within 3 s a busy machine may not have heard of the mapper yet.
    run = subprocess.run([CSOM, 'map', 'summary', '-n', '/nobody', '--timeout', NOBODY_WAIT],
                         env=ros_env(), text=True, capture_output=True, timeout=60, check=False)
    assert run.returncode == 2, run.stdout + run.stderr
    assert run.stdout == '' and len(run.stderr.splitlines()) == 1, run.stderr
    assert f'no service /nobody/csom/get_graph within {NOBODY_WAIT} s' in run.stderr, run.stderr
    assert f'mappers seen in namespaces: {NS}' in run.stderr, run.stderr

    assert main(['param', 'get', '/nobody', 'x', '--timeout', NOBODY_WAIT]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and 'no node /nobody answers' in err, err
    assert f'{NS}/mapper_node' in err, err


def test_save_writes_the_map_file_and_reset_empties_the_map(
        mapper: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """save: the mapper rewrites its map_file; reset: the entrance alone (runs last here)."""
    mapper.unlink()
    assert main(['map', 'save', '-n', NS, *WAIT]) == 0
    assert str(mapper) in capsys.readouterr().out
    assert len(load_som(mapper).nodes) == 5
    assert main(['map', 'reset', '-n', NS, *WAIT]) == 0
    capsys.readouterr()
    assert main(['map', 'summary', '-n', NS, '--json', *WAIT]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary['nodes'], summary['victims'], summary['edges']) == (1, 0, 0)


def test_plot_draws_any_map_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """No DDS: a figure of a map file over a world; a broken file is one line, exit 1."""
    save_som(_walk_and_victim(), tmp_path / 'walk.json')
    assert main(['map', 'plot', str(tmp_path / 'walk.json'), '--world', 'paper']) == 0
    assert (tmp_path / 'walk.png').stat().st_size > 0
    (tmp_path / 'bad.json').write_text('{"schema": "other"}')
    assert main(['map', 'plot', str(tmp_path / 'bad.json')]) == 1
    assert 'not a csom_mapper map file' in capsys.readouterr().err
