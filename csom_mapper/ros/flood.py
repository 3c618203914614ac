"""The ROS side of `csom bench live` and `csom bench soak`: a pose flood into a mapper_node.

A mapper_node (its real console script) in the namespace NS maps from PoseStamped
(pose_source 'pose', every pose one free-space observation), applies on arrival
(reorder_window 0) and echoes, for every ECHO_EVERY-th pose, its stamp and the wall time it
was applied on csom/processed (csom_mapper.ros.echoes). The flood publisher, a child process
(`python -m csom_mapper.ros.flood flood RATE COUNT READERS DEPTH`), sends poses at a fixed
rate over reliable QoS, each stamped with the wall time it was sent. The `EchoCollector`
node gathers the echoes and reads the mapper's observation count (csom/get_graph), so a
benchmark can count what was lost and measure publish -> map update on one clock.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from typing import IO, Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64MultiArray
from std_srvs.srv import Trigger

from csom_mapper.ros.echoes import TOPIC as ECHO_TOPIC
from csom_mapper.ros.ros_env import find_executable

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
    Reliable, keep-last `depth` (1000 for `csom bench live`). Not keep-all: a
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
    return [sys.executable, '-m', 'csom_mapper.ros.flood', 'flood', str(rate), str(count),
            str(readers), str(depth)]


def start_mapper(env: dict[str, str], *params: str,
                 log: IO[str] | int = subprocess.DEVNULL) -> subprocess.Popen[bytes]:
    """mapper_node (its console script) in NS with MAPPER_PARAMS and `params` ('name:=value')."""
    args = [find_executable('mapper_node'), '--ros-args', '-r', f'__ns:={NS}']
    for param in (*MAPPER_PARAMS, *params):
        args += ['-p', param]
    return subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT)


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


if __name__ == '__main__':
    if len(sys.argv) == 6 and sys.argv[1] == 'flood':
        _flood(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
    else:
        sys.exit('usage: python -m csom_mapper.ros.flood flood RATE COUNT READERS DEPTH')
