"""The one thing the bags layer takes from rosbags outside its public API.

Naming the ROS 2 distro inside the storage file. rosbags' `Writer.close()` hands the
serialized metadata, with `ros_distro: rosbags` written into it, to its storage plugin,
which stores it in the file (the MCAP `rosbag2` metadata record, the sqlite3 `metadata`
table), and the sqlite3 plugin's `schema` table says 'rosbags' too. The Writer's public API
(`set_compression`, `set_custom_data`, `add_connection`, `write`, `close`) has no option for
the distro, and an MCAP file cannot be edited after closing without rewriting its summary
offsets. So the storage plugin's `close(version, metadata)` is wrapped for this one close:
the metadata is rewritten on its way in, and for sqlite3 the `schema` row is updated on the
plugin's cursor in the same transaction.

Checked against rosbags 0.11.9. test/test_library_compat.py fails when rosbags changes
underneath, and when it starts naming a distro of its own (then this module can go).
"""

from __future__ import annotations

from collections.abc import Callable

from rosbags.rosbag2 import StoragePlugin, Writer

from csom_mapper.bags.errors import BagError

__all__ = ['close_naming_distro']


def close_naming_distro(writer: Writer, distro: str, rewrite: Callable[[str], str]) -> None:
    """`writer.close()`, storing `rewrite(metadata)` in the file and `distro` in its schema.

    `rewrite` maps the serialized metadata rosbags stores to the text to store instead.
    """
    storage = writer.storage
    if storage is None:
        msg = f'bag {str(writer.path)!r} is not open'
        raise BagError(msg)
    close_storage = storage.close
    cursor = None
    if writer.storage_plugin == StoragePlugin.SQLITE3:
        # Looked up now, so a renamed attribute fails before anything is closed.
        cursor = storage.cursor  # type: ignore[attr-defined]

    def close(version: int, metadata: str) -> None:
        if cursor is not None:
            cursor.execute('UPDATE schema SET ros_distro = ?', (distro,))
        close_storage(version, rewrite(metadata))

    storage.close = close  # type: ignore[method-assign]  # no public option: see above
    writer.close()
