"""The team map: several robots' maps merged into one, in one team datum (`merge_maps`).

Each robot maps alone (its own datum, its own node ids); a base station merges what they
send. The merge works on map snapshots (`MapState`, what a map file holds), so it runs
offline on map files and, later, at a base on the maps its robots' deltas rebuild. Rules:

- Datum. The team datum is the one given, else the first robot's. Every robot's positions
  and evidence cells are re-expressed in it (robot ENU -> geodetic -> team ENU, exact at any
  distance; a robot with the team's own datum is copied as it is, to the bit). A robot whose
  map has no datum (it mapped in its own odometry frame) is refused with that reason: its
  positions share no frame with the others'.
- Evidence. The obstacle hits and swept cells of every robot, re-binned onto the team grid
  (params.obstacle_cell) by their cells' centres; hits of one cell are summed.
- Places. The robots are taken in the order given and their nodes in id order. A waypoint
  becomes the team waypoint nearest to it within waypoint_insertion_distance whose segment
  to it crosses no obstacle cell either robot saw (outside the swept cells: the map's own
  blocked test), if that team node holds no other node of the same robot (a robot's map
  keeps its own places apart); else a new team waypoint. Merged, a node's position is the
  hits-weighted mean (a fixed node stays), its hits the sum, its confidence the
  hits-weighted mean, fixed if either was. Each robot's entrance is a waypoint like any
  other; the team entrance is node 0 at the team datum's origin.
- Victims. Likewise within victim_merge_radius (never across a wall either saw, short of
  victim_body_radius at each end: a victim node lies on the person, whose body the IR saw
  too), live nodes
  only (a node merged into another in its robot's map is dropped: its person is the other's).
  The state: confirmed if any robot's operator confirmed it, else discarded if any
  discarded it, else active if any robot reports it, else candidate, else inactive; the
  support summed (at most victim_support_max), first and last seen the earliest and the
  latest, the histories joined in stamp order (the first and the latest HISTORY_KEEP - 1).
  Each team victim lists who saw it (`Sighting`: robot, that robot's node id, first and last
  seen). Two nodes one robot set apart (victim_separation) stay apart in the team map.
- Edges: every robot edge between the team nodes its ends became, with its evidence (summed
  where two robots have the same edge), except one with a joined end (a node of several
  robots, at their mean) that crosses an obstacle cell no robot swept between the merged
  positions (`_walled`) while the other edges still connect its ends (`_edges_kept`;
  checked on the finished team map, so the same in any merge order that gives those
  positions).
- Counters are summed; the team map has no last waypoint and no trail (it is no robot's walk).

Deterministic: the same maps in the same order give the same team map, to the bit (the nearest
node is found over cells of the search radius, the same node a scan in id order finds). Not
independent of the order where places merge: the first robot's node is the one the others
join (its id comes first, a merged position is a mean in merge order); the victims, their
states and supports, the edges and the evidence do not depend on it.

A base merges again whenever one robot's map changed: `TeamMerger` gives merge_maps's team
map, to the bit, from what changed (the evidence summed per team cell, the team map kept
after each robot and merged again from the first robot it must; its docstring says why that
is exact).
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from typing import NamedTuple

from csom_mapper.core.evidence_grid import EvidenceGrid, Grid
from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.core.state import MapState, Node
from csom_mapper.core.victims import HISTORY_KEEP, SHOWN, VictimRecord, VictimState

__all__ = ['EvidenceCache', 'RobotMap', 'Sighting', 'TeamMap', 'TeamMergeError', 'TeamMerger',
           'merge_maps', 'shown_victims']

_WAYPOINT, _VICTIM = NodeClass.WAYPOINT, NodeClass.VICTIM
Datum = tuple[float, float, float]
Vec3 = tuple[float, float, float]
#: where each cell (i, j) of a robot's grid lies on the team grid
Places = dict[tuple[int, int], tuple[int, int]]


class TeamMergeError(ValueError):
    """The maps cannot be merged (no robot with a datum, two robots of one name)."""


class RobotMap(NamedTuple):
    """One robot's map: its name (unique in the team) and its snapshot."""

    robot: str
    state: MapState


class Sighting(NamedTuple):
    """A robot's victim node that a team victim holds, with its first and last sighting."""

    robot: str
    node: int
    first_seen: float | None
    last_seen: float | None


class TeamMap(NamedTuple):
    """The merge: the team map's snapshot, where each robot's nodes went, who saw each team
    victim, each robot's datum offset in the team frame, and the robots refused (name,
    reason)."""

    state: MapState
    node_map: dict[str, dict[int, int]]
    sightings: dict[int, tuple[Sighting, ...]]
    offsets: dict[str, Vec3]
    refused: tuple[tuple[str, str], ...]


class _Transform:
    """A robot's ENU positions in the team's ENU frame (identity for the team's datum)."""

    def __init__(self, robot: Datum, team: Datum) -> None:
        self.identity = tuple(robot) == tuple(team)
        self._robot = EnuFrame(*robot)
        self._team = EnuFrame(*team)

    def __call__(self, x: float, y: float, z: float) -> Vec3:
        if self.identity:
            return (x, y, z)
        return self._team.to_enu(*self._robot.to_geodetic(x, y, z))


# The order of precedence of a merged victim's state (the operator's decisions first).
_PRECEDENCE = (VictimState.CONFIRMED, VictimState.DISCARDED, VictimState.ACTIVE,
               VictimState.CANDIDATE, VictimState.INACTIVE)


#: A wall test a robot's merge asked (`_Team.log`): p, q, the body radius, the answer.
WallTest = tuple[Vec3, Vec3, float, bool]


class _Team:
    """The team map under construction (on `grid`, the robots' evidence on the team grid; an
    empty one when not given)."""

    def __init__(self, params: CsomParams, grid: Grid | None = None) -> None:
        self.params = params
        self.kinds: list[NodeClass] = [_WAYPOINT]
        self.pos: list[Vec3] = [(0.0, 0.0, 0.0)]
        self.hits: list[int] = [0]
        self.conf: list[float] = [1.0]
        self.fixed: list[bool] = [True]
        #: the robots whose nodes each team node holds
        self.members: list[frozenset[str]] = [frozenset()]
        self.victims: dict[int, tuple[tuple[str, int, VictimRecord], ...]] = {}
        self.edges: dict[tuple[int, int], int] = {}
        self.grid = EvidenceGrid(params.obstacle_cell, params.chord_tolerance) \
            if grid is None else grid
        #: per (kind, search radius) the team nodes by cell of that side (`_near`), in the
        #: order they came (tuples, so that a copy of the team shares them)
        self._cells: dict[tuple[NodeClass, float], dict[tuple[int, int], tuple[int, ...]]] = {}
        #: when a list, every wall test asked is appended to it (TeamMerger)
        self.log: list[WallTest] | None = None

    def copy(self) -> _Team:
        """The same team map, sharing nothing that changes but the grid (TeamMerger keeps
        one after each robot)."""
        out = _Team.__new__(_Team)
        out.params, out.grid, out.log = self.params, self.grid, None
        out.kinds, out.pos, out.hits = list(self.kinds), list(self.pos), list(self.hits)
        out.conf, out.fixed, out.members = list(self.conf), list(self.fixed), list(self.members)
        out.victims, out.edges = dict(self.victims), dict(self.edges)
        out._cells = {key: dict(cells) for key, cells in self._cells.items()}
        return out

    def nearest(self, kind: NodeClass, p: Vec3, radius: float, robot: str,
                apart: Iterable[int] = ()) -> int:
        """The nearest team node of `kind` strictly within `radius` of p that holds no node of
        `robot`, is not in `apart`, and is not behind an obstacle seen (lowest id on a tie);
        -1: none. The candidates come from the cells of side `radius` around p (`_cells`):
        every node within `radius` lies in those nine, whatever its height."""
        excluded = set(apart) if apart else ()
        body = self.params.victim_body_radius if kind is _VICTIM else 0.0
        r2 = radius * radius
        pos, members = self.pos, self.members
        px, py, pz = p[0], p[1], p[2]
        found = []
        for ids in self._near(kind, p, radius):
            for i in ids:
                q = pos[i]
                d2 = (q[0] - px) ** 2 + (q[1] - py) ** 2 + (q[2] - pz) ** 2
                if d2 < r2 and robot not in members[i] and i not in excluded:
                    found.append((d2, i))
        if len(found) > 1:
            # the nearest not walled off, the lowest id on a tie: what a scan in id order
            # keeping the first strictly nearer node gives
            found.sort()
        for _, i in found:
            walled = _walled(self.grid, p, pos[i], body)
            if self.log is not None:
                self.log.append((p, pos[i], body, walled))
            if not walled:
                return i
        return -1

    def _near(self, kind: NodeClass, p: Vec3, radius: float) -> list[tuple[int, ...]]:
        """The team nodes of `kind` in the 3 x 3 cells of side `radius` around p, by cell."""
        cells = self._cells.get((kind, radius))
        if cells is None:  # a first query at this radius: index every node of the kind
            lists: dict[tuple[int, int], list[int]] = {}
            for i, k in enumerate(self.kinds):
                if k is kind:
                    lists.setdefault(_cell(self.pos[i], radius), []).append(i)
            cells = self._cells[(kind, radius)] = {c: tuple(ids) for c, ids in lists.items()}
        ci, cj = _cell(p, radius)
        get = cells.get
        out = [get((ci + di, cj + dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1)]
        return [ids for ids in out if ids]

    def _moved(self, i: int, before: Vec3 | None) -> None:
        """Node i is new (`before` None) or moved from `before`: its cells follow."""
        p, kind = self.pos[i], self.kinds[i]
        for (k, radius), cells in self._cells.items():
            if k is not kind:
                continue
            if before is not None:
                old = _cell(before, radius)
                if old == _cell(p, radius):
                    continue
                ids = cells[old]
                at = ids.index(i)
                cells[old] = ids[:at] + ids[at + 1:]
            c = _cell(p, radius)
            cells[c] = (*cells.get(c, ()), i)

    def add(self, node: Node, p: Vec3, robot: str) -> int:
        self.kinds.append(node.kind)
        self.pos.append(p)
        self.hits.append(node.hits)
        self.conf.append(node.confidence)
        self.fixed.append(node.fixed)
        self.members.append(frozenset((robot,)))
        i = len(self.kinds) - 1
        self._moved(i, None)
        return i

    def join(self, i: int, node: Node, p: Vec3, robot: str) -> None:
        total = self.hits[i] + node.hits
        w = node.hits / total if total else 0.5
        if not self.fixed[i]:
            q = self.pos[i]
            self.pos[i] = (q[0] + w * (p[0] - q[0]), q[1] + w * (p[1] - q[1]),
                           q[2] + w * (p[2] - q[2]))
            self._moved(i, q)
        self.conf[i] += w * (node.confidence - self.conf[i])
        self.hits[i] = total
        self.fixed[i] = self.fixed[i] or node.fixed
        self.members[i] = self.members[i] | {robot}


def _walled(grid: Grid, p: Vec3, q: Vec3, body: float) -> bool:
    """An obstacle cell not swept lies on segment pq, short of `body` at each end (a victim
    node is on the person, whose own hits the IR saw: victim_body_radius). The answer
    depends on the grid only through the cells that are walls and not swept (TeamMerger
    relies on it)."""
    if not grid.has_walls:
        return False
    dx, dy = q[0] - p[0], q[1] - p[1]
    length = math.hypot(dx, dy)
    if body > 0.0:
        if length <= 2.0 * body:
            return False
        ux, uy = dx / length * body, dy / length * body
        return grid.blocked(p[0] + ux, p[1] + uy, q[0] - ux, q[1] - uy, swept=False)
    return grid.blocked(p[0], p[1], q[0], q[1], swept=False)


def _cell(p: Vec3, size: float) -> tuple[int, int]:
    """The cell of side `size` (m) that holds p's ground-plane position."""
    return (math.floor(p[0] / size), math.floor(p[1] / size))


def _rebinned(cells: Iterable[tuple[int, ...]], cell_in: float, cell_out: float,
              move: _Transform,
              where: Places | None = None) -> list[tuple[int, ...]]:
    """Cells (i, j, rest...) of one grid on the team grid, by their centres; `where` (an
    EvidenceCache's) remembers each cell's place, so a cell is re-expressed once."""
    if move.identity and cell_in == cell_out:
        return [tuple(c) for c in cells]
    where = {} if where is None else where
    out = []
    for c in cells:
        ij = (c[0], c[1])
        place = where.get(ij)
        if place is None:
            x, y, _ = move((c[0] + 0.5) * cell_in, (c[1] + 0.5) * cell_in, 0.0)
            place = where[ij] = (math.floor(x / cell_out), math.floor(y / cell_out))
        out.append((*place, *c[2:]))
    return out


def _merged_record(team_id: int, parts: Sequence[tuple[str, int, VictimRecord]],
                   params: CsomParams) -> VictimRecord:
    """The team's record of one victim from its robots' records (module docstring)."""
    states = {r.state for _, _, r in parts}
    state = next(s for s in _PRECEDENCE if s in states)
    if state is VictimState.CONFIRMED:
        support = params.victim_support_max
    else:
        support = min(params.victim_support_max, sum(r.support for _, _, r in parts))
    firsts = [r.first_seen for _, _, r in parts if r.first_seen is not None]
    lasts = [r.last_seen for _, _, r in parts if r.last_seen is not None]
    history = sorted((h for _, _, r in parts for h in r.history),
                     key=lambda h: (-math.inf if h[0] is None else h[0]))
    if len(history) > HISTORY_KEEP:
        history = [history[0], *history[-(HISTORY_KEEP - 1):]]
    suppressed = sum(r.suppressed for _, _, r in parts) if state is VictimState.DISCARDED \
        else 0.0
    return VictimRecord(team_id, state, support, min(firsts) if firsts else None,
                        max(lasts) if lasts else None, suppressed, None, (),
                        tuple(history))


def _datum_of(m: RobotMap) -> Datum:
    d = m.state.datum
    assert d is not None  # refused before
    return d


class EvidenceCache:
    """Each robot's evidence cells on the team grid, remembered between merges (a base merges
    again whenever one robot's map changed): the cells of another datum are re-expressed one
    by one, exactly, through geodetic coordinates, which would dominate a merge of many
    robots. A robot's map only gains cells, so each cell is re-expressed once: the cache
    keeps, per robot, datums and grids, where each of its cells went."""

    def __init__(self) -> None:
        self._where: dict[tuple[str, tuple[object, ...]], Places] = {}

    def places(self, robot: str, key: tuple[object, ...]) -> Places:
        """Where `robot`'s cells went under `key` (its datum, the team's, both grids), for
        `_rebinned` to look up and fill."""
        return self._where.setdefault((robot, key), {})


def _prepared(maps: Sequence[RobotMap], datum: Datum | None, params: CsomParams | None
              ) -> tuple[list[RobotMap], tuple[tuple[str, str], ...], Datum, CsomParams]:
    """The robots to merge (those with a datum, in order), the refused with the reason, the
    team datum and the params; TeamMergeError when none can be merged or two share a name."""
    names = [m.robot for m in maps]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise TeamMergeError(f'two maps of robot {dupes[0]!r}: robot names must be unique')
    refused = tuple((m.robot, 'its map has no datum: it mapped in its own odometry frame, '
                              'which no other map shares') for m in maps if m.state.datum is None)
    usable = [m for m in maps if m.state.datum is not None]
    if not usable:
        raise TeamMergeError('no map with a datum to merge'
                             + (f' ({"; ".join(f"{r}: {w}" for r, w in refused)})'
                                if refused else ''))
    first = usable[0].state.datum
    assert first is not None
    team_datum: Datum = first if datum is None else (float(datum[0]), float(datum[1]),
                                                     float(datum[2]))
    return usable, refused, team_datum, params if params is not None else usable[0].state.params


def _take(team: _Team, m: RobotMap, positions: Sequence[Vec3], params: CsomParams
          ) -> dict[int, int]:
    """Merge robot `m`'s nodes (at `positions` in the team frame, one per node), victims and
    edges into `team` (the module docstring's rules); where each of its nodes went."""
    records = {r.id: r for r in m.state.victims}
    mapping: dict[int, int] = {}
    for node, p in zip(m.state.nodes, positions, strict=True):
        if node.kind is _WAYPOINT:
            i = team.nearest(_WAYPOINT, p, params.waypoint_insertion_distance, m.robot)
        else:
            record = records.get(node.id)
            if record is not None and record.merged_into is not None:
                continue  # its person is the node it was merged into
            apart = [mapping[a] for a in (record.apart_from if record else ()) if a in mapping]
            i = team.nearest(_VICTIM, p, params.victim_merge_radius, m.robot, apart) \
                if params.victim_merge_radius > 0.0 else -1
        if i < 0:
            i = team.add(node, p, m.robot)
        else:
            team.join(i, node, p, m.robot)
        mapping[node.id] = i
        if node.kind is _VICTIM:
            fallback = VictimRecord(node.id, VictimState.ACTIVE, node.hits * node.confidence,
                                    None, None)
            team.victims[i] = (*team.victims.get(i, ()),
                               (m.robot, node.id, records.get(node.id, fallback)))
    for a, b, evidence in m.state.edges:
        if a in mapping and b in mapping and mapping[a] != mapping[b]:
            key = (min(mapping[a], mapping[b]), max(mapping[a], mapping[b]))
            team.edges[key] = team.edges.get(key, 0) + evidence
    return mapping


def _moved_through_a_wall(team: _Team, a: int, b: int) -> bool:
    """Team edge a-b has an end that several robots' nodes joined (its position their mean,
    not where its robot linked it) and, between the merged positions, crosses an obstacle
    cell no robot swept (`_walled`, victim_body_radius short of a victim end). A robot's
    edge stands for a way or a line of sight between its own nodes; moved with a joined end
    it may cross a wall either robot saw, which the merge never trusts."""
    members = team.members
    if len(members[a]) < 2 and len(members[b]) < 2:
        return False
    victim = team.kinds[a] is _VICTIM or team.kinds[b] is _VICTIM
    body = team.params.victim_body_radius if victim else 0.0
    return _walled(team.grid, team.pos[a], team.pos[b], body)


def _edges_kept(team: _Team) -> list[tuple[int, int, int]]:
    """The team map's edges, (a, b, evidence) sorted: every one but those moved through a
    wall (`_moved_through_a_wall`) whose ends the other edges still connect. An edge that
    alone joins two parts stays: its robot went that way (or saw the person from there),
    and only its merged ends put it across the wall; dropping it would cut the map."""
    edges = sorted(team.edges.items())
    walled = [k for k, _ in edges if _moved_through_a_wall(team, *k)]
    if not walled:
        return [(a, b, ev) for (a, b), ev in edges]
    adjacency: dict[int, set[int]] = {}
    for (a, b), _ in edges:
        adjacency.setdefault(a, set()).add(b)
        adjacency.setdefault(b, set()).add(a)
    dropped = set()
    for a, b in walled:  # in key order: deterministic
        adjacency[a].discard(b)
        adjacency[b].discard(a)
        if _connected(adjacency, a, b):
            dropped.add((a, b))
        else:
            adjacency[a].add(b)
            adjacency[b].add(a)
    return [(a, b, ev) for (a, b), ev in edges if (a, b) not in dropped]


def _connected(adjacency: dict[int, set[int]], a: int, b: int) -> bool:
    """A path from a to b over `adjacency` (breadth first)."""
    seen, todo = {a}, [a]
    while todo:
        nxt = []
        for u in todo:
            for w in adjacency[u]:
                if w == b:
                    return True
                if w not in seen:
                    seen.add(w)
                    nxt.append(w)
        todo = nxt
    return False


def _finished(team: _Team, usable: Sequence[RobotMap], node_map: dict[str, dict[int, int]],
              team_datum: Datum, params: CsomParams,
              evidence: tuple[tuple[tuple[int, int, int], ...], tuple[tuple[int, int], ...]],
              offsets: dict[str, Vec3], refused: tuple[tuple[str, str], ...]) -> TeamMap:
    """The TeamMap of a team map merged (its evidence: obstacles and swept cells, sorted)."""
    nodes = [Node(i, k, team.pos[i], team.hits[i], team.conf[i], team.fixed[i])
             for i, k in enumerate(team.kinds)]
    victims = []
    for i in sorted(team.victims):
        record = _merged_record(i, team.victims[i], params)
        apart = sorted({node_map[robot][a] for robot, _, r in team.victims[i]
                        for a in r.apart_from if a in node_map[robot]} - {i})
        victims.append(record._replace(apart_from=tuple(apart)))
    counters: dict[str, int] = {}
    for m in usable:
        for name, value in m.state.counters.items():
            counters[name] = counters.get(name, 0) + value
    state = MapState(
        frame=usable[0].state.frame, datum=team_datum, params=params, nodes=nodes,
        edges=_edges_kept(team),
        last_waypoint=None, last_position=None, counters=counters,
        obstacles=evidence[0], trail=(), swept=evidence[1], victims=tuple(victims))
    sightings = {i: tuple(Sighting(robot, node, r.first_seen, r.last_seen)
                          for robot, node, r in team.victims[i]) for i in sorted(team.victims)}
    return TeamMap(state, node_map, sightings, offsets, refused)


def merge_maps(maps: Sequence[RobotMap], *, datum: Datum | None = None,
               params: CsomParams | None = None,
               cache: EvidenceCache | None = None) -> TeamMap:
    """The team map of `maps` (the module docstring has the rules); TeamMergeError when no
    robot can be merged or two share a name. `params` default: the first merged robot's.
    `cache` keeps the robots' re-expressed evidence between merges (the same team map)."""
    usable, refused, team_datum, params = _prepared(maps, datum, params)
    team = _Team(params)
    moves = {m.robot: _Transform(_datum_of(m), team_datum) for m in usable}
    offsets = {m.robot: moves[m.robot](0.0, 0.0, 0.0) for m in usable}
    obstacles: dict[tuple[int, int], int] = {}
    swept: set[tuple[int, int]] = set()
    for m in usable:
        cell_in = m.state.params.obstacle_cell
        if cell_in > 0.0 and params.obstacle_cell > 0.0:
            move = moves[m.robot]
            where = None if cache is None else cache.places(
                m.robot, (_datum_of(m), team_datum, cell_in, params.obstacle_cell))
            hits = _rebinned(m.state.obstacles, cell_in, params.obstacle_cell, move, where)
            cells = _rebinned(m.state.swept, cell_in, params.obstacle_cell, move, where)
            for i, j, n in hits:
                obstacles[(i, j)] = obstacles.get((i, j), 0) + n
            swept.update((c[0], c[1]) for c in cells)
    team.grid.load(sorted((i, j, n) for (i, j), n in obstacles.items()), sorted(swept))

    node_map: dict[str, dict[int, int]] = {}
    for m in usable:
        move = moves[m.robot]
        node_map[m.robot] = _take(team, m, [move(*n.position) for n in m.state.nodes], params)
    return _finished(team, usable, node_map, team_datum, params,
                     (team.grid.obstacles(), team.grid.swept_cells()), offsets, refused)


class _Robot:
    """What a TeamMerger keeps of one robot: the map it last merged, its transform to the
    team frame, and its evidence cells, each with the team cell it went to."""

    __slots__ = ('key', 'move', 'obstacles', 'offset', 'positions', 'state', 'swept')

    def __init__(self, key: tuple[object, ...], move: _Transform) -> None:
        self.key, self.move = key, move  # key: (its datum, the team's, both cells)
        self.offset = move(0.0, 0.0, 0.0)
        self.state: MapState | None = None
        #: its cell (i, j) -> (the team cell, its hits) and -> the team cell
        self.obstacles: dict[tuple[int, int], tuple[tuple[int, int], int]] = {}
        self.swept: dict[tuple[int, int], tuple[int, int]] = {}
        #: its node positions in the team frame, by its own position (the last map's)
        self.positions: dict[tuple[float, ...], Vec3] = {}

    def placed(self, nodes: Sequence[Node]) -> list[Vec3]:
        """The nodes' positions in the team frame (each re-expressed once while it stays)."""
        if self.move.identity:
            return [(n.position[0], n.position[1], n.position[2]) for n in nodes]
        known, move = self.positions, self.move
        fresh = {}
        for n in nodes:
            p = tuple(n.position)
            q = known.get(p)
            fresh[p] = q if q is not None else move(*p)
        self.positions = fresh
        return [fresh[tuple(n.position)] for n in nodes]


class _Step:
    """One robot of a TeamMerger's last merge: the robot, its map then, the team map after
    it (`team`), where its nodes went and the wall tests it asked."""

    __slots__ = ('log', 'mapping', 'robot', 'state', 'team')

    def __init__(self, robot: str, state: MapState, team: _Team, mapping: dict[int, int],
                 log: list[WallTest]) -> None:
        self.robot, self.state, self.team, self.mapping, self.log = \
            robot, state, team, mapping, log


class TeamMerger:
    """merge_maps again and again as the robots' maps change (a base's mirrors), taking in
    only what changed: the same team map, to the bit, as merge_maps of the same maps.

    The evidence is kept summed per team cell (how many robot cells hold a wall or a swept
    cell there, and the hits): a robot's changed map adds and takes out only its changed
    cells, and the team grid gains them in place (it is loaded again only when a cell goes).
    The places are greedy in robot order, so the merger keeps the team map after each robot
    of the last merge with the wall tests that robot asked; a merge starts again from the
    first robot whose map is another object than the one merged last (or that is another
    robot) or one of whose wall tests the changed evidence answers otherwise, and takes the
    robots before it as they were. Exact: a robot's joins depend only on the team map before
    it, its own map and the answers of its wall tests, and a wall test depends only on the
    cells that are walls and not swept, so a test is asked again only where such a cell
    changed. A map is a snapshot: a changed map must be a new MapState (the base's mirrors
    are), one changed in place is not seen."""

    def __init__(self) -> None:
        self._config: tuple[Datum, CsomParams] | None = None
        self._places = EvidenceCache()
        #: merges; robots merged again (summed over the merges); merges started before the
        #: first changed robot (a wall test answered otherwise); grids loaded again
        self.counts: Counter[str] = Counter()
        self._reset()

    def _reset(self) -> None:
        """Forget every robot (another team datum or params: everything is merged again)."""
        self._robots: dict[str, _Robot] = {}
        self._steps: list[_Step] = []
        self._hits: dict[tuple[int, int], int] = {}
        self._walls: dict[tuple[int, int], int] = {}  # team cell -> robot cells there
        self._swept: dict[tuple[int, int], int] = {}
        self._grid: Grid | None = None
        self._obstacle_keys: list[tuple[int, int]] = []  # sorted, with _obstacle_items
        self._obstacle_items: list[tuple[int, int, int]] = []
        self._swept_cells: list[tuple[int, int]] = []  # sorted

    def merge(self, maps: Sequence[RobotMap], *, datum: Datum | None = None,
              params: CsomParams | None = None) -> TeamMap:
        """merge_maps(maps, datum=datum, params=params), from what changed since the last
        merge; TeamMergeError as merge_maps."""
        usable, refused, team_datum, params = _prepared(maps, datum, params)
        if self._config != (team_datum, params):
            self._config = (team_datum, params)
            self._reset()
        flipped, gone = self._evidence(usable, team_datum, params)
        grid = self._grid
        if grid is None or gone:
            grid = self._grid = EvidenceGrid(params.obstacle_cell, params.chord_tolerance)
            grid.load(self._obstacle_items, self._swept_cells)
            self.counts['grids_loaded'] += 1
        changed, start = self._start(usable, flipped, params.obstacle_cell)
        self.counts['merges'] += 1
        self.counts['robots_merged'] += len(usable) - start
        self.counts['wall_tests_changed'] += start < changed
        del self._steps[start:]
        team = _Team(params, grid) if start == 0 else self._steps[start - 1].team.copy()
        team.grid = grid
        for k in range(start, len(usable)):
            m = usable[k]
            team.log = []
            mapping = _take(team, m, self._robots[m.robot].placed(m.state.nodes), params)
            log, team.log = team.log, None
            last = k == len(usable) - 1
            self._steps.append(_Step(m.robot, m.state, team, mapping, log))
            if not last:
                team = team.copy()
        if self._steps:
            team = self._steps[-1].team
        node_map = {s.robot: dict(s.mapping) for s in self._steps}
        offsets = {m.robot: self._robots[m.robot].offset for m in usable}
        return _finished(team, usable, node_map, team_datum, params,
                         (tuple(self._obstacle_items), tuple(self._swept_cells)), offsets,
                         refused)

    def _start(self, usable: Sequence[RobotMap], flipped: set[tuple[int, int]],
               cell: float) -> tuple[int, int]:
        """The first robot that is not the last merge's robot at its place with the same map,
        and the first to merge again: that one, or one before it whose wall tests the cells
        `flipped` (a wall not swept before and not now, or now and not before) answer
        otherwise."""
        start = 0
        steps = self._steps
        while start < min(len(steps), len(usable)) and steps[start].robot == \
                usable[start].robot and steps[start].state is usable[start].state:
            start += 1
        if not flipped or start == 0:
            return start, start
        inv = 1.0 / cell
        i0 = min(c[0] for c in flipped) - 1
        i1 = max(c[0] for c in flipped) + 1
        j0 = min(c[1] for c in flipped) - 1
        j1 = max(c[1] for c in flipped) + 1
        grid = self._grid
        assert grid is not None
        for k in range(start):
            for p, q, body, walled in steps[k].log:
                # the walk's cells lie in the box of its ends (one cell more for rounding)
                if math.floor(max(p[0], q[0]) * inv) < i0 or \
                        math.floor(min(p[0], q[0]) * inv) > i1 or \
                        math.floor(max(p[1], q[1]) * inv) < j0 or \
                        math.floor(min(p[1], q[1]) * inv) > j1:
                    continue
                if _walled(grid, p, q, body) != walled:
                    return start, k
        return start, start

    def _evidence(self, usable: Sequence[RobotMap], team_datum: Datum, params: CsomParams
                  ) -> tuple[set[tuple[int, int]], bool]:
        """Bring the summed evidence and the grid to `usable`'s maps: the team cells that
        became or stopped being a wall not swept, and whether a cell went (the grid must be
        loaded again)."""
        wall_before: dict[tuple[int, int], bool] = {}  # touched cell -> a wall not swept
        hits, walls, swept = self._hits, self._walls, self._swept

        def touch(c: tuple[int, int]) -> None:
            if c not in wall_before:
                wall_before[c] = c in walls and c not in swept

        new_walls: dict[tuple[int, int], int] = {}
        new_swept: list[tuple[int, int]] = []
        gone = False
        names = {m.robot for m in usable}
        for name in [r for r in self._robots if r not in names]:  # a robot that left
            left_team = self._robots.pop(name)
            gone |= bool(left_team.obstacles or left_team.swept)
            self._drop(left_team, touch)
        for m in usable:
            robot = self._robots.get(m.robot)
            cell_in = m.state.params.obstacle_cell
            key = (_datum_of(m), team_datum, cell_in, params.obstacle_cell)
            if robot is not None and robot.state is m.state:
                continue
            if robot is not None and robot.key != key:  # another datum or cell: all again
                gone |= bool(robot.obstacles or robot.swept)
                self._drop(robot, touch)
                robot = None
            if robot is None:
                robot = self._robots[m.robot] = _Robot(key, _Transform(key[0], team_datum))
            robot.state = m.state
            if not (cell_in > 0.0 and params.obstacle_cell > 0.0):
                continue
            where = self._places.places(m.robot, key)
            cells: dict[tuple[int, int], int] = {}
            for i, j, n in m.state.obstacles:
                cells[(i, j)] = cells.get((i, j), 0) + n
            old = robot.obstacles
            fresh = [(i, j, n) for (i, j), n in cells.items() if (i, j) not in old]
            for (i, j), n in cells.items():
                was = old.get((i, j))
                if was is not None and was[1] != n:
                    hits[was[0]] += n - was[1]
                    new_walls[was[0]] = hits[was[0]]
                    old[(i, j)] = (was[0], n)
            left = [c for c in old if c not in cells]
            for c in left:
                t, n = old.pop(c)
                touch(t)
                hits[t] -= n
                walls[t] -= 1
                if walls[t] == 0:
                    del walls[t], hits[t]
                    new_walls.pop(t, None)
                    gone = True
                else:
                    new_walls[t] = hits[t]
            for (i, j, n), (ti, tj, _) in zip(
                    fresh, _rebinned(fresh, cell_in, params.obstacle_cell, robot.move, where),
                    strict=True):
                t = (ti, tj)
                touch(t)
                old[(i, j)] = (t, n)
                hits[t] = hits.get(t, 0) + n
                walls[t] = walls.get(t, 0) + 1
                new_walls[t] = hits[t]
            had = robot.swept
            now = set(m.state.swept)
            for c in [c for c in had if c not in now]:
                t = had.pop(c)
                touch(t)
                swept[t] -= 1
                if swept[t] == 0:
                    del swept[t]
                    gone = True
            added = [c for c in now if c not in had]
            for c, (ti, tj) in zip(added, _rebinned(added, cell_in, params.obstacle_cell,
                                                    robot.move, where), strict=True):
                t = (ti, tj)
                touch(t)
                had[(c[0], c[1])] = t
                if t not in swept:
                    swept[t] = 0
                    new_swept.append(t)
                swept[t] += 1
        self._sorted_evidence(new_walls, new_swept, gone)
        if self._grid is not None and not gone:
            self._grid.add_cells([(i, j, n) for (i, j), n in new_walls.items()], new_swept)
        flipped = {c for c, was in wall_before.items()
                   if was != (c in walls and c not in swept)}
        return flipped, gone

    def _drop(self, robot: _Robot, touch: Callable[[tuple[int, int]], None]) -> None:
        """Take a robot's evidence cells out of the sums (the grid is loaded again after)."""
        hits, walls, swept = self._hits, self._walls, self._swept
        for t, n in robot.obstacles.values():
            touch(t)
            hits[t] -= n
            walls[t] -= 1
            if walls[t] == 0:
                del walls[t], hits[t]
        for t in robot.swept.values():
            touch(t)
            swept[t] -= 1
            if swept[t] == 0:
                del swept[t]
        robot.obstacles, robot.swept = {}, {}

    def _sorted_evidence(self, new_walls: dict[tuple[int, int], int],
                         new_swept: Sequence[tuple[int, int]], gone: bool) -> None:
        """The team map's obstacles and swept cells, sorted, brought up to the sums: changed
        in place, or sorted again when a cell went."""
        if gone:
            self._obstacle_items = sorted((i, j, n) for (i, j), n in self._hits.items())
            self._obstacle_keys = [(i, j) for i, j, _ in self._obstacle_items]
            self._swept_cells = sorted(self._swept)
            return
        keys, items = self._obstacle_keys, self._obstacle_items
        for (i, j), n in new_walls.items():
            k = bisect.bisect_left(keys, (i, j))
            if k < len(keys) and keys[k] == (i, j):
                items[k] = (i, j, n)
            else:
                keys.insert(k, (i, j))
                items.insert(k, (i, j, n))
        cells = self._swept_cells
        for c in new_swept:
            bisect.insort(cells, c)

def shown_victims(team: TeamMap) -> list[int]:
    """The team victims reported (active or confirmed), by id."""
    return [r.id for r in team.state.victims if r.state in SHOWN]
