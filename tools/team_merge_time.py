"""How long a base's merge takes (docs/team.md): the robots' maps of `csom bench team` (four
real paper runs, a snapshot a second, robot r following run r % 4 with its datum 30 m
further east each lap), one robot's map changing at a time in robot order, second by
second, as the bench's base sees them; after each change the team map merged from scratch
(`merge_maps`, with its cell memo) and by a TeamMerger, checked to be the same, each timed.

Usage (the venv's python, from the repository):
    python tools/team_merge_time.py [--robots 20] [--profile]

Prints the milliseconds per merge of both (mean, p50, p99), the robots the TeamMerger merged
again per merge and, with --profile, the functions where the from-scratch merge of the last
second's maps spends its time (cProfile).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import time

from csom_mapper.benchmarks.team import LAP_EAST_M, RUNS, _growth, _moved_east
from csom_mapper.core.state import MapState
from csom_mapper.core.team_merge import EvidenceCache, RobotMap, TeamMerger, merge_maps


def _ms(values: list[float]) -> str:
    """Mean, p50 and p99 (nearest rank) of `values` (s), in ms."""
    ordered = sorted(values)
    p99 = ordered[max(0, round(0.99 * len(ordered)) - 1)]
    return (f'mean {1000 * statistics.fmean(ordered):.1f}, p50 '
            f'{1000 * statistics.median(ordered):.1f}, p99 {1000 * p99:.1f} ms')


def main(argv: list[str] | None = None) -> int:
    """Time both merges over the bench's changes; 1 when they differ."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--robots', type=int, default=20)
    ap.add_argument('--profile', action='store_true')
    args = ap.parse_args(argv)
    growths = [_growth(seed) for seed in range(1, RUNS + 1)]
    seconds = min(len(g) for g in growths)
    names = [f'robot_{r + 1}' for r in range(args.robots)]
    maps = [[_moved_east(s, (r // RUNS) * LAP_EAST_M) for s in growths[r % RUNS][:seconds]]
            for r in range(args.robots)]
    now: dict[str, MapState] = {}
    merger, cache = TeamMerger(), EvidenceCache()
    full: list[float] = []
    incremental: list[float] = []
    team: list[RobotMap] = []
    for second in range(seconds):
        for r, name in enumerate(names):
            now[name] = maps[r][second]
            team = [RobotMap(n, now[n]) for n in names if n in now]
            if not any(m.state.datum is not None for m in team):
                continue  # no fix yet: nothing to merge
            t0 = time.perf_counter()
            want = merge_maps(team, cache=cache)
            t1 = time.perf_counter()
            got = merger.merge(team)
            t2 = time.perf_counter()
            if got != want:
                print(f'second {second}, {name}: the merges differ', file=sys.stderr)
                return 1
            full.append(t1 - t0)
            incremental.append(t2 - t1)
    counts = merger.counts
    print(f'{len(full)} merges of up to {args.robots} robots, the same team maps; '
          f'merge_maps {_ms(full)}; TeamMerger {_ms(incremental)}, '
          f'{counts["robots_merged"] / counts["merges"]:.2f} robots merged again a merge')
    if args.profile:
        profile = cProfile.Profile()
        profile.runcall(lambda: [merge_maps(team, cache=cache) for _ in range(5)])
        pstats.Stats(profile).sort_stats('tottime').print_stats(12)
    return 0


if __name__ == '__main__':
    sys.exit(main())
