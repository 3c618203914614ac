"""One map fed several robots' raw messages (`CentralSession`): the central mapper a perfect
link would allow, every robot's sensors sent to one place (docs/team.md, `central-raw`).

What is the world's is one: one ConstructiveSOM (one graph, one set of victims, one evidence
grid: a wall one robot's IR saw blocks every robot's links through it, and a cell any
robot's body swept is free space for all, as in the team merge's summed grids). What follows
a robot's walk is the robot's own:

- its messages go to its own MappingSession (its own assembler, pose filter, odometry fields,
  wall heading and wall map, time-jump state), all of them on the one map;
- the map's walk (`csom_mapper.core.node_store.Walk`: the last waypoint and position, the
  trail, the camera frame under way) is swapped to the robot's before each of its messages,
  so a robot's moves link its own waypoints and its victims to where it stands, never to
  where another robot was (two walks interleaved in one walk would link across robots).

Order: one reorder buffer for every robot, released by the rule of MappingSession (a
watermark over every robot's inputs, or `reorder_window` seconds of header time), sorted by
(header stamp, robot in the order given, channel, sensor key, arrival): every robot's
messages in time order, each robot's messages of one stamp together. The per-robot sessions
apply what they get at once (their window 0). One robot through a CentralSession therefore
meets exactly the sequence of operations of a MappingSession on the same messages, hence
the same map to the bit (test/test_central.py).

Several robots need one datum (`SessionOptions.datum`, or the map's), given before the first
message: each robot's assembler expresses its fixes in it from its first message on (a
robot's first fix as its own datum would shift its map by the distance between the robots'
first fixes). A time jump (one input's header time back by more than a second) releases
what is held and starts the buffer's watermark again; the robot's session restarts its own
estimate; with `on_time_jump: reset` the map starts again and so does every robot's walk.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
from collections.abc import Sequence
from typing import Any

from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM, Walk
from csom_mapper.pipeline.session import (
    CHANNELS,
    TIME_JUMP_NS,
    MappingSession,
    SessionOptions,
    release_until,
)
from msg_defs.parsers import stamp_ns

__all__ = ['CentralSession']

_RANK = {name: rank for rank, name in enumerate(CHANNELS)}


class CentralSession:
    """Feed each robot's messages by robot and channel; read the one map and each robot's
    session (its counts, rejections and pose estimate). See the module docstring."""

    def __init__(self, robots: Sequence[str], params: CsomParams | None = None,
                 options: SessionOptions | None = None, *,
                 som: ConstructiveSOM | None = None) -> None:
        names = tuple(robots)
        if not names or len(set(names)) != len(names) \
                or not all(isinstance(r, str) and r for r in names):
            raise ValueError(f'robots must be distinct non-empty names, got {list(robots)!r}')
        options = options or SessionOptions()
        self.som = som if som is not None else ConstructiveSOM(params or CsomParams())
        if som is not None and params is not None:
            self.som.set_params(params)
        if len(names) > 1 and options.datum is None and self.som.datum is None:
            raise ValueError('one map of several robots needs one datum (the team\'s): give '
                             'the datum setting; each robot\'s first fix would be its own')
        if len(names) > 1 and options.pose_source in ('odometry', 'pose'):
            raise ValueError(f'pose_source {options.pose_source!r}: each robot\'s odometry '
                             'is in its own frame; one map of several robots needs fixes')
        self.robots = names
        self.options = options
        self._index = {r: k for k, r in enumerate(names)}
        # each robot's own session, applying at once what the shared buffer releases
        own = dataclasses.replace(options, reorder_window=0.0)
        self.sessions = tuple(MappingSession(options=own, som=self.som) for _ in names)
        #: each robot's walk while another robot's is the map's (None: the map's now)
        self._walks: list[Walk | None] = [None] + [Walk() for _ in names[1:]]
        self._active = 0
        self._held: list[tuple[int, int, int, str, int, str, Any, str | int | None]] = []
        self._seq = itertools.count()
        self._newest_ns = 0
        self._first_ns: int | None = None
        self._last_ns: dict[tuple[int, str, str], int] = {}
        self._window_ns = round(options.reorder_window * 1e9)
        self._new_window()

    def _new_window(self) -> None:
        """The reorder state of a new stream (MappingSession._new_window, for every robot):
        each robot's expected inputs hold the watermark until they speak or a window passes."""
        self._newest_ns = 0
        self._first_ns = None
        self._last_ns.clear()
        for k, session in enumerate(self.sessions):
            for channel, key in session.expected_inputs():
                self._last_ns[(k, channel, str(key or ''))] = -1

    @property
    def held(self) -> int:
        """Messages received but not yet applied (inside the reorder window)."""
        return len(self._held)

    def session(self, robot: str) -> MappingSession:
        """The robot's own session (its counts, rejections, pose estimate)."""
        return self.sessions[self._robot(robot)]

    def _robot(self, robot: str) -> int:
        k = self._index.get(robot)
        if k is None:
            raise ValueError(f'unknown robot {robot!r} (robots: {", ".join(self.robots)})')
        return k

    def handle(self, robot: str, channel: str, msg: Any, key: str | int | None = None) -> int:
        """Take one message of `robot`, apply those the reorder window releases; the
        observations applied. Never raises for a bad message (its robot's session counts
        the rejection); ValueError for an unknown robot or channel."""
        k = self._robot(robot)
        if channel not in _RANK:
            raise ValueError(f'unknown channel {channel!r} (known: {", ".join(CHANNELS)})')
        try:
            stamp = stamp_ns(msg.header)
        except (AttributeError, TypeError, ValueError, OverflowError):
            return self._apply(k, channel, msg, key)
        skey = str(key or '')
        source = (k, channel, skey)
        last = self._last_ns
        applied = 0
        newest = last.get(source, -1)
        if newest >= 0 and stamp < newest - TIME_JUMP_NS:
            # a restarted input: what is held goes first, then a new watermark (the robot's
            # session restarts its estimate when the message reaches it)
            applied = self._release(None)
            self._new_window()
        if stamp > last.get(source, -1):
            last[source] = stamp
        if self._window_ns == 0:
            return applied + self._apply(k, channel, msg, key)
        heapq.heappush(self._held, (stamp, k, _RANK[channel], skey, next(self._seq),
                                    channel, msg, key))
        self._newest_ns = max(self._newest_ns, stamp)
        if self._first_ns is None:
            self._first_ns = stamp
        return applied + self._release(release_until(last, self._newest_ns, self._first_ns,
                                                     self._window_ns))

    def flush(self) -> int:
        """Apply every held message, in order; returns observations applied."""
        return self._release(None)

    def _release(self, until_ns: int | None) -> int:
        applied = 0
        held = self._held
        while held and (until_ns is None or held[0][0] <= until_ns):
            _, k, _, _, _, channel, msg, key = heapq.heappop(held)
            applied += self._apply(k, channel, msg, key)
        return applied

    def _apply(self, k: int, channel: str, msg: Any, key: str | int | None) -> int:
        """Robot k's message to its session, with the map following robot k's walk."""
        if k != self._active:
            walk = self._walks[k]
            assert walk is not None
            self._walks[self._active] = self.som.swap_walk(walk)
            self._walks[k] = None
            self._active = k
        session = self.sessions[k]
        jumps = len(session.time_jumps)
        applied = session.handle(channel, msg, key)
        if len(session.time_jumps) > jumps and self.options.on_time_jump == 'reset':
            # the map started again: no robot's walk is on it any more
            self._walks = [None if w is None else Walk() for w in self._walks]
        return applied

    def summary(self) -> dict[str, Any]:
        """Counts for reports: the map's size, and each robot's session summary by name."""
        stats = self.som.stats
        return {
            'held': len(self._held),
            'nodes': stats['nodes'],
            'waypoints': stats['waypoints'],
            'victims': stats['victims'],
            'edges': stats['edges'],
            'robots': {r: s.summary() for r, s in zip(self.robots, self.sessions, strict=True)},
        }
