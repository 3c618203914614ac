"""A whole MCAP bag's messages in one pass, in the order rosbags yields them: a fast replay.

rosbags reads an MCAP chunk through a BytesIO per record and makes a tuple per message of
every topic, and its heap merge compares them; a replay needs the bytes of a few topics
and only the count of the rest (/clock is half of a simulated bag). `read_batch` reads each
chunk rosbags would read, checks and decompresses it with rosbags' own `decompress` (size
and CRC), walks its records with `struct` on the chunk's bytes, counts every message and
keeps the bytes of the wanted topics only. The order is rosbags' (`McapReader.messages`):
by log time, ties by the chunk's offset in the file, then by the order within the chunk
(its stable sort); a message outside its chunk's listed time span is dropped, as rosbags
drops it.

It declines (returns None, and the caller reads the bag the plain way, whose errors are
the usual ones) for anything it does not read exactly as rosbags does: a bag that is not
one MCAP file with a chunk index, compressed messages or files, a record that does not
fit, and a bag whose chunks hold more than `MAX_BYTES` (everything is checked and read
before the first message is handed over, so a damaged bag is never half replayed here).
"""

from __future__ import annotations

import struct
from collections.abc import Collection
from typing import Any, Final, NamedTuple

from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.storage_mcap import McapReader, decompress

__all__ = ['MAX_BYTES', 'Batch', 'read_batch']

#: The most chunk bytes (uncompressed) read whole; a larger bag streams the plain way.
MAX_BYTES: Final = 256 * 1024 * 1024

_RECORD: Final = struct.Struct('<BQ')  # opcode, length
_MESSAGE: Final = struct.Struct('<HIQ')  # channel id, sequence, log time
_CRC: Final = struct.Struct('<I')


class Batch(NamedTuple):
    """A bag read whole: per topic the messages read (every topic), and the wanted topics'
    messages as (log time ns, topic, CDR bytes) in rosbags' order."""

    counts: dict[str, int]
    messages: list[tuple[int, str, bytes]]


class _Decline(Exception):
    """Internal: the batch reader cannot read this bag as rosbags would."""


def read_batch(reader: Any, connections: Collection[Any], wanted: Collection[str]
               ) -> Batch | None:
    """The messages of `connections` (rosbags Connections of the bag's `reader`, a rosbags
    `Reader`), the bytes of those whose topic is in `wanted`; None: read the plain way."""
    try:
        return _read(reader, connections, wanted)
    except (_Decline, ReaderError, OSError, ValueError, struct.error, IndexError, KeyError):
        return None  # ReaderError: rosbags' decompress (size, CRC); the rest: a damaged file


def _storage(reader: Any) -> McapReader:
    """The one MCAP storage of a rosbags Reader, uncompressed; else _Decline."""
    storage = getattr(reader, 'storage', None)
    if isinstance(storage, McapReader):
        return storage
    storages = getattr(storage, 'storages', None)
    metadata = getattr(storage, 'metadata', None)
    if not storages or len(storages) != 1 or metadata is None or metadata.compression_mode:
        raise _Decline('not one uncompressed MCAP file')
    mcap = storages[0]
    if not isinstance(mcap, McapReader):
        raise _Decline('not MCAP')
    return mcap


def _channels(storage: McapReader, connections: Collection[Any]) -> dict[int, str]:
    """MCAP channel id -> topic, for the channels rosbags maps to `connections` (its
    DirectoryReader's rule: same topic, type, extension, and digest when both have one)."""
    out: dict[int, str] = {}
    for x in storage.connections:
        for y in connections:
            if y.topic == x.topic and y.msgtype == x.msgtype and y.ext == x.ext and (
                    not x.digest or not y.digest or y.digest == x.digest):
                out[x.id] = y.topic
                break
    return out


def _read(reader: Any, connections: Collection[Any], wanted: Collection[str]) -> Batch:
    storage = _storage(reader)
    chunks = list(storage.chunks)
    if not chunks or storage.bio is None:
        raise _Decline('no chunk index')
    channels = _channels(storage, connections)
    keep = {cid for cid, topic in channels.items() if topic in wanted}
    chunks = [c for c in chunks if any(c.channel_count.get(cid, 0) for cid in channels)]
    if len({c.chunk_start_offset for c in chunks}) != len(chunks):
        raise _Decline('a chunk indexed twice')
    if sum(c.uncompressed_size for c in chunks) > MAX_BYTES:
        raise _Decline('too large to read whole')
    counts = dict.fromkeys(channels.values(), 0)
    per_channel = dict.fromkeys(channels, 0)
    found: list[tuple[int, int, int, int, bytes]] = []
    bio = storage.bio
    unpack_record = _RECORD.unpack_from
    unpack_message = _MESSAGE.unpack_from
    for chunk in sorted(chunks, key=lambda c: c.chunk_start_offset):
        bio.seek(chunk.chunk_start_offset + 9 + 24)
        head = bio.read(4)
        if len(head) != 4:
            raise _Decline('truncated chunk')
        (crc,) = _CRC.unpack(head)
        bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
        data = bio.read(chunk.compressed_size)
        if len(data) != chunk.compressed_size:
            raise _Decline('truncated chunk')
        raw = decompress(data, chunk.compression, chunk.uncompressed_size, crc)
        start, stop = chunk.message_start_time, chunk.message_end_time + 1
        offset = chunk.chunk_start_offset
        pos, end, index = 0, len(raw), 0
        while pos < end:
            op, size = unpack_record(raw, pos)
            body = pos + 9
            pos = body + size
            if pos > end:
                raise _Decline('a record runs past its chunk')
            if op != 0x05:
                continue
            if size < 22:
                raise _Decline('short message record')
            cid, _, log_time = unpack_message(raw, body)
            if cid not in channels or not start <= log_time < stop:
                continue
            per_channel[cid] += 1
            if cid in keep:
                found.append((log_time, offset, index, cid, raw[body + 22:pos]))
                index += 1
    for cid, n in per_channel.items():
        counts[channels[cid]] += n
    found.sort(key=lambda m: m[:3])
    return Batch(counts, [(t, channels[cid], data) for t, _, _, cid, data in found])
