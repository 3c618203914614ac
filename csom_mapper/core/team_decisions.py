"""The operator's decisions at a team's base: kept by the robots' nodes they were about, laid
over every new team map, and sent back to the robots (`TeamDecisions`).

A team map is merged anew from the robots' maps whenever one changes (merge_maps), and its
victim ids follow the merge order, so a decision cannot be kept by team id. It is kept by the
sightings of the team victim it was made on (robot, that robot's node id) and laid over each
new merge (`apply`):

- a team victim holding a decided sighting takes that decision: confirm, discard or reset,
  applied by the map's own rule (ConstructiveSOM.victim_command), so a confirmed victim has
  the full support, a discarded one stays discarded whatever a robot later reports of it
  (its node active again in the robot's map, more support), and a reset gives it back to the
  evidence;
- a robot's node that joins a decided victim later (another robot saw the same person)
  takes its decision too, and is kept with it: the decision follows the person;
- several decisions over one team victim: the latest (by stamp, then by the order made).
- a sighting once joined to a decided victim keeps that decision, also if a later merge
  puts it with another person: the decision was made about what the base showed then.

`for_robot(robot)` gives what the base sends back: each of the robot's decided nodes with
its command, until the robot's map shows it done (`command_applied` on the robot's own
record), so no robot goes on reporting a person the operator has settled. Deterministic:
the same decisions and maps give the same team map.

`to_dict` / `from_dict` keep the book in the base's autosave (csom_mapper/formats/team_files.py):
a restarted base lays the same decisions over its mirrors, and sends them on, also those no
robot had taken yet (a robot out of reach when the operator decided).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

from csom_mapper.core.errors import VictimError
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import MapState
from csom_mapper.core.team_merge import TeamMap
from csom_mapper.core.victims import COMMANDS, command_applied

__all__ = ['Decision', 'TeamDecisions']


class Decision(NamedTuple):
    """An operator's command, when (s, None: unknown) and its place in the order made."""

    command: str
    stamp: float | None
    order: int


class TeamDecisions:
    """The base's decisions by sighting (robot, robot node id)."""

    def __init__(self) -> None:
        self._by_sighting: dict[tuple[str, int], Decision] = {}
        self._made = 0

    def __len__(self) -> int:
        return len(self._by_sighting)

    def to_dict(self) -> dict[str, Any]:
        """The book as JSON-ready data: every (robot, node) with its decision, in the order
        made, and how many were made."""
        rows = sorted(self._by_sighting.items(), key=lambda e: (e[1].order, e[0]))
        return {'made': self._made,
                'sightings': [[robot, node, d.command, d.stamp, d.order]
                              for (robot, node), d in rows]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TeamDecisions:
        """The book `to_dict` wrote; ValueError saying what is wrong."""
        if not isinstance(d, Mapping) or set(d) != {'made', 'sightings'}:
            raise ValueError('decisions: needs made and sightings')
        made, rows = d['made'], d['sightings']
        if not _count(made) or not isinstance(rows, list):
            raise ValueError('decisions: made is a count, sightings a list')
        out = cls()
        out._made = made
        for k, row in enumerate(rows):
            if not (isinstance(row, list) and len(row) == 5):
                raise ValueError(f'decisions.sightings[{k}]: [robot, node, command, stamp, '
                                 'order]')
            robot, node, command, stamp, order = row
            good_stamp = stamp is None or (isinstance(stamp, (int, float))
                                           and not isinstance(stamp, bool)
                                           and math.isfinite(stamp))
            if not (isinstance(robot, str) and robot and _count(node) and command in COMMANDS
                    and good_stamp and _count(order) and 1 <= order <= made):
                raise ValueError(f'decisions.sightings[{k}]: {row!r} is no decision')
            if (robot, node) in out._by_sighting:
                raise ValueError(f'decisions.sightings[{k}]: {robot} node {node} twice')
            out._by_sighting[(robot, node)] = Decision(
                command, None if stamp is None else float(stamp), order)
        return out

    def decide(self, team: TeamMap, victim: int, command: str, stamp: float | None) -> None:
        """The operator's `command` on team victim `victim` of `team`; VictimError for an
        unknown command or an id that is no team victim."""
        if command not in COMMANDS:
            raise VictimError(f'unknown victim command {command!r} (use one of '
                              f'{", ".join(COMMANDS)})')
        sightings = team.sightings.get(victim)
        if not sightings:
            raise VictimError(f'team node {victim} is no victim of the team map')
        self._made += 1
        decision = Decision(command, stamp, self._made)
        for s in sightings:
            self._by_sighting[(s.robot, s.node)] = decision

    def _latest(self, team: TeamMap, victim: int) -> Decision | None:
        """The latest decision over the sightings of team victim `victim` (None: none)."""
        found = [self._by_sighting[(s.robot, s.node)] for s in team.sightings.get(victim, ())
                 if (s.robot, s.node) in self._by_sighting]
        if not found:
            return None
        return max(found, key=lambda d: (-1e300 if d.stamp is None else d.stamp, d.order))

    def apply(self, team: TeamMap) -> MapState:
        """The team map with every decision laid over it (module docstring); the robots'
        nodes that joined a decided victim are kept with its decision."""
        decided = {}
        for victim in sorted(team.sightings):
            latest = self._latest(team, victim)
            if latest is None:
                continue
            decided[victim] = latest
            for s in team.sightings[victim]:
                self._by_sighting.setdefault((s.robot, s.node), latest)
        if not decided:
            return team.state
        som = ConstructiveSOM.from_state(team.state)
        for victim, d in decided.items():
            som.victim_command(victim, d.command, d.stamp)
        return som.state()

    def for_robot(self, robot: str, state: MapState | None) -> list[tuple[int, str]]:
        """The (node id, command) pairs to send `robot`: its decided nodes whose record in
        its map `state` (the base's mirror; None: nothing known) does not show them done. A
        node the robot has since merged into another is the other's: the command goes to
        that one (the robot's map refuses commands on a merged node), once per node."""
        records = {} if state is None else {r.id: r for r in state.victims}
        out: dict[int, str] = {}
        for (who, node), d in sorted(self._by_sighting.items(), key=lambda e: (e[0], e[1].order)):
            if who != robot:
                continue
            record = records.get(node)
            seen = {node}
            while record is not None and record.merged_into is not None and \
                    record.merged_into not in seen:
                node = record.merged_into
                seen.add(node)
                record = records.get(node)
            if record is None or not command_applied(record.state, d.command):
                out[node] = d.command  # the later decision of the same node wins
        return sorted(out.items())


def _count(v: object) -> bool:
    """Whether `v` is a non-negative int (not a bool)."""
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0
