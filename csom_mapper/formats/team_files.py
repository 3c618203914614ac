"""The team radio's files: a robot's (or base's) boot epoch, the team key, the base's
autosave and the link schedule of a rendezvous (csom_mapper/core/team_link.py and
team_radio.py hold the protocol; this module only reads and writes).

- Boot epoch: a text file holding one integer. `next_boot_epoch` reads it (0 when missing),
  adds one, writes it atomically (fsync'd, os.replace) and only then returns it: a robot
  that crashes right after still never reuses an epoch, so its (epoch, sequence) numbers
  are never used twice.
- Team key: the raw bytes of a file (at least 16: an HMAC-SHA256 key shorter than that is
  guessable).
- Base autosave: JSON (`DeltaReceiver.to_dict`, and under `decisions` the operator's
  decisions, `TeamDecisions.to_dict`), written atomically.
- Link schedule: YAML or JSON, `{robots: {name: [[start_s, end_s], ...]}}`, each robot's
  up intervals sorted.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

import yaml

from csom_mapper.core.errors import CsomError
from csom_mapper.core.team_decisions import TeamDecisions
from csom_mapper.core.team_delta import DeltaError
from csom_mapper.core.team_link import DeltaReceiver
from csom_mapper.core.team_radio import check_schedule
from csom_mapper.formats.io import read_json, write_text_atomic

__all__ = ['MIN_KEY_BYTES', 'TeamFileError', 'load_base', 'load_base_decisions', 'next_boot_epoch',
           'read_link_schedule', 'read_team_key', 'save_base']

#: The shortest team key accepted (bytes).
MIN_KEY_BYTES = 16


class TeamFileError(CsomError):
    """A team file that cannot be read or written; the message names it and says why."""


def next_boot_epoch(path: str | os.PathLike[str], *, make_folder: bool = False) -> int:
    """The epoch of this boot: the file's number plus one (0 without a file), saved first
    (`make_folder`: its folder made if missing, as a node's first start wants)."""
    p = Path(path)
    if make_folder:
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TeamFileError(f'{p}: cannot make its folder: {exc}') from None
    previous = -1
    if p.exists():
        try:
            text = p.read_text(encoding='utf-8').strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise TeamFileError(f'{p}: cannot read the boot epoch: {exc}') from None
        if not (text.isascii() and text.isdigit()) or int(text) >= 2 ** 32 - 1:
            raise TeamFileError(f'{p}: the boot epoch file must hold one integer below '
                                f'2**32 - 1, got {text[:40]!r}')
        previous = int(text)
    epoch = previous + 1
    try:
        write_text_atomic(p, f'{epoch}\n')
    except OSError as exc:
        raise TeamFileError(f'{p}: cannot save the boot epoch: {exc}') from None
    return epoch


def read_team_key(path: str | os.PathLike[str]) -> bytes:
    """The team key: the file's bytes (at least MIN_KEY_BYTES)."""
    try:
        key = Path(path).read_bytes()
    except OSError as exc:
        raise TeamFileError(f'{path}: cannot read the team key: {exc}') from None
    if len(key) < MIN_KEY_BYTES:
        raise TeamFileError(f'{path}: a team key of {len(key)} bytes; at least '
                            f'{MIN_KEY_BYTES} (e.g. head -c 32 /dev/urandom > {path})')
    return key


def save_base(path: str | os.PathLike[str], base: DeltaReceiver,
              decisions: TeamDecisions | None = None) -> Path:
    """Autosave the base's state, and the operator's `decisions` with it, atomically (a crash
    leaves the old file or the new one)."""
    d = base.to_dict()
    if decisions is not None:
        d['decisions'] = decisions.to_dict()
    text = json.dumps(d, indent=1, allow_nan=False) + '\n'
    try:
        return write_text_atomic(path, text)
    except OSError as exc:
        raise TeamFileError(f'{path}: cannot autosave the base: {exc}') from None


def load_base(path: str | os.PathLike[str], team: Iterable[str], *, key: bytes | None = None,
              base_epoch: int = 0) -> DeltaReceiver:
    """A base restored from its autosave, with this boot's `base_epoch` (greater than the
    saved one's, or its robots ignore its acks as old: next_boot_epoch)."""
    return load_base_decisions(path, team, key=key, base_epoch=base_epoch)[0]


def load_base_decisions(path: str | os.PathLike[str], team: Iterable[str], *,
                        key: bytes | None = None,
                        base_epoch: int = 0) -> tuple[DeltaReceiver, TeamDecisions]:
    """`load_base`, and the operator's decisions the autosave holds (none in an autosave
    written without them)."""
    d = read_json(path, what='team base autosave', error=TeamFileError)
    try:
        base = DeltaReceiver.from_dict(d, team, key=key, base_epoch=base_epoch)
        decisions = (TeamDecisions.from_dict(d['decisions']) if 'decisions' in d
                     else TeamDecisions())
    except (DeltaError, ValueError) as exc:
        raise TeamFileError(f'{path}: {exc}') from None
    return base, decisions


def read_link_schedule(path: str | os.PathLike[str]) -> dict[str, tuple[tuple[float, float], ...]]:
    """The link schedule file (module docstring) as Relay's LinkModel takes it."""
    try:
        d = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise TeamFileError(f'{path}: cannot read the link schedule: {exc}') from None
    if not isinstance(d, dict) or set(d) != {'robots'} or not isinstance(d['robots'], dict):
        raise TeamFileError(f'{path}: a link schedule is {{robots: {{name: [[start, end], '
                            '...]}}}}')
    try:
        return check_schedule(d['robots'])
    except ValueError as exc:
        raise TeamFileError(f'{path}: {exc}') from None
