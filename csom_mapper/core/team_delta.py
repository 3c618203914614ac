"""What a robot's map changed, as a delta small enough for the radio, and the base's mirror.

A robot sends its base what changed in its map (`diff_states(old, new)`), never its
sensors; the base rebuilds the robot's map from the deltas (`apply_delta`), to the bit:
`apply_delta(old, diff_states(old, new)) == new`, floats included (-0.0 stays -0.0). A
delta is a list of items, each a whole fact of the new map: a node, a victim record, an
edge, an obstacle cell, a run of swept cells, the node count, the frame, datum, parameters,
walk (last waypoint and position), counters, the trail and the camera frame under way.
Removals are items too (a victim record, an edge, an obstacle cell, a run of swept cells;
nodes above the count). A list of items rather than a record of lists (nodes added,
changed, removed, ...) because it cuts into packets between any two items and each packet
then applies alone, in order. A full delta (`diff_states(None, new)`, `MapDelta.full`) starts
from an empty map: a robot's first message of a boot, or a base that knows nothing of it.

Order: the victims first (their nodes, then their records), then the other nodes, the
edges, the evidence cells, and the map's walk and counters last. On a radio with a
bandwidth cap the persons found are the first bytes to arrive, and a base can show them
(`Mirror.victims`) before the rest of a large delta (a reconnection's catch-up) is in.

The wire (`encode(delta, limit)`): chunks of at most `limit` bytes (1,500 by default, the
payload of the SubT radio), each a version byte, a flags byte (full, the delta's first
chunk, its last) and whole items; every chunk decodes on its own (`decode`) and applies
in order to a `Mirror`, which is a consistent map again after the last chunk of each
delta. Items are packed with `struct`, little-endian, ids as uint32, cells as int32,
floats as float64 (bit-exact), optional values behind a flag byte. The parameters go as
one item, their JSON (Python's shortest round-trip float repr, so exact too): validated
as a whole by CsomParams, whose rules relate several values. `decode` checks every field
(finite floats, coordinates within MAX_COORDINATE, confidences in [0, 1], known kinds,
states and causes, ids and counts below MAX_ID, UTF-8 names, nothing left over) and
raises DeltaError naming what is wrong; the mirror checks what spans items (node ids
0..n-1, edges between nodes, one record per victim node) when a delta ends (`state`).

The diff compares nodes and victim records by their packed bytes, not by `==`, so a change
of a float's sign bit is a change. A MapState is taken as `snapshot` and the map file give
it: nodes by id, edges, obstacle and swept cells sorted, victim records by id.
"""

from __future__ import annotations

import bisect
import json
import math
import struct
from collections.abc import Iterable, Iterator, Sequence
from typing import NamedTuple

from csom_mapper.core.checks import MAX_COORDINATE, check_datum
from csom_mapper.core.errors import CsomError
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.core.state import MapState, Node
from csom_mapper.core.victims import CAUSES, VictimRecord, VictimState

__all__ = ['CHUNK_LIMIT', 'FORMAT_VERSION', 'MAX_ID', 'Chunk', 'DeltaError', 'MapDelta',
           'Mirror', 'apply_delta', 'decode', 'diff_states', 'encode']

#: The version byte of every chunk; a chunk of another version is refused.
FORMAT_VERSION = 1
#: The payload of the SubT radio (bytes): the most a packet carries.
CHUNK_LIMIT = 1500
#: The largest node id, node count, edge evidence or hits a chunk may carry: a hundred
#: times the nodes of the largest map a long run of the large worlds makes, and far below
#: what would fill a base's memory.
MAX_ID = 10_000_000
#: The longest run of swept cells one item may carry: 5 km of 0.05 m cells (a run is a column
#: of cells the robot's body swept). A map holds at most MAX_SWEPT_CELLS (the map file's
#: bound): an item beyond is refused before it fills the base's memory.
MAX_RUN = 100_000
MAX_SWEPT_CELLS = 10_000_000
#: Trail points per item (768 bytes of them).
TRAIL_PER_ITEM = 32

_FULL, _FIRST, _LAST = 1, 2, 4
_KINDS = tuple(NodeClass)
_STATES = tuple(VictimState)
_NONE_ID = 0xFFFFFFFF


class DeltaError(CsomError, ValueError):
    """A delta that cannot be encoded, decoded or applied; the message says why."""


# The items: each a whole fact of the new map (module docstring).
class SetNode(NamedTuple):
    """A node added or changed."""

    node: Node


class SetVictim(NamedTuple):
    """A victim record added or changed."""

    record: VictimRecord


class DropVictim(NamedTuple):
    """A victim record gone (its node removed or no longer a victim)."""

    id: int


class NodeCount(NamedTuple):
    """The number of nodes: ids 0..n-1 (nodes at or above n are removed)."""

    n: int


class SetEdge(NamedTuple):
    """An edge a < b added or its evidence changed."""

    a: int
    b: int
    evidence: int


class DropEdge(NamedTuple):
    """An edge removed."""

    a: int
    b: int


class SetObstacle(NamedTuple):
    """An obstacle cell's hits, added or changed."""

    i: int
    j: int
    hits: int


class DropObstacle(NamedTuple):
    """An obstacle cell removed."""

    i: int
    j: int


class AddSwept(NamedTuple):
    """Swept cells (i, j) for j in j0..j1."""

    i: int
    j0: int
    j1: int


class DropSwept(NamedTuple):
    """Swept cells (i, j) for j in j0..j1 removed."""

    i: int
    j0: int
    j1: int


class SetFrame(NamedTuple):
    """The map's frame id."""

    frame: str


class SetDatum(NamedTuple):
    """The map's datum (None: its own odometry frame)."""

    datum: tuple[float, float, float] | None


class SetParams(NamedTuple):
    """The map's parameters, all of them."""

    params: CsomParams


class SetWalk(NamedTuple):
    """The last waypoint and the last waypoint observation's position."""

    last_waypoint: int | None
    last_position: tuple[float, float, float] | None


class SetCounters(NamedTuple):
    """Every counter, in the map's order."""

    counters: tuple[tuple[str, int], ...]


class CutTrail(NamedTuple):
    """The trail keeps its first `keep` points."""

    keep: int


class DropTrailHead(NamedTuple):
    """The trail loses its first `n` points (it is a sliding window)."""

    n: int


class SetCounterValues(NamedTuple):
    """Counters changed, by their index in the map's order (the names as before)."""

    values: tuple[tuple[int, int], ...]


class AddTrail(NamedTuple):
    """Points appended to the trail."""

    points: tuple[tuple[float, float, float], ...]


class SetVictimFrame(NamedTuple):
    """The camera frame under way (MapState.victim_frame)."""

    frame: tuple[float, tuple[tuple[int, float, float, float], ...]] | None


Item = (SetNode | SetVictim | DropVictim | NodeCount | SetEdge | DropEdge | SetObstacle
        | DropObstacle | AddSwept | DropSwept | SetFrame | SetDatum | SetParams | SetWalk
        | SetCounters | SetCounterValues | CutTrail | DropTrailHead | AddTrail
        | SetVictimFrame)


class MapDelta(NamedTuple):
    """What changed from one snapshot to the next: items in wire order; `full`: from an
    empty map (the receiver forgets what it had)."""

    full: bool
    items: tuple[Item, ...]


class Chunk(NamedTuple):
    """One decoded chunk: part of a delta, in order; `first`/`last`: the delta's first and
    last chunk."""

    full: bool
    first: bool
    last: bool
    items: tuple[Item, ...]


# ---------------------------------------------------------------------------- packing

_NODE = struct.Struct('<IBdddIdB')
_VICTIM_HEAD = struct.Struct('<IBdBdBddIHHH')
_HISTORY = struct.Struct('<BdBB')
_U32 = struct.Struct('<I')
_U32X2 = struct.Struct('<II')
_U32X3 = struct.Struct('<III')
_CELL = struct.Struct('<ii')
_CELL_N = struct.Struct('<iiI')
_RUN = struct.Struct('<iii')
_DATUM = struct.Struct('<Bddd')
_WALK = struct.Struct('<BIddd')
_POINT = struct.Struct('<ddd')
_WIN = struct.Struct('<Iddd')
_FRAME_HEAD = struct.Struct('<BdH')
_U16 = struct.Struct('<H')
_U64 = struct.Struct('<Q')

(_C_NODE, _C_VICTIM, _C_DROP_VICTIM, _C_COUNT, _C_EDGE, _C_DROP_EDGE, _C_OBST,
 _C_DROP_OBST, _C_SWEPT, _C_DROP_SWEPT, _C_FRAME, _C_DATUM, _C_PARAMS, _C_WALK,
 _C_COUNTERS, _C_CUT, _C_TRAIL, _C_VFRAME, _C_HEAD, _C_VALUES) = range(1, 21)


def _opt(v: float | None) -> tuple[int, float]:
    return (0, 0.0) if v is None else (1, v)


def _node_bytes(n: Node) -> bytes:
    return _NODE.pack(n.id, _KINDS.index(n.kind), *n.position, n.hits, n.confidence,
                      n.fixed)


def _victim_bytes(r: VictimRecord) -> bytes:
    head = _VICTIM_HEAD.pack(
        r.id, _STATES.index(r.state), r.support, *_opt(r.first_seen), *_opt(r.last_seen),
        r.suppressed, _NONE_ID if r.merged_into is None else r.merged_into,
        len(r.merged_from), len(r.apart_from), len(r.history))
    ids = struct.pack(f'<{len(r.merged_from) + len(r.apart_from)}I', *r.merged_from,
                      *r.apart_from)
    history = b''.join(_HISTORY.pack(*_opt(stamp), _STATES.index(VictimState(state)),
                                     CAUSES.index(cause)) for stamp, state, cause in r.history)
    return head + ids + history


def _short_str(text: str) -> bytes:
    raw = text.encode('utf-8')
    if len(raw) > 255:
        raise DeltaError(f'{text[:40]!r}...: longer than 255 bytes')
    return bytes([len(raw)]) + raw


def _item_bytes(item: Item) -> bytes:
    """The wire form of one item: its code byte and its fields."""
    try:
        return bytes([_code(item)]) + _body(item)
    except (struct.error, ValueError, OverflowError) as exc:  # a value beyond its field
        if isinstance(exc, DeltaError):
            raise
        raise DeltaError(f'cannot encode {type(item).__name__}: {exc}') from None


def _code(item: Item) -> int:
    return _CODES[type(item)]


def _body(item: Item) -> bytes:
    if isinstance(item, SetNode):
        return _node_bytes(item.node)
    if isinstance(item, SetVictim):
        return _victim_bytes(item.record)
    if isinstance(item, (DropVictim, NodeCount, CutTrail, DropTrailHead)):
        return _U32.pack(item[0])
    if isinstance(item, SetEdge):
        return _U32X3.pack(*item)
    if isinstance(item, DropEdge):
        return _U32X2.pack(*item)
    if isinstance(item, SetObstacle):
        return _CELL_N.pack(*item)
    if isinstance(item, DropObstacle):
        return _CELL.pack(*item)
    if isinstance(item, (AddSwept, DropSwept)):
        return _RUN.pack(*item)
    if isinstance(item, SetFrame):
        return _short_str(item.frame)
    if isinstance(item, SetDatum):
        return _DATUM.pack(0, 0.0, 0.0, 0.0) if item.datum is None else _DATUM.pack(1, *item.datum)
    if isinstance(item, SetParams):
        raw = json.dumps(item.params.to_dict(), separators=(',', ':'),
                         allow_nan=False).encode('utf-8')
        return _U16.pack(len(raw)) + raw
    if isinstance(item, SetWalk):
        flags = (item.last_waypoint is not None) | (item.last_position is not None) << 1
        pos = item.last_position or (0.0, 0.0, 0.0)
        return _WALK.pack(flags, item.last_waypoint or 0, *pos)
    if isinstance(item, SetCounters):
        return bytes([len(item.counters)]) + b''.join(
            _short_str(name) + _U64.pack(value) for name, value in item.counters)
    if isinstance(item, SetCounterValues):
        return bytes([len(item.values)]) + b''.join(
            bytes([k]) + _U64.pack(v) for k, v in item.values)
    if isinstance(item, AddTrail):
        return _U16.pack(len(item.points)) + b''.join(_POINT.pack(*p) for p in item.points)
    assert isinstance(item, SetVictimFrame)
    if item.frame is None:
        return _FRAME_HEAD.pack(0, 0.0, 0)
    stamp, wins = item.frame
    return _FRAME_HEAD.pack(1, stamp, len(wins)) + b''.join(_WIN.pack(*w) for w in wins)


_CODES: dict[type, int] = {
    SetNode: _C_NODE, SetVictim: _C_VICTIM, DropVictim: _C_DROP_VICTIM, NodeCount: _C_COUNT,
    SetEdge: _C_EDGE, DropEdge: _C_DROP_EDGE, SetObstacle: _C_OBST, DropObstacle: _C_DROP_OBST,
    AddSwept: _C_SWEPT, DropSwept: _C_DROP_SWEPT, SetFrame: _C_FRAME, SetDatum: _C_DATUM,
    SetParams: _C_PARAMS, SetWalk: _C_WALK, SetCounters: _C_COUNTERS, CutTrail: _C_CUT,
    AddTrail: _C_TRAIL, SetVictimFrame: _C_VFRAME, DropTrailHead: _C_HEAD,
    SetCounterValues: _C_VALUES}


# ---------------------------------------------------------------------------- diff


def _runs(cells: Iterable[tuple[int, int]]) -> Iterator[tuple[int, int, int]]:
    """Sorted cells as runs (i, j0, j1) along j."""
    run: list[int] | None = None
    for i, j in sorted(cells):
        if run is not None and run[0] == i and run[2] == j - 1:
            run[2] = j
            continue
        if run is not None:
            yield run[0], run[1], run[2]
        run = [i, j, j]
    if run is not None:
        yield run[0], run[1], run[2]


def _same_floats(a: Sequence[float], b: Sequence[float]) -> bool:
    """Equal to the bit (a sign of zero counts)."""
    return struct.pack(f'<{len(a)}d', *a) == struct.pack(f'<{len(b)}d', *b) \
        if len(a) == len(b) else False


def _same_opt_floats(a: Sequence[float] | None, b: Sequence[float] | None) -> bool:
    if a is None or b is None:
        return a is b
    return _same_floats(a, b)


def diff_states(old: MapState | None, new: MapState) -> MapDelta:
    """The delta that turns `old` into `new` (None: a full delta, from an empty map)."""
    full = old is None
    items: list[Item] = []
    old_nodes = {} if old is None else {n.id: _node_bytes(n) for n in old.nodes}
    changed = [n for n in new.nodes if old_nodes.get(n.id) != _node_bytes(n)]
    old_victims = {} if old is None else {r.id: _victim_bytes(r) for r in old.victims}
    new_ids = {r.id for r in new.victims}
    # victims first: their nodes, their records
    items.extend(SetNode(n) for n in changed if n.kind is NodeClass.VICTIM)
    items.extend(SetVictim(r) for r in new.victims if old_victims.get(r.id) != _victim_bytes(r))
    items.extend(DropVictim(i) for i in sorted(set(old_victims) - new_ids))
    items.extend(SetNode(n) for n in changed if n.kind is not NodeClass.VICTIM)
    if old is None or len(old.nodes) != len(new.nodes):
        items.append(NodeCount(len(new.nodes)))
    old_edges = {} if old is None else {(a, b): ev for a, b, ev in old.edges}
    new_edges = {(a, b): ev for a, b, ev in new.edges}
    items.extend(SetEdge(a, b, ev) for (a, b), ev in new_edges.items()
                 if old_edges.get((a, b)) != ev)
    items.extend(DropEdge(a, b) for a, b in sorted(set(old_edges) - set(new_edges)))
    old_obst = {} if old is None else {(i, j): n for i, j, n in old.obstacles}
    new_obst = {(i, j): n for i, j, n in new.obstacles}
    items.extend(SetObstacle(i, j, n) for (i, j), n in new_obst.items()
                 if old_obst.get((i, j)) != n)
    items.extend(DropObstacle(i, j) for i, j in sorted(set(old_obst) - set(new_obst)))
    old_swept = set() if old is None else set(old.swept)
    new_swept = set(new.swept)
    items.extend(AddSwept(*r) for r in _runs(new_swept - old_swept))
    items.extend(DropSwept(*r) for r in _runs(old_swept - new_swept))
    if old is None or old.frame != new.frame:
        items.append(SetFrame(new.frame))
    if old is None or not _same_opt_floats(old.datum, new.datum):
        items.append(SetDatum(new.datum))
    if old is None or _params_bytes(old.params) != _params_bytes(new.params):
        items.append(SetParams(new.params))
    if old is None or old.last_waypoint != new.last_waypoint \
            or not _same_opt_floats(old.last_position, new.last_position):
        items.append(SetWalk(new.last_waypoint, new.last_position))
    counters = tuple(new.counters.items())
    if old is None or list(old.counters) != list(new.counters):
        items.append(SetCounters(counters))
    elif tuple(old.counters.items()) != counters:
        before = list(old.counters.values())
        items.append(SetCounterValues(tuple((k, v) for k, (_, v) in enumerate(counters)
                                            if before[k] != v)))
    rest: Sequence[tuple[float, float, float]] = new.trail
    if old is not None:
        rest = _trail_items(old.trail, new.trail, items)
    items.extend(AddTrail(tuple(rest[k:k + TRAIL_PER_ITEM]))
                 for k in range(0, len(rest), TRAIL_PER_ITEM))
    if not _same_victim_frame(None if old is None else old.victim_frame, new.victim_frame):
        items.append(SetVictimFrame(new.victim_frame))
    return MapDelta(full, tuple(items))


def _trail_items(old: Sequence[tuple[float, float, float]],
                 new: Sequence[tuple[float, float, float]], items: list[Item],
                 ) -> Sequence[tuple[float, float, float]]:
    """Append the item that makes `new` from `old` with the fewest points to send (keep a
    prefix, or drop a head: the trail is a sliding window), and return those points."""
    packed_old = [_POINT.pack(*p) for p in old]
    packed_new = [_POINT.pack(*p) for p in new]
    keep = 0
    for p, q in zip(packed_old, packed_new, strict=False):
        if p != q:
            break
        keep += 1
    best = ('keep', keep, len(new) - keep)
    if packed_new:
        for drop in range(1, len(old) + 1):
            tail = packed_old[drop:]
            if len(tail) <= len(packed_new) and packed_new[:len(tail)] == tail \
                    and len(new) - len(tail) < best[2]:
                best = ('drop', drop, len(new) - len(tail))
                break  # the first match keeps the most points
    how, n, _ = best
    if how == 'drop':
        items.append(DropTrailHead(n))
        return new[len(old) - n:]
    if n < len(old):
        items.append(CutTrail(n))
    return new[n:]


def _params_bytes(params: CsomParams) -> bytes:
    return _body(SetParams(params))


VictimFrame = tuple[float, tuple[tuple[int, float, float, float], ...]] | None


def _same_victim_frame(a: VictimFrame, b: VictimFrame) -> bool:
    return _body(SetVictimFrame(a)) == _body(SetVictimFrame(b))


# ---------------------------------------------------------------------------- the mirror


class Mirror:
    """A map rebuilt from deltas: chunks (or whole deltas) applied in order; `state()` is
    the map after the last one, checked as a whole."""

    def __init__(self) -> None:
        self.frame: str | None = None
        self.datum: tuple[float, float, float] | None = None
        self.params: CsomParams | None = None
        self.nodes: dict[int, Node] = {}
        self.n_nodes = 0
        self.edges: dict[tuple[int, int], int] = {}
        self.victims: dict[int, VictimRecord] = {}
        self.obstacles: dict[tuple[int, int], int] = {}
        self.swept: set[tuple[int, int]] = set()
        # the swept cells sorted as `state` last gave them, and the changes since (a map's
        # swept cells grow by a few per delta: inserting them beats sorting them all)
        self._swept_sorted: list[tuple[int, int]] = []
        self._swept_added: set[tuple[int, int]] = set()
        self._swept_dropped: set[tuple[int, int]] = set()
        self.last_waypoint: int | None = None
        self.last_position: tuple[float, float, float] | None = None
        self.counters: dict[str, int] = {}
        self.trail: list[tuple[float, float, float]] = []
        self.victim_frame: tuple[float, tuple[tuple[int, float, float, float], ...]] | None \
            = None

    @classmethod
    def of(cls, state: MapState) -> Mirror:
        """A mirror holding `state`."""
        m = cls()
        m.apply(diff_states(None, state).items)
        return m

    def apply(self, items: Iterable[Item]) -> None:
        """Apply items in order (each a whole fact; the checks across items are `state`'s)."""
        for item in items:
            self._apply(item)

    def _apply(self, item: Item) -> None:
        if isinstance(item, SetNode):
            self.nodes[item.node.id] = item.node
        elif isinstance(item, SetVictim):
            self.victims[item.record.id] = item.record
        elif isinstance(item, DropVictim):
            self.victims.pop(item.id, None)
        elif isinstance(item, NodeCount):
            self.n_nodes = item.n
            for i in [i for i in self.nodes if i >= item.n]:
                del self.nodes[i]
        elif isinstance(item, SetEdge):
            self.edges[(item.a, item.b)] = item.evidence
        elif isinstance(item, DropEdge):
            self.edges.pop((item.a, item.b), None)
        elif isinstance(item, SetObstacle):
            self.obstacles[(item.i, item.j)] = item.hits
        elif isinstance(item, DropObstacle):
            self.obstacles.pop((item.i, item.j), None)
        elif isinstance(item, AddSwept):
            if len(self.swept) + item.j1 - item.j0 >= MAX_SWEPT_CELLS:
                raise DeltaError(f'more than {MAX_SWEPT_CELLS:,} swept cells')
            cells = {(item.i, j) for j in range(item.j0, item.j1 + 1)} - self.swept
            self.swept |= cells
            self._swept_added |= cells
            self._swept_dropped -= cells
        elif isinstance(item, DropSwept):
            cells = {(item.i, j) for j in range(item.j0, item.j1 + 1)} & self.swept
            self.swept -= cells
            self._swept_dropped |= cells
            self._swept_added -= cells
        elif isinstance(item, SetFrame):
            self.frame = item.frame
        elif isinstance(item, SetDatum):
            self.datum = item.datum
        elif isinstance(item, SetParams):
            self.params = item.params
        elif isinstance(item, SetWalk):
            self.last_waypoint, self.last_position = item.last_waypoint, item.last_position
        elif isinstance(item, SetCounters):
            self.counters = dict(item.counters)
        elif isinstance(item, SetCounterValues):
            names = list(self.counters)
            if any(k >= len(names) for k, _ in item.values):
                raise DeltaError('a counter index beyond the counters held')
            for k, v in item.values:
                self.counters[names[k]] = v
        elif isinstance(item, DropTrailHead):
            del self.trail[:item.n]
        elif isinstance(item, CutTrail):
            del self.trail[item.keep:]
        elif isinstance(item, AddTrail):
            self.trail.extend(item.points)
        else:
            self.victim_frame = item.frame

    def victims_shown(self) -> list[tuple[Node, VictimRecord | None]]:
        """The victim nodes this mirror holds with their records, by id, whether or not the
        delta under way is complete (the victims come first: a base shows them early)."""
        return [(n, self.victims.get(i)) for i, n in sorted(self.nodes.items())
                if n.kind is NodeClass.VICTIM]

    def _sorted_swept(self) -> list[tuple[int, int]]:
        """The swept cells, sorted: the last sorted list with the changes since merged in
        (a full sort when they are many)."""
        cells = self._swept_sorted
        if len(self._swept_added) + len(self._swept_dropped) > len(cells) // 8:
            cells = sorted(self.swept)
        else:
            for c in self._swept_dropped:
                del cells[bisect.bisect_left(cells, c)]
            for c in self._swept_added:
                bisect.insort(cells, c)
        self._swept_sorted = cells
        self._swept_added, self._swept_dropped = set(), set()
        return cells

    def state(self) -> MapState:
        """The map this mirror holds; DeltaError when it is not a whole, consistent map (a
        delta under way, or deltas that do not fit together)."""
        if self.frame is None or self.params is None:
            raise DeltaError('no frame or parameters yet (a full delta has not been applied)')
        n = self.n_nodes
        if len(self.nodes) != n or n == 0:
            missing = sorted(set(range(n)) - set(self.nodes))[:5]
            raise DeltaError(f'{n} nodes expected, {len(self.nodes)} held (missing '
                             f'{missing or "none"})')
        nodes = [self.nodes[i] for i in range(n)]
        if nodes[0].kind is not NodeClass.WAYPOINT or not nodes[0].fixed:
            raise DeltaError('node 0 must be the entrance: a fixed waypoint')
        victim_ids = [i for i in range(n) if nodes[i].kind is NodeClass.VICTIM]
        if sorted(self.victims) != victim_ids:
            raise DeltaError('the victim records do not match the victim nodes')
        is_victim = set(victim_ids)
        for r in self.victims.values():
            refs = [*r.merged_from, *r.apart_from,
                    *(() if r.merged_into is None else (r.merged_into,))]
            if any(i not in is_victim or i == r.id for i in refs):
                raise DeltaError(f'victim {r.id} refers to a node that is no other victim')
        edges = sorted((a, b, ev) for (a, b), ev in self.edges.items())
        if any(b >= n for _, b, _ in edges):
            raise DeltaError('an edge refers to a node that does not exist')
        lw = self.last_waypoint
        if lw is not None and (lw >= n or nodes[lw].kind is not NodeClass.WAYPOINT):
            raise DeltaError(f'last waypoint {lw} is not a waypoint')
        if (lw is None) != (self.last_position is None):
            raise DeltaError('the last waypoint and the last position are both set or neither')
        if self.victim_frame is not None and any(w[0] not in is_victim
                                                 for w in self.victim_frame[1]):
            raise DeltaError('the camera frame under way refers to a node that is no victim')
        return MapState(
            frame=self.frame, datum=self.datum, params=self.params, nodes=nodes,
            edges=edges, last_waypoint=lw, last_position=self.last_position,
            counters=dict(self.counters),
            obstacles=tuple(sorted((i, j, h) for (i, j), h in self.obstacles.items())),
            trail=tuple(self.trail), swept=tuple(self._sorted_swept()),
            victims=tuple(self.victims[i] for i in victim_ids),
            victim_frame=self.victim_frame)


def apply_delta(state: MapState | None, delta: MapDelta) -> MapState:
    """`state` with `delta` applied (a full delta ignores `state`); DeltaError when they do
    not fit together."""
    if delta.full:
        mirror = Mirror()
    elif state is None:
        raise DeltaError('a delta that is not full needs the map it was made from')
    else:
        mirror = Mirror.of(state)
    mirror.apply(delta.items)
    return mirror.state()


# ---------------------------------------------------------------------------- the wire


def encode(delta: MapDelta, limit: int = CHUNK_LIMIT) -> list[bytes]:
    """The delta as chunks of at most `limit` bytes, items in order (none for an empty
    delta that is not full); DeltaError when one item does not fit in a chunk."""
    if not delta.items and not delta.full:
        return []
    bodies: list[list[bytes]] = [[]]
    size = 2
    for item in delta.items:
        raw = _item_bytes(item)
        if 2 + len(raw) > limit:
            raise DeltaError(f'{type(item).__name__} of {len(raw)} bytes does not fit in a '
                             f'chunk of {limit}')
        if size + len(raw) > limit:
            bodies.append([])
            size = 2
        bodies[-1].append(raw)
        size += len(raw)
    out = []
    for k, body in enumerate(bodies):
        flags = (_FULL if delta.full else 0) | (_FIRST if k == 0 else 0) \
            | (_LAST if k == len(bodies) - 1 else 0)
        out.append(bytes([FORMAT_VERSION, flags]) + b''.join(body))
    return out


def decode(data: bytes) -> Chunk:
    """One chunk, every field checked; DeltaError saying what is wrong."""
    if len(data) < 2:
        raise DeltaError(f'a chunk of {len(data)} bytes (at least 2)')
    if data[0] != FORMAT_VERSION:
        raise DeltaError(f'chunk version {data[0]} (this version reads {FORMAT_VERSION})')
    flags = data[1]
    if flags & ~(_FULL | _FIRST | _LAST):
        raise DeltaError(f'unknown chunk flags {flags:#x}')
    reader = _Reader(data, 2)
    items = []
    while reader.pos < len(data):
        items.append(reader.item())
    return Chunk(bool(flags & _FULL), bool(flags & _FIRST), bool(flags & _LAST), tuple(items))


def decode_delta(chunks: Sequence[bytes]) -> MapDelta:
    """A whole delta from its chunks, in order (first to last); DeltaError otherwise."""
    parts = [decode(c) for c in chunks]
    if not parts or not parts[0].first or not parts[-1].last \
            or any(p.first for p in parts[1:]) or any(p.last for p in parts[:-1]) \
            or len({p.full for p in parts}) != 1:
        raise DeltaError('the chunks are not one whole delta in order')
    return MapDelta(parts[0].full, tuple(i for p in parts for i in p.items))


def _coordinate(v: float, what: str) -> float:
    if not (math.isfinite(v) and abs(v) <= MAX_COORDINATE):
        raise DeltaError(f'{what} {v!r}: not a finite coordinate within {MAX_COORDINATE:g} m')
    return v


def _finite(v: float, what: str, low: float = -math.inf, high: float = math.inf) -> float:
    if not (math.isfinite(v) and low <= v <= high):
        raise DeltaError(f'{what} {v!r}: not a finite number in [{low:g}, {high:g}]')
    return v


def _id(v: int, what: str) -> int:
    if v >= MAX_ID:
        raise DeltaError(f'{what} {v}: beyond {MAX_ID:,}')
    return v


def _flag(v: int, what: str) -> bool:
    if v not in (0, 1):
        raise DeltaError(f'{what}: flag byte {v} (0 or 1)')
    return bool(v)


class _Reader:
    """Reads items off a chunk, checking each field."""

    def __init__(self, data: bytes, pos: int) -> None:
        self.data, self.pos = data, pos

    def take(self, s: struct.Struct) -> tuple:  # type: ignore[type-arg]
        if self.pos + s.size > len(self.data):
            raise DeltaError(f'truncated chunk: {s.size} bytes wanted at {self.pos}, '
                             f'{len(self.data) - self.pos} left')
        out = s.unpack_from(self.data, self.pos)
        self.pos += s.size
        return out

    def raw(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise DeltaError(f'truncated chunk: {n} bytes wanted at {self.pos}')
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def text(self, what: str) -> str:
        (n,) = self.take(_BYTE)
        try:
            return self.raw(n).decode('utf-8')
        except UnicodeDecodeError:
            raise DeltaError(f'{what}: not UTF-8') from None

    def stamp(self, flag: int, value: float, what: str) -> float | None:
        return _finite(value, what) if _flag(flag, what) else None

    def item(self) -> Item:
        (code,) = self.take(_BYTE)
        if code == _C_NODE:
            i, kind, x, y, z, hits, conf, fixed = self.take(_NODE)
            if kind >= len(_KINDS):
                raise DeltaError(f'node {i}: unknown kind {kind}')
            return SetNode(Node(_id(i, 'node id'), _KINDS[kind],
                                (_coordinate(x, 'x'), _coordinate(y, 'y'), _coordinate(z, 'z')),
                                _id(hits, 'hits'), _finite(conf, 'confidence', 0.0, 1.0),
                                _flag(fixed, 'fixed')))
        if code == _C_VICTIM:
            return SetVictim(self.victim())
        if code in (_C_DROP_VICTIM, _C_COUNT, _C_CUT, _C_HEAD):
            (v,) = self.take(_U32)
            if code == _C_DROP_VICTIM:
                return DropVictim(_id(v, 'victim id'))
            if code == _C_COUNT:
                return NodeCount(_id(v, 'node count'))
            if code == _C_HEAD:
                return DropTrailHead(_id(v, 'trail points'))
            return CutTrail(_id(v, 'trail length'))
        if code == _C_EDGE:
            a, b, ev = self.take(_U32X3)
            if not (a < b and ev >= 1):
                raise DeltaError(f'edge ({a}, {b}, {ev}): needs a < b and evidence >= 1')
            return SetEdge(a, _id(b, 'edge end'), _id(ev, 'evidence'))
        if code == _C_DROP_EDGE:
            a, b = self.take(_U32X2)
            if not a < b:
                raise DeltaError(f'edge ({a}, {b}): needs a < b')
            return DropEdge(a, _id(b, 'edge end'))
        if code == _C_OBST:
            i, j, hits = self.take(_CELL_N)
            if not 1 <= hits < MAX_ID:
                raise DeltaError(f'obstacle cell ({i}, {j}): hits {hits}')
            return SetObstacle(i, j, hits)
        if code == _C_DROP_OBST:
            return DropObstacle(*self.take(_CELL))
        if code in (_C_SWEPT, _C_DROP_SWEPT):
            i, j0, j1 = self.take(_RUN)
            if not 0 <= j1 - j0 < MAX_RUN:
                raise DeltaError(f'swept run ({i}, {j0}, {j1}): needs j0 <= j1 and at most '
                                 f'{MAX_RUN:,} cells')
            return (AddSwept if code == _C_SWEPT else DropSwept)(i, j0, j1)
        if code == _C_FRAME:
            frame = self.text('frame')
            if not frame:
                raise DeltaError('an empty frame id')
            return SetFrame(frame)
        if code == _C_DATUM:
            has, lat, lon, alt = self.take(_DATUM)
            if not _flag(has, 'datum'):
                return SetDatum(None)
            try:
                return SetDatum(check_datum((lat, lon, alt)))
            except ValueError as exc:
                raise DeltaError(str(exc)) from None
        if code == _C_PARAMS:
            return SetParams(self.params())
        if code == _C_WALK:
            flags, lw, x, y, z = self.take(_WALK)
            if flags & ~3:
                raise DeltaError(f'walk flags {flags}')
            pos = (_coordinate(x, 'x'), _coordinate(y, 'y'), _coordinate(z, 'z'))
            return SetWalk(_id(lw, 'last waypoint') if flags & 1 else None,
                           pos if flags & 2 else None)
        if code == _C_COUNTERS:
            (n,) = self.take(_BYTE)
            counters = []
            for _ in range(n):
                name = self.text('counter name')
                (value,) = self.take(_U64)
                if not name.isidentifier() or value >= 2 ** 63:
                    raise DeltaError(f'counter {name!r} = {value}')
                counters.append((name, value))
            if len({c for c, _ in counters}) != n:
                raise DeltaError('a counter is listed twice')
            return SetCounters(tuple(counters))
        if code == _C_VALUES:
            (n,) = self.take(_BYTE)
            values = []
            for _ in range(n):
                k, value = self.take(_INDEXED)
                if value >= 2 ** 63:
                    raise DeltaError(f'counter {k} = {value}')
                values.append((k, value))
            if len({k for k, _ in values}) != n:
                raise DeltaError('a counter is listed twice')
            return SetCounterValues(tuple(values))
        if code == _C_TRAIL:
            (n,) = self.take(_U16)
            pts = []
            for _ in range(n):
                x, y, z = self.take(_POINT)
                pts.append((_coordinate(x, 'x'), _coordinate(y, 'y'), _coordinate(z, 'z')))
            return AddTrail(tuple(pts))
        if code == _C_VFRAME:
            has, stamp, n = self.take(_FRAME_HEAD)
            if not _flag(has, 'victim frame'):
                if n:
                    raise DeltaError('wins without a camera frame')
                return SetVictimFrame(None)
            wins = []
            for _ in range(n):
                i, x, y, z = self.take(_WIN)
                wins.append((_id(i, 'victim id'), _coordinate(x, 'x'), _coordinate(y, 'y'),
                             _coordinate(z, 'z')))
            return SetVictimFrame((_finite(stamp, 'frame stamp'), tuple(wins)))
        raise DeltaError(f'unknown item code {code} at byte {self.pos - 1}')

    def victim(self) -> VictimRecord:
        (i, state, support, f1, first, f2, last, suppressed, into, n_from, n_apart,
         n_hist) = self.take(_VICTIM_HEAD)
        if state >= len(_STATES):
            raise DeltaError(f'victim {i}: unknown state {state}')
        ids = struct.unpack(f'<{n_from + n_apart}I', self.raw(4 * (n_from + n_apart)))
        history = []
        for _ in range(n_hist):
            flag, stamp, h_state, cause = self.take(_HISTORY)
            if h_state >= len(_STATES) or cause >= len(CAUSES):
                raise DeltaError(f'victim {i}: a history entry of unknown state or cause')
            history.append((self.stamp(flag, stamp, 'history stamp'), _STATES[h_state].value,
                            CAUSES[cause]))
        return VictimRecord(
            _id(i, 'victim id'), _STATES[state], _finite(support, 'support', 0.0),
            self.stamp(f1, first, 'first_seen'), self.stamp(f2, last, 'last_seen'),
            _finite(suppressed, 'suppressed', 0.0),
            None if into == _NONE_ID else _id(into, 'merged_into'),
            tuple(_id(v, 'merged_from') for v in ids[:n_from]),
            tuple(history), tuple(_id(v, 'apart_from') for v in ids[n_from:]))

    def params(self) -> CsomParams:
        (n,) = self.take(_U16)
        raw = self.raw(n)

        def refuse(name: str) -> None:
            raise DeltaError(f'parameters: {name} is not a number')

        try:
            values = json.loads(raw.decode('utf-8'), parse_constant=refuse)
        except DeltaError:
            raise
        except (ValueError, RecursionError):  # not UTF-8, not JSON, an integer too long
            raise DeltaError('parameters: not UTF-8 JSON') from None
        names = [s.name for s in CsomParams.specs()]
        if not isinstance(values, dict) or sorted(values) != sorted(names):
            raise DeltaError('parameters: every parameter by name, nothing else')
        try:
            return CsomParams.from_dict(values)
        except (ValueError, TypeError) as exc:
            raise DeltaError(f'parameters: {exc}') from None


_BYTE = struct.Struct('<B')
_INDEXED = struct.Struct('<BQ')
