"""The frontier controller closed over DDS: `csom launch --controller frontier` drives the sim
to the live mapper's goals (csom_mapper/ros/live_goals.py), and its command lines."""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from ros_harness import ros_env

from csom_mapper.cli import launch
from csom_mapper.formats.mapfile import load_som
from sim_bridge.sim import CONTROLLERS

CSOM = str(Path(sys.executable).with_name('csom'))


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    launch.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_frontier_turns_the_mappers_explore_on_and_the_sims_controller() -> None:
    """--controller reaches the sim; frontier also turns the mapper's explore on; the
    launch's choices are the sim's controllers."""
    assert launch.LAUNCH_CONTROLLERS == CONTROLLERS
    path, frontier = _args(), _args('--controller', 'frontier')
    assert 'controller:=path' in launch.sim_args(path) and launch.explore_args(path) == []
    assert 'controller:=frontier' in launch.sim_args(frontier)
    assert launch.explore_args(frontier) == ['explore:=true']


def test_a_team_on_frontier_is_refused_before_any_node_starts() -> None:
    """A team's frontiers are not shared out over DDS: one line, no node started."""
    with pytest.raises(SystemExit, match='drives one robot'):
        launch.run(_args('--controller', 'frontier', '--robots', '2'))


@pytest.mark.ros
def test_the_sim_drives_to_the_live_mappers_goals(tmp_path: Path) -> None:
    """40 s of sim time in the paper world on the frontier controller: the sim hears the
    mapper's pose and routes and the robot leaves the entrance (the controller drives nowhere
    without a route), both nodes stop cleanly."""
    out = tmp_path / 'launch'
    # sim seconds, not wall ones: how far the robot gets must not depend on the machine's load
    result = subprocess.run([CSOM, 'launch', '--controller', 'frontier', '-p',
                             'sim:duration:=40', '--real-time-factor', '2', '--out', str(out)],
                            env=ros_env(), text=True, capture_output=True, timeout=240,
                            check=False)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text[-4000:]
    assert 'Traceback' not in text
    assert 'controller frontier' in text and 'explore: the next goal' in text, text[-4000:]
    assert 'duration reached at sim time 40.00 s' in text, text[-4000:]
    heard = re.search(r'frontier: (\d+) pose estimates and (\d+) routes', text)
    assert heard is not None, text[-4000:]
    assert int(heard.group(1)) > 0 and int(heard.group(2)) > 0, heard.group(0)
    som = load_som(out / 'map.json')
    farthest = max(math.hypot(*n.position[:2]) for n in som.nodes)
    assert farthest > 1.0, (farthest, text[-3000:])
