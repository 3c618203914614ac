"""sim_node and mapper_node together over loopback DDS: `csom demo` and `csom launch`."""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

import pytest
from ros_harness import ros_env

from csom_mapper import NodeClass
from csom_mapper.cli import launch
from csom_mapper.formats.mapfile import load_som
from sim_bridge.world import load_world

pytestmark = pytest.mark.ros

CSOM = str(Path(sys.executable).with_name('csom'))


def test_demo_on_the_paper_world_finds_the_victims(tmp_path: Path) -> None:
    """The demo runs both nodes to the end of the path; victims appear near true victims."""
    out = tmp_path / 'demo'
    result = subprocess.run([CSOM, 'demo', '--out', str(out)], env=ros_env(), text=True,
                            capture_output=True, timeout=300, check=False)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    assert 'Traceback' not in result.stdout + result.stderr
    for name in ('map.json', 'map.geojson', 'map.png'):
        assert (out / name).is_file(), name
    som = load_som(out / 'map.json')
    truth = [(v.x, v.y) for v in load_world('paper').victims]
    victims = [n for n in som.nodes if n.kind is NodeClass.VICTIM]
    # Robot mode (the paper): a victim node is where the robot stood when it saw the person,
    # so about a camera distance away; each one must still be close to some true victim.
    for v in victims:
        assert min(math.dist(v.position[:2], t) for t in truth) < 2.0, v
    found = [t for t in truth if any(math.dist(v.position[:2], t) < 1.5 for v in victims)]
    assert len(found) >= 4, (victims, truth)
    assert set(som.reachable_victims()) == {v.id for v in victims}
    assert 'true victims with a victim node within 1 m' in result.stdout


def test_launch_runs_both_nodes_and_stops_them_cleanly(tmp_path: Path) -> None:
    """`csom launch --duration`: prefixed output of both nodes, both end with exit 0; the
    map they saved is summarised and drawn into --out."""
    out = tmp_path / 'launch'
    result = subprocess.run([CSOM, 'launch', '--duration', '6', '--real-time-factor', '2',
                             '--out', str(out)], env=ros_env(),
                            text=True, capture_output=True, timeout=120, check=False)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text[-4000:]
    assert '[sim] ' in text and '[mapper] ' in text
    assert 'Traceback' not in text
    assert 'mapper 0' in text and 'sim 0' in text
    saved = load_som(out / 'map.json')  # saved on shutdown
    assert len(saved.nodes) > 1
    assert f'map: {len(saved.nodes)} nodes' in result.stdout
    assert (out / 'map.png').stat().st_size > 0


def test_launch_ends_at_the_end_of_the_path_as_the_demo_does(tmp_path: Path) -> None:
    """No --duration: the sim exits at the path's end, the mapper is stopped and saves."""
    result = subprocess.run([CSOM, 'launch', '--real-time-factor', '0', '--out', str(tmp_path),
                             '--map-file', str(tmp_path / 'map.json')], env=ros_env(), text=True,
                            capture_output=True, timeout=240, check=False)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text[-4000:]
    assert 'controller done' in text
    assert 'csom launch: stopped (mapper 0, sim 0)' in text
    assert 'Traceback' not in text
    assert len(load_som(tmp_path / 'map.json').nodes) > 1


def test_launch_continue_keeps_the_sim_past_the_path() -> None:
    """--continue leaves exit_at_path_end off; a -p override still reaches the sim."""
    parser = argparse.ArgumentParser()
    launch.add_arguments(parser)
    ends = parser.parse_args([])
    goes_on = parser.parse_args(['--continue', '-p', 'sim:seed:=3'])
    assert not ends.keep_going and goes_on.keep_going
    assert 'exit_at_path_end:=true' in launch.sim_args(ends)
    assert 'exit_at_path_end:=true' not in launch.sim_args(goes_on)
    assert 'seed:=3' in launch.sim_args(goes_on)


def test_launch_names_a_child_that_did_not_stop_cleanly(capsys: pytest.CaptureFixture[str]) -> None:
    """Exit 1 with a line per child that failed, was killed or had to be terminated."""
    assert launch.report_failures({'mapper': 0, 'sim': 0}, {}) == 0
    assert launch.report_failures({'mapper': 0, 'sim': 1, 'record': -2},
                                  {'mapper': 'SIGTERM'}) == 1
    err = capsys.readouterr().err
    assert 'mapper did not stop on SIGINT and was ended with SIGTERM' in err
    assert 'sim failed (exit 1)' in err and 'record failed (killed by SIGINT)' in err


def test_launch_refuses_a_bad_option() -> None:
    """A malformed parameter override is a one-line error, not a trace."""
    result = subprocess.run([CSOM, 'launch', '-p', 'learning_rate:=0.2'], env=ros_env(),
                            text=True, capture_output=True, timeout=60, check=False)
    assert result.returncode != 0
    assert "want 'mapper:NAME:=VALUE'" in result.stderr
    assert 'Traceback' not in result.stderr


def test_launch_of_a_team_runs_a_mapper_per_robot_the_relay_and_the_base(tmp_path: Path) -> None:
    """`csom launch --robots N`'s command lines: a mapper in team mode in each robot's
    namespace (its own map file, no map -> odom of its own), the relay with the link model,
    the base in /base; a team it cannot run is refused before any node starts."""
    parser = argparse.ArgumentParser()
    launch.add_arguments(parser)
    args = parser.parse_args(['--robots', '3', '--comms', 'lossy', '--team-key-file', 'team.key',
                              '--seed', '4', '--out', str(tmp_path)])
    names = ['robot_1', 'robot_2', 'robot_3']
    argv = launch.team_argv(args, names, tmp_path / 'team.json')
    assert list(argv) == ['base', 'relay', *names]
    key = f'team_key_file:={Path("team.key").resolve()}'
    for name in names:
        a = argv[name]
        assert a[-2:] == ['-r', f'__ns:=/{name}'] and 'team:=true' in a and key in a
        assert f'map_file:={(tmp_path / name / "map.json").resolve()}' in a
        assert a.index('publish_tf:=false') > a.index('publish_tf:=true')  # the last one wins
    assert '__ns:=/base' in argv['base'] and 'robots:=[robot_1,robot_2,robot_3]' in argv['base']
    assert key in argv['base'] and f'map_file:={tmp_path / "team.json"}' in argv['base']
    assert {'preset:=lossy', 'seed:=4', 'robots:=[robot_1,robot_2,robot_3]'} <= set(argv['relay'])
    for bad, why in ((['--robots', '9'], 'robots must be from 1 to'),
                     (['--robots', '2', '--comms', 'rendezvous'], 'needs --link-schedule'),
                     (['--robots', '2', '--map-file', 'm.json'], "one robot's")):
        with pytest.raises(SystemExit, match=why):
            launch.run(parser.parse_args(bad))
