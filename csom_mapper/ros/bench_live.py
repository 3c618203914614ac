"""`csom bench live`: flood a real mapper_node over loopback DDS and measure what it keeps up with.

Three processes, so none steals another's interpreter lock: a mapper_node (its real console
script) mapping from PoseStamped (pose_source 'pose', every pose one free-space observation),
applying on arrival (reorder_window 0) and echoing, for every 10th pose, its stamp and the
wall time it was applied on csom/processed; a flood publisher (`python -m
csom_mapper.ros.bench_live flood`) sending poses at a fixed rate over reliable QoS,
each stamped with the wall time it was sent; and this process, which collects the echoes
and reads the mapper's observation count (csom/get_graph) before and after each rate:
lost = sent - observations made; latency = applied - sent (publish -> map update, one
machine, one clock). The mapper sends its echoes in batches (csom_mapper.ros.echoes).

The result: one row per rate tried, `{"asked", "sent", "count", "lost", "p50_ms", "p99_ms",
"echoes"}` (asked and sent in msgs/s, count the messages sent, lost those never mapped, the
latencies in ms over the echoes), in `rates`; `max_msgs_per_s` is the highest rate kept up
with (`kept_up`: nothing lost, at least 90 % of the asked rate sent, and p99 under the
target of csom_mapper/formats/targets.py, LIVE_P99_MS), with its `lost` and `p99_latency_ms`.
Rates are tried upwards until one loses messages or cannot be sent.

The pieces (`start_mapper`, `flood_command`, `EchoCollector`) also serve `csom bench soak`
(csom_mapper.ros.bench_soak), which runs one rate for minutes with bag_record beside.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from typing import IO, Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64MultiArray
from std_srvs.srv import Trigger

from csom_mapper.formats.targets import LIVE_LOST, LIVE_P99_MS
from csom_mapper.ros.echoes import TOPIC as ECHO_TOPIC
from csom_mapper.ros.ros_env import find_executable, isolated_ros_env

RATES = (1000, 2000, 5000, 7500, 10000, 15000, 20000)
SECONDS_PER_RATE = 3.0
ECHO_EVERY = 10
NS = '/bench'
POSE_TOPIC = f'{NS}/pose'
#: mapper_node's parameters in every flood: one observation per pose, applied on arrival.
MAPPER_PARAMS = ('pose_source:=pose', 'free_space_from:=pose', 'reorder_window:=0.0',
                 f'echo_every:={ECHO_EVERY}', 'input_qos:=reliable', 'marker_rate:=1.0')


def _flood(rate: int, count: int, readers: int = 1, depth: int = 1000) -> None:
    """The flood publisher (a child process): `count` poses at `rate` per second, then a report.

    It waits for `readers` subscriptions, prints `{"started": wall ns}` as it starts sending
    and `{"sent", "sent_s"}` once every reader acknowledged everything (or 10 s passed).
    Reliable, keep-last `depth` (1000 for `csom bench live`, as before). Not keep-all: a
    keep-all writer whose readers' acknowledgements lag on a loaded machine fills its history
    and then fails to publish ('cannot publish data', seen 2.5 minutes into a soak).
    """
    rclpy.init()
    node = rclpy.create_node('csom_bench_flood')
    pub = node.create_publisher(PoseStamped, POSE_TOPIC, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + 30.0
    while pub.get_subscription_count() < readers and time.monotonic() < end:
        time.sleep(0.01)
    time.sleep(0.5)  # let the reader side finish matching too
    msg = PoseStamped()
    msg.pose.orientation.w = 1.0
    print(json.dumps({'started': time.time_ns()}), flush=True)
    t0 = time.monotonic()
    for i in range(count):
        ahead = t0 + i / rate - time.monotonic()
        if ahead > 0.0:
            time.sleep(ahead)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
        angle = 2.0 * math.pi * (i % 2000) / 2000.0  # a 30 m loop, walked over and over
        msg.pose.position.x = 4.8 * math.cos(angle)
        msg.pose.position.y = 4.8 * math.sin(angle)
        pub.publish(msg)
    sent_s = time.monotonic() - t0
    end = time.monotonic() + 10.0  # reliable: stay until the mapper acknowledged everything
    while not pub.wait_for_all_acked(rclpy.duration.Duration(seconds=0.5)) and \
            time.monotonic() < end:
        pass
    print(json.dumps({'sent': count, 'sent_s': sent_s}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def flood_command(rate: int, count: int, *, readers: int = 1, depth: int = 1000) -> list[str]:
    """The command line of the flood publisher child (see `_flood`)."""
    return [sys.executable, '-m', 'csom_mapper.ros.bench_live', 'flood', str(rate), str(count),
            str(readers), str(depth)]


def start_mapper(env: dict[str, str], *params: str,
                 log: IO[str] | int = subprocess.DEVNULL) -> subprocess.Popen[bytes]:
    """mapper_node (its console script) in NS with MAPPER_PARAMS and `params` ('name:=value')."""
    args = [find_executable('mapper_node'), '--ros-args', '-r', f'__ns:={NS}']
    for param in (*MAPPER_PARAMS, *params):
        args += ['-p', param]
    return subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT)


def percentile_ms(latencies_ns: Sequence[int], q: float) -> float | None:
    """The q-th percentile of latencies in ns, in ms rounded to µs (None: no latency)."""
    if not latencies_ns:
        return None
    return round(float(np.percentile(np.asarray(latencies_ns, dtype=float), q)) / 1e6, 3)


class EchoCollector:
    """The benchmark's own node: the mapper's echoes, its observation count, its DDS losses.

    Echoes are kept as (sent wall ns, latency ns). `observations()` spins the executor in
    the calling thread, so call it while the echo spinner (`start`/`stop`) is stopped.
    """

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('csom_bench_live', context=self.context)
        self._lock = threading.Lock()
        self._echoes: list[tuple[int, int]] = []
        self.diagnostics: dict[str, str] = {}  # the mapper's last /diagnostics key -> value
        self.node.create_subscription(Int64MultiArray, f'{NS}/{ECHO_TOPIC}', self._on_echo,
                                      QoSProfile(depth=1000,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self._graph = self.node.create_client(Trigger, f'{NS}/csom/get_graph')
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spinning = threading.Event()
        self._spinner: threading.Thread | None = None

    def _on_echo(self, msg: Int64MultiArray) -> None:
        data = msg.data.tolist()  # [stamp0, applied0, stamp1, ...] (csom_mapper.ros.echoes)
        pairs = [(sent, applied - sent) for sent, applied in zip(data[::2], data[1::2],
                                                                 strict=True)]
        with self._lock:
            self._echoes += pairs

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == 'csom_mapper':
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def wait_for_mapper(self, timeout_s: float = 60.0) -> None:
        """Wait until the mapper answers csom/get_graph; RuntimeError when it never does."""
        if not self._graph.wait_for_service(timeout_sec=timeout_s):
            raise RuntimeError('mapper_node did not start')

    def observations(self, timeout_s: float = 20.0, retry_s: float = 3.0) -> int:
        """The observations the mapper's map has taken so far (csom/get_graph).

        The request is sent again every `retry_s`: a service can see a client's request
        before its response writer has matched the client's reader, and then drops the
        response ('failed to send response (timeout)', seen here just after start).
        """
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            future = self._graph.call_async(Trigger.Request())
            wait = min(retry_s, max(0.0, end - time.monotonic()))
            self.executor.spin_until_future_complete(future, timeout_sec=wait)
            if future.done():
                return int(json.loads(future.result().message)['state']['observations'])
            self._graph.remove_pending_request(future)
        raise RuntimeError('mapper_node did not answer csom/get_graph')

    def echoes(self, *, clear: bool = False) -> list[tuple[int, int]]:
        """The echoes collected so far (a copy), emptied with `clear`."""
        with self._lock:
            out = list(self._echoes)
            if clear:
                self._echoes.clear()
        return out

    def start(self) -> None:
        """Spin in a thread of its own, collecting echoes, until `stop`."""
        self._spinning.set()
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        while self._spinning.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        """Stop the spinner thread (after its current spin)."""
        self._spinning.clear()
        if self._spinner is not None:
            self._spinner.join()
            self._spinner = None

    def close(self) -> None:
        """Stop spinning and shut the node and its context down."""
        self.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stop_process(proc: subprocess.Popen[Any], timeout_s: float = 15.0) -> int:
    """SIGTERM (a clean stop for the nodes here), SIGKILL after `timeout_s`; the exit code."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)
    return int(proc.returncode)


def bench_live(rates: tuple[int, ...] = RATES,
               seconds: float = SECONDS_PER_RATE) -> dict[str, Any]:
    """Flood at each rate in turn; the highest rate with nothing lost, its figures, all rows."""
    env = isolated_ros_env()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    mapper = start_mapper(env)
    collector = EchoCollector()
    results: list[dict[str, Any]] = []
    try:
        collector.wait_for_mapper()
        for rate in rates:
            before = collector.observations()
            collector.echoes(clear=True)
            count = int(rate * seconds)
            collector.start()
            flood = subprocess.run(flood_command(rate, count), env=env, capture_output=True,
                                   text=True, timeout=120, check=False)
            time.sleep(1.0)  # the last echoes
            collector.stop()
            if flood.returncode != 0:
                raise RuntimeError(f'flood publisher failed: {flood.stderr[-2000:]}')
            report = json.loads(flood.stdout.strip().splitlines()[-1])
            made = collector.observations() - before
            lat = [lat for _, lat in collector.echoes()]
            row = {'asked': rate, 'sent': round(count / report['sent_s']), 'count': count,
                   'lost': count - made, 'p50_ms': percentile_ms(lat, 50),
                   'p99_ms': percentile_ms(lat, 99), 'echoes': len(lat)}
            results.append(row)
            print(f'  {rate:6d} msg/s asked, {row["sent"]:6d} sent/s: lost {row["lost"]}'
                  f'{LIVE_LOST.mark(row["lost"])}, p50 {row["p50_ms"]} ms, p99 '
                  f'{row["p99_ms"]} ms{LIVE_P99_MS.mark(row["p99_ms"])} '
                  f'({row["echoes"]} echoes)', flush=True)
            if row['lost'] > 0 or row['sent'] < 0.9 * rate:
                break
    finally:
        collector.close()
        stop_process(mapper)
    return summary(results)


def kept_up(row: dict[str, Any]) -> bool:
    """A rate kept up with: nothing lost, 90 % of it sent, p99 under the target."""
    return (row['lost'] == 0 and row['sent'] >= 0.9 * row['asked']
            and LIVE_P99_MS.met(row['p99_ms']))


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The JSON of the benchmark: the highest rate kept up with, its figures, every row."""
    best = max((r for r in rows if kept_up(r)), key=lambda r: r['asked'], default=None)
    return {'max_msgs_per_s': best['asked'] if best else 0,
            'lost': best['lost'] if best else None,
            'p99_latency_ms': best['p99_ms'] if best else None,
            'rates': rows}


if __name__ == '__main__':
    if len(sys.argv) == 6 and sys.argv[1] == 'flood':
        _flood(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
    else:
        print(json.dumps(bench_live()))
