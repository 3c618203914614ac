"""Read rosbag2 recordings (sqlite3 or MCAP) without ROS, with the type store of the bag's distro.

`open_bag(path)` returns an open `BagReader`; use it as a context manager:

    with open_bag('run1') as bag:
        for msg in bag.messages(['/gps']):
            fix = bag.deserialize(msg)
        if bag.shortfall():
            print(bag.shortfall())          # 'read 0 of 20 messages listed ...'

Decisions:
- The type store follows the bag's ROS distro: `ros_distro` in metadata.yaml (rosbag2 v8+),
  else the sqlite3 `schema` table's `ros_distro`, else Jazzy. A Humble `sensor_msgs/Range`
  (no `variance`) only decodes with the Humble store.
- Types the store has are always taken from the store (some bags embed truncated or wrong
  definitions, e.g. rosbag2's own talker test bag); types it lacks are registered from the
  bag's embedded definitions (MCAP schemas, sqlite3 `message_definitions`); a type with
  neither is skipped: its topic is not yielded and its listed messages are counted as skipped,
  with a warning.
- Listed (metadata `message_count`) and yielded counts are kept per topic, so a caller can
  say loudly that it read 0 of 20 messages instead of reporting an empty bag as fine.
- Every failure of the storage layer (truncated, corrupt, missing files, bad YAML) becomes a
  `BagError` with the bag's path in its message; no raw library traceback leaks.
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Callable, Collection, Iterator
from contextlib import suppress
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

from rosbags.interfaces import Connection, MessageDefinitionFormat, Qos
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from csom_mapper.bags.batch import Batch, read_batch
from csom_mapper.bags.errors import BagError
from csom_mapper.bags.fast_cdr import decoder_for
from msg_defs.interface_defs import register_interfaces

__all__ = [
    'DEFAULT_DISTRO',
    'DISTRO_STORES',
    'BagMessage',
    'BagReader',
    'BagTopic',
    'TopicCounts',
    'open_bag',
    'typestore_for_distro',
]

_LOG = logging.getLogger(__name__)

DEFAULT_DISTRO = 'jazzy'

# ROS 2 distro name (as rosbag2 writes it) -> rosbags type store.
DISTRO_STORES: dict[str, Stores] = {
    'dashing': Stores.ROS2_DASHING,
    'eloquent': Stores.ROS2_ELOQUENT,
    'foxy': Stores.ROS2_FOXY,
    'galactic': Stores.ROS2_GALACTIC,
    'humble': Stores.ROS2_HUMBLE,
    'iron': Stores.ROS2_IRON,
    'jazzy': Stores.ROS2_JAZZY,
    'kilted': Stores.ROS2_KILTED,
}

_IDL_SEPARATOR = '=' * 80 + '\n'


class BagTopic(NamedTuple):
    """One topic as the bag's metadata lists it."""

    name: str
    msgtype: str
    listed: int  # message_count in the metadata
    qos: tuple[Qos, ...]  # the offered QoS profiles recorded for the topic
    skipped: str | None  # why the topic's messages are not yielded, or None


class TopicCounts(NamedTuple):
    """Listed versus yielded messages of one topic, after (part of) an iteration."""

    listed: int
    yielded: int
    skipped: int  # listed messages of a skipped type


class BagMessage(NamedTuple):
    """One stored message: raw CDR bytes, never deserialized until asked."""

    topic: str
    msgtype: str
    timestamp_ns: int  # the recorder's receive time (rosbag2 log time)
    rawdata: bytes


_SHARED_STORES: dict[str, Typestore] = {}


def typestore_for_distro(distro: str | None, *, shared: bool = False) -> tuple[str, Typestore]:
    """The rosbags type store of a ROS 2 distro name; unknown names get the Jazzy store.

    Our interface packages' messages are registered in it (msg_defs.interface_defs).
    Returns the distro whose store is used and the store: a fresh one that callers may
    register types in, or with `shared` one cached per distro (never register in it), whose
    generated decoders are reused by every bag of that distro (a replay saves ~15 % of its
    time).
    """
    name = (distro or '').strip().lower()
    if name not in DISTRO_STORES:
        name = DEFAULT_DISTRO
    if not shared:
        return name, register_interfaces(get_typestore(DISTRO_STORES[name]))
    if name not in _SHARED_STORES:
        _SHARED_STORES[name] = register_interfaces(get_typestore(DISTRO_STORES[name]))
    return name, _SHARED_STORES[name]


def open_bag(path: str | Path, *, default_distro: str = DEFAULT_DISTRO) -> BagReader:
    """Open a rosbag2 folder (or a .db3/.mcap file in one) and return the open reader."""
    reader = BagReader(path, default_distro=default_distro)
    reader.open()
    return reader


def _sqlite_distro(paths: list[Path]) -> str | None:
    """The ros_distro of the first .db3 file's `schema` table (rosbag2 sqlite3 schema >= 3)."""
    for path in paths:
        if path.suffix != '.db3' or not path.is_file():
            continue
        try:
            con = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
        except sqlite3.Error:
            continue
        try:
            row = con.execute('SELECT ros_distro FROM schema').fetchone()
        except sqlite3.Error:
            row = None
        finally:
            con.close()
        if row and row[0]:
            return str(row[0])
    return None


def _types_from_definition(connection: Connection) -> dict[str, Any]:
    """Parse a connection's embedded definition (ros2msg or ros2idl) into rosbags type defs."""
    msgdef = connection.msgdef
    if msgdef.format == MessageDefinitionFormat.MSG:
        return dict(get_types_from_msg(msgdef.data, connection.msgtype))
    types: dict[str, Any] = {}
    if msgdef.data.startswith(f'{_IDL_SEPARATOR}IDL: '):
        for part in msgdef.data.split(_IDL_SEPARATOR)[1:]:
            _, idl = part.split('\n', 1)
            types.update(get_types_from_idl(idl))
    else:
        types.update(get_types_from_idl(msgdef.data))
    return types


class BagReader:
    """Read one rosbag2 recording; a context manager, like the rosbags readers it wraps."""

    def __init__(self, path: str | Path, *, default_distro: str = DEFAULT_DISTRO) -> None:
        """Remember the path; nothing is read until `open()`."""
        self.path = Path(path)
        self.default_distro = default_distro
        self.distro = default_distro
        self.distro_source = 'default'  # 'metadata', 'sqlite3 schema' or 'default'
        self.storage = ''  # 'sqlite3' or 'mcap'
        self.typestore: Typestore = get_typestore(Stores.EMPTY)
        self.topics: dict[str, BagTopic] = {}
        self.warnings: list[str] = []
        self.skipped_types: dict[str, int] = {}  # msgtype -> listed messages skipped
        self._reader: Reader | None = None
        self._connections: list[Connection] = []
        self._yielded: dict[str, int] = {}

    # -- resource -----------------------------------------------------------------------------

    def _target(self) -> Path:
        """The folder (with metadata.yaml) or bare storage file that rosbags should open."""
        path = self.path
        if not path.exists():
            msg = f'bag {str(path)!r} does not exist'
            raise BagError(msg)
        if path.is_file() and (path.parent / 'metadata.yaml').is_file():
            return path.parent
        if path.is_file() and path.suffix not in ('.db3', '.mcap'):
            msg = f'bag {str(path)!r} is neither a rosbag2 folder nor a .db3 or .mcap file'
            raise BagError(msg)
        if path.is_dir() and not (path / 'metadata.yaml').is_file():
            files = sorted([*path.glob('*.mcap'), *path.glob('*.db3')])
            if len(files) == 1:
                return files[0]
            msg = (
                f'bag folder {str(path)!r} has no metadata.yaml '
                '(and not exactly one .db3/.mcap file)'
            )
            raise BagError(msg)
        return path

    def open(self) -> None:
        """Open the bag, choose the type store and register or skip the types it lacks."""
        if self._reader is not None:
            msg = f'bag {str(self.path)!r} is already open'
            raise BagError(msg)
        target = self._target()
        try:
            reader = Reader(target)
            reader.open()
        except Exception as err:  # ReaderError, sqlite3/apsw errors, struct.error, KeyError...
            msg = (
                f'cannot open bag {str(self.path)!r} (truncated or corrupt?): '
                f'{type(err).__name__}: {err}'
            )
            raise BagError(msg) from None
        self._reader = reader
        try:
            self._setup(reader, target)
        except BaseException:
            self.close()
            raise

    def _setup(self, reader: Reader, target: Path) -> None:
        """Pick the type store from the distro and index the topics."""
        storage_paths = [target] if target.is_file() else sorted(target.iterdir())
        self.storage = 'mcap' if any(p.suffix == '.mcap' for p in storage_paths) else 'sqlite3'
        distro = reader.ros_distro
        source = 'metadata'
        if not distro:
            distro, source = _sqlite_distro(storage_paths), 'sqlite3 schema'
        if not distro:
            distro, source = self.default_distro, 'default'
        self._connections = list(reader.connections)
        used, self.typestore = typestore_for_distro(distro, shared=True)
        if any(c.msgtype not in self.typestore.fielddefs for c in self._connections):
            used, self.typestore = typestore_for_distro(distro)  # a store of its own to extend
        if used != distro.lower():
            self._warn(
                f'bag {self.path.name}: ros_distro {distro!r} has no type store; using {used}'
            )
            source = 'default'
        self.distro, self.distro_source = used, source

        skipped: dict[str, str] = {}
        for connection in self._connections:
            msgtype = connection.msgtype
            if msgtype in self.typestore.fielddefs or msgtype in skipped:
                continue
            reason = self._register(connection)
            if reason:
                skipped[msgtype] = reason
        topics: dict[str, BagTopic] = {}
        for connection in self._connections:
            qos = tuple(getattr(connection.ext, 'offered_qos_profiles', ()) or ())
            reason = skipped.get(connection.msgtype)
            have = topics.get(connection.topic)
            listed = connection.msgcount + (have.listed if have else 0)
            topics[connection.topic] = BagTopic(
                connection.topic, connection.msgtype, listed, qos, reason
            )
        self.topics = topics
        for msgtype, reason in sorted(skipped.items()):
            count = sum(t.listed for t in topics.values() if t.msgtype == msgtype)
            self.skipped_types[msgtype] = count
            self._warn(
                f'bag {self.path.name}: skipping {count} message(s) of type {msgtype}: {reason}'
            )
        self._yielded = dict.fromkeys(topics, 0)

    def _register(self, connection: Connection) -> str | None:
        """Register a type the store lacks from its embedded definition; else say why not."""
        if connection.msgdef.format == MessageDefinitionFormat.NONE or not connection.msgdef.data:
            return f'not in the ROS 2 {self.distro} type store and no definition in the bag'
        try:
            types = _types_from_definition(connection)
            # Never override what the store knows: embedded definitions can be truncated.
            new = {k: v for k, v in types.items() if k not in self.typestore.fielddefs}
            self.typestore.register(new)
        except Exception as err:  # rosbags TypesysError, parser errors on a bad definition
            return f'its embedded definition does not parse ({type(err).__name__}: {err})'
        if connection.msgtype not in self.typestore.fielddefs:
            return 'its embedded definition does not define it'
        return None

    def _warn(self, text: str) -> None:
        self.warnings.append(text)
        _LOG.warning(text)

    def close(self) -> None:
        """Close the bag; safe to call twice."""
        reader, self._reader = self._reader, None
        if reader is not None:
            with suppress(Exception):
                reader.close()

    def __enter__(self) -> BagReader:
        """Open (unless `open_bag` already did) when entering the context."""
        if self._reader is None:
            self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        """Close when leaving the context."""
        self.close()

    def _check_open(self) -> Reader:
        if self._reader is None:
            msg = f'bag {str(self.path)!r} is not open'
            raise BagError(msg)
        return self._reader

    # -- contents -----------------------------------------------------------------------------

    @property
    def start_time_ns(self) -> int:
        """Log time of the first message (from the metadata)."""
        return self._check_open().start_time

    @property
    def duration_ns(self) -> int:
        """Log-time span of the recording (from the metadata)."""
        return self._check_open().duration

    @property
    def listed_count(self) -> int:
        """Messages the metadata lists over all topics (including skipped types)."""
        return sum(t.listed for t in self.topics.values())

    @property
    def yielded_count(self) -> int:
        """Messages `messages()` has yielded so far."""
        return sum(self._yielded.values())

    def counts(self) -> dict[str, TopicCounts]:
        """Per topic: listed in the metadata, yielded so far, skipped (unknown type)."""
        return {
            name: TopicCounts(t.listed, self._yielded.get(name, 0), t.listed if t.skipped else 0)
            for name, t in self.topics.items()
        }

    def messages(self, topics: Collection[str] | None = None) -> Iterator[BagMessage]:
        """Yield the messages of the chosen topics (default all readable) in log-time order.

        Topics of skipped types are never yielded. Raises BagError when the storage turns out
        to be damaged part way through.
        """
        reader = self._check_open()
        unknown = sorted(set(topics or ()) - set(self.topics))
        if unknown:
            msg = f'bag {self.path.name} has no topic(s) {unknown}; it has {sorted(self.topics)}'
            raise BagError(msg)
        wanted = [
            c
            for c in self._connections
            if not self.topics[c.topic].skipped and (topics is None or c.topic in topics)
        ]
        if not wanted:
            return
        try:
            for connection, timestamp, rawdata in reader.messages(connections=wanted):
                self._yielded[connection.topic] += 1
                yield BagMessage(connection.topic, connection.msgtype, timestamp, rawdata)
        except Exception as err:  # storage errors part way: a truncated or corrupt file
            msg = (
                f'bag {str(self.path)!r} is damaged after {self.yielded_count} message(s): '
                f'{type(err).__name__}: {err}'
            )
            raise BagError(msg) from None

    def read_batch(self, keep: Collection[str]) -> Batch | None:
        """Every readable message at once (csom_mapper/bags/batch.py): the count of each
        topic's and the bytes of those in `keep`, in the order `messages()` yields them (the
        counts are then yielded as by a full iteration). None when the bag is not one the
        batch reader reads (then iterate `messages()`); it reads nothing then."""
        reader = self._check_open()
        wanted = [c for c in self._connections if not self.topics[c.topic].skipped]
        batch = read_batch(reader, wanted, keep)
        if batch is not None:
            for topic, n in batch.counts.items():
                self._yielded[topic] += n
        return batch

    def decoder(self, topic: str) -> Callable[[bytes], Any]:
        """A decoder of the topic's CDR bytes: the flat one (csom_mapper/bags/fast_cdr.py)
        where the store defines the type as it reads it, the store's (`deserialize`, with its
        BagError) for every other type and for any message the flat one does not read."""
        msgtype = self.topics[topic].msgtype

        def plain(raw: bytes) -> Any:
            return self.deserialize(BagMessage(topic, msgtype, 0, raw))

        flat = decoder_for(self.typestore, msgtype, typestore_for_distro('jazzy', shared=True)[1])
        if flat is None:
            return plain

        def decode(raw: bytes) -> Any:
            try:
                return flat(raw)
            except Exception:  # DecodeError, struct.error, UnicodeDecodeError: rosbags says
                return plain(raw)

        return decode

    def deserialize(self, message: BagMessage) -> Any:
        """Decode one message with the bag's type store; BagError names topic, type and distro."""
        try:
            return self.typestore.deserialize_cdr(message.rawdata, message.msgtype)
        except Exception as err:  # rosbags SerdeError, struct.error on a short buffer
            msg = (
                f'cannot decode a {message.msgtype} message of {message.topic} with the ROS 2 '
                f'{self.distro} type store (from {self.distro_source}): {err}'
            )
            raise BagError(msg) from None

    def shortfall(self, topics: Collection[str] | None = None) -> str | None:
        """After a full iteration: a loud sentence when fewer messages came out than listed.

        Skipped types count as accounted for (they were warned about); None when complete.
        """
        counts = self.counts()
        names = [n for n in counts if topics is None or n in topics]
        listed = sum(counts[n].listed - counts[n].skipped for n in names)
        yielded = sum(counts[n].yielded for n in names)
        if yielded >= listed:
            return None
        short = [
            f'{n} {counts[n].yielded}/{counts[n].listed}'
            for n in names
            if counts[n].yielded < counts[n].listed - counts[n].skipped
        ]
        return (
            f'read {yielded} of {listed} messages listed in the metadata of bag '
            f'{str(self.path)!r} ({", ".join(short)}); the storage and the metadata disagree'
        )
