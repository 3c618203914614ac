"""The radio between robots and their base as the sim and the tests see it: a seeded,
deterministic relay with a link model (`Relay`, `LinkModel`, `PRESETS`).

Each packet, in either direction (uplink: robot to base; downlink: the base's acks), goes
through, in this order:

- a bandwidth cap per robot and direction (`bandwidth` bytes/s, a token bucket of `burst`
  bytes): a packet leaves when the bucket holds its size, first in first out; the bytes
  waiting may not exceed `queue` (beyond it the packet is dropped, drop-tail, as a radio's
  transmit queue does). None: no cap, the packet leaves at once.
- the link at the moment it leaves: up when the robot is in range and, with a schedule,
  inside one of its up intervals [start, end) (rendezvous; a robot the schedule does not
  list never has a link). Range is the multi-wall form of indoor path loss (Motley and
  Keenan; ITU-R P.1238): the loss grows by 10 n log10(d) with the distance d and by
  `wall_db` per wall crossed, so a link that reaches `range_m` in a clear line reaches
  range_m / 10 ** (walls * wall_db / (10 n)) through `walls` walls. The walls come from a
  callable given the robot's and the base's positions (a wall-crossing count, fractional
  if it likes): the relay knows no world.
- a loss draw (`loss`, each packet independently) and a duplicate draw (`duplicate`: the
  packet arrives twice, as a mesh's own retransmissions can make it);
- a delay: `delay` plus a uniform draw in [0, `jitter`) (a jitter larger than the time
  between packets reorders them).

Deterministic: one random.Random(seed), drawn in the order packets leave (time, then the
order they were sent); the same seed and sends give the same deliveries to the bit.

Presets (`PRESETS`), for a 2.4 GHz mesh radio in a building:
- perfect: every packet, at once.
- building: range_m 30 m in a clear line, path-loss exponent n = 3 (ITU-R P.1238's
  distance power loss coefficient for offices at 2.4 GHz is 30, i.e. n = 3), wall_db 10 dB
  (an assumption: between the ~3 dB of plasterboard and the 10-15 dB of brick and concrete
  that 2.4 GHz measurements report), loss 2 %, delay 20 ms, jitter 10 ms, 25,000 bytes/s
  per robot (200 kbit/s, an assumption for what a multi-hop mesh leaves each of a few
  robots), burst 3,000 bytes, queue 64,000 bytes. The clear-line range itself is an
  assumption (a low-power mesh node indoors); it is metres of a real building: a scaled
  world (the paper's 8 m maze for a 0.2 m robot) wants range_m scaled with it.
- rendezvous: the building's figures with a schedule (given separately) instead of the
  range: the link is up only at the planned meetings.
- lossy: no range, 30 % loss, 10 % duplicates, delay 0.1 s, jitter 0.5 s: the protocol's
  worst case for the tests.
No figure here was measured by this project.
"""

from __future__ import annotations

import heapq
import math
import random
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import NamedTuple

__all__ = ['PRESETS', 'Delivery', 'LinkModel', 'Relay', 'Schedule', 'check_schedule']

Vec3 = tuple[float, float, float]
#: Per robot, its link's up intervals [start, end) in seconds, sorted, not overlapping.
Schedule = Mapping[str, tuple[tuple[float, float], ...]]


def check_schedule(raw: Mapping[str, object]) -> dict[str, tuple[tuple[float, float], ...]]:
    """A schedule from plain values (robot -> [[start, end], ...]); ValueError otherwise."""
    out = {}
    for robot, intervals in raw.items():
        if not isinstance(robot, str) or not robot or not isinstance(intervals, (list, tuple)):
            raise ValueError(f'schedule: {robot!r} must be a robot name with a list of '
                             '[start, end] intervals')
        got: list[tuple[float, float]] = []
        for iv in intervals:
            if not (isinstance(iv, (list, tuple)) and len(iv) == 2 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in iv) and iv[0] < iv[1]):
                raise ValueError(f'schedule: {robot}: {iv!r} is not [start, end], start < end')
            if got and iv[0] < got[-1][1]:
                raise ValueError(f'schedule: {robot}: intervals must be sorted, not overlapping')
            got.append((float(iv[0]), float(iv[1])))
        out[robot] = tuple(got)
    return out


@dataclass(frozen=True)
class LinkModel:
    """How the radio treats a packet (module docstring; None: that part is off)."""

    range_m: float | None = None
    wall_db: float = 10.0
    exponent: float = 3.0
    schedule: Schedule | None = None
    loss: float = 0.0
    duplicate: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    bandwidth: float | None = None
    burst: int = 3000
    queue: int = 64_000
    _walls_factor: float = field(default=0.0, init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ('loss', 'duplicate'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'{name} must be in [0, 1], got {getattr(self, name)!r}')
        for name in ('delay', 'jitter', 'wall_db'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {v!r}')
        if self.range_m is not None and not (math.isfinite(self.range_m) and self.range_m > 0):
            raise ValueError(f'range_m must be > 0, got {self.range_m!r}')
        if not (math.isfinite(self.exponent) and self.exponent > 0):
            raise ValueError(f'exponent must be > 0, got {self.exponent!r}')
        if self.bandwidth is not None and not (math.isfinite(self.bandwidth)
                                               and self.bandwidth > 0):
            raise ValueError(f'bandwidth must be > 0 bytes/s, got {self.bandwidth!r}')
        if self.burst < 1500 or self.queue < self.burst:
            raise ValueError('burst must hold a whole packet (>= 1500 bytes) and queue >= burst')
        if self.schedule is not None:
            object.__setattr__(self, 'schedule', check_schedule(self.schedule))
        object.__setattr__(self, '_walls_factor', self.wall_db / (10.0 * self.exponent))

    def reach(self, walls: float) -> float:
        """The range (m) through `walls` walls (range_m in a clear line)."""
        assert self.range_m is not None
        return self.range_m / math.pow(10.0, walls * self._walls_factor)

    def scheduled(self, robot: str, t: float) -> bool:
        """Whether the schedule (if any) has the robot's link up at t."""
        if self.schedule is None:
            return True
        return any(a <= t < b for a, b in self.schedule.get(robot, ()))


_BUILDING = LinkModel(range_m=30.0, wall_db=10.0, exponent=3.0, loss=0.02, delay=0.02,
                      jitter=0.01, bandwidth=25_000.0, burst=3000, queue=64_000)
#: The presets of the module docstring (`rendezvous` wants its schedule:
#: dataclasses.replace(PRESETS['rendezvous'], schedule=read_link_schedule(path))).
PRESETS: dict[str, LinkModel] = {
    'perfect': LinkModel(),
    'building': _BUILDING,
    'rendezvous': replace(_BUILDING, range_m=None, schedule={}),
    'lossy': LinkModel(loss=0.3, duplicate=0.1, delay=0.1, jitter=0.5),
}


class Delivery(NamedTuple):
    """A packet arriving: when, the robot it is from or for, its direction, its bytes."""

    time: float
    robot: str
    uplink: bool
    data: bytes


class _Bucket:
    """A token bucket and the departures still queued behind it (one robot, one direction)."""

    def __init__(self, burst: float) -> None:
        self.tokens, self.t = burst, -math.inf
        self.waiting: list[tuple[float, int]] = []  # (departure, size)


class Relay:
    """Carries packets between robots and the base through a `LinkModel`, seeded."""

    def __init__(self, model: LinkModel, *, seed: int,
                 position: Callable[[str, float], Vec3] | None = None,
                 base: Vec3 = (0.0, 0.0, 0.0),
                 walls: Callable[[Vec3, Vec3], float] | None = None) -> None:
        if model.range_m is not None and position is None:
            raise ValueError('a range model needs the robots\' positions')
        self.model, self.base = model, base
        self.position, self.walls = position, walls
        self.rng = random.Random(seed)
        self.counts: Counter[str] = Counter()
        self._order = 0
        self._leaving: list[tuple[float, int, str, bool, bytes]] = []
        self._flying: list[tuple[float, int, str, bool, bytes]] = []
        self._buckets: dict[tuple[str, bool], _Bucket] = {}

    def send(self, now: float, robot: str, data: bytes, *, uplink: bool = True) -> None:
        """Hand a packet to the radio at `now` (uplink: from `robot`; else to it)."""
        m = self.model
        self.counts['sent'] += 1
        depart = now
        if m.bandwidth is not None:
            b = self._buckets.setdefault((robot, uplink), _Bucket(m.burst))
            b.waiting = [w for w in b.waiting if w[0] > now]
            if sum(size for _, size in b.waiting) + len(data) > m.queue:
                self.counts['dropped_queue'] += 1
                return
            start = max(now, b.t)
            tokens = min(m.burst, b.tokens + (start - b.t) * m.bandwidth) \
                if b.t > -math.inf else m.burst
            depart = start if tokens >= len(data) else start + (len(data) - tokens) / m.bandwidth
            b.tokens = max(0.0, tokens - len(data)) if tokens >= len(data) else 0.0
            b.t = depart
            b.waiting.append((depart, len(data)))
        self._order += 1
        heapq.heappush(self._leaving, (depart, self._order, robot, uplink, data))

    def _link_up(self, robot: str, t: float) -> bool:
        m = self.model
        if not m.scheduled(robot, t):
            return False
        if m.range_m is None:
            return True
        assert self.position is not None
        p = self.position(robot, t)
        d = math.dist(p, self.base)
        walls = self.walls(p, self.base) if self.walls is not None else 0.0
        return d <= m.reach(walls)

    def deliver(self, now: float) -> list[Delivery]:
        """The packets that arrive by `now`, in arrival order."""
        m = self.model
        while self._leaving and self._leaving[0][0] <= now:
            t, order, robot, uplink, data = heapq.heappop(self._leaving)
            lost, twice, wait = self.rng.random(), self.rng.random(), self.rng.random()
            if not self._link_up(robot, t):
                self.counts['no_link'] += 1
                continue
            if lost < m.loss:
                self.counts['lost'] += 1
                continue
            for k in range(2 if twice < m.duplicate else 1):
                arrive = t + m.delay + m.jitter * wait + k * m.jitter
                heapq.heappush(self._flying, (arrive, order, robot, uplink, data))
        out = []
        while self._flying and self._flying[0][0] <= now:
            t, _, robot, uplink, data = heapq.heappop(self._flying)
            self.counts['delivered'] += 1
            out.append(Delivery(t, robot, uplink, data))
        return out

    def pending(self) -> int:
        """Packets still on their way."""
        return len(self._leaving) + len(self._flying)
