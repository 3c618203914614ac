"""`csom bench replay`: how fast `csom replay` maps a recorded paper-world bag.

The bag is `csom simulate --world paper` (defaults: path controller, 120 s at most, so the
whole guided run, ~84 s; `--duration` shortens it) written to a temporary folder. Timed:
replay() from opening the bag to the flushed map (no output files), median of --repeats runs
after an untimed warm-up run (the process's first replay also pays one-off imports and code
generation). msgs_per_s = messages read (every topic, /clock included) / wall; x_real_time =
bag duration / wall.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile

from csom_mapper.benchmarks.targets import REPLAY_X_REAL_TIME
from csom_mapper.pipeline.replay import ReplayConfig, replay
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate


def run(args: argparse.Namespace) -> int:
    """Simulate the bag, replay it --repeats times; print the figures and (--json) the line."""
    with tempfile.TemporaryDirectory(prefix='csom-bench-replay-') as tmp:
        info = simulate(tmp, SimulateOptions(duration=args.duration or 120.0, seed=args.seed))
        bag = f'{tmp}/{BAG_DIR}'
        replay(bag, None, ReplayConfig())
        runs = [replay(bag, None, ReplayConfig()).report for _ in range(max(1, args.repeats))]
    walls = sorted(r['wall_seconds'] for r in runs)
    report = runs[0]
    wall = statistics.median(walls)
    cpu = statistics.median(r['cpu_seconds'] for r in runs)
    msgs_per_s = report['read'] / wall
    x_real_time = report['duration_s'] / wall
    print(f'paper world, seed {args.seed}: {info["sim_seconds"]:.1f} s bag, {report["read"]} '
          f'messages ({report["storage"]}); replay {wall:.3f} s wall (median of {len(walls)}): '
          f'{msgs_per_s:,.0f} msgs/s, {x_real_time:.0f}x real time'
          f'{REPLAY_X_REAL_TIME.mark(x_real_time)} (CPU {cpu:.3f} s: '
          f'{report["duration_s"] / cpu:.0f}x); map {report["nodes"]} '
          f'nodes, {report["edges"]} edges, {report["victims"]} victims')
    if args.json:
        print(json.dumps({'msgs_per_s': round(msgs_per_s), 'x_real_time': round(x_real_time, 1)}))
    return 0
