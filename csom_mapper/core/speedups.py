"""The map's compiled hot paths (module csom_mapper.core._speedups, built from _speedups.c by
setup.py): whether they are used.

They are optional: without a C compiler at install the build goes on, and the pure-Python
code they stand for serves, giving the same maps bit for bit, slower (`csom bench core`).
CSOM_SPEEDUPS=off chooses the Python code where the compiled code is built (to check the
two against each other, or to debug); the tests hold both to the same results.
"""

from __future__ import annotations

import os
from types import ModuleType

__all__ = ['BACKEND', 'compiled']


def _load() -> ModuleType | None:
    wanted = os.environ.get('CSOM_SPEEDUPS', 'on')
    if wanted not in ('on', 'off'):
        raise ValueError(f"CSOM_SPEEDUPS must be 'on' or 'off', not {wanted!r}")
    if wanted == 'off':
        return None
    try:  # here, not at the top: CSOM_SPEEDUPS=off leaves the compiled module unloaded
        from csom_mapper.core import _speedups
    except ImportError:  # not built: the Python code serves
        return None
    return _speedups


#: The compiled module, or None when the Python code serves.
compiled: ModuleType | None = _load()
#: 'compiled' or 'python' (`csom bench core` prints it).
BACKEND = 'python' if compiled is None else 'compiled'
