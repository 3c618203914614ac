"""`csom bench core`: the CSOM's observe() on maps of 1,000 / 10,000 / 100,000 nodes.

The maps are spread over a large area. Every map holds the same explored block at the origin
(30 x 30 waypoints 1 m apart, built by a serpentine walk so neighbours link, and a victim
every 5 m), and the rest of its nodes on a square 1 m lattice around it (317 m wide at
100,000 nodes). Parameters are the defaults but max_step 1.5 m, so 1 m moves link. The timed
stream is the same for every size: a seeded random walk of the robot in the block, 90 %
waypoint observations (0.2 m noise around the robot's lattice point, a step to a neighbour
every 5 observations, so edges gain evidence and the vicinity is updated) and 10 % victim
observations near the nearest victim with a uniform confidence (about a third fall under the
threshold and are ignored). So the sizes differ only in how much map there is elsewhere,
which is what "does not slow down as the map grows" means. Walking the block for long makes
its nodes denser (Kohonen pulls neighbours together, gaps get new nodes), the same at every
size; the table shows the node count after the run. The stream is built before the clock
starts; only observe() is timed, median of --repeats runs, after an untimed warm-up run.
Each size is timed with the defaults, and with the swept-path and obstacle evidence
off (chord_tolerance 0, obstacle_cell 0: the CSOM's rules without them), since that
evidence costs in proportion to the distance moved per observation: this stream moves about
0.5 m an observation, a robot at 10 Hz and 0.3 m/s moves 3 cm. A third figure, labelled
'3 cm steps' and not the target's, times the defaults on such a robot (`make_drive_stream`:
the same block, the same kind of random walk from lattice point to lattice point, but driven
at 3 cm an observation with 2 cm of pose noise, victims as above). The last line with --json
is one JSON object: {"hot_paths": "compiled" or "python", "sizes": [...], "obs_per_s": [...],
"us_per_obs": [...], "obs_per_s_raw_rules": [...], "us_per_obs_raw_rules": [...],
"obs_per_s_3cm_steps": [...], "us_per_obs_3cm_steps": [...]}. The first line says whether the
compiled hot paths ran (csom_mapper/core/speedups.py); CSOM_SPEEDUPS=off times the Python code.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import statistics
import time
from collections.abc import Callable

from csom_mapper.benchmarks.targets import CORE_GROWTH, CORE_OBS_PER_S
from csom_mapper.core import speedups
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM

BLOCK = 30  # the explored block: BLOCK x BLOCK waypoints 1 m apart at the origin
VICTIM_SPACING = 5  # a victim every 5 m in the block, both directions
N_BLOCK_VICTIMS = (BLOCK // VICTIM_SPACING) ** 2
BLOCK_NODES = BLOCK * BLOCK + N_BLOCK_VICTIMS
# Defaults, except that a 1 m step between observations is a move, not a GPS jump (the lattice
# is 1 m; with the default max_step of 0.5 m nothing would link and the vicinity would idle).
BENCH_PARAMS = CsomParams(max_step=1.5)
#: The same without the swept-path and obstacle evidence: the CSOM's rules without them.
RAW_RULES = BENCH_PARAMS.replace(chord_tolerance=0.0, obstacle_cell=0.0)
#: The robot of `make_drive_stream`: 0.3 m/s at 10 Hz, a fused pose within 2 cm.
DRIVE_STEP = 0.03
DRIVE_NOISE = 0.02
Stream = Callable[[int, int], list[Observation]]


def build_map(size: int, params: CsomParams = BENCH_PARAMS) -> ConstructiveSOM:
    """A map of exactly `size` nodes: the block, then waypoints over a large square lattice."""
    if size < BLOCK_NODES:
        raise ValueError(f'size must be at least {BLOCK_NODES} nodes, got {size}')
    som = ConstructiveSOM(params)
    observe = som.observe
    for j in range(BLOCK):  # serpentine: consecutive points are neighbours and link
        for k in range(BLOCK):
            i = BLOCK - 1 - k if j % 2 else k
            observe(Observation(NodeClass.WAYPOINT, (float(i), float(j), 0.0), 0.9))
    for a in range(BLOCK // VICTIM_SPACING):
        for b in range(BLOCK // VICTIM_SPACING):
            i, j = VICTIM_SPACING * a, VICTIM_SPACING * b
            # stand next to it
            observe(Observation(NodeClass.WAYPOINT, (float(i), float(j), 0.0), 0.9))
            observe(Observation(NodeClass.VICTIM, (i + 0.5, j + 0.5, 0.0), 0.9))
    side = math.isqrt(size) + 1
    left = size - len(som)
    for j in range(side):
        if left == 0:
            break
        for k in range(side):
            i = side - 1 - k if j % 2 else k
            if i < BLOCK and j < BLOCK:
                continue
            observe(Observation(NodeClass.WAYPOINT, (float(i), float(j), 0.0), 0.9))
            left -= 1
            if left == 0:
                break
    if len(som) != size:
        raise RuntimeError(f'benchmark map has {len(som)} nodes, expected {size}')
    return som


def make_stream(count: int, seed: int) -> list[Observation]:
    """The timed observations: a random walk in the block (module docstring)."""
    rnd = random.Random(seed)
    i = j = BLOCK // 2
    out = []
    for k in range(count):
        if k % 5 == 0:
            di, dj = rnd.choice(((1, 0), (-1, 0), (0, 1), (0, -1)))
            if 0 <= i + di < BLOCK and 0 <= j + dj < BLOCK:
                i, j = i + di, j + dj
        if k % 10 == 9:
            out.append(_victim_near(rnd, i, j))
        else:
            pos = (i + rnd.uniform(-0.2, 0.2), j + rnd.uniform(-0.2, 0.2), 0.0)
            out.append(Observation(NodeClass.WAYPOINT, pos, rnd.uniform(0.5, 1.0)))
    return out


def _victim_near(rnd: random.Random, x: float, y: float) -> Observation:
    """A detection near the block's victim nearest to (x, y), of a uniform confidence."""
    top = VICTIM_SPACING * (BLOCK // VICTIM_SPACING - 1)
    vx = min(max(VICTIM_SPACING * round(x / VICTIM_SPACING), 0), top) + 0.5
    vy = min(max(VICTIM_SPACING * round(y / VICTIM_SPACING), 0), top) + 0.5
    pos = (vx + rnd.uniform(-0.3, 0.3), vy + rnd.uniform(-0.3, 0.3), 0.0)
    return Observation(NodeClass.VICTIM, pos, rnd.random())


def make_drive_stream(count: int, seed: int) -> list[Observation]:
    """A robot driving the block at DRIVE_STEP an observation (module docstring): from lattice
    point to a random neighbour in a straight line, DRIVE_NOISE of pose noise; every tenth
    observation a victim detection, as in `make_stream`."""
    rnd = random.Random(seed)
    i = j = BLOCK // 2
    x, y = float(i), float(j)
    out = []
    for k in range(count):
        if (x, y) == (i, j):  # arrived: on to a neighbour inside the block
            while True:
                di, dj = rnd.choice(((1, 0), (-1, 0), (0, 1), (0, -1)))
                if 0 <= i + di < BLOCK and 0 <= j + dj < BLOCK:
                    i, j = i + di, j + dj
                    break
        dx, dy = i - x, j - y
        d = math.hypot(dx, dy)
        x, y = (float(i), float(j)) if d <= DRIVE_STEP else (x + dx / d * DRIVE_STEP,
                                                              y + dy / d * DRIVE_STEP)
        if k % 10 == 9:
            out.append(_victim_near(rnd, x, y))
        else:
            pos = (x + rnd.uniform(-DRIVE_NOISE, DRIVE_NOISE),
                   y + rnd.uniform(-DRIVE_NOISE, DRIVE_NOISE), 0.0)
            out.append(Observation(NodeClass.WAYPOINT, pos, rnd.uniform(0.5, 1.0)))
    return out


def _time_core(args: argparse.Namespace, sizes: list[int], params: CsomParams,
               label: str, make: Stream = make_stream) -> tuple[list[int], list[float]]:
    """observe() per second and microseconds per observation at each size, with `params`,
    on the stream `make` builds."""
    obs_per_s: list[int] = []
    us_per_obs: list[float] = []
    warm = build_map(BLOCK_NODES, params)  # untimed: the first loop of a process runs cold
    for obs in make(min(args.observations, 50_000), args.seed - 1):
        warm.observe(obs)
    for size in sizes:
        times = []
        som = None
        for rep in range(args.repeats):
            som = build_map(size, params)
            stream = make(args.observations, args.seed + rep)
            observe = som.observe
            t0 = time.perf_counter()
            for obs in stream:
                observe(obs)
            times.append(time.perf_counter() - t0)
        assert som is not None
        t = statistics.median(times)
        obs_per_s.append(round(args.observations / t))
        us_per_obs.append(round(t / args.observations * 1e6, 2))
        s = som.stats
        print(f'{label}: {size:>8d} nodes: {obs_per_s[-1]:>9,d} obs/s  {us_per_obs[-1]:6.2f} '
              f'us/obs  (after: {s["nodes"]} nodes, {s["trusted_edges"]} trusted edges; '
              f'stream: {args.observations} obs, median of {args.repeats})'
              f'{CORE_OBS_PER_S.mark(obs_per_s[-1])}', flush=True)
    if len(sizes) > 1:
        growth = us_per_obs[-1] / us_per_obs[0]
        print(f'{label}: us/obs at {sizes[-1]} over {sizes[0]}: {growth:.2f}x'
              f'{CORE_GROWTH.mark(growth)}')
    return obs_per_s, us_per_obs


def run(args: argparse.Namespace) -> int:
    """Time observe() at each map size, with the default rules, with the rules without the
    evidence (RAW_RULES) and with the defaults on 3 cm steps; print a table and (with --json)
    the JSON line."""
    sizes = [int(s) for s in args.sizes.split(',')]
    print(f'hot paths: {speedups.BACKEND} (the core compiled by Cython, '
          f'csom_mapper/core/speedups.py; CSOM_SPEEDUPS=off times the Python code)', flush=True)
    obs_per_s, us_per_obs = _time_core(args, sizes, BENCH_PARAMS, 'default rules')
    raw_obs, raw_us = _time_core(args, sizes, RAW_RULES, 'no swept/obstacle evidence')
    drive_obs, drive_us = _time_core(args, sizes, BENCH_PARAMS, '3 cm steps, default rules',
                                     make_drive_stream)
    if args.json:
        print(json.dumps({'hot_paths': speedups.BACKEND, 'sizes': sizes,
                          'obs_per_s': obs_per_s, 'us_per_obs': us_per_obs,
                          'obs_per_s_raw_rules': raw_obs, 'us_per_obs_raw_rules': raw_us,
                          'obs_per_s_3cm_steps': drive_obs, 'us_per_obs_3cm_steps': drive_us}))
    return 0
