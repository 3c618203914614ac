"""tools/build_interfaces.py: up to date is a no-op, and what a build lacks is one clear line.

The build itself ran when `make` made the venv (it is what the typed-service tests in
test/test_mapper_node.py use); here only its decisions, which take no minute of compiling.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TOOL = REPO / 'tools' / 'build_interfaces.py'


def _run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(TOOL), *args], capture_output=True, text=True,
                          timeout=120, env=env, check=False)


def test_the_venvs_package_is_up_to_date_and_imports() -> None:
    done = _run()
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f'build_interfaces: csom_msgs is up to date in {sys.prefix}'
    from csom_msgs.msg import Graph, GraphNode  # built from msg_defs/csom_msgs

    assert GraphNode.KIND_VICTIM == 1 and Graph().header.frame_id == ''


def test_no_compiler_is_one_line_naming_what_to_install(tmp_path: Path) -> None:
    """With only the venv's bin on PATH (cmake and ninja, no cc), a forced build stops at once."""
    env = {k: v for k, v in os.environ.items() if k not in ('CC', 'CXX', 'ROS_DISTRO')}
    env['PATH'] = str(Path(sys.executable).parent)
    done = _run('--force', env=env)
    assert done.returncode == 2
    assert done.stdout == ''
    assert done.stderr == ('build_interfaces: cannot build csom_msgs: no C compiler found '
                           "(install gcc and g++, for example Debian's build-essential, or set "
                           'CC)\n')


def test_a_sourced_ros_install_is_left_to_colcon() -> None:
    done = _run(env=dict(os.environ, ROS_DISTRO='jazzy'))
    assert done.returncode == 0
    assert 'build csom_msgs with colcon' in done.stdout
