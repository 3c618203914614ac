"""Maps for the team radio's tests: a real run's map as it grew (`csom simulate --world
paper --seed 1 --duration 40 --gps-noise 0.3` replayed with the defaults, a snapshot each
second of bag time, made once per test process, about 3 s) and a large synthetic map."""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.core.state import MapState, Node
from csom_mapper.core.victims import HISTORY_KEEP, VictimRecord, VictimState
from csom_mapper.pipeline.replay import ReplayConfig, map_snapshots
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

DURATION = 40.0
WP, VI = NodeClass.WAYPOINT, NodeClass.VICTIM


@functools.lru_cache(maxsize=1)
def paper_snapshots() -> tuple[MapState, ...]:
    """The map of the paper run (seed 1, 0.3 m GPS) every 1 s of bag time, oldest first."""
    with tempfile.TemporaryDirectory(prefix='csom_team_') as tmp:
        run = Path(tmp) / 'run'
        simulate(run, SimulateOptions(duration=DURATION, seed=1, gps_noise=0.3))
        snaps, _ = map_snapshots(run / BAG_DIR, 1.0, ReplayConfig())
    return tuple(snaps)


def big_map(n_nodes: int = 4000, n_victims: int = 300) -> MapState:
    """A large synthetic map: a grid of waypoints, victims with full histories, set apart and
    merged, a chain of edges, obstacle and swept cells, a trail and a camera frame."""
    nodes = [Node(0, WP, (0.0, 0.0, 0.0), 0, 1.0, True)]
    victim_ids = set(range(n_nodes - n_victims, n_nodes))
    for i in range(1, n_nodes):
        nodes.append(Node(i, VI if i in victim_ids else WP,
                          (0.37 * (i % 97), -0.41 * (i // 97), 0.01 * (i % 3)),
                          i % 50, (i % 11) / 10.0, i % 7 == 0))
    vids = sorted(victim_ids)
    victims = []
    for k, i in enumerate(vids):
        history = tuple((None if h == 0 else 10.0 + h * 0.5, 'active' if h % 2 else 'candidate',
                         'detection') for h in range(HISTORY_KEEP))
        apart = tuple(v for v in vids[max(0, k - 3):k + 4] if v != i)
        victims.append(VictimRecord(i, VictimState.ACTIVE, 3.25 + k * 0.01, 1.0 + k, 2.0 + k,
                                    0.0, vids[0] if k == 5 else None,
                                    (vids[5],) if k == 0 else (), history, apart))
    edges = [(i, i + 1, 1 + i % 4) for i in range(n_nodes - 1)]
    obstacles = tuple((i, j, 1 + (i * j) % 9) for i in range(-40, 40) for j in range(0, 50, 7))
    swept = tuple((i, j) for i in range(-30, 30) for j in range(-20, 20) if (i + j) % 5)
    return MapState('map', (47.0, 8.0, 400.0), CsomParams(), nodes, edges, 12, (1.5, 2.0, 0.0),
                    {'observations': 9000, 'inserted': 4000, 'updated': 5000,
                     'ignored_low_confidence': 3, 'refuted_edges': 1},
                    obstacles, tuple((0.1 * k, 0.2, 0.0) for k in range(70)), swept,
                    tuple(victims), (55.5, ((vids[0], 1.0, 2.0, 0.3), (vids[1], -1.0, 2.5, 0.3))))
