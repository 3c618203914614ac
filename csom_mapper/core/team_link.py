"""The radio protocol between a robot and its base: numbered deltas, acknowledgements,
resends, catch-up, authentication (`DeltaSender`, `DeltaReceiver`).

A robot's `DeltaSender` diffs its map against what it last sent (`update`), encodes the
delta in chunks (csom_mapper/core/team_delta.py) and numbers each packet by (robot, boot
epoch, sequence). The epoch is the robot's boot count: the caller reads it from a file,
adds one and writes it back (atomically, fsync'd: `next_boot_epoch` in
csom_mapper/formats/team_files.py) before the first packet of the boot, and the sequence
starts at 0 in each epoch; so a number is never used twice, even by a robot that restarts
from a map autosaved before its last packets. Every packet, not every delta, has its own
sequence number: one counter, one cumulative acknowledgement, and a chunk lost is resent
alone. A packet carries its delta's flags (full, first, last); the base's mirror of the
robot is a whole map again after each delta's last chunk.

The base's `DeltaReceiver` applies each robot's packets exactly once, in sequence order,
whatever order and however often they arrive: per robot, the epoch it follows and the next
sequence it expects; packets ahead wait in a reorder buffer (bounded); packets behind are
duplicates, counted and dropped; packets of an older epoch are stale. A full delta's first
packet beyond the expected one, or of a newer epoch, is a fresh start: the mirror is
rebuilt from it and everything before it is superseded. Its acknowledgement (`ack`) says,
for the robot's epoch, the last sequence applied, which of the next 64 it holds (a
selective acknowledgement, so a robot resends only what is missing), and whether it needs
a full delta (a delta that did not fit the mirror). Acks carry the base's own boot epoch
and a counter, so a robot ignores an ack older than one it has seen (reordered on the
radio) instead of taking it for a base that went back.

The robot keeps each packet until it is acknowledged, and resends one not acknowledged
after `resend_after` seconds, doubling up to `resend_max` (a link that is down is not
flooded), back to `resend_after` whenever an ack arrives (the link is up). When the base is
behind what the robot still holds (a base restarted from its autosave, which lost the
packets after it), or knows nothing of the robot's epoch, and no full delta is on its way,
the robot sends a full snapshot: the base jumps to it. The outbox is bounded the same way:
when what waits there exceeds twice the last full snapshot, a new full snapshot of the map
replaces it if it is smaller (a robot reconnecting after minutes sends its map, not every
second of those minutes).

The base accepts packets only from the robots of its team. With a team key every packet
carries an HMAC-SHA256 tag over all its bytes before the tag (the robot, epoch, sequence,
flags and payload; acks likewise), compared with hmac.compare_digest; an unsigned packet or
one whose tag does not verify is rejected before its payload is read. A replayed packet is
a duplicate or stale by its number. Every rejection is counted by its reason
(`REJECTIONS`) and returned in a `Receipt`, never raised: a truncated, garbled, forged or
absurd packet never reaches the mirror. The key is one per team (bytes from a key file):
a robot of the team could sign another's packets; per-robot keys would close that.

A team that explores also sends goal claims up (CLAIM_KIND: the robot's goal point and
cost, numbered within its epoch) and boards down (BOARD_KIND: the goals the robot keeps
away from and where the others drove, numbered like acks), in the same header, checked the
same way; what they mean is csom_mapper/core/team_goals.py's. `packet_kind` tells one kind
from another on a radio that carries several.

The base's state (each robot's mirror at its last whole delta, the epoch and sequence
there, the counters) saves to a dict (`to_dict`, the mirrors as full deltas' chunks, so the
restore is exact and as strictly checked as the radio) for an atomic autosave
(csom_mapper/formats/team_files.py); a restarted base acks from there, and its robots
resend or snapshot what it lacks. The team map is `merge_maps` over the mirrors
(`team_map`), merged incrementally (`TeamMerger`: only the robots from the first changed one
on are merged again, the same team map to the bit).
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import math
import struct
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Generic, NamedTuple, Protocol, TypeGuard, TypeVar

from csom_mapper.core.errors import CsomError
from csom_mapper.core.params import CsomParams
from csom_mapper.core.state import MapState, Node
from csom_mapper.core.team_delta import (
    CHUNK_LIMIT,
    Chunk,
    DeltaError,
    Mirror,
    decode,
    diff_states,
    encode,
)
from csom_mapper.core.team_merge import RobotMap, TeamMap, TeamMerger
from csom_mapper.core.victims import COMMANDS, VictimRecord

__all__ = ['ACK_KIND', 'BOARD_KIND', 'CLAIM_KIND', 'DECISIONS_KIND', 'DELTA_KIND',
           'LINK_VERSION', 'MAX_BOARD', 'MAX_DECISIONS', 'REJECTIONS', 'Ack', 'Board', 'Claim',
           'DecisionInbox', 'Decisions', 'DeltaReceiver', 'DeltaSender', 'Frame', 'LinkError',
           'NewestInbox', 'Receipt', 'board_packet', 'claim_packet', 'decisions_packet',
           'join_packet', 'packet_kind', 'read_ack', 'read_board', 'read_claim',
           'read_decisions', 'split_packet']

MAGIC = b'CT'
#: The version byte of every packet; another version is refused.
LINK_VERSION = 1
#: Bytes of an HMAC-SHA256 tag.
TAG_SIZE = 32
#: The longest robot name (UTF-8 bytes).
MAX_NAME = 32
#: Held packets of one robot at most (the reorder buffer).
MAX_BUFFER = 4096
#: The reasons a packet is rejected, each counted.
REJECTIONS = ('malformed', 'version', 'wrong_kind', 'unknown_robot', 'unsigned', 'bad_tag',
              'bad_payload', 'inconsistent', 'buffer_full', 'ack_ahead', 'other_robot',
              'epoch_behind')

#: The packet kinds: a robot's delta, the base's ack, the operator's decisions to a robot, a
#: robot's goal claim, the base's board of the goals a robot keeps away from and of where
#: the others drove (csom_mapper/core/team_goals.py).
DELTA_KIND, ACK_KIND, DECISIONS_KIND, CLAIM_KIND, BOARD_KIND = 1, 2, 3, 4, 5
_DELTA, _ACK, _DECISIONS = DELTA_KIND, ACK_KIND, DECISIONS_KIND
_TAGGED = 1
_HEAD = struct.Struct('<2sBBB')
_SEQ = struct.Struct('<II')
_ACK_BODY = struct.Struct('<IIBIIQ')
_KNOWN, _APPLIED, _NEED_FULL = 1, 2, 4
_HELD_BITS = 64
_DECISION = struct.Struct('<IB')  # a decided node's id, its command's index in COMMANDS
#: Decisions in one packet at most (within CHUNK_LIMIT with the longest name and a tag).
MAX_DECISIONS = (CHUNK_LIMIT - _HEAD.size - 1 - MAX_NAME - _SEQ.size - TAG_SIZE - 2) \
    // _DECISION.size
# has a goal, its x, y (m, the team frame) and cost (m), the robot's x, y
_CLAIM = struct.Struct('<Bddddd')
_POINT = struct.Struct('<dd')
_COUNTS = struct.Struct('<HH')
#: Points in one board packet at most, kept and seen together (within CHUNK_LIMIT with the
#: longest name and a tag).
MAX_BOARD = (CHUNK_LIMIT - _HEAD.size - 1 - MAX_NAME - _SEQ.size - _COUNTS.size
             - TAG_SIZE) // _POINT.size
_SCHEMA = 'csom_mapper.team_base'


class LinkError(CsomError, ValueError):
    """A packet refused: `reason` (one of REJECTIONS) and what is wrong."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f'{reason}: {message}')
        self.reason = reason


def _tag(key: bytes, data: bytes) -> bytes:
    return hmac.new(key, data, hashlib.sha256).digest()


def _packet(kind: int, robot: str, body: bytes, key: bytes | None) -> bytes:
    name = robot.encode('utf-8')
    head = _HEAD.pack(MAGIC, LINK_VERSION, kind, _TAGGED if key is not None else 0)
    data = head + bytes([len(name)]) + name + body
    return data + _tag(key, data) if key is not None else data


def _overhead(robot: str, key: bytes | None) -> int:
    return _HEAD.size + 1 + len(robot.encode('utf-8')) + _SEQ.size + \
        (TAG_SIZE if key is not None else 0)


def _open(data: bytes, key: bytes | None, kind: int,
          team: Iterable[str] | None = None) -> tuple[str, bytes]:
    """(robot, body) of a packet of `kind`, checked: header, robot (in `team`), tag."""
    if len(data) < _HEAD.size + 2:
        raise LinkError('malformed', f'{len(data)} bytes, shorter than a header')
    magic, version, got, flags = _HEAD.unpack_from(data)
    if magic != MAGIC:
        raise LinkError('malformed', 'not a csom_mapper team packet')
    if version != LINK_VERSION:
        raise LinkError('version', f'packet version {version} (this base reads {LINK_VERSION})')
    if got != kind:
        raise LinkError('wrong_kind', f'packet kind {got}, expected {kind}')
    if flags & ~_TAGGED:
        raise LinkError('malformed', f'unknown flags {flags:#x}')
    n = data[_HEAD.size]
    end = _HEAD.size + 1 + n
    if not 1 <= n <= MAX_NAME or len(data) < end:
        raise LinkError('malformed', f'robot name of {n} bytes')
    try:
        robot = data[_HEAD.size + 1:end].decode('utf-8')
    except UnicodeDecodeError:
        raise LinkError('malformed', 'robot name is not UTF-8') from None
    if team is not None and robot not in team:
        raise LinkError('unknown_robot', f'{robot!r} is not in the team')
    tagged = bool(flags & _TAGGED)
    if key is not None:
        if not tagged:
            raise LinkError('unsigned', f'{robot!r}: a packet without a tag (the team has a key)')
        if len(data) < end + TAG_SIZE or not hmac.compare_digest(
                _tag(key, data[:-TAG_SIZE]), data[-TAG_SIZE:]):
            raise LinkError('bad_tag', f'{robot!r}: the tag does not verify')
    if tagged:
        if len(data) < end + TAG_SIZE:
            raise LinkError('malformed', 'shorter than its tag')
        return robot, data[end:-TAG_SIZE]
    return robot, data[end:]


class Ack(NamedTuple):
    """A base's acknowledgement to one robot (module docstring)."""

    robot: str
    base_epoch: int
    number: int  # increasing within base_epoch
    epoch: int | None  # the robot's epoch the base follows (None: none)
    applied: int | None  # the last sequence applied in it (None: none)
    held: int  # bit k: sequence applied + 1 + k is held
    need_full: bool


def read_ack(data: bytes, key: bytes | None) -> Ack:
    """An ack, checked (its tag too with a key); LinkError otherwise."""
    robot, body = _open(data, key, _ACK)
    if len(body) != _ACK_BODY.size:
        raise LinkError('malformed', f'an ack body of {len(body)} bytes ({_ACK_BODY.size})')
    base_epoch, number, flags, epoch, applied, held = _ACK_BODY.unpack(body)
    if flags & ~(_KNOWN | _APPLIED | _NEED_FULL) or (flags & _APPLIED and not flags & _KNOWN):
        raise LinkError('malformed', f'ack flags {flags:#x}')
    return Ack(robot, base_epoch, number, epoch if flags & _KNOWN else None,
               applied if flags & _APPLIED else None, held, bool(flags & _NEED_FULL))


def _ack_bytes(ack: Ack, key: bytes | None) -> bytes:
    flags = (_KNOWN if ack.epoch is not None else 0) | \
        (_APPLIED if ack.applied is not None else 0) | (_NEED_FULL if ack.need_full else 0)
    body = _ACK_BODY.pack(ack.base_epoch, ack.number, flags, ack.epoch or 0, ack.applied or 0,
                          ack.held)
    return _packet(_ACK, ack.robot, body, key)


class Frame(NamedTuple):
    """A packet's parts as its bytes hold them (`split_packet`, `join_packet`): what a typed
    message carries (msg_defs/team_packets.py). Every kind's body starts with two u32."""

    version: int
    kind: int
    robot: str
    epoch: int  # a delta: the robot's boot epoch; an ack, decisions: the base's
    sequence: int  # a delta: its sequence; an ack, decisions: the base's count
    payload: bytes  # the rest of the body
    tag: bytes  # b'': unsigned


def split_packet(data: bytes) -> Frame:
    """The parts of a packet's bytes, by structure only (the receiver checks version, kind
    and tag); LinkError 'malformed' for bytes that are no packet."""
    if len(data) < _HEAD.size + 2:
        raise LinkError('malformed', f'{len(data)} bytes, shorter than a header')
    magic, version, kind, flags = _HEAD.unpack_from(data)
    if magic != MAGIC:
        raise LinkError('malformed', 'not a csom_mapper team packet')
    if flags & ~_TAGGED:
        raise LinkError('malformed', f'unknown flags {flags:#x}')
    n = data[_HEAD.size]
    end = _HEAD.size + 1 + n
    tag_size = TAG_SIZE if flags & _TAGGED else 0
    if not 1 <= n <= MAX_NAME or len(data) < end + _SEQ.size + tag_size:
        raise LinkError('malformed', f'a robot name of {n} bytes in {len(data)} bytes')
    try:
        robot = data[_HEAD.size + 1:end].decode('utf-8')
    except UnicodeDecodeError:
        raise LinkError('malformed', 'robot name is not UTF-8') from None
    epoch, sequence = _SEQ.unpack_from(data, end)
    body_end = len(data) - tag_size
    return Frame(version, kind, robot, epoch, sequence, data[end + _SEQ.size:body_end],
                 data[body_end:])


def join_packet(frame: Frame) -> bytes:
    """The bytes of a packet's parts, `split_packet`'s inverse to the bit; LinkError
    'malformed' for parts no packet has."""
    name = frame.robot.encode('utf-8')
    if not 1 <= len(name) <= MAX_NAME:
        raise LinkError('malformed', f'a robot name of {len(name)} bytes (1 to {MAX_NAME})')
    if not (0 <= frame.version < 256 and 0 <= frame.kind < 256):
        raise LinkError('malformed', f'version {frame.version}, kind {frame.kind}: one byte')
    if not (_is_u32(frame.epoch) and _is_u32(frame.sequence)):
        raise LinkError('malformed', f'epoch {frame.epoch}, sequence {frame.sequence}: u32')
    if len(frame.tag) not in (0, TAG_SIZE):
        raise LinkError('malformed', f'a tag of {len(frame.tag)} bytes (0 or {TAG_SIZE})')
    head = _HEAD.pack(MAGIC, frame.version, frame.kind, _TAGGED if frame.tag else 0)
    return head + bytes([len(name)]) + name + _SEQ.pack(frame.epoch, frame.sequence) + \
        bytes(frame.payload) + bytes(frame.tag)


class Decisions(NamedTuple):
    """The operator's decisions the base sends one robot: (node id, command) pairs of the
    robot's own nodes (TeamDecisions.for_robot), numbered like acks."""

    robot: str
    base_epoch: int
    number: int
    commands: tuple[tuple[int, str], ...]


def decisions_packet(decisions: Decisions, key: bytes | None) -> bytes:
    """The packet of `decisions` (at most MAX_DECISIONS), signed with a key."""
    if len(decisions.commands) > MAX_DECISIONS:
        raise ValueError(f'{len(decisions.commands)} decisions: at most {MAX_DECISIONS} a packet')
    body = _SEQ.pack(decisions.base_epoch, decisions.number) + b''.join(
        _DECISION.pack(node, COMMANDS.index(command)) for node, command in decisions.commands)
    return _packet(_DECISIONS, decisions.robot, body, key)


def read_decisions(data: bytes, key: bytes | None) -> Decisions:
    """Decisions, checked (their tag too with a key); LinkError otherwise."""
    robot, body = _open(data, key, _DECISIONS)
    if len(body) < _SEQ.size or (len(body) - _SEQ.size) % _DECISION.size:
        raise LinkError('malformed', f'a decisions body of {len(body)} bytes')
    base_epoch, number = _SEQ.unpack_from(body)
    commands = []
    for node, code in _DECISION.iter_unpack(body[_SEQ.size:]):
        if code >= len(COMMANDS):
            raise LinkError('malformed', f'decision command {code}')
        commands.append((node, COMMANDS[code]))
    return Decisions(robot, base_epoch, number, tuple(commands))


class _FromBase(Protocol):
    """A packet the base numbers for one robot (decisions, a board)."""

    @property
    def robot(self) -> str: ...
    @property
    def base_epoch(self) -> int: ...
    @property
    def number(self) -> int: ...


_P = TypeVar('_P', bound=_FromBase)


class NewestInbox(Generic[_P]):
    """A robot's side of a kind the base numbers: the newest packet for this robot taken,
    older ones (reordered on the radio, replayed) left; a refused one counted by reason,
    never raised. `read` checks the packet (read_decisions, read_board)."""

    def __init__(self, robot: str, key: bytes | None,
                 read: Callable[[bytes, bytes | None], _P]) -> None:
        self.robot, self.key, self._read = robot, key, read
        self.counts: Counter[str] = Counter()  # taken, stale, rejected_<reason>
        self._newest: tuple[int, int] = (-1, -1)

    def take_packet(self, data: bytes) -> _P | None:
        """The packet, or None: refused or not newer."""
        try:
            packet = self._read(data, self.key)
            if packet.robot != self.robot:
                raise LinkError('other_robot', f'a packet for {packet.robot!r}')
        except LinkError as exc:
            self.counts[f'rejected_{exc.reason}'] += 1
            return None
        if (packet.base_epoch, packet.number) <= self._newest:
            self.counts['stale'] += 1
            return None
        self._newest = (packet.base_epoch, packet.number)
        self.counts['taken'] += 1
        return packet


class DecisionInbox(NewestInbox[Decisions]):
    """A robot's side of the decisions (NewestInbox of read_decisions)."""

    def __init__(self, robot: str, key: bytes | None) -> None:
        super().__init__(robot, key, read_decisions)

    def take(self, data: bytes) -> tuple[tuple[int, str], ...] | None:
        """The (node, command) pairs to apply, or None: refused or not newer."""
        d = self.take_packet(data)
        return None if d is None else d.commands


def packet_kind(data: bytes) -> int | None:
    """The kind byte of a packet's bytes (None: too short or not a team packet), for a base
    that takes several kinds off one radio; the kind's reader checks the rest."""
    if len(data) < _HEAD.size or data[:2] != MAGIC:
        return None
    return data[3]


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class Claim(NamedTuple):
    """A robot's goal as it tells the base (csom_mapper/core/team_goals.py): numbered within
    the robot's boot epoch; `point` None when it holds no goal; where the robot is (its pose
    estimate, the team frame)."""

    robot: str
    epoch: int
    number: int
    point: tuple[float, float] | None
    cost: float  # the planner's cost (m): route length - gain weight x gain; 0 without goal
    position: tuple[float, float] = (0.0, 0.0)


def claim_packet(claim: Claim, key: bytes | None) -> bytes:
    """The packet of `claim`, signed with a key; ValueError for a number not finite."""
    x, y = claim.point if claim.point is not None else (0.0, 0.0)
    cost = claim.cost if claim.point is not None else 0.0
    px, py = claim.position
    if not _finite(x, y, cost, px, py):
        raise ValueError(f'a claim of ({x}, {y}) at cost {cost} from ({px}, {py}): finite '
                         'numbers only')
    body = _SEQ.pack(claim.epoch, claim.number) + _CLAIM.pack(claim.point is not None, x, y,
                                                              cost, px, py)
    return _packet(CLAIM_KIND, claim.robot, body, key)


def read_claim(data: bytes, key: bytes | None, team: Iterable[str] | None = None) -> Claim:
    """A claim, checked (its robot in `team`, its tag with a key); LinkError otherwise."""
    robot, body = _open(data, key, CLAIM_KIND, team)
    if len(body) != _SEQ.size + _CLAIM.size:
        raise LinkError('malformed', f'a claim body of {len(body)} bytes')
    epoch, number = _SEQ.unpack_from(body)
    has, x, y, cost, px, py = _CLAIM.unpack_from(body, _SEQ.size)
    if has > 1 or not _finite(x, y, cost, px, py):
        raise LinkError('bad_payload', f'a claim of ({x}, {y}) at cost {cost} from '
                                       f'({px}, {py}), flag {has}')
    return Claim(robot, epoch, number, (x, y) if has else None, cost, (px, py))


class Board(NamedTuple):
    """What the base tells one robot (csom_mapper/core/team_goals.py), numbered like acks:
    the goals to keep away from (the other robots' claims it does not win), and places near
    it that other robots have driven (their waypoints)."""

    robot: str
    base_epoch: int
    number: int
    points: tuple[tuple[float, float], ...]
    seen: tuple[tuple[float, float], ...] = ()


def board_packet(board: Board, key: bytes | None) -> bytes:
    """The packet of `board` (at most MAX_BOARD points, both lists), signed with a key."""
    n = len(board.points) + len(board.seen)
    if n > MAX_BOARD:
        raise ValueError(f'{n} points: at most {MAX_BOARD} a board')
    if not all(_finite(x, y) for x, y in (*board.points, *board.seen)):
        raise ValueError('a board of points that are not finite')
    body = _SEQ.pack(board.base_epoch, board.number) + \
        _COUNTS.pack(len(board.points), len(board.seen)) + \
        b''.join(_POINT.pack(x, y) for x, y in (*board.points, *board.seen))
    return _packet(BOARD_KIND, board.robot, body, key)


def read_board(data: bytes, key: bytes | None) -> Board:
    """A board, checked (its tag too with a key); LinkError otherwise."""
    robot, body = _open(data, key, BOARD_KIND)
    head = _SEQ.size + _COUNTS.size
    if len(body) < head:
        raise LinkError('malformed', f'a board body of {len(body)} bytes')
    base_epoch, number = _SEQ.unpack_from(body)
    kept, seen = _COUNTS.unpack_from(body, _SEQ.size)
    n = kept + seen
    if n > MAX_BOARD or len(body) != head + n * _POINT.size:
        raise LinkError('malformed', f'a board of {n} points in {len(body)} bytes')
    points = tuple(_POINT.iter_unpack(body[head:]))
    if not all(_finite(x, y) for x, y in points):
        raise LinkError('bad_payload', 'a board point that is not finite')
    return Board(robot, base_epoch, number, points[:kept], points[kept:])


# ---------------------------------------------------------------------------- robot side


class _Out:
    """A packet in the outbox."""

    __slots__ = ('data', 'held', 'interval', 'sent_at', 'seq', 'start')

    def __init__(self, seq: int, data: bytes, start: bool, interval: float) -> None:
        self.seq, self.data, self.start = seq, data, start  # start: a full delta's first
        self.sent_at: float | None = None
        self.interval = interval
        self.held = False


class DeltaSender:
    """A robot's side: its map's deltas numbered, kept until acknowledged, resent."""

    def __init__(self, robot: str, epoch: int, *, key: bytes | None = None,
                 resend_after: float = 2.0, resend_max: float = 30.0,
                 limit: int = CHUNK_LIMIT) -> None:
        if not 1 <= len(robot.encode('utf-8')) <= MAX_NAME:
            raise ValueError(f'robot name {robot!r}: 1 to {MAX_NAME} UTF-8 bytes')
        if not 0 <= epoch < 2 ** 32:
            raise ValueError(f'epoch {epoch}: 0 to 2**32 - 1')
        if not 0.0 < resend_after <= resend_max:
            raise ValueError('resend_after must be > 0 and at most resend_max')
        self.robot, self.epoch, self.key = robot, epoch, key
        self.resend_after, self.resend_max = resend_after, resend_max
        self.chunk_limit = limit - _overhead(robot, key)
        self.next_seq = 0
        self.outbox: list[_Out] = []
        #: sent, resent, snapshots, acks, stale_acks, rejected_<reason>
        self.counts: Counter[str] = Counter()
        self._last: MapState | None = None  # the map as the packets sent so far leave it
        self._full_bytes = 0
        self._newest_ack: tuple[int, int] = (-1, -1)

    @property
    def outbox_bytes(self) -> int:
        """Bytes waiting for an acknowledgement."""
        return sum(len(o.data) for o in self.outbox)

    def update(self, state: MapState) -> int:
        """Queue the delta from what was sent to `state` (the first of the epoch: full);
        the number of packets queued."""
        if self._last is None:
            return self._snapshot(state)
        chunks = encode(diff_states(self._last, state), self.chunk_limit)
        self._last = state
        self._queue(chunks, start=False)
        if self.outbox_bytes > 2 * self._full_bytes:  # waiting for long: the map instead?
            full = encode(diff_states(None, state), self.chunk_limit)
            self._full_bytes = sum(map(len, full))
            if self._full_bytes < self.outbox_bytes:
                return self._snapshot(state, full)
        return len(chunks)

    def _snapshot(self, state: MapState, chunks: Sequence[bytes] | None = None) -> int:
        """Replace the outbox with a full delta of `state` (`chunks`: already encoded); the
        base jumps to it."""
        if chunks is None:
            chunks = encode(diff_states(None, state), self.chunk_limit)
        self._last = state
        self._full_bytes = sum(map(len, chunks))
        self.outbox.clear()
        self.counts['snapshots'] += 1
        self._queue(chunks, start=True)
        return len(chunks)

    def _queue(self, chunks: Sequence[bytes], *, start: bool) -> None:
        for k, chunk in enumerate(chunks):
            body = _SEQ.pack(self.epoch, self.next_seq) + chunk
            self.outbox.append(_Out(self.next_seq, _packet(_DELTA, self.robot, body, self.key),
                                    start and k == 0, self.resend_after))
            self.next_seq += 1
        if self.next_seq >= 2 ** 32:
            raise OverflowError('sequence numbers of this epoch used up: restart (new epoch)')

    def due(self, now: float, budget: int | None = None) -> list[bytes]:
        """The packets to transmit at `now` (new ones, and resends whose time came), in
        sequence order; at most `budget` bytes when given."""
        out: list[bytes] = []
        used = 0
        for o in self.outbox:
            if o.held or (o.sent_at is not None and now - o.sent_at < o.interval):
                continue
            if budget is not None and used + len(o.data) > budget:
                break
            if o.sent_at is None:
                self.counts['sent'] += 1
            else:
                self.counts['resent'] += 1
                o.interval = min(2.0 * o.interval, self.resend_max)
            o.sent_at = now
            used += len(o.data)
            out.append(o.data)
        return out

    def on_ack(self, data: bytes) -> bool:
        """Take a base's ack: drop what it applied, mark what it holds, resend sooner, and
        queue a full snapshot when the base cannot go on otherwise. False (counted): a
        packet refused."""
        try:
            ack = read_ack(data, self.key)
            if ack.robot != self.robot:
                raise LinkError('other_robot', f'an ack for {ack.robot!r}')
            order = (ack.base_epoch, ack.number)
            if order <= self._newest_ack:  # reordered on the radio: harmless, not a rejection
                self.counts['stale_acks'] += 1
                return False
            if ack.epoch is not None and ack.epoch > self.epoch:
                raise LinkError('epoch_behind', f'the base follows epoch {ack.epoch} of this '
                                f'robot, newer than {self.epoch}: its boot epoch file was '
                                'lost; restart it with a higher epoch')
            same = ack.epoch == self.epoch
            applied = ack.applied if same and ack.applied is not None else -1
            if applied >= self.next_seq:
                raise LinkError('ack_ahead', f'sequence {applied} acknowledged, '
                                             f'{self.next_seq} sent')
        except LinkError as exc:
            self.counts[f'rejected_{exc.reason}'] += 1
            return False
        self._newest_ack = order
        self.counts['acks'] += 1
        self.outbox = [o for o in self.outbox if o.seq > applied]
        for o in self.outbox:
            k = o.seq - applied - 1
            o.held = same and 0 <= k < _HELD_BITS and bool(ack.held >> k & 1)
            o.interval = self.resend_after
        need_full = ack.need_full and same
        starts = any(o.start for o in self.outbox)
        go_on = starts if need_full else \
            starts or bool(self.outbox and self.outbox[0].seq == applied + 1)
        if self._last is not None and (need_full or applied < self.next_seq - 1) \
                and not go_on:
            self._snapshot(self._last)
        return True


# ---------------------------------------------------------------------------- base side


class Receipt(NamedTuple):
    """What a packet did: its robot (None: unreadable), the outcome ('applied', 'buffered',
    'duplicate', 'stale', 'rejected'), the rejection's reason and detail, and the ack to
    send back (None for a packet refused before its payload was read: no answer to a
    forgery; an inconsistent delta's ack asks for a full one)."""

    robot: str | None
    outcome: str
    reason: str
    detail: str
    ack: bytes | None


class _Stream:
    """One robot at the base."""

    def __init__(self) -> None:
        self.epoch = -1  # none yet
        self.expected = 0
        self.buffer: dict[tuple[int, int], Chunk] = {}
        self.working = Mirror()
        self.state: MapState | None = None
        self.whole = (-1, -1)  # (epoch, sequence) of the last chunk of the last whole delta
        self.in_delta = False
        self.need_full = False
        self.acks = 0


class DeltaReceiver:
    """The base's side: per team robot the mirror of its map, rebuilt from its deltas."""

    def __init__(self, team: Iterable[str], *, key: bytes | None = None, base_epoch: int = 0,
                 max_buffer: int = MAX_BUFFER) -> None:
        self.team = tuple(team)
        if len(set(self.team)) != len(self.team) or not self.team:
            raise ValueError('the team is a list of distinct robot names')
        self.key, self.base_epoch, self.max_buffer = key, base_epoch, max_buffer
        self.streams = {r: _Stream() for r in self.team}
        self._merger = TeamMerger()  # merge_maps of the mirrors, from what changed
        self.counts: Counter[str] = Counter()  # outcomes
        self.rejected: Counter[str] = Counter()  # by reason

    def receive(self, data: bytes) -> Receipt:
        """Take one packet off the radio; never raises for what is in it."""
        try:
            robot, body = _open(data, self.key, _DELTA, self.team)
        except LinkError as exc:
            return self._reject(None, exc)
        try:
            if len(body) < _SEQ.size:
                raise LinkError('malformed', 'no epoch and sequence')
            epoch, seq = _SEQ.unpack_from(body)
            chunk = decode(body[_SEQ.size:])
        except LinkError as exc:
            return self._reject(robot, exc)
        except DeltaError as exc:
            return self._reject(robot, LinkError('bad_payload', str(exc)))
        st = self.streams[robot]
        key = (epoch, seq)
        if key < (st.epoch, st.expected) or key in st.buffer:
            outcome = 'stale' if epoch < st.epoch else 'duplicate'
            self.counts[outcome] += 1
            return Receipt(robot, outcome, '', '', self.ack(robot))
        if len(st.buffer) >= self.max_buffer:
            return self._reject(robot, LinkError('buffer_full', f'{len(st.buffer)} held'))
        st.buffer[key] = chunk
        applied, problem = self._drain(st)
        if problem:
            self.rejected['inconsistent'] += 1
            return Receipt(robot, 'rejected', 'inconsistent', problem, self.ack(robot))
        outcome = 'applied' if applied else 'buffered'
        self.counts[outcome] += 1
        return Receipt(robot, outcome, '', '', self.ack(robot))

    def _reject(self, robot: str | None, exc: LinkError) -> Receipt:
        self.rejected[exc.reason] += 1
        return Receipt(robot, 'rejected', exc.reason, str(exc), None)

    def _drain(self, st: _Stream) -> tuple[int, str]:
        """Apply what is next in order (jumping to a fresh start when stuck); the number
        applied and a problem ('' if none)."""
        applied, problem = 0, ''
        while True:
            here = (st.epoch, st.expected)
            chunk = st.buffer.pop(here, None)
            if chunk is None:
                starts = [k for k, c in st.buffer.items() if c.full and c.first and k > here]
                if not starts:
                    break
                st.epoch, st.expected = min(starts)
                continue
            st.expected += 1
            applied += 1
            problem = self._apply(st, chunk) or problem
        for k in [k for k in st.buffer if k < (st.epoch, st.expected)]:
            del st.buffer[k]  # superseded by a fresh start
            self.counts['superseded'] += 1
        return applied, problem

    def _apply(self, st: _Stream, chunk: Chunk) -> str:
        if chunk.full and chunk.first:
            st.working, st.in_delta, st.need_full = Mirror(), True, False
        elif st.need_full:
            self.counts['skipped'] += 1  # waiting for a full delta
            return ''
        elif chunk.first == st.in_delta:
            return self._broken(st, 'a delta began before the last one ended' if chunk.first
                                else 'a chunk outside any delta')
        try:
            st.working.apply(chunk.items)
        except DeltaError as exc:
            return self._broken(st, str(exc))
        st.in_delta = not chunk.last
        if chunk.last:
            try:
                st.state = st.working.state()
            except DeltaError as exc:
                return self._broken(st, str(exc))
            st.whole = (st.epoch, st.expected - 1)
        return ''

    def _broken(self, st: _Stream, why: str) -> str:
        """A delta that does not fit: back to the last whole map, and ask for a full one."""
        st.working = Mirror() if st.state is None else Mirror.of(st.state)
        st.in_delta, st.need_full = False, True
        return why

    def ack(self, robot: str) -> bytes:
        """The ack of `robot` now (sent after each packet, and at times to every robot:
        a base restarted from its autosave asks for what it lacks)."""
        st = self.streams[robot]
        st.acks += 1
        known = st.epoch >= 0
        applied = st.expected - 1 if known and st.expected > 0 else None
        held = 0
        if known:
            start = st.expected
            for k in range(_HELD_BITS):
                if (st.epoch, start + k) in st.buffer:
                    held |= 1 << k
        return _ack_bytes(Ack(robot, self.base_epoch, st.acks, st.epoch if known else None,
                              applied, held, st.need_full), self.key)

    def acks(self) -> dict[str, bytes]:
        """An ack for every robot of the team."""
        return {r: self.ack(r) for r in self.team}

    def mirror(self, robot: str) -> MapState | None:
        """The robot's map at its last whole delta (None: nothing yet)."""
        return self.streams[robot].state

    def victims_under_way(self, robot: str) -> list[tuple[Node, VictimRecord | None]]:
        """The robot's victim nodes and records as received so far, a delta under way
        included (they come first: shown before the rest of a large delta is in)."""
        return self.streams[robot].working.victims_shown()

    def team_map(self, *, datum: tuple[float, float, float] | None = None,
                 params: CsomParams | None = None) -> TeamMap | None:
        """merge_maps over the mirrors, in team order, by the base's TeamMerger (None: no
        robot's map yet, or none with a datum yet: a robot's first map, before its first
        fix, has none)."""
        maps = [RobotMap(r, st.state) for r, st in self.streams.items() if st.state is not None]
        if not any(m.state.datum is not None for m in maps):
            return None
        return self._merger.merge(maps, datum=datum, params=params)

    def merger_counts(self) -> dict[str, int]:
        """What the base's merges did so far (TeamMerger.counts: merges, robots merged again,
        ...)."""
        return dict(self._merger.counts)

    def to_dict(self) -> dict[str, Any]:
        """The base's state to autosave: each mirror at its last whole delta as a full
        delta's chunks (base64), its epoch and last sequence, the counters."""
        robots = {}
        for r, st in self.streams.items():
            if st.state is None:
                continue
            chunks = encode(diff_states(None, st.state), 1 << 16)
            robots[r] = {'epoch': st.whole[0], 'applied': st.whole[1],
                         'map': [base64.b64encode(c).decode('ascii') for c in chunks]}
        return {'schema': _SCHEMA, 'version': LINK_VERSION, 'base_epoch': self.base_epoch,
                'robots': robots, 'counts': dict(sorted(self.counts.items())),
                'rejected': dict(sorted(self.rejected.items()))}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], team: Iterable[str], *, key: bytes | None = None,
                  base_epoch: int = 0, max_buffer: int = MAX_BUFFER) -> DeltaReceiver:
        """A base restored from `to_dict`'s dict (a new `base_epoch`: the restarted base's);
        DeltaError saying what is wrong. Robots saved but no longer in the team are left."""
        if not isinstance(d, Mapping) or d.get('schema') != _SCHEMA \
                or d.get('version') != LINK_VERSION:
            raise DeltaError(f'not a version {LINK_VERSION} {_SCHEMA} autosave')
        saved_epoch = d.get('base_epoch')
        if not _is_u32(saved_epoch) or not base_epoch > saved_epoch:
            raise DeltaError(f'the restarted base needs a boot epoch above the saved one '
                             f'({saved_epoch!r}), got {base_epoch}: its robots ignore acks '
                             'older than the newest they took')
        out = cls(team, key=key, base_epoch=base_epoch, max_buffer=max_buffer)
        robots = d.get('robots')
        if not isinstance(robots, Mapping):
            raise DeltaError('robots: must be an object')
        for r, saved in robots.items():
            if r not in out.streams:
                continue
            if not isinstance(saved, Mapping) or set(saved) != {'epoch', 'applied', 'map'} \
                    or not all(_is_u32(saved[k]) for k in ('epoch', 'applied')) \
                    or not isinstance(saved['map'], list) or not saved['map']:
                raise DeltaError(f'robots.{r}: needs epoch, applied (integers) and map')
            mirror = Mirror()
            try:
                chunks = [decode(base64.b64decode(c, validate=True)) for c in saved['map']]
            except (ValueError, TypeError) as exc:
                raise DeltaError(f'robots.{r}: map: {exc}') from None
            for c in chunks:
                mirror.apply(c.items)
            st = out.streams[r]
            st.state = mirror.state()
            st.working = mirror
            st.epoch, st.expected = saved['epoch'], saved['applied'] + 1
            st.whole = (st.epoch, saved['applied'])
        for name in ('counts', 'rejected'):
            values = d.get(name, {})
            if not isinstance(values, Mapping) or not all(
                    isinstance(k, str) and _is_u32(v) for k, v in values.items()):
                raise DeltaError(f'{name}: must map names to counts')
            getattr(out, name).update(values)
        return out


def _is_u32(v: object) -> TypeGuard[int]:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2 ** 32
