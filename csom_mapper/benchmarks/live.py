"""`csom bench live`: flood a real mapper_node over loopback DDS and measure what it keeps up with.

Three processes, so none steals another's interpreter lock: a mapper_node, the flood
publisher and this process's echo collector (csom_mapper.ros.flood), which reads the
mapper's observation count (csom/get_graph) before and after each rate: lost = sent -
observations made; latency = applied - sent (publish -> map update, one machine, one clock).
The mapper sends its echoes in batches (csom_mapper.ros.echoes).

The result: one row per rate tried, `{"asked", "sent", "count", "lost", "p50_ms", "p99_ms",
"echoes"}` (asked and sent in msgs/s, count the messages sent, lost those never mapped, the
latencies in ms over the echoes), in `rates`; `max_msgs_per_s` is the highest rate kept up
with (`kept_up`: nothing lost, at least 90 % of the asked rate sent, and p99 under the
target of csom_mapper/benchmarks/targets.py, LIVE_P99_MS), with its `lost` and
`p99_latency_ms`. Rates are tried upwards until one loses messages or cannot be sent.
`csom bench soak` (csom_mapper.benchmarks.soak) runs one rate for minutes with bag_record
beside.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from csom_mapper.benchmarks.targets import LIVE_LOST, LIVE_MSGS_PER_S, LIVE_P99_MS
from csom_mapper.ros.flood import EchoCollector, flood_command, start_mapper, stop_process
from csom_mapper.ros.ros_env import isolated_ros_env

RATES = (1000, 2000, 5000, 7500, 10000, 15000, 20000)
SECONDS_PER_RATE = 3.0


def percentile_ms(latencies_ns: Sequence[int], q: float) -> float | None:
    """The q-th percentile of latencies in ns, in ms rounded to µs (None: no latency)."""
    if not latencies_ns:
        return None
    return round(float(np.percentile(np.asarray(latencies_ns, dtype=float), q)) / 1e6, 3)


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


def run(args: argparse.Namespace) -> int:
    """`csom bench live`: the highest rate kept up with and its p99; exit 1 when none was."""
    result = bench_live()
    best = result['max_msgs_per_s']
    p99 = result['p99_latency_ms']
    print(f'mapper_node keeps up with {best} msgs/s (reliable QoS, nothing lost, p99 '
          f'{LIVE_P99_MS.text()}){LIVE_MSGS_PER_S.mark(best)}; p99 publish -> map update '
          f'{p99} ms{LIVE_P99_MS.mark(p99)}')
    if args.json:
        print(json.dumps({k: result[k]
                          for k in ('max_msgs_per_s', 'lost', 'p99_latency_ms', 'rates')}))
    return 0 if best else 1


if __name__ == '__main__':
    print(json.dumps(bench_live()))
