"""`csom synthetic`: the core alone on a built-in synthetic run, no sim and no DDS.

A remotely guided robot (as in the paper)
walks a small layout of 1 m corridors from the entrance and back, its GPS off by up to
0.1 m (uniform noise, seeded), reporting free space at every step and people when it is
close to one. Layout (metres):

    (4, 6) V1                         (7, 4) V2 ---- (10, 4)
      |                                                 |
      |                                                 |
    (0, 0) entrance ---- (4, 0) ------------------- (10, 0) V3

Detections within 1 m of a victim have a confidence falling with distance; one false
detection (confidence 0.15) is under the threshold and ignored. Victim positions are the
robot's (the paper's mode). The map is written as map.json and map.geojson (Nav2 route
graph) into --out.
"""

from __future__ import annotations

import argparse
import itertools
import math
import random
from pathlib import Path

from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.mapfile import save_som
from csom_mapper.formats.route_graph import export_route_graph

# The guided path: out along every corridor and back to the entrance.
PATH: tuple[tuple[float, float], ...] = (
    (0, 0), (4, 0), (4, 6), (4, 0), (10, 0), (10, 4), (7, 4), (10, 4), (10, 0), (0, 0),
)
VICTIMS: tuple[tuple[float, float], ...] = ((4.2, 6.3), (6.7, 4.2), (10.4, -0.3))
FALSE_DETECTION = (2.0, 0.2)
STEP = 0.05  # m between observations (0.2 m/s at 4 Hz)
GPS_NOISE = 0.1  # m, uniform
DETECTION_RANGE = 1.0  # m


def synthetic_run(seed: int = 0) -> list[Observation]:
    """The observations of the demo run, in order (deterministic for a seed)."""
    rnd = random.Random(seed)
    out: list[Observation] = []
    t = 0.0
    for (x0, y0), (x1, y1) in itertools.pairwise(PATH):
        steps = max(1, round(math.hypot(x1 - x0, y1 - y0) / STEP))
        for k in range(steps):
            f = k / steps
            x, y = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
            gx = x + rnd.uniform(-GPS_NOISE, GPS_NOISE)
            gy = y + rnd.uniform(-GPS_NOISE, GPS_NOISE)
            gamma = rnd.uniform(0.05, 0.35)  # IR: walls 0.5 m away, sometimes debris
            out.append(Observation(NodeClass.WAYPOINT, (gx, gy, 0.0), 1.0 - gamma, t))
            for vx, vy in VICTIMS:
                d = math.hypot(vx - x, vy - y)
                if d < DETECTION_RANGE:
                    conf = 0.95 * (1.0 - 0.6 * d / DETECTION_RANGE)
                    out.append(Observation(NodeClass.VICTIM, (gx, gy, 0.0), conf, t))
            if math.hypot(x - FALSE_DETECTION[0], y - FALSE_DETECTION[1]) < 0.3:
                out.append(Observation(NodeClass.VICTIM, (gx, gy, 0.0), 0.15, t))
            t += 0.25
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `csom synthetic`."""
    parser.add_argument('--out', type=Path, default=Path('runs/synthetic'),
                        help='folder for map.json and map.geojson (default: runs/synthetic)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the GPS and IR noise')


def run(args: argparse.Namespace) -> int:
    """Feed the synthetic run to the CSOM, print the map summary, write the map files."""
    som = ConstructiveSOM()
    for obs in synthetic_run(args.seed):
        som.observe(obs)
    print(som.summary())
    path = som.route_to_victim()
    if path is None:
        print('route to the nearest victim: none (no victim reachable over trusted edges)')
    else:
        print(f'route to the nearest victim ({path[-1]}): {len(path)} nodes, '
              f'{som.route_length(path):.2f} m: {" -> ".join(map(str, path))}')
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    save_som(som, out / 'map.json')
    export_route_graph(som, out / 'map.geojson')
    print(f'wrote {out / "map.json"} and {out / "map.geojson"}')
    return 0
