"""The console scripts' command lines: --help everywhere, and misspelt parameters reported."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest
from ros_harness import BIN, NodeProcess, ros_env

from csom_mapper.cli import COMMANDS
from csom_mapper.core.params import CsomParams, ParamSpec
from csom_mapper.pipeline.settings import SETTINGS, nearest_name, parameters_help
from sim_bridge.sim_node import PARAMETERS as SIM_PARAMETERS

pytestmark = pytest.mark.ros

NODE_SPECS = {'mapper_node': (*CsomParams.specs(), *SETTINGS), 'sim_node': SIM_PARAMETERS}


def _help(argv: list[str]) -> subprocess.CompletedProcess[str]:
    """Run a console script with --help; ROS would keep a node running past the timeout."""
    return subprocess.run(argv, env=ros_env(), capture_output=True, text=True, timeout=60,
                          check=False)


def _flat(text: str) -> str:
    return ' '.join(text.split())


@pytest.mark.parametrize('script', sorted(NODE_SPECS))
def test_node_help_lists_every_parameter_and_starts_nothing(script: str) -> None:
    """Usage, then each parameter with its default and help; exit 0, no node log line.

    The ROS arguments given after --help would make a started node run on (and log).
    """
    result = _help([str(BIN / script), '--help', '--ros-args', '-r', '__ns:=/helponly'])
    assert result.returncode == 0, result.stderr
    out = _flat(result.stdout)
    assert f'usage: {script} [-h] [--ros-args ...]' in out
    for spec in NODE_SPECS[script]:
        assert f' {spec.name} (' in out, spec.name
        assert _flat(spec.description) in out, spec.name
    assert '[INFO]' not in result.stdout + result.stderr


@pytest.mark.parametrize('script', ['bag_record', 'bag_play'])
def test_tool_help_is_usage_and_exit_0(script: str) -> None:
    """The recorder and the player answer --help before ROS starts."""
    result = _help([str(BIN / script), '--help'])
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {script}')
    assert '[INFO]' not in result.stdout + result.stderr


@pytest.mark.parametrize('command', ['', *sorted(COMMANDS)])
def test_csom_and_every_subcommand_answer_help(command: str) -> None:
    """`csom --help` and `csom NAME --help`: usage, exit 0."""
    argv = [str(BIN / 'csom'), *([command] if command else []), '--help']
    result = _help(argv)
    assert result.returncode == 0, result.stderr
    assert f'usage: csom {command}'.strip() in result.stdout


def test_a_node_refuses_an_option_it_does_not_have() -> None:
    """Anything before --ros-args is the node's own: a stray option is a usage error."""
    result = _help([str(BIN / 'mapper_node'), '--learning-rate', '0.2'])
    assert result.returncode == 2
    assert 'unrecognized arguments: --learning-rate' in result.stderr


def test_parameters_help_shows_type_default_range_and_read_only() -> None:
    """One entry per spec: the facts on the first line, the help below it."""
    spec = ParamSpec(name='rate', type=float, default=2.0, low=0.0, high=10.0, low_open=True,
                     description='how often', read_only=True)
    assert parameters_help([spec]) == (
        '  rate (float; default 2.0; a number in (0, 10]; read-only)\n      how often')


@pytest.mark.parametrize(('given', 'nearest'), [
    ('learnig_rate', 'learning_rate'), ('map_fle', 'map_file'), ('LEARNING_RATE', None),
    ('zzz', None)])
def test_nearest_name(given: str, nearest: str | None) -> None:
    """A misspelling finds its name; something unlike every name finds none."""
    known = [s.name for s in NODE_SPECS['mapper_node']]
    assert nearest_name(given, known) == nearest


def _wait_for(proc: NodeProcess, text: str, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in proc.output():
            return True
        if proc.proc.poll() is not None:
            break
        time.sleep(0.05)
    return text in proc.output()


def test_mapper_node_names_an_undeclared_parameter_and_its_nearest(tmp_path: Path) -> None:
    """From -p and from a params file: one warning each, with the likely name; the node runs
    on with its defaults; declared and rclpy's own parameters are not warned about."""
    params = tmp_path / 'p.yaml'
    params.write_text("/**:\n  ros__parameters:\n    map_fle: 'x.json'\n"
                      '    reorder_window: 1.0\n    qqq_nothing_like_it: 3\n')
    proc = NodeProcess('mapper_node', ['--ros-args', '-r', '__ns:=/typo', '-p',
                                       'learnig_rate:=0.1', '-p', 'use_sim_time:=false',
                                       '--params-file', str(params)], tmp_path / 'mapper.log')
    try:
        assert _wait_for(proc, 'mapping from', 90.0), proc.output()
        assert _wait_for(proc, 'qqq_nothing_like_it', 10.0), proc.output()
    finally:
        assert proc.stop() == 0
    lines = [line for line in proc.output().splitlines() if 'is not a parameter' in line]
    assert len(lines) == 3, lines
    assert any("'learnig_rate'" in x and "did you mean 'learning_rate'?" in x for x in lines)
    assert any("'map_fle'" in x and "did you mean 'map_file'?" in x for x in lines)
    assert any("'qqq_nothing_like_it'" in x and 'mapper_node --help' in x for x in lines)
    assert all('WARN' in x for x in lines)


def test_sim_node_names_an_undeclared_parameter(tmp_path: Path) -> None:
    """sim_node has the same check (its own declared names)."""
    proc = NodeProcess('sim_node', ['--ros-args', '-r', '__ns:=/simtypo', '-p', 'sed:=3',
                                    '-p', 'real_time_factor:=1.0'], tmp_path / 'sim.log')
    try:
        assert _wait_for(proc, "'sed' is not a parameter", 90.0), proc.output()
    finally:
        assert proc.stop() == 0
    assert "did you mean 'seed'?" in proc.output()

