"""A node stopped by SIGINT or SIGTERM exits 0 with no traceback, even under load, every time.

rclpy's own handlers shut the context down from another thread while the node runs on
(csom_mapper/ros/shutdown.py); before the fix about half the SIGTERM stops of a busy node
ended in an RCLError traceback and exit 1.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_harness import NodeProcess, TestClient

from csom_mapper.ros.shutdown import StopSignals, spin_until_stopped

pytestmark = pytest.mark.ros

SIMS = 4  # feeders: each a sim_node at 8x real time in a namespace of its own
MAPPERS_PER_SIM = 5  # 20 mappers in all, each mapping its sim's stream
STOP_GAP_S = 0.1  # one stop after the other: the rest stay busy while one stops


@pytest.fixture
def burners() -> Iterator[list[subprocess.Popen[bytes]]]:
    """A CPU-bound process per core, for as long as the test wants load."""
    procs: list[subprocess.Popen[bytes]] = []
    yield procs
    for p in procs:
        p.kill()
        p.wait(10)


def _start_burning(procs: list[subprocess.Popen[bytes]]) -> None:
    for _ in range(os.cpu_count() or 2):
        procs.append(subprocess.Popen([sys.executable, '-c', 'while True: pass']))


class Received:
    """Messages received so far per mapper, as its latest /diagnostics says.

    Kept up to date in the subscription's callback, so a check costs a look-up per mapper
    however many reports came. The client takes one message per spin and checks between two:
    a check that re-read every report so far, once per mapper, took 0.3-0.5 s here with both
    cores busy, so the client took 2-4 of the 20 reports a second, each from a mapper at
    random, and some mapper's next report could go unseen past the wait's minute.
    """

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def on_diagnostics(self, array: DiagnosticArray) -> None:
        for status in array.status:
            if status.name.startswith('csom_mapper: /stop'):
                self.counts[status.name.split(': ', 1)[1]] = sum(
                    int(kv.value) for kv in status.values if kv.key.startswith('received.'))


@pytest.mark.alone  # its burners and 24 nodes would starve the tests beside it
def test_twenty_mappers_and_four_sims_stop_cleanly_under_load(
        tmp_path: Path, burners: list[subprocess.Popen[bytes]]) -> None:
    """Every node busy (mapping, simulating) with every core burning; SIGINT or SIGTERM,
    one after the other: each exits 0 and prints no traceback."""
    sims = [NodeProcess('sim_node', ['--ros-args', '-r', f'__ns:=/stop{i}',
                                     '-p', 'real_time_factor:=8.0'], tmp_path / f'sim{i}.log')
            for i in range(SIMS)]
    mappers = {f'/stop{i}/mapper_{k}': NodeProcess(
        'mapper_node', ['--ros-args', '-r', f'__ns:=/stop{i}', '-r', f'__node:=mapper_{k}'],
        tmp_path / f'mapper{i}_{k}.log') for i in range(SIMS) for k in range(MAPPERS_PER_SIM)}
    client = TestClient('csom_stop_watcher')
    t0 = time.monotonic()
    try:
        received = Received()
        counts = received.counts
        client.node.create_subscription(DiagnosticArray, '/diagnostics',
                                        received.on_diagnostics, 100)
        client.require(lambda: all(counts.get(n, 0) > 0 for n in mappers), 120.0,
                       'every mapper receiving its sim')
        started = time.monotonic() - t0
        _start_burning(burners)
        seen = dict(counts)
        client.require(lambda: all(counts[n] > seen[n] for n in mappers), 60.0,
                       'every mapper receiving more under load')
        stops = [*mappers.values(), *sims]
        signals = [signal.SIGINT if j % 2 == 0 else signal.SIGTERM for j in range(len(stops))]
        t1 = time.monotonic()
        for proc, sig in zip(stops, signals, strict=True):
            proc.proc.send_signal(sig)
            time.sleep(STOP_GAP_S)  # spacing, not a wait for a condition
        codes = [proc.proc.wait(60) for proc in stops]
        stopping = time.monotonic() - t1
    finally:
        client.close()
        for proc in [*mappers.values(), *sims]:
            proc.stop(timeout=10.0)
    bad = [(proc.log.name, sig.name, code, proc.output()[-1500:])
           for proc, sig, code in zip(stops, signals, codes, strict=True)
           if code != 0 or 'Traceback' in proc.output()]
    assert not bad, bad
    print(f'{len(stops)} stops: nodes up in {started:.1f} s, stopped in {stopping:.1f} s, '
          f'{time.monotonic() - t0:.1f} s in all')


def test_a_stop_signal_only_ends_the_spin_and_a_second_interrupts() -> None:
    """In-process: SIGTERM sent from a callback ends the spin after that callback, the
    context is still up (nothing shut it down underneath), the handlers are put back."""
    client = TestClient('csom_stop_self')
    before = signal.getsignal(signal.SIGTERM)
    calls: list[int] = []
    try:
        node: Node = client.node

        def kill_self() -> None:
            calls.append(1)
            if len(calls) == 3:
                os.kill(os.getpid(), signal.SIGTERM)

        node.create_timer(0.01, kill_self)
        executor: SingleThreadedExecutor = client.executor
        with StopSignals() as stop:
            spin_until_stopped(executor, stop)
            assert stop.requested and stop.received == signal.SIGTERM
            assert rclpy.ok(context=client.context)
            assert len(calls) == 3
            with pytest.raises(KeyboardInterrupt):
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5.0)  # not reached: the handler raises as soon as os.kill returns
        assert signal.getsignal(signal.SIGTERM) is before
    finally:
        client.close()
