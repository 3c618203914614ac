"""`csom bench live`: flood a real mapper_node over loopback DDS and measure what it keeps up with.

Three processes, so none steals another's interpreter lock: a mapper_node (its real console
script) mapping from PoseStamped (pose_source 'pose', every pose one free-space observation),
applying on arrival (reorder_window 0) and echoing, for every 10th pose, its stamp and the
wall time it was applied on csom/processed; a flood publisher (`python -m
csom_mapper.ros.bench_live flood`) sending poses at a fixed rate over reliable QoS,
each stamped with the wall time it was sent; and this process, which collects the echoes
and reads the mapper's observation count (csom/get_graph) before and after each rate:
lost = sent - observations made; latency = applied - sent (publish -> map update, one
machine, one clock).

The result: one row per rate tried, `{"asked", "sent", "count", "lost", "p50_ms", "p99_ms",
"echoes"}` (asked and sent in msgs/s, count the messages sent, lost those never mapped, the
latencies in ms over the echoes), in `rates`; `max_msgs_per_s` is the highest rate kept up
with (`kept_up`: nothing lost, at least 90 % of the asked rate sent, and p99 under the
target of csom_mapper/formats/targets.py, LIVE_P99_MS), with its `lost` and `p99_latency_ms`.
Rates are tried upwards until one loses messages or cannot be sent.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from csom_mapper.formats.targets import LIVE_LOST, LIVE_P99_MS
from csom_mapper.ros.ros_env import find_executable, isolated_ros_env

RATES = (1000, 2000, 5000, 7500, 10000, 15000, 20000)
SECONDS_PER_RATE = 3.0
ECHO_EVERY = 10
NS = '/bench'


def _flood(rate: int, count: int) -> None:
    """The flood publisher (a child process): `count` poses at `rate` per second, then a report."""
    rclpy.init()
    node = rclpy.create_node('csom_bench_flood')
    pub = node.create_publisher(PoseStamped, f'{NS}/pose', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    time.sleep(0.5)  # let the reader side finish matching too
    msg = PoseStamped()
    msg.pose.orientation.w = 1.0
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


def bench_live(rates: tuple[int, ...] = RATES,
               seconds: float = SECONDS_PER_RATE) -> dict[str, Any]:
    """Flood at each rate in turn; the highest rate with nothing lost, its figures, all rows."""
    env = isolated_ros_env()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    mapper = subprocess.Popen(
        [find_executable('mapper_node'), '--ros-args', '-r', f'__ns:={NS}',
         '-p', 'pose_source:=pose', '-p', 'free_space_from:=pose', '-p', 'reorder_window:=0.0',
         '-p', f'echo_every:={ECHO_EVERY}', '-p', 'input_qos:=reliable', '-p', 'marker_rate:=1.0'],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('csom_bench_live', context=context)
    lock = threading.Lock()
    latencies: list[int] = []

    def on_echo(h: Header) -> None:
        with lock:
            latencies.append(int(h.frame_id) - (h.stamp.sec * 1_000_000_000 + h.stamp.nanosec))

    node.create_subscription(Header, f'{NS}/csom/processed', on_echo, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    graph = node.create_client(Trigger, f'{NS}/csom/get_graph')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def observations() -> int:
        future = graph.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=20.0)
        if not future.done():
            raise RuntimeError('mapper_node did not answer csom/get_graph')
        return int(json.loads(future.result().message)['state']['observations'])

    spinning = threading.Event()

    def spin() -> None:
        while spinning.is_set():
            executor.spin_once(timeout_sec=0.05)

    results: list[dict[str, Any]] = []
    try:
        if not graph.wait_for_service(timeout_sec=60.0):
            raise RuntimeError('mapper_node did not start')
        for rate in rates:
            before = observations()
            with lock:
                latencies.clear()
            count = int(rate * seconds)
            spinning.set()
            spinner = threading.Thread(target=spin, daemon=True)
            spinner.start()
            flood = subprocess.run(
                [sys.executable, '-m', 'csom_mapper.ros.bench_live', 'flood', str(rate),
                 str(count)], env=env, capture_output=True, text=True, timeout=120, check=False)
            time.sleep(1.0)  # the last echoes
            spinning.clear()
            spinner.join()
            if flood.returncode != 0:
                raise RuntimeError(f'flood publisher failed: {flood.stderr[-2000:]}')
            report = json.loads(flood.stdout.strip().splitlines()[-1])
            made = observations() - before
            with lock:
                lat = np.array(latencies, dtype=float) / 1e6
            row = {'asked': rate, 'sent': round(count / report['sent_s']), 'count': count,
                   'lost': count - made,
                   'p50_ms': round(float(np.percentile(lat, 50)), 3) if len(lat) else None,
                   'p99_ms': round(float(np.percentile(lat, 99)), 3) if len(lat) else None,
                   'echoes': len(lat)}
            results.append(row)
            print(f'  {rate:6d} msg/s asked, {row["sent"]:6d} sent/s: lost {row["lost"]}'
                  f'{LIVE_LOST.mark(row["lost"])}, p50 {row["p50_ms"]} ms, p99 '
                  f'{row["p99_ms"]} ms{LIVE_P99_MS.mark(row["p99_ms"])} '
                  f'({row["echoes"]} echoes)', flush=True)
            if row['lost'] > 0 or row['sent'] < 0.9 * rate:
                break
    finally:
        spinning.clear()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        mapper.terminate()
        try:
            mapper.wait(15)
        except subprocess.TimeoutExpired:
            mapper.kill()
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
    if len(sys.argv) == 4 and sys.argv[1] == 'flood':
        _flood(int(sys.argv[2]), int(sys.argv[3]))
    else:
        print(json.dumps(bench_live()))
