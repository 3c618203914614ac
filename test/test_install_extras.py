"""The simulator is an install extra: mapping, replaying and the mapper node import no pybullet,
and the tools that need the world say which extra to install instead of a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[1] / 'config'

# Run a snippet in a fresh interpreter where `import pybullet` fails, as on an install
# without the `sim` extra (a None in sys.modules makes Python refuse the import).
WITHOUT_PYBULLET = "import sys; sys.modules['pybullet'] = None\n"


def _without_pybullet(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-c', WITHOUT_PYBULLET + code], capture_output=True,
                          text=True, timeout=120, check=False)


def test_the_mapper_node_and_the_replay_import_no_simulator() -> None:
    """The modules a robot's install runs load without pybullet."""
    done = _without_pybullet(
        'import csom_mapper.ros.mapper_node, csom_mapper.pipeline.replay, '
        'csom_mapper.pipeline.session, csom_mapper.cli.replay\n'
        "assert sys.modules['pybullet'] is None\n")
    assert done.returncode == 0, done.stderr


def test_a_real_bag_replays_without_the_simulator(shared_data: Path, tmp_path: Path) -> None:
    """`csom replay` of a recorded robot bag maps with no simulator installed."""
    bag = shared_data / 'realbags' / 'webots_epuck_range'
    done = _without_pybullet(
        'from csom_mapper.cli import main\n'
        f"sys.exit(main(['replay', {str(bag)!r}, '--params', {str(CONFIG / 'epuck.yaml')!r}, "
        f"'--out', {str(tmp_path / 'run')!r}, '--no-figure']))\n")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / 'run' / 'map.json').is_file()


def test_simulate_without_the_simulator_names_the_extra(tmp_path: Path) -> None:
    """`csom simulate` without pybullet: exit 2, the extra to install, no traceback."""
    done = _without_pybullet(
        'from csom_mapper.cli import main\n'
        f"sys.exit(main(['simulate', '--out', {str(tmp_path / 'sim')!r}]))\n")
    assert done.returncode == 2, done.stderr
    assert "pip install 'csom_mapper[sim]'" in done.stderr
    assert 'Traceback' not in done.stderr
    assert not (tmp_path / 'sim').exists()
