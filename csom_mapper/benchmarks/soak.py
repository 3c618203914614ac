"""`csom bench soak`: one rate for minutes into mapper_node, with bag_record recording it.

The set-up of `csom bench live` (csom_mapper.ros.flood: the same mapper_node parameters,
flood publisher and echo collector), held at one rate, with a bag_record (its
real console script) recording the pose topic beside the mapper, and the mapper saving its
map (map_file, autosave every 10 s as by default), so the soak runs what a deployment runs.
The flood keeps the last FLOOD_DEPTH samples (10 s at 5,000 msgs/s) where `bench live`'s keeps
1000, so its writer overwrites a sample no reader acknowledged only when a reader is 10 s
behind: what is lost is lost by a reader, and the writer never blocks (a keep-all one did,
until it failed to publish).

What is counted, and from what:
- lost_mapper = sent - the observations the mapper's map took (csom/get_graph after the
  flood; every pose is one observation);
- lost_bag = sent - the messages on the pose topic read back from the closed bag
  (csom_mapper.bags.reader, so a message counted is one that is really in the file);
- lost = lost_mapper + lost_bag; beside them, what DDS itself reported missed
  (dds_lost_mapper from the mapper's last /diagnostics, dds_lost_bag from the bag's
  custom_data), which cannot see a reader's own history overflowing.
- Latency: publish -> map update of every 10th pose (the echo), overall (p50, p99) and per
  tenth of the run by send time (p99_windows_ms); p99_start_ms / p99_end_ms are the first and
  the last tenth.
- RSS (VmRSS) of the mapper and of bag_record, sampled every second: rss_start_mb as the
  flood starts sending (the nodes are matched, nothing sent yet), rss_end_mb as it has
  sent its last message; rss_mb is the mapper's at the end of each tenth, so a warm-up step
  can be told from a steady climb.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path
from typing import IO, Any

from csom_mapper.bags.reader import open_bag
from csom_mapper.benchmarks.live import percentile_ms
from csom_mapper.benchmarks.targets import SOAK_LOST, SOAK_P99_DRIFT, SOAK_RSS_GROWTH
from csom_mapper.ros.flood import (
    ECHO_EVERY,
    POSE_TOPIC,
    EchoCollector,
    flood_command,
    start_mapper,
    stop_process,
)
from csom_mapper.ros.ros_env import find_executable, isolated_ros_env

WINDOWS = 10  # tenths of the run: p99 and RSS per tenth
FLOOD_DEPTH = 50_000
SAMPLE_S = 1.0  # RSS sampling period
SETTLE_S = 5.0  # after the flood: the longest to wait for echoes that stopped coming


def rss_mb(pid: int) -> float | None:
    """A process's resident set (VmRSS) in MB, None once it is gone."""
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith('VmRSS:'):
            return round(int(line.split()[1]) / 1024, 1)
    return None


def _read_bag(bag: Path) -> tuple[int, int]:
    """(messages on the pose topic read back from the bag, DDS losses in its custom_data)."""
    from ruamel.yaml import YAML  # the bag tools' YAML; only for the metadata read here

    with open_bag(bag) as reader:
        recorded = sum(1 for _ in reader.messages([POSE_TOPIC]))
    meta = YAML(typ='safe').load((bag / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information'].get('custom_data') or {}
    return recorded, int(custom.get(f'bag_record.lost.{POSE_TOPIC}', 0))


class _Flood:
    """The flood child: started, its start line read, then watched until it exits."""

    def __init__(self, rate: int, count: int, env: dict[str, str], log: IO[str]) -> None:
        self.proc = subprocess.Popen(flood_command(rate, count, readers=2, depth=FLOOD_DEPTH),
                                     env=env, stdout=subprocess.PIPE, stderr=log, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()  # blocks until it sends (or dies)
        if not line:
            raise RuntimeError('flood publisher ended before sending')
        self.started_ns = int(json.loads(line)['started'])

    def report(self) -> dict[str, Any]:
        """Its closing line once it has exited (RuntimeError when it failed)."""
        assert self.proc.stdout is not None
        rest = self.proc.stdout.read()
        if self.proc.wait() != 0 or not rest.strip():
            raise RuntimeError(f'flood publisher failed (exit {self.proc.returncode})')
        return dict(json.loads(rest.strip().splitlines()[-1]))


def _windows(echoes: list[tuple[int, int]], start_ns: int, span_ns: int) -> list[float | None]:
    """p99 of the echoes' latencies in each of WINDOWS equal slices of the run by send time."""
    slices: list[list[int]] = [[] for _ in range(WINDOWS)]
    for sent, lat in echoes:
        k = min(max((sent - start_ns) * WINDOWS // max(span_ns, 1), 0), WINDOWS - 1)
        slices[k].append(lat)
    return [percentile_ms(s, 99) for s in slices]


def _wait_for_echoes(collector: EchoCollector, expected: int) -> None:
    """Until `expected` echoes came, or none came for SETTLE_S (some poses were lost)."""
    seen, quiet_since = -1, time.monotonic()
    while True:
        n = len(collector.echoes())
        if n >= expected:
            return
        if n != seen:
            seen, quiet_since = n, time.monotonic()
        elif time.monotonic() - quiet_since > SETTLE_S:
            return
        time.sleep(0.1)


def bench_soak(minutes: float, rate: int, *, out: Path | None = None) -> dict[str, Any]:
    """Run the soak; the figures (module docstring). `out` keeps the bag, map and logs."""
    env = isolated_ros_env()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    with tempfile.TemporaryDirectory(prefix='csom-bench-soak-') as tmp:
        folder = out or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        return _run(folder, env, minutes, rate)


def _run(folder: Path, env: dict[str, str], minutes: float, rate: int) -> dict[str, Any]:
    count = round(minutes * 60.0 * rate)
    bag = folder / 'bag'
    with open(folder / 'mapper.log', 'w') as mapper_log, \
            open(folder / 'bag_record.log', 'w') as bag_log, \
            open(folder / 'flood.log', 'w') as flood_log:
        mapper = start_mapper(env, f'map_file:={folder / "map.json"}', log=mapper_log)
        recorder = subprocess.Popen([find_executable('bag_record'), '-o', str(bag), '--topics',
                                     POSE_TOPIC], env=env, stdout=bag_log,
                                    stderr=subprocess.STDOUT)
        collector = EchoCollector()
        flood: _Flood | None = None
        try:
            collector.wait_for_mapper()
            before = collector.observations()
            collector.start()
            flood = _Flood(rate, count, env, flood_log)
            samples = _sample_rss(flood.proc, mapper.pid, recorder.pid)
            report = flood.report()
            _wait_for_echoes(collector, count // ECHO_EVERY)
            collector.stop()
            mapped = collector.observations() - before
            diagnostics = dict(collector.diagnostics)
        finally:
            collector.close()
            if flood is not None:
                stop_process(flood.proc)
            bag_exit = stop_process(recorder)
            mapper_exit = stop_process(mapper)
    if bag_exit != 0 or mapper_exit != 0:
        raise RuntimeError(f'a node failed: bag_record exit {bag_exit}, mapper_node exit '
                           f'{mapper_exit} (logs in {folder})')
    recorded, dds_lost_bag = _read_bag(bag)
    echoes = collector.echoes()
    span_ns = round(report['sent_s'] * 1e9)
    return _figures(minutes, rate, count, report, mapped, recorded, echoes,
                    _windows(echoes, flood.started_ns, span_ns), samples,
                    dds_lost_mapper=int(diagnostics.get(f'lost.{POSE_TOPIC}', 0)),
                    dds_lost_bag=dds_lost_bag)


def _sample_rss(flood: subprocess.Popen[str], mapper_pid: int,
                bag_pid: int) -> list[tuple[float, float | None, float | None]]:
    """(seconds since the start, mapper MB, bag_record MB) every SAMPLE_S until the flood
    exits; the first sample is taken at once (the start of sending)."""
    t0 = time.monotonic()
    samples = [(0.0, rss_mb(mapper_pid), rss_mb(bag_pid))]
    while flood.poll() is None:
        time.sleep(SAMPLE_S)
        samples.append((round(time.monotonic() - t0, 1), rss_mb(mapper_pid), rss_mb(bag_pid)))
    return samples


def _nearest(samples: list[tuple[float, float | None, float | None]],
             t: float) -> tuple[float, float | None, float | None]:
    """The sample taken nearest to `t` seconds."""
    return min(samples, key=lambda s: abs(s[0] - t))


def _growth_pct(start: float | None, end: float | None) -> float | None:
    return None if not start or end is None else round(100.0 * (end - start) / start, 1)


def _figures(minutes: float, rate: int, count: int, report: dict[str, Any], mapped: int,
             recorded: int, echoes: list[tuple[int, int]], p99_windows: list[float | None],
             samples: list[tuple[float, float | None, float | None]], *,
             dds_lost_mapper: int, dds_lost_bag: int) -> dict[str, Any]:
    """The soak's JSON (module docstring)."""
    latencies = [lat for _, lat in echoes]
    seconds = report['sent_s']
    sending = [s for s in samples if s[0] <= seconds] or samples[:1]  # not the acks after
    tenth = [_nearest(sending, (k + 1) * seconds / WINDOWS)[1] for k in range(WINDOWS)]
    start, end = sending[0], sending[-1]
    p99_start, p99_end = p99_windows[0], p99_windows[-1]
    return {
        'minutes': minutes, 'rate': rate, 'count': count,
        'sent_per_s': round(count / report['sent_s']),
        'lost': (count - mapped) + (count - recorded),
        'lost_mapper': count - mapped, 'lost_bag': count - recorded,
        'mapped': mapped, 'recorded': recorded,
        'dds_lost_mapper': dds_lost_mapper, 'dds_lost_bag': dds_lost_bag,
        'echoes': len(latencies),
        'p50_latency_ms': percentile_ms(latencies, 50),
        'p99_latency_ms': percentile_ms(latencies, 99),
        'p99_start_ms': p99_start, 'p99_end_ms': p99_end,
        'p99_end_over_start': (round(p99_end / p99_start, 2)
                               if p99_start and p99_end is not None else None),
        'p99_windows_ms': p99_windows,
        'rss_start_mb': start[1], 'rss_end_mb': end[1],
        'rss_growth_pct': _growth_pct(start[1], end[1]),
        'rss_mb': tenth,
        'bag_rss_start_mb': start[2], 'bag_rss_end_mb': end[2],
        'bag_rss_growth_pct': _growth_pct(start[2], end[2]),
    }


def run(args: argparse.Namespace) -> int:
    """`csom bench soak`: --minutes at --rate into mapper_node and bag_record; the figures."""
    result = bench_soak(args.minutes, args.rate, out=args.out)
    print('\n'.join(describe(result)))
    if args.json:
        print(json.dumps(result))
    return 0


def describe(result: dict[str, Any]) -> list[str]:
    """The soak's figures as lines, with the MISSED marks of csom_mapper.benchmarks.targets."""
    r = result
    return [
        f'{r["minutes"]:g} min at {r["rate"]:,d} msgs/s asked ({r["sent_per_s"]:,d} sent/s, '
        f'{r["count"]:,d} poses): lost {r["lost"]}{SOAK_LOST.mark(r["lost"])} (mapper '
        f'{r["lost_mapper"]}, bag {r["lost_bag"]}; DDS reported mapper {r["dds_lost_mapper"]},'
        f' bag {r["dds_lost_bag"]})',
        f'  publish -> map update: p50 {r["p50_latency_ms"]} ms, p99 {r["p99_latency_ms"]} '
        f'ms; p99 first tenth {r["p99_start_ms"]} ms, last tenth {r["p99_end_ms"]} ms '
        f'({r["p99_end_over_start"]}x{SOAK_P99_DRIFT.mark(r["p99_end_over_start"])})',
        f'  mapper RSS {r["rss_start_mb"]} -> {r["rss_end_mb"]} MB ({r["rss_growth_pct"]} %'
        f'{SOAK_RSS_GROWTH.mark(r["rss_growth_pct"])}); bag_record RSS '
        f'{r["bag_rss_start_mb"]} -> {r["bag_rss_end_mb"]} MB ({r["bag_rss_growth_pct"]} %'
        f'{SOAK_RSS_GROWTH.mark(r["bag_rss_growth_pct"])})',
    ]
