"""Test-wide set-up: DDS stays on loopback and every test run gets a ROS_DOMAIN_ID of its own."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from csom_mapper.ros.ros_env import reserve_domain_id

# Set before any test imports rclpy or starts a subprocess, so all of them inherit it.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ['ROS_DOMAIN_ID'] = str(reserve_domain_id())

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / 'shared' / 'data'


@pytest.fixture(scope='session')
def shared_data() -> Path:
    """The read-only real material (bags, Nav2 graphs) next to the repository."""
    if not SHARED_DATA.is_dir():
        pytest.fail(f'shared data folder missing: {SHARED_DATA}')
    return SHARED_DATA


@pytest.fixture(autouse=True)
def _no_node_outlives_its_test() -> Iterator[None]:
    """Whatever a test leaves running (it failed before its own stop) is stopped after it."""
    harness = sys.modules.get('ros_harness')
    before = harness.live_nodes() if harness is not None else set()
    yield
    harness = sys.modules.get('ros_harness')
    if harness is not None:
        harness.stop_leftovers(before)


# The commands that talk DDS: the nodes and the csom subcommands that start or ask them.
_DDS_SCRIPTS = frozenset({'mapper_node', 'sim_node', 'bag_record', 'bag_play', 'team_node',
                          'team_relay'})
_DDS_SUBCOMMANDS = frozenset({'demo', 'launch', 'map', 'param', 'victim', 'view'})
_ROS_ALLOWED = {'now': True}


def _dds_command(argv: object) -> str | None:
    """The DDS-using program an argv starts, or None (`csom bench live|soak` included)."""
    if isinstance(argv, str | bytes | os.PathLike):
        return None  # a shell line or a bare program: not how the tests start nodes
    words = [os.fspath(a) if isinstance(a, os.PathLike) else str(a) for a in argv]
    if not words:
        return None
    name = Path(words[0]).name
    if name in _DDS_SCRIPTS:
        return name
    rest = words[1:]
    if rest[:2] == ['-m', 'csom_mapper.cli']:
        name, rest = 'csom', rest[2:]
    if name == 'csom' and rest and (
            rest[0] in _DDS_SUBCOMMANDS or rest[:2] in (['bench', 'live'], ['bench', 'soak'])):
        return f'csom {" ".join(rest[:2])}'
    return None


def _refuse_unmarked(what: str) -> None:
    if not _ROS_ALLOWED['now']:
        pytest.fail(f'{what} talks DDS: mark the test `@pytest.mark.ros` (or its module '
                    '`pytestmark = pytest.mark.ros`)', pytrace=False)


def _guard_dds() -> None:
    """Wrap rclpy.init and subprocess.Popen so that a test without the `ros` marker cannot use DDS.

    `make check` leaves the ros tests out; this keeps that promise honest.
    """
    import subprocess

    popen_init = subprocess.Popen.__init__
    if not getattr(popen_init, '_csom_guard', False):
        def guarded_popen(self: subprocess.Popen[Any], args: Any, *rest: Any, **kw: Any) -> None:
            command = _dds_command(args)
            if command is not None:
                _refuse_unmarked(command)
            popen_init(self, args, *rest, **kw)

        guarded_popen._csom_guard = True
        subprocess.Popen.__init__ = guarded_popen
    rclpy = sys.modules.get('rclpy')
    if rclpy is not None and not getattr(rclpy.init, '_csom_guard', False):
        init = rclpy.init

        def guarded_init(*args: Any, **kw: Any) -> Any:
            _refuse_unmarked('rclpy.init')
            return init(*args, **kw)

        guarded_init._csom_guard = True
        rclpy.init = guarded_init


# The files that take longest here (30-70 s each, in this order), run first: `make test`
# runs the DDS tests in two processes with xdist's loadfile, which hands the files out in
# collection order, so a long file begun last would leave one process working alone.
_LONGEST_FIRST = ('test_launch_respawn.py', 'test_nodes_together.py',
                  'test_live_equals_offline.py', 'test_team_live.py', 'test_view_browser.py',
                  'test_mapper_node.py', 'test_team_bag_equals_base.py', 'test_victim_ops.py',
                  'test_bag_record.py', 'test_map_cli.py', 'test_bag_play.py')


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest files first (above); a file's tests stay together and in their order."""
    rank = {name: k for k, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    """Each test may use DDS only when it is marked `ros`."""
    _guard_dds()
    _ROS_ALLOWED['now'] = item.get_closest_marker('ros') is not None
    try:
        yield
    finally:
        _ROS_ALLOWED['now'] = True
