"""Write rosbag2 recordings (MCAP default, sqlite3 on request) without ROS, the way Jazzy does.

    with BagWriter('run1', storage='mcap') as bag:
        bag.add_topic('/gps/fix', 'sensor_msgs/msg/NavSatFix', qos=make_qos(depth=10))
        bag.write('/gps/fix', stamp_ns, typestore.serialize_cdr(fix, 'sensor_msgs/msg/NavSatFix'))

What is recorded, as rosbag2 on Jazzy records it (metadata version 9):
- `ros_distro: jazzy` (rosbags writes 'rosbags'; this module puts the distro into
  metadata.yaml, the MCAP `rosbag2` metadata record and the sqlite3 `schema` table);
- `offered_qos_profiles` per topic as a YAML list with enum names (`reliability: reliable`),
  infinite durations as sec 9223372036 / nsec 854775807 (RMW_DURATION_INFINITE);
- `custom_data` (`set_custom_data`): a flat map of strings, as rosbag2 reads it;
- message definitions with their dependencies as `ros2msg` text (MCAP schemas, the sqlite3
  `message_definitions` table) and the RIHS01 `type_description_hash`, from the distro's
  rosbags type store (or a given definition and hash for types the store lacks).
"""

from __future__ import annotations

from collections.abc import Sequence
from io import StringIO
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import typestore_for_distro
from csom_mapper.bags.rosbags_compat import close_naming_distro
from csom_mapper.formats.io import write_text_atomic

__all__ = ['DEFAULT_QOS', 'INFINITE_NS', 'STORAGES', 'BagWriter', 'make_qos']

# RMW_DURATION_INFINITE: what rclpy reports and rosbag2 records for "no deadline/lifespan".
INFINITE_NS = 9223372036854775807
STORAGES: dict[str, StoragePlugin] = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_METADATA_KEY = 'rosbag2_bagfile_information'


def _qos_time(ns: int | None) -> QosTime:
    ns = INFINITE_NS if ns is None else int(ns)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def make_qos(
    *,
    reliability: str = 'reliable',
    durability: str = 'volatile',
    history: str = 'keep_last',
    depth: int = 10,
    deadline_ns: int | None = None,
    lifespan_ns: int | None = None,
    liveliness: str = 'automatic',
    liveliness_lease_duration_ns: int | None = None,
    avoid_ros_namespace_conventions: bool = False,
) -> Qos:
    """A rosbags QoS profile from policy names ('reliable', 'transient_local', ...).

    Durations are nanoseconds; None means infinite. Names are those of the rclpy enums
    (case-insensitive), so `policy.name` of an rclpy QoSProfile field can be passed.
    """
    try:
        return Qos(
            QosHistory[history.upper()],
            int(depth),
            QosReliability[reliability.upper()],
            QosDurability[durability.upper()],
            _qos_time(deadline_ns),
            _qos_time(lifespan_ns),
            QosLiveliness[liveliness.upper()],
            _qos_time(liveliness_lease_duration_ns),
            bool(avoid_ros_namespace_conventions),
        )
    except KeyError as err:
        msg = f'unknown QoS policy value {err}'
        raise BagError(msg) from None


# rosbag2's recorder default when it knows nothing better.
DEFAULT_QOS = make_qos()


def _yaml() -> YAML:
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    yaml.width = 4096  # one line per value, as rosbag2 writes it (no folded RIHS01 hashes)
    return yaml


def _with_distro(text: str, distro: str) -> str:
    """The YAML metadata `text` (with or without the top key) with ros_distro set."""
    data = _yaml().load(text)
    (data.get(_METADATA_KEY, data))['ros_distro'] = distro
    out = StringIO()
    _yaml().dump(data, out)
    return out.getvalue()


class BagWriter:
    """Create one rosbag2 recording; a context manager that always leaves a readable bag."""

    def __init__(
        self,
        path: str | Path,
        *,
        storage: str = 'mcap',
        distro: str = 'jazzy',
        typestore: Typestore | None = None,
    ) -> None:
        """Remember the settings; `open()` creates the folder (which must not exist)."""
        if storage not in STORAGES:
            msg = f'unknown storage {storage!r}: choose from {sorted(STORAGES)}'
            raise BagError(msg)
        self.path = Path(path)
        self.storage = storage
        used, store = typestore_for_distro(distro)
        if used != distro:
            msg = f'no rosbags type store for ROS 2 distro {distro!r}'
            raise BagError(msg)
        self.distro = distro
        self.typestore = typestore if typestore is not None else store
        self._writer: Writer | None = None
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}

    def open(self) -> None:
        """Create the bag folder and its storage file."""
        if self._writer is not None:
            msg = f'bag {str(self.path)!r} is already open'
            raise BagError(msg)
        if self.path.exists():
            msg = f'bag {str(self.path)!r} exists already; not overwriting it'
            raise BagError(msg)
        try:
            writer = Writer(self.path, version=9, storage_plugin=STORAGES[self.storage])
            writer.open()
        except Exception as err:  # WriterError, OSError
            msg = f'cannot create bag {str(self.path)!r}: {err}'
            raise BagError(msg) from None
        self._writer = writer

    def _check_open(self) -> Writer:
        if self._writer is None:
            msg = f'bag {str(self.path)!r} is not open'
            raise BagError(msg)
        return self._writer

    def has_topic(self, name: str) -> bool:
        """Whether `add_topic` was called for `name`."""
        return name in self._connections

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type of every added topic."""
        return {name: c.msgtype for name, c in self._connections.items()}

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self.counts.values())

    def add_topic(
        self,
        name: str,
        msgtype: str,
        *,
        qos: Qos | Sequence[Qos] | None = None,
        typestore: Typestore | None = None,
        msgdef: str | None = None,
        type_hash: str | None = None,
    ) -> None:
        """Declare a topic: its type, its offered QoS profile(s), its message definition.

        The definition comes from `msgdef` + `type_hash` (RIHS01) when both are given, else
        from `typestore` (default: the writer's distro store); a type found in neither is a
        BagError, so a bag never holds messages nobody can decode.
        """
        writer = self._check_open()
        if name in self._connections:
            msg = f'topic {name!r} was already added to bag {self.path.name}'
            raise BagError(msg)
        profiles = [DEFAULT_QOS] if qos is None else [qos] if isinstance(qos, Qos) else list(qos)
        store = typestore if typestore is not None else self.typestore
        if msgdef is None or type_hash is None:
            if msgtype not in store.fielddefs:
                msg = (
                    f'cannot record {name!r}: type {msgtype!r} is not in the ROS 2 {self.distro} '
                    'type store and no definition was given'
                )
                raise BagError(msg)
            kwargs: dict[str, Any] = {'typestore': store}
        else:
            kwargs = {'msgdef': msgdef, 'rihs01': type_hash}
        try:
            connection = writer.add_connection(
                name, msgtype, offered_qos_profiles=profiles, **kwargs
            )
        except Exception as err:  # WriterError, TypesysError
            msg = f'cannot add topic {name!r} ({msgtype}) to bag {self.path.name}: {err}'
            raise BagError(msg) from None
        self._connections[name] = connection
        self.counts[name] = 0

    def write(self, topic: str, timestamp_ns: int, rawdata: bytes | memoryview) -> None:
        """Store one serialized (CDR) message of an added topic at its log time."""
        writer = self._writer
        connection = self._connections.get(topic)
        if writer is None or connection is None:
            self._check_open()
            msg = f'topic {topic!r} was not added to bag {self.path.name}'
            raise BagError(msg)
        writer.write(connection, timestamp_ns, rawdata)
        self.counts[topic] += 1

    def set_custom_data(self, key: str, value: str) -> None:
        """Store `key: value` in the metadata's `custom_data` (rosbag2's string map) at close."""
        writer = self._check_open()
        if not isinstance(key, str) or not isinstance(value, str):
            msg = f'custom_data maps strings to strings, got {key!r}: {value!r}'
            raise BagError(msg)
        writer.set_custom_data(key, value)

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml; safe to call twice."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        distro = self.distro
        try:
            close_naming_distro(writer, distro, lambda text: _with_distro(text, distro).strip())
            meta = self.path / 'metadata.yaml'
            write_text_atomic(meta, _with_distro(meta.read_text('utf8'), distro))
        except Exception as err:
            msg = f'cannot finish bag {str(self.path)!r}: {err}'
            raise BagError(msg) from None

    def __enter__(self) -> BagWriter:
        """Open when entering the context."""
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        """Close even after an error, so what was written stays readable."""
        self.close()
