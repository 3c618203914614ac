"""The exit watchdog ends a process whose main thread is stuck holding the GIL, and only then.

The stuck call is libc's sleep() called through ctypes.PyDLL, which keeps the GIL as rclpy
keeps it inside a livelocked Fast DDS teardown (csom_mapper/ros/shutdown.py): no Python
thread or signal handler could end such a process; each case would hang for its 60 s.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest
from ros_harness import ros_env

STUCK = 'import ctypes; ctypes.PyDLL(None).sleep(60)'  # holds the GIL for 60 s
CAP_S = 30.0  # a watchdog that does not fire fails the case by TimeoutExpired


def _run(code: str) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=CAP_S, env=ros_env())
    return done, time.monotonic() - t0


def test_an_armed_watchdog_exits_with_its_code_from_under_a_held_gil() -> None:
    done, took = _run(f'''
        from csom_mapper.ros import _exit_watchdog
        _exit_watchdog.arm(0.5, 0, b'watchdog: gave up\\n')
        {STUCK}
        print('not reached')
    ''')
    assert done.returncode == 0, done.stderr
    assert done.stderr.endswith('watchdog: gave up\n')
    assert 'not reached' not in done.stdout
    assert took < CAP_S


def test_a_disarmed_watchdog_lets_the_process_go_on() -> None:
    done, _ = _run('''
        import time
        from csom_mapper.ros import _exit_watchdog
        _exit_watchdog.arm(0.2, 0, b'watchdog: gave up\\n')
        _exit_watchdog.disarm()
        time.sleep(0.8)
        print('went on')
        raise SystemExit(3)
    ''')
    assert (done.returncode, done.stdout, done.stderr) == (3, 'went on\n', '')


def test_arming_again_replaces_the_last_arm() -> None:
    done, _ = _run(f'''
        from csom_mapper.ros import _exit_watchdog
        _exit_watchdog.arm(0.2, 5, b'first\\n')
        _exit_watchdog.arm(1.0, 6, b'second\\n')
        {STUCK}
    ''')
    assert (done.returncode, done.stderr) == (6, 'second\n')


def test_a_bad_delay_is_refused() -> None:
    from csom_mapper.ros import _exit_watchdog
    for bad in (0.0, -1.0, float('nan'), 1e9):
        with pytest.raises(ValueError, match='seconds must be in'):
            _exit_watchdog.arm(bad, 0, b'')


@pytest.mark.ros
def test_release_saves_first_then_ends_a_teardown_that_hangs() -> None:
    """A node whose destroy_node hangs holding the GIL: `close` ran (the save), the process
    exits with the node's code after the limit, and says why."""
    done, _ = _run(f'''
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from csom_mapper.ros.shutdown import init, release

        class Stuck(Node):
            def destroy_node(self):
                {STUCK}

        init([])
        executor = SingleThreadedExecutor()
        node = Stuck('csom_stuck_teardown')
        executor.add_node(node)
        release('stuck_node', executor, [node], code=0, close=lambda: print('saved'),
                limit_s=1.0)
        print('not reached')
    ''')
    assert done.returncode == 0, done.stderr
    assert done.stdout == 'saved\n'
    assert 'stuck_node: DDS teardown still running after 1 s' in done.stderr


@pytest.mark.ros
def test_release_of_a_healthy_node_returns() -> None:
    done, _ = _run('''
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from csom_mapper.ros.shutdown import init, release

        init([])
        executor = SingleThreadedExecutor()
        node = Node('csom_healthy_teardown')
        executor.add_node(node)
        release('healthy_node', executor, [node], code=4, limit_s=5.0)
        print('returned')
        raise SystemExit(7)
    ''')
    assert (done.returncode, done.stdout) == (7, 'returned\n'), done.stderr
    assert 'teardown still running' not in done.stderr
