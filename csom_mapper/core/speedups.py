"""Which form of the map's hot paths runs: compiled or Python.

The modules of `COMPILED` (the evidence grid, the spatial index, the node store and the
learning step) are one Python source each, which setup.py compiles with Cython where it can
(their C types are in the .pxd beside each; docs/decisions.md says why Cython). Built, the
compiled module is the one imported; without Cython or a C compiler at install the .py
serves, the same maps bit for bit, slower (`csom bench core`). CSOM_SPEEDUPS=off imports the
.py even where the compiled modules are built (to check the two against each other, or to
debug in Python); it must be set before the core is imported, and csom_mapper.core imports
this module first. The tests hold both forms to the same results."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from collections.abc import Sequence
from importlib.machinery import ModuleSpec
from pathlib import Path
from types import ModuleType

__all__ = ['BACKEND', 'COMPILED', 'is_compiled', 'python_module']

#: The core's modules setup.py compiles (csom_mapper/core/<name>.py).
COMPILED = ('evidence_grid', 'spatial_index', 'node_store', 'learning')
_HERE = Path(__file__).resolve().parent
_PACKAGE = __name__.rpartition('.')[0]


def _wanted() -> str:
    wanted = os.environ.get('CSOM_SPEEDUPS', 'on')
    if wanted not in ('on', 'off'):
        raise ValueError(f"CSOM_SPEEDUPS must be 'on' or 'off', not {wanted!r}")
    return wanted


class _PythonSource:
    """A finder that imports the .py of the compiled modules (CSOM_SPEEDUPS=off)."""

    names = frozenset(f'{_PACKAGE}.{name}' for name in COMPILED)

    def find_spec(self, name: str, path: Sequence[str] | None = None,
                  target: ModuleType | None = None) -> ModuleSpec | None:
        """The spec of the module's .py, for the compiled modules only."""
        if name not in self.names:
            return None
        return importlib.util.spec_from_file_location(name, _HERE / f'{name.rpartition(".")[2]}.py')


def is_compiled(module: ModuleType) -> bool:
    """The module was loaded from a compiled extension, not from its .py."""
    origin = getattr(module, '__file__', None) or ''
    return origin.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES))


def python_module(name: str) -> ModuleType:
    """A fresh module of csom_mapper/core/<name>.py run as Python, under a name of its own
    (`<package>.<name>_python`), whatever is built: what the tests hold the compiled one to."""
    spec = importlib.util.spec_from_file_location(f'{_PACKAGE}.{name}_python', _HERE / f'{name}.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


if _wanted() == 'off' and not any(isinstance(f, _PythonSource) for f in sys.meta_path):
    sys.meta_path.insert(0, _PythonSource())

# the core's other modules import these, so `BACKEND` says what they got
from csom_mapper.core import evidence_grid, learning, node_store, spatial_index  # noqa: E402

#: 'compiled' when every module of COMPILED runs compiled, else 'python' (`csom bench core`
#: prints it).
BACKEND = 'compiled' if all(map(is_compiled, (evidence_grid, spatial_index, node_store,
                                               learning))) else 'python'
