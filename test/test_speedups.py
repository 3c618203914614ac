"""The compiled hot paths (the core's modules compiled by Cython from their own source,
setup.py) make the maps the Python code makes, bit for bit: a simulated run replayed both ways
(CSOM_SPEEDUPS=on and off, real processes), and the bench's streams with walls seen beside
them. The compiled modules are their .py's: the same names, classes, methods and signatures;
and the grid is the Grid protocol's."""

from __future__ import annotations

import gc
import inspect
import json
import os
import subprocess
import sys
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

from csom_mapper.core import evidence_grid, speedups
from csom_mapper.core.evidence_grid import EvidenceGrid, Grid
from csom_mapper.core.learning import Learner
from csom_mapper.core.linking import Linker
from csom_mapper.core.node_store import NodeStore
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.pipeline.simulate import SimulateOptions, simulate


def _compiled() -> None:
    """Fail (not skip) where the core is not compiled: test_evidence_grid's
    test_the_compiled_code_is_built says why it must be."""
    if speedups.BACKEND != 'compiled':
        pytest.fail('the core is not compiled (test_evidence_grid: '
                    'test_the_compiled_code_is_built says why)')


def _replay(run: Path, out: Path, setting: str) -> bytes:
    """`csom replay RUN --out OUT` with CSOM_SPEEDUPS=setting; the map file's bytes."""
    done = subprocess.run([sys.executable, '-m', 'csom_mapper.cli', 'replay', str(run), '--out',
                           str(out)], env={**os.environ, 'CSOM_SPEEDUPS': setting},
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return (out / 'map.json').read_bytes()


def test_a_replayed_run_maps_the_same_compiled_and_in_python(tmp_path: Path) -> None:
    """A 40 s paper-world run: the same map file, byte for byte, whichever code ran; the run
    holds walls, swept cells and refuted edges, so every rule of the grid was at work."""
    _compiled()
    run = tmp_path / 'run'
    simulate(run, SimulateOptions(duration=40.0, seed=1))
    compiled = _replay(run, tmp_path / 'on', 'on')
    python = _replay(run, tmp_path / 'off', 'off')
    m = json.loads(compiled)
    assert m['obstacles'] and m['swept'] and len(m['nodes']) > 20
    assert compiled == python


#: The bench's map of 1,000 nodes fed one of its streams, with walls seen beside the robot
#: every tenth observation (the bench itself sees none); the map file's bytes on stdout.
STREAM_MAP = """
import random, sys
from csom_mapper.benchmarks.core import BENCH_PARAMS, build_map, make_drive_stream, make_stream
from csom_mapper.core import speedups
from csom_mapper.formats.mapfile import encode_map, som_to_dict
som = build_map(1000, BENCH_PARAMS)
make = make_stream if sys.argv[1] == 'bench' else make_drive_stream
rnd = random.Random(7)
for k, obs in enumerate(make(3000, 11)):
    som.observe(obs)
    if k % 10 == 0:
        x, y = obs.position[0], obs.position[1]
        som.see_obstacles([(x + rnd.uniform(-1.5, 1.5), y + rnd.uniform(-1.5, 1.5))
                           for _ in range(4)])
print(speedups.BACKEND)
sys.stdout.write(encode_map(som_to_dict(som)).decode())
"""


def _stream_map(stream_of: str, setting: str) -> tuple[str, bytes]:
    """STREAM_MAP in a process of its own with CSOM_SPEEDUPS=setting: the form that ran, and
    the map's bytes."""
    done = subprocess.run([sys.executable, '-c', STREAM_MAP, stream_of],
                          env={**os.environ, 'CSOM_SPEEDUPS': setting}, capture_output=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    backend, _, doc = done.stdout.partition(b'\n')
    return backend.decode(), doc


@pytest.mark.parametrize('stream_of', ['bench', '3 cm steps'])
def test_the_bench_streams_map_the_same_compiled_and_in_python(stream_of: str) -> None:
    """`csom bench core`'s streams on a 1,000-node map: the same map, byte for byte."""
    _compiled()
    backend, compiled = _stream_map(stream_of, 'on')
    assert backend == 'compiled'
    backend, python = _stream_map(stream_of, 'off')
    assert backend == 'python'
    doc = json.loads(compiled)
    assert doc['obstacles'] and doc['swept']
    assert doc['state']['refuted_edges'] > 0 or stream_of != 'bench'
    assert compiled == python


def _compiled_calls() -> dict[str, Callable[[], object]]:
    """Each compiled entry point on a small grid, index and store, called the same way again
    and again (every branch that makes Python objects: fresh keys, walks, hypot's fallback, a
    re-filing that moves a node out of its cell and back, the vicinity's moves)."""
    grid = EvidenceGrid(0.05, 0.1)
    for k in range(50):
        grid.sweep(k * 0.03, 0.0, (k + 1) * 0.03, 0.01)
    grid.add_hits([(0.5, 0.3), (0.7, -0.3)])
    store = NodeStore(CsomParams(), 'map', None)
    for x, y in ((1.0, 0.0), (1.5, 0.2), (0.4, 0.1)):
        store.add_node(NodeClass.WAYPOINT, x, y, 0.0, hits=1, confidence=1.0, fixed=False)
    for v in (1, 2, 3):
        store.add_evidence(0, v, 5)
    store.grid = grid
    xs, ys, adj = store.xs, store.ys, store.adjacency
    index = store.indexes[NodeClass.WAYPOINT]
    learner = Learner(store, Linker(store), None)  # type: ignore[arg-type]
    pts = [(0.3, 0.0, 0.0), (0.6, 0.01, 0.0)]

    def refile() -> None:
        for x in (0.6, 0.4):
            xs[3] = x
            index.move(3)

    def vicinity() -> None:
        xs[1:] = [1.0, 1.5, 0.4]
        for i in (1, 2, 3):
            index.move(i)
        learner._update_vicinity(0, NodeClass.WAYPOINT, 0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.3)

    return {
        'sweep': lambda: grid.sweep(0.1, 0.0, 0.9, 0.02),
        'add_hits': lambda: grid.add_hits([(0.5, 0.3), (3.0, 3.0)]),
        'blocked': lambda: grid.blocked(0.0, 0.0, 1.4, 0.01, swept=True, inner=True),
        'blocked near a whole step': lambda: grid.blocked(0.0, 0.0, 0.3, 0.4, swept=True),
        'blocked, margin': lambda: grid.blocked(0.0, 0.0, 1.4, 0.5, swept=False, margin=True),
        'moves_inside': lambda: grid.moves_inside(0.0, 0.0, 0.2, 0.0, xs, ys, adj[0]),
        'clear_way': lambda: grid.clear_way(0.0, 0.0, 1.0, 0.0, pts, 0, 2, 0.01, True, True),
        'sight_clear': lambda: grid.sight_clear(0.0, 0.0, 1.0, 0.3, 0.15, True),
        'crosses': lambda: grid.crosses(0.0, 0.0, 1.0, 0.3, {123, 456}),
        'obstacles': grid.obstacles,
        'swept_cells': grid.swept_cells,
        'n_swept': grid.n_swept,
        'within': lambda: index.within(0.9, 0.1, 0.0),
        'refile': refile,
        'vicinity': vicinity,
    }


@pytest.mark.slow
def test_the_compiled_calls_keep_no_memory() -> None:
    """20,000 more of the same call leave Python's traced memory where it was (a reference
    leaked a call, one int, would be 560 kB): no compiled entry point keeps what it made."""
    _compiled()
    tracemalloc.start()
    try:
        grown = {}
        for name, call in _compiled_calls().items():
            for _ in range(2_000):
                call()
            gc.collect()
            before = tracemalloc.get_traced_memory()[0]
            for _ in range(20_000):
                call()
            gc.collect()
            grown[name] = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert all(b < 16_384 for b in grown.values()), grown


# ------------------------------------------------------------------ the interface


def _arguments(item: object) -> str:
    """A callable's arguments, name and kind (its types are the .pxd's where compiled), or
    'attribute'."""
    try:
        found = inspect.signature(item)  # type: ignore[arg-type]
    except (TypeError, ValueError):  # an attribute, not a callable
        return 'attribute'
    return ', '.join(f'{p.kind.name} {p.name}' for p in found.parameters.values())


def _interface(module: ModuleType) -> dict[str, str]:
    """The module's own public functions and classes, and each class's methods and
    attributes, with their arguments (__init__ left out: a compiled class's shows none)."""
    out = {}
    for name, value in vars(module).items():
        if name.startswith('__') or getattr(value, '__module__', None) != module.__name__:
            continue
        if inspect.isclass(value):
            out[name] = 'class'
            for member, item in vars(value).items():
                if not member.startswith('__'):
                    out[f'{name}.{member}'] = _arguments(item)
        elif callable(value):
            out[name] = _arguments(value)
    return out


@pytest.mark.parametrize('name', speedups.COMPILED)
def test_a_compiled_module_is_its_python_source(name: str) -> None:
    """Each compiled module holds what its .py holds, public name for public name, and each
    function and method takes the same arguments: the compiled code is the Python code, not
    a twin of it. (Private helpers the .pxd makes C functions are not Python-visible there.)"""
    _compiled()
    compiled = sys.modules[f'csom_mapper.core.{name}']
    assert speedups.is_compiled(compiled)
    python = speedups.python_module(name)
    assert not speedups.is_compiled(python)
    ours, theirs = _interface(compiled), _interface(python)
    public = {k: v for k, v in theirs.items()
              if not any(part.startswith('_') and not part.startswith('__')
                         for part in k.split('.'))}
    assert {k: ours.get(k) for k in public} == public


@pytest.mark.parametrize('name', speedups.COMPILED)
def test_the_compiled_modules_are_built_from_the_source_as_it_is(name: str) -> None:
    """A compiled module beside its .py (an editable install, a checkout) is newer than the
    .py and the .pxd it was built from: an edit without a rebuild (make does it; or python
    setup.py build_ext --inplace) would leave the old code running under the new source."""
    _compiled()
    module = sys.modules[f'csom_mapper.core.{name}']
    built = Path(module.__file__ or '')
    for source in (built.with_name(f'{name}.py'), built.with_name(f'{name}.pxd')):
        if source.exists():
            assert built.stat().st_mtime >= source.stat().st_mtime, \
                f'{built.name} is older than {source.name}: rebuild (make, or python setup.py ' \
                f'build_ext --inplace)'


def test_the_grid_is_the_grid_protocol() -> None:
    """EvidenceGrid, compiled or not, has every member the Grid protocol names (the map's
    other parts call no other), and the protocol names no member it lacks."""
    protocol = {m for m in vars(Grid) if not m.startswith('_')} | {'__bool__'}
    protocol |= set(Grid.__annotations__)
    for form in (EvidenceGrid, speedups.python_module('evidence_grid').EvidenceGrid):
        grid = form(0.05, 0.1)
        assert all(hasattr(grid, m) for m in protocol), form
    assert evidence_grid.EvidenceGrid is EvidenceGrid
