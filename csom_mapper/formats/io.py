"""Writing files so that a crash never leaves a broken one: one helper for every layer."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ['write_atomic', 'write_text_atomic']


def write_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` atomically: a temporary file in the same folder, fsync'd, then
    os.replace'd over the target and the folder fsync'd. A crash leaves the old file or the
    new one, never a broken one. FileNotFoundError when the folder does not exist."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path('.')
    if not folder.is_dir():
        raise FileNotFoundError(f'{target}: cannot save, folder {folder} does not exist')
    try:  # keep an existing file's permissions; a new one gets rw-r--r-- (mkstemp: rw-------)
        mode = target.stat().st_mode & 0o777
    except OSError:
        mode = 0o644
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f'.{target.name}.', suffix='.tmp')
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, 'wb') as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):  # the rename itself durable; not on every platform
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    return target


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """`write_atomic` of UTF-8 text."""
    return write_atomic(path, text.encode('utf-8'))
