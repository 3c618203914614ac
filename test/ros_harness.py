"""Helpers for tests that talk to real nodes over DDS (loopback, this run's ROS_DOMAIN_ID).

Nodes run as their real console scripts in subprocesses; the test side is an rclpy node in
a private Context spun by an explicit executor until a condition holds, with a cap.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

BIN = Path(sys.executable).parent


def ros_env() -> dict[str, str]:
    """The test run's environment: conftest set loopback discovery and the domain id."""
    env = dict(os.environ)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID']
    env['PYTHONUNBUFFERED'] = '1'
    return env


_LIVE: list[NodeProcess] = []


def live_nodes() -> set[int]:
    """Ids of the node processes running now (see stop_leftovers)."""
    return {id(p) for p in _LIVE}


def stop_leftovers(keep: set[int]) -> None:
    """Stop the nodes a test started and left running (a failed assertion, a timeout).

    Those in `keep` (started before the test, by a module fixture) stay.
    """
    for proc in [p for p in _LIVE if id(p) not in keep]:
        proc.stop(timeout=5.0)


class NodeProcess:
    """A console script in a subprocess with its output in a log file."""

    def __init__(self, script: str, args: Sequence[str], log: Path) -> None:
        self.log = log
        self._fh = open(log, 'w')  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([str(BIN / script), *args], stdout=self._fh,
                                     stderr=subprocess.STDOUT, env=ros_env())
        _LIVE.append(self)

    def output(self) -> str:
        return self.log.read_text()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._fh.close()
        if self in _LIVE:
            _LIVE.remove(self)
        return self.proc.returncode


class TestClient:
    """An rclpy node in its own Context, spun until conditions hold."""

    __test__ = False

    def __init__(self, name: str = 'csom_test_client') -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def require(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until the condition holds; fail the test naming `what` when the time is up."""
        if not self.spin_until(condition, timeout):
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 20.0,
             retry_every: float = 3.0) -> Any:
        """Call a service; resend every `retry_every` s until `timeout`.

        A resend matters after a server was killed and restarted: discovery still lists the
        dead server for a while, and a request sent before the new one is matched is lost.
        """
        client = self.node.create_client(srv_type, name)
        end = time.monotonic() + timeout
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                raise AssertionError(f'service {name} not available within {timeout} s')
            while time.monotonic() < end:
                future = client.call_async(request)
                wait = min(retry_every, max(0.0, end - time.monotonic()))
                if self.spin_until(future.done, wait):
                    return future.result()
                client.remove_pending_request(future)
            raise AssertionError(f'service {name} did not answer within {timeout} s')
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class MapperStatus:
    """The latest /diagnostics values of the mapper_node in namespace `ns`, as strings."""

    def __init__(self, client: TestClient, ns: str) -> None:
        self.client = client
        self.name = f'{ns.rstrip("/")}/mapper_node'
        self.reports = 0
        self.values: dict[str, str] = {}
        client.node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 10)

    def _on(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(self.name):
                self.values = {v.key: v.value for v in status.values}
                self.reports += 1

    def received(self) -> int:
        """Messages the mapper's session has taken, every input together."""
        return sum(int(v) for k, v in self.values.items() if k.startswith('received.'))

    def wait(self, condition: Callable[[MapperStatus], bool], timeout: float, what: str) -> None:
        """Spin until a report satisfies `condition`; fail with the last report otherwise."""
        if not self.client.spin_until(lambda: bool(self.values) and condition(self), timeout):
            raise AssertionError(f'timed out after {timeout} s waiting for {what}; '
                                 f'last report: {self.values}')

    def settled(self, timeout: float = 30.0) -> None:
        """Wait until the mapper holds nothing and took nothing between two of its reports
        (1 s apart): the input has stopped and the reorder window is flushed."""
        seen = [-1, -1]  # reports, messages taken at the last report that held nothing

        def quiet(status: MapperStatus) -> bool:
            if status.reports == seen[0]:
                return False
            if status.values.get('held') != '0':
                seen[:] = [status.reports, -1]
                return False
            was, seen[:] = seen[1], [status.reports, status.received()]
            return was == seen[1]

        self.wait(quiet, timeout, 'the mapper to hold nothing and take nothing new')
