"""`csom bench WHICH`: run one benchmark of csom_mapper/benchmarks/ and print its figures.

Each benchmark is a module with `run(args) -> int`, imported only when chosen, so `bench
core` never loads pybullet (sim, replay) or rclpy (live, soak). A new benchmark registers in
BENCHES and takes its options from `add_arguments`.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

#: name -> the module of csom_mapper/benchmarks/ that runs it.
BENCHES: dict[str, str] = {
    'core': 'csom_mapper.benchmarks.core',
    'sim': 'csom_mapper.benchmarks.sim',
    'replay': 'csom_mapper.benchmarks.replay',
    'live': 'csom_mapper.benchmarks.live',
    'soak': 'csom_mapper.benchmarks.soak',
    'view': 'csom_mapper.benchmarks.view',
    'team': 'csom_mapper.benchmarks.team',
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `csom bench`."""
    parser.add_argument('which', choices=sorted(BENCHES), help='the benchmark to run')
    parser.add_argument('--json', action='store_true',
                        help='end with one JSON line of the figures')
    parser.add_argument('--sizes', default='1000,10000,100000',
                        help='core: map sizes in nodes, comma-separated')
    parser.add_argument('--observations', type=int, default=100_000,
                        help='core: timed observations per run')
    parser.add_argument('--repeats', type=int, default=3,
                        help='core: runs per size; replay: timed replays (the median)')
    parser.add_argument('--seed', type=int, default=1,
                        help='random seed: core, of the streams; sim and replay, of the run')
    parser.add_argument('--duration', type=float, default=None,
                        help='sim, replay: sim seconds (default 30 for sim; the whole paper '
                        'run, at most 120, for replay)')
    parser.add_argument('--minutes', type=float, default=10.0,
                        help='soak: how long to send, in minutes')
    parser.add_argument('--rate', type=int, default=5000, help='soak: poses per second')
    parser.add_argument('--nodes', type=int, default=10_000,
                        help='view: the map size in nodes')
    parser.add_argument('--robots', type=int, default=20,
                        help="team: robots whose deltas feed the base (default 20)")
    parser.add_argument('--out', type=Path, default=None,
                        help='soak: keep the bag, the map file and the logs in this folder')


def run(args: argparse.Namespace) -> int:
    """Run the chosen benchmark."""
    return int(importlib.import_module(BENCHES[args.which]).run(args))
