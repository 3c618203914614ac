"""Files every layer reads and writes: atomic writes (a crash never leaves a broken file) and
JSON reads whose errors say what is wrong; one helper each for every layer."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ['read_json', 'write_atomic', 'write_text_atomic']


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


def read_json(path: str | os.PathLike[str], *, what: str,
              error: Callable[[str], Exception]) -> Any:
    """The JSON document in the file `what` (e.g. 'map file') at `path`; `error(message)` is
    raised when it is missing, unreadable, empty, not valid JSON, or beyond what Python's json
    reads (nested too deeply, an integer of over 4300 digits), the message naming the path
    and what is wrong."""
    try:
        text = Path(path).read_text(encoding='utf-8')
    except FileNotFoundError:
        raise error(f'{path}: no such {what}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f'{path}: cannot read {what}: {exc}') from None
    if not text.strip():
        raise error(f'{path}: the {what} is empty')
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f'{path}: not valid JSON (truncated or corrupt?): {exc.msg} '
                    f'at line {exc.lineno} column {exc.colno}') from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise error(f'{path}: not a usable JSON {what}: {exc}') from None
    except RecursionError:
        raise error(f'{path}: not a usable JSON {what}: nested too deeply') from None
