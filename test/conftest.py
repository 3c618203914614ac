"""Test-wide set-up: DDS stays on loopback and every test run gets a ROS_DOMAIN_ID of its own."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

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
    import sys

    harness = sys.modules.get('ros_harness')
    before = harness.live_nodes() if harness is not None else set()
    yield
    harness = sys.modules.get('ros_harness')
    if harness is not None:
        harness.stop_leftovers(before)
