"""Frontier goals shared out among a team: each robot claims its goal, the base settles
who keeps a goal that two want, and tells each robot which goals to keep away from.

Each robot explores from its own map (csom_mapper/core/frontiers.py), as one robot alone
does, so it goes on when the link is down. What the team adds is a claim: every
DELTA period the robot sends the base its goal (`Claim`: the point and the planner's cost,
route length minus gain weight x gain, numbered within its boot epoch) over the same radio
as its map's deltas (csom_mapper/core/team_link.py, CLAIM_KIND). The base's `GoalBoard`
keeps each robot's newest claim for `claim_ttl` s from its arrival (a robot out of range
holds no goal there for ever) and, with every ack, sends each robot a `Board`: the points of
the other robots' claims that it must keep away from. Two claims closer than `radius` are
one goal: the one with the lower cost keeps it (ties: the robot first in the team's order),
and only the other is told to keep away, so no two robots head for the same frontier. A
robot's `GoalClaimer` takes the newest board and holds its points for `claim_ttl` s from
their arrival (a link that went down leaves the robot alone again, on its own map, after
that); its planner then chooses no frontier within `radius` of them (FrontierPlanner's
`avoid`), and gives up a goal it holds there.

The board also carries where the others have been: the waypoints of the other robots'
maps as the base holds them (its mirrors), the nearest to the robot's position (which its
claim carries) first, as many as the packet has room for (MAX_BOARD with the goals). The
robot's planner takes no frontier within SEEN_RADIUS of one (another robot drove there and
its IR saw that far round it) while it has another, so each robot explores the unknown
beyond its own map and the places no other robot has driven; a robot whose every frontier
lies where others drove goes on through there (its own map knows no way beyond). With the
link down it has only its own map again.

The radius is two gain radii (CLAIM_RADIUS, 1 m: frontiers that close share the unknown
area each is worth, so a second robot there finds it already seen). Deterministic: the
team's order settles ties, no set is iterated. No rclpy.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Final

from csom_mapper.core.team_link import (
    MAX_BOARD,
    Board,
    Claim,
    LinkError,
    NewestInbox,
    board_packet,
    claim_packet,
    read_board,
    read_claim,
)

__all__ = ['CLAIM_RADIUS', 'CLAIM_TTL_S', 'SEEN_RADIUS', 'GoalBoard', 'GoalClaimer']

#: Two goals closer than this (m) are one (module docstring).
CLAIM_RADIUS: Final = 1.0
#: How long (s) a claim holds at the base, and a board at a robot, from its arrival: twice
#: the frontier planner's progress timeout (15 s), so a claim lives through a goal's pause.
CLAIM_TTL_S: Final = 30.0
#: A frontier closer than this (m) to another robot's waypoint is no goal: the sim's IR
#: reaches 0.5 m from the robot's centre (0.1 m body, 0.4 m range), and waypoints lie along
#: the way it drove.
SEEN_RADIUS: Final = 0.5


def _check_ttl(ttl: float) -> None:
    if not ttl > 0:
        raise ValueError(f'claim_ttl must be > 0 s, got {ttl!r}')


class GoalBoard:
    """The base's side: each robot's newest claim, settled into each robot's board."""

    def __init__(self, team: Iterable[str], *, key: bytes | None = None, base_epoch: int = 0,
                 radius: float = CLAIM_RADIUS, claim_ttl: float = CLAIM_TTL_S) -> None:
        self.team = tuple(team)
        if len(set(self.team)) != len(self.team) or not self.team:
            raise ValueError('the team is a list of distinct robot names')
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f'radius must be a positive number (m), got {radius!r}')
        _check_ttl(claim_ttl)
        self.key, self.base_epoch = key, base_epoch
        self.radius, self.claim_ttl = radius, claim_ttl
        self.claims: dict[str, tuple[Claim, float]] = {}  # robot: (newest claim, arrival s)
        self.counts: Counter[str] = Counter()  # taken, stale, rejected_<reason>
        self._number = 0

    def receive(self, data: bytes, now: float) -> bool:
        """Take one claim packet off the radio at `now` (s); whether it was newer than the
        robot's last. Never raises for what is in it: a refusal is counted by its reason."""
        try:
            claim = read_claim(data, self.key, self.team)
        except LinkError as exc:
            self.counts[f'rejected_{exc.reason}'] += 1
            return False
        held = self.claims.get(claim.robot)
        if held is not None and (claim.epoch, claim.number) <= (held[0].epoch, held[0].number):
            self.counts['stale'] += 1
            return False
        self.claims[claim.robot] = (claim, now)
        self.counts['taken'] += 1
        return True

    def _live(self, now: float) -> dict[str, Claim]:
        """The claims with a goal that arrived within claim_ttl of `now`."""
        return {r: c for r, (c, at) in self.claims.items()
                if c.point is not None and now - at < self.claim_ttl}

    def keep_away(self, robot: str, now: float) -> list[tuple[float, float]]:
        """The points `robot` keeps away from at `now`: every other robot's live claim but
        those within `radius` of its own that it wins (the lower cost, then the team's
        order), in the team's order, at most MAX_BOARD."""
        live = self._live(now)
        own = live.get(robot)
        rank = {r: k for k, r in enumerate(self.team)}
        points: list[tuple[float, float]] = []
        for other in self.team:
            c = live.get(other)
            if other == robot or c is None or c.point is None:
                continue
            if own is not None and own.point is not None \
                    and math.dist(own.point, c.point) < self.radius \
                    and (own.cost, rank[robot]) < (c.cost, rank[other]):
                continue  # the same goal, and `robot` keeps it
            points.append(c.point)
        return points[:MAX_BOARD]

    def seen_near(self, robot: str, now: float,
                  driven: Mapping[str, Sequence[tuple[float, float]]],
                  room: int) -> list[tuple[float, float]]:
        """At most `room` of the other robots' waypoints (`driven`, by robot) nearest to
        `robot`'s position in its live claim (none without one); ties in the team's order."""
        held = self.claims.get(robot)
        if held is None or now - held[1] >= self.claim_ttl or room <= 0:
            return []
        px, py = held[0].position
        near = [((x - px) ** 2 + (y - py) ** 2, k, j, (float(x), float(y)))
                for k, other in enumerate(self.team) if other != robot
                for j, (x, y) in enumerate(driven.get(other, ()))]
        near.sort(key=lambda e: e[:3])
        return [e[3] for e in near[:room]]

    def packets(self, now: float, driven: Mapping[str, Sequence[tuple[float, float]]]
                | None = None) -> dict[str, bytes]:
        """Each robot's board packet at `now`, numbered (one count for the team): the goals
        it keeps away from and, from `driven` (each robot's waypoints, as the base's mirrors
        hold them), the places near it that others drove."""
        self._number += 1
        out = {}
        for r in self.team:
            points = tuple(self.keep_away(r, now))
            seen = tuple(self.seen_near(r, now, driven or {}, MAX_BOARD - len(points)))
            out[r] = board_packet(Board(r, self.base_epoch, self._number, points, seen),
                                  self.key)
        return out


class GoalClaimer:
    """A robot's side: its claims numbered, and the newest board's points, held for
    claim_ttl s from their arrival; a refused board is counted, never raised."""

    def __init__(self, robot: str, *, epoch: int = 1, key: bytes | None = None,
                 claim_ttl: float = CLAIM_TTL_S) -> None:
        _check_ttl(claim_ttl)
        self.robot, self.epoch, self.key, self.claim_ttl = robot, epoch, key, claim_ttl
        self._inbox = NewestInbox(robot, key, read_board)
        self.counts = self._inbox.counts  # boards taken, stale, rejected_<reason>
        self._number = 0
        self._points: tuple[tuple[float, float], ...] = ()
        self._seen: tuple[tuple[float, float], ...] = ()
        self._at = -math.inf

    def claim(self, point: Sequence[float] | None, cost: float,
              position: Sequence[float] = (0.0, 0.0)) -> bytes:
        """The packet claiming `point` (x, y; None: no goal) at `cost` (m), from the robot's
        `position` (x, y)."""
        self._number += 1
        goal = None if point is None else (float(point[0]), float(point[1]))
        return claim_packet(Claim(self.robot, self.epoch, self._number, goal,
                                  float(cost) if goal is not None else 0.0,
                                  (float(position[0]), float(position[1]))), self.key)

    def take(self, data: bytes, now: float) -> bool:
        """Take a board packet at `now` (s); whether it was the newest for this robot."""
        board = self._inbox.take_packet(data)
        if board is None:
            return False
        self._points, self._seen, self._at = board.points, board.seen, now
        return True

    def keep_away(self, now: float) -> tuple[tuple[float, float], ...]:
        """The newest board's goals while it is younger than claim_ttl; none after."""
        return self._points if now - self._at < self.claim_ttl else ()

    def seen(self, now: float) -> tuple[tuple[float, float], ...]:
        """The newest board's places others drove, while it is younger than claim_ttl."""
        return self._seen if now - self._at < self.claim_ttl else ()
