"""The benchmarks' targets, in one place, and the mark a figure gets when it misses one.

Every benchmark of csom_mapper/benchmarks/ (core, sim, replay, live, soak) prints its
figures with `Target.mark` beside them, so a missed target reads "MISSED" on the line and
never passes for a success. docs/benchmarks.md states the same targets.
"""

from __future__ import annotations

from typing import Final, NamedTuple

__all__ = [
    'CORE_GROWTH',
    'CORE_OBS_PER_S',
    'LIVE_LOST',
    'LIVE_MSGS_PER_S',
    'LIVE_P99_MS',
    'REPLAY_X_REAL_TIME',
    'SIM_X_REAL_TIME',
    'SOAK_LOST',
    'SOAK_P99_DRIFT',
    'SOAK_RSS_GROWTH',
    'TEAM_LOST',
    'TEAM_P99_MS',
    'Target',
]


_COMPARE: Final = {'>=': float.__ge__, '<=': float.__le__, '<': float.__lt__}


class Target(NamedTuple):
    """A figure's target: `op` ('>=', '<=' or '<') `limit`, in `unit`."""

    op: str
    limit: float
    unit: str

    def met(self, value: float | None) -> bool:
        """Whether the figure meets the target (no figure meets none)."""
        return value is not None and bool(_COMPARE[self.op](float(value), float(self.limit)))

    def text(self) -> str:
        """The target in words: '>= 20x real time', '< 20 ms'."""
        return f'{self.op} {self.limit:,g}{self.unit}'

    def mark(self, value: float | None) -> str:
        """'' when met; else '  MISSED (target ...)', to print right after the figure."""
        return '' if self.met(value) else f'  MISSED (target {self.text()})'


CORE_OBS_PER_S: Final = Target('>=', 50_000, ' obs/s')  # observe(), at every map size
CORE_GROWTH: Final = Target('<=', 1.5, 'x')  # us/obs of the largest map over the smallest
SIM_X_REAL_TIME: Final = Target('>=', 20, 'x real time')  # paper world, camera 10 Hz
REPLAY_X_REAL_TIME: Final = Target('>=', 200, 'x real time')  # the whole guided paper run
# The live mapper: 10,000 msgs/s (a team of robots at ~220 msgs/s each), lost 0, p99 < 10 ms
LIVE_MSGS_PER_S: Final = Target('>=', 10_000, ' msgs/s')  # kept up with: lost 0, p99 met
LIVE_P99_MS: Final = Target('<', 10, ' ms')  # publish -> map update, p99
LIVE_LOST: Final = Target('<=', 0, ' lost')  # sent and never mapped, at each rate
# The soak: 10 min at 5,000 msgs/s into mapper_node with bag_record beside
SOAK_LOST: Final = Target('<=', 0, ' lost')  # mapper and bag together
SOAK_RSS_GROWTH: Final = Target('<=', 10, ' %')  # RSS at the end of sending over its start
SOAK_P99_DRIFT: Final = Target('<=', 1, 'x')  # p99 of the last tenth over the first's
# The team's base: 20 robots' deltas in real time, nothing lost, p99 delta -> team map
TEAM_LOST: Final = Target('<=', 0, ' lost')
TEAM_P99_MS: Final = Target('<', 100, ' ms')
