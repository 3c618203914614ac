"""The compiled hot paths (csom_mapper/core/_speedups.c) make the maps the Python code makes,
bit for bit: a simulated run replayed both ways (CSOM_SPEEDUPS=on and off, real processes),
and the bench's streams with walls seen beside them, in one process. Their interface is the
one _speedups.pyi declares, and the grid's half of it is the Grid protocol's."""

from __future__ import annotations

import ast
import gc
import json
import os
import random
import subprocess
import sys
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import pytest

from csom_mapper.benchmarks.core import BENCH_PARAMS, build_map, make_drive_stream, make_stream
from csom_mapper.core import evidence_grid, node_store, speedups
from csom_mapper.core.evidence_grid import CompiledEvidenceGrid, PyEvidenceGrid
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.spatial_index import GridIndex
from csom_mapper.formats.mapfile import encode_map, som_to_dict
from csom_mapper.pipeline.simulate import SimulateOptions, simulate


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
    if speedups.compiled is None:
        pytest.fail('the compiled code is not built (test_evidence_grid: '
                    'test_the_compiled_code_is_built says why)')
    run = tmp_path / 'run'
    simulate(run, SimulateOptions(duration=40.0, seed=1))
    compiled = _replay(run, tmp_path / 'on', 'on')
    python = _replay(run, tmp_path / 'off', 'off')
    m = json.loads(compiled)
    assert m['obstacles'] and m['swept'] and len(m['nodes']) > 20
    assert compiled == python


def _stream_map(stream_of: str, size: int) -> bytes:
    """The bench's map of `size` nodes fed its stream, with walls seen beside the robot every
    tenth observation (the bench itself sees none); the map's bytes."""
    som = build_map(size, BENCH_PARAMS)
    make = make_stream if stream_of == 'bench' else make_drive_stream
    rnd = random.Random(7)
    for k, obs in enumerate(make(3000, 11)):
        som.observe(obs)
        if k % 10 == 0:
            x, y = obs.position[0], obs.position[1]
            som.see_obstacles([(x + rnd.uniform(-1.5, 1.5), y + rnd.uniform(-1.5, 1.5))
                               for _ in range(4)])
    return encode_map(som_to_dict(som))


@pytest.mark.parametrize('stream_of', ['bench', '3 cm steps'])
def test_the_bench_streams_map_the_same_compiled_and_in_python(
        stream_of: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """`csom bench core`'s streams on a 1,000-node map: the same map, byte for byte."""
    if speedups.compiled is None:
        pytest.fail('the compiled code is not built')
    compiled = _stream_map(stream_of, 1000)
    monkeypatch.setattr(node_store, 'EvidenceGrid', PyEvidenceGrid)
    monkeypatch.setattr(speedups, 'compiled', None)
    som = ConstructiveSOM()
    store = som._store
    assert type(store.grid) is PyEvidenceGrid and not store.indexes[NodeClass.WAYPOINT]._compiled
    python = _stream_map(stream_of, 1000)
    doc = json.loads(compiled)
    assert doc['obstacles'] and doc['swept']
    assert doc['state']['refuted_edges'] > 0 or stream_of != 'bench'
    assert compiled == python


def _compiled_calls() -> dict[str, Callable[[], object]]:
    """Each compiled entry point on a small grid and index, called the same way again and
    again (every branch that makes Python objects: fresh keys, walks, hypot's fallback, a
    re-filing that moves a node out of its cell and back, the vicinity's moves)."""
    assert CompiledEvidenceGrid is not None and speedups.compiled is not None
    grid = CompiledEvidenceGrid(0.05, 0.1)
    for k in range(50):
        grid.sweep(k * 0.03, 0.0, (k + 1) * 0.03, 0.01)
    grid.add_hits([(0.5, 0.3), (0.7, -0.3)])
    xs, ys, zs = [0.0, 1.0, 1.5, 0.4], [0.0, 0.0, 0.2, 0.1], [0.0] * 4
    adj = [{1: 1, 2: 1, 3: 1}, {0: 1}, {0: 1}, {0: 1}]
    index = GridIndex(0.5, xs, ys, zs)
    for i in range(4):
        index.insert(i)
    pts = [(0.3, 0.0, 0.0), (0.6, 0.01, 0.0)]
    kinds, fixed = [NodeClass.WAYPOINT] * 4, [False] * 4
    compiled = speedups.compiled
    step = compiled.Vicinity(xs, ys, zs, kinds, fixed, adj, NodeClass.WAYPOINT, index, grid, 1,
                             4.0)

    def refile() -> None:
        for x in (0.6, 0.4):
            xs[3] = x
            index.move(3)

    def vicinity() -> None:
        xs[1:] = [1.0, 1.5, 0.4]
        for i in (1, 2, 3):
            index.move(i)
        step.move(0, 0.3, 0.0, 0.0, 0.0, 0.05, 0.0, 0.0)

    def bind() -> None:
        compiled.Vicinity(xs, ys, zs, kinds, fixed, adj, NodeClass.WAYPOINT, index, grid, 1, 4.0)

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
        'within': lambda: index.within(0.9, 0.1, 0.0),
        'refile': refile,
        'vicinity': vicinity,
        'Vicinity()': bind,
    }


@pytest.mark.slow
def test_the_compiled_calls_keep_no_memory() -> None:
    """20,000 more of the same call leave Python's traced memory where it was (a reference
    leaked a call, one int, would be 560 kB): no compiled entry point keeps what it made."""
    if speedups.compiled is None:
        pytest.fail('the compiled code is not built')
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

STUB = Path(speedups.__file__).with_name('_speedups.pyi')


def _class(tree: ast.Module, name: str) -> ast.ClassDef:
    """The class `name` defined anywhere in a module (CompiledEvidenceGrid is under an `if`)."""
    found = [c for c in ast.walk(tree) if isinstance(c, ast.ClassDef) and c.name == name]
    assert len(found) == 1, name
    return found[0]


def _members(cls: ast.ClassDef) -> dict[str, str]:
    """A class's methods (name -> their signature as written) and annotated attributes
    (name -> their type), __init__ left out."""
    out = {}
    for item in cls.body:
        if isinstance(item, ast.FunctionDef) and item.name != '__init__':
            returns = '' if item.returns is None else ast.unparse(item.returns)
            out[item.name] = f'({ast.unparse(item.args)}) -> {returns}'
        elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            out[item.target.id] = ast.unparse(item.annotation)
    return out


def _public(members: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in members.items()
            if not k.startswith('_') or (k.startswith('__') and k.endswith('__'))}


def test_the_stub_and_the_grid_protocol_declare_the_same_grid() -> None:
    """The compiled grid is _speedups.pyi's Cells (in C) and CompiledEvidenceGrid's own
    methods (in Python, evidence_grid.py); together they are the Grid protocol the map
    uses, member for member, and what both declare they declare alike. A method one of them
    gains and the other lacks fails here."""
    stub = _public(_members(_class(ast.parse(STUB.read_text()), 'Cells')))
    grid_source = ast.parse(Path(evidence_grid.__file__).read_text())
    protocol = _members(_class(grid_source, 'Grid'))
    python_half = _public(_members(_class(grid_source, 'CompiledEvidenceGrid')))
    assert stub.keys().isdisjoint(python_half)  # each member lives in one half
    assert sorted(stub.keys() | python_half.keys()) == sorted(protocol)
    assert {**stub, **python_half} == protocol  # with the same arguments and types


def test_the_stub_declares_what_the_module_has() -> None:
    """_speedups.pyi names exactly the compiled module's functions, types and constants, and
    each type's methods and members: a C entry point added, renamed or dropped without the
    stub (or the other way round) fails here."""
    try:  # built or not, whatever CSOM_SPEEDUPS says
        from csom_mapper.core import _speedups as module
    except ImportError:
        pytest.fail('the compiled code is not built')
    stub = ast.parse(STUB.read_text())
    declared: dict[str, set[str]] = {}
    names = set()
    for item in stub.body:
        if isinstance(item, ast.ClassDef):
            names.add(item.name)
            declared[item.name] = set(_members(item)) | {'__init__'}
        elif isinstance(item, ast.FunctionDef):
            names.add(item.name)
        elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            names.add(item.target.id)
    assert names == {n for n in dir(module) if not n.startswith('__')}
    for name, members in declared.items():
        have = {n for n in vars(getattr(module, name)) if n not in ('__doc__', '__new__')}
        assert members == have, name
