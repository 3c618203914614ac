"""`csom bench team`: N robots' map deltas into one base in real time (the team radio's base,
csom_mapper/core/team_link.py): lost packets, delta-to-team-map latency, the base's CPU and
memory per robot.

    csom bench team --robots 20 --json

The robots' maps are real: `RUNS` runs of the paper world (`csom simulate --world paper
--seed K`, 0.3 m GPS, replayed with the defaults), a snapshot of each map every second;
robot r follows run r % RUNS, its datum moved 30 m east per lap of the runs, so that the base
re-expresses it in the team datum and the team map grows with every robot. Each robot's
deltas are made before the clock starts (a robot's own CPU is not the base's) with every
packet acknowledged at once; then, in real time, robot r hands the base its delta of second
s at s + r / N (the robots spread over the second), and the base applies each packet as it
comes and merges its mirrors into the team map whenever one changed. A delta's latency is
from the moment its last packet was handed over to the end of the first merge that includes
it. The figures: lost (packets the base did not apply), the latencies' p50 and p99, the base's
CPU (process time over the run) per robot per minute of the run, how many robots a merge took
in again on average (the base's TeamMerger merges again from the first changed robot on), and
its peak of Python memory (tracemalloc) per robot. tracemalloc hooks every allocation (it made
the merges several times slower), so the memory is measured apart, after the timed run: a
second base is fed the same packets in the same batches, merging after each batch as the
timed base did, as fast as it goes. The JSON line's first keys are robots, lost and
p99_latency_ms.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Final

from csom_mapper.benchmarks.targets import TEAM_LOST, TEAM_P99_MS
from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.state import MapState
from csom_mapper.core.team_link import DeltaReceiver, DeltaSender, read_ack

#: the runs the robots' maps come from, their length (s of sim time) and GPS noise (m)
RUNS: Final = 4
RUN_S: Final = 60.0
GPS_NOISE: Final = 0.3
#: metres east between two laps of the runs (robot r and r + RUNS)
LAP_EAST_M: Final = 30.0


def _growth(seed: int) -> list[MapState]:
    """The map of the paper run of `seed` every second of its bag, oldest first."""
    from csom_mapper.pipeline.replay import map_snapshots  # pybullet: the run needs it
    from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

    with tempfile.TemporaryDirectory(prefix='csom_bench_team_') as tmp:
        run = Path(tmp) / 'run'
        simulate(run, SimulateOptions(duration=RUN_S, seed=seed, gps_noise=GPS_NOISE))
        snaps, _ = map_snapshots(run / BAG_DIR, 1.0)
    return snaps


def _moved_east(state: MapState, metres: float) -> MapState:
    """The same map with its datum `metres` east: the base puts it that far away."""
    if metres == 0.0 or state.datum is None:
        return state
    lat, lon, alt = EnuFrame(*state.datum).to_geodetic(-metres, 0.0, 0.0)
    return state._replace(datum=(lat, lon, alt))


def _packets(robot: str, growth: list[MapState]) -> list[list[bytes]]:
    """Per second the packets of the robot's delta, every one acknowledged at once."""
    sender = DeltaSender(robot, 1)
    receiver = DeltaReceiver([robot])
    out = []
    for k, state in enumerate(growth):
        sender.update(state)
        packets = sender.due(float(k))
        for p in packets:
            receiver.receive(p)
        sender.on_ack(receiver.ack(robot))
        out.append(packets)
    return out


def _hand_over(receiver: DeltaReceiver, packets: list[bytes]) -> int:
    """Give the base one robot's delta of one second; the packets applied."""
    applied = 0
    for p in packets:
        receipt = receiver.receive(p)
        applied += receipt.outcome == 'applied'
        if receipt.ack is not None:
            read_ack(receipt.ack, None)  # the ack the base would send back
    return applied


def _peak_memory(names: list[str], deltas: list[list[bytes]], batches: list[int]) -> int:
    """The peak of Python memory (bytes, tracemalloc) of a base fed `deltas` in `batches`,
    merging after each batch: the timed run's work again, untimed."""
    receiver = DeltaReceiver(names)
    tracemalloc.start()
    i = 0
    for size in batches:
        for packets in deltas[i:i + size]:
            _hand_over(receiver, packets)
        i += size
        receiver.team_map()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def _rounded(value: float | None) -> float | None:
    """`value` to 0.01 (None stays None)."""
    return None if value is None else round(value, 2)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; print its figures (and the JSON line)."""
    n = int(getattr(args, 'robots', 20) or 20)
    if not 1 <= n <= 200:
        print(f'csom bench team: --robots {n}: 1 to 200', file=sys.stderr, flush=True)
        return 2
    print(f'csom bench team: {n} robots; the maps of {RUNS} paper runs of {RUN_S:g} s ...',
          flush=True)
    growths = [_growth(seed) for seed in range(1, RUNS + 1)]
    seconds = min(len(g) for g in growths)
    names = [f'robot_{r + 1}' for r in range(n)]
    schedule = []  # (offset s, robot index, second, packets)
    for r, name in enumerate(names):
        lap = r // RUNS
        growth = [_moved_east(s, lap * LAP_EAST_M) for s in growths[r % RUNS][:seconds]]
        for second, packets in enumerate(_packets(name, growth)):
            if packets:
                schedule.append((second + r / n, r, second, packets))
    schedule.sort(key=lambda e: (e[0], e[1]))
    total_packets = sum(len(e[3]) for e in schedule)
    total_bytes = sum(len(p) for e in schedule for p in e[3])
    print(f'csom bench team: {total_packets} packets ({total_bytes} bytes) over {seconds} s; '
          'feeding the base in real time', flush=True)

    receiver = DeltaReceiver(names)
    latencies: list[float] = []
    waiting: list[float] = []  # hand-over times of the deltas not yet in a merge
    batches: list[int] = []  # per merge, the schedule's entries it took in
    applied = 0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    i = 0
    while i < len(schedule) or waiting:
        now = time.perf_counter() - wall0
        while i < len(schedule) and schedule[i][0] <= now:
            applied += _hand_over(receiver, schedule[i][3])
            waiting.append(wall0 + schedule[i][0])
            i += 1
        if waiting:
            receiver.team_map()
            done = time.perf_counter()
            batches.append(len(waiting))
            latencies.extend(done - t for t in waiting)
            waiting.clear()
        elif i < len(schedule):
            time.sleep(max(0.0, schedule[i][0] - (time.perf_counter() - wall0)))
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    merges = len(batches)
    merged = receiver.merger_counts()
    peak = _peak_memory(names, [e[3] for e in schedule], batches)
    latencies.sort()

    def pct(q: float) -> float | None:
        """The q-quantile of the latencies (ms), the nearest rank; None without one."""
        if not latencies:
            return None
        return 1000.0 * latencies[max(0, math.ceil(q * len(latencies)) - 1)]

    lost = total_packets - applied
    final = receiver.team_map()
    figures = {
        'robots': n, 'lost': lost, 'p99_latency_ms': _rounded(pct(0.99)),
        'p50_latency_ms': _rounded(pct(0.50)), 'deltas': len(latencies), 'packets':
        total_packets, 'bytes': total_bytes, 'merges': merges, 'run_s': round(wall, 2),
        'base_cpu_s_per_robot_min': round(cpu / n / (wall / 60.0), 3),
        'robots_merged_per_merge': round(merged['robots_merged'] / max(1, merged['merges']), 2),
        'base_peak_mib_per_robot': round(peak / n / 2 ** 20, 3),
        'team_nodes': 0 if final is None else len(final.state.nodes),
    }
    print(f'csom bench team: {n} robots, {len(latencies)} deltas ({total_packets} packets) in '
          f'{wall:.1f} s: lost {lost}{TEAM_LOST.mark(lost)}, delta to team map p50 '
          f'{figures["p50_latency_ms"]} ms, p99 {figures["p99_latency_ms"]} ms'
          f'{TEAM_P99_MS.mark(figures["p99_latency_ms"])}; {merges} merges (each took in '
          f'{figures["robots_merged_per_merge"]} robots again); '
          f'base CPU {figures["base_cpu_s_per_robot_min"]} s per robot-minute, Python memory '
          f'peak {figures["base_peak_mib_per_robot"]} MiB per robot; team map '
          f'{figures["team_nodes"]} nodes', flush=True)
    if args.json:
        print(json.dumps(figures))
    return 0
