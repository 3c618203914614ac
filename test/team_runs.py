"""A real run's map as it grew, for the team radio's tests: `csom simulate --world paper
--seed 1 --duration 40 --gps-noise 0.3` replayed with the defaults, a snapshot each second of
bag time. Made once per test process (about 3 s)."""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

from csom_mapper.core.state import MapState
from csom_mapper.pipeline.replay import ReplayConfig, replay
from csom_mapper.pipeline.session import MappingSession
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

DURATION = 40.0


@functools.lru_cache(maxsize=1)
def paper_snapshots() -> tuple[MapState, ...]:
    """The map of the paper run (seed 1, 0.3 m GPS) every 1 s of bag time, oldest first."""
    snaps: list[MapState] = []
    due: list[int] = []

    def take(t_ns: int, session: MappingSession) -> None:
        if not due:
            due.append(t_ns)
        if t_ns >= due[0]:
            snaps.append(session.som.state())
            due[0] += 1_000_000_000

    with tempfile.TemporaryDirectory(prefix='csom_team_') as tmp:
        run = Path(tmp) / 'run'
        simulate(run, SimulateOptions(duration=DURATION, seed=1, gps_noise=0.3))
        result = replay(run / BAG_DIR, None, ReplayConfig(), on_message=take)
    snaps.append(result.session.som.state())
    return tuple(snaps)
