"""The compiled hot paths (csom_mapper/core/_speedups.c) make the maps the Python code makes,
bit for bit: a simulated run replayed both ways (CSOM_SPEEDUPS=on and off, real processes),
and the bench's streams with walls seen beside them, in one process."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

from csom_mapper.cli.bench import BENCH_PARAMS, build_map, make_drive_stream, make_stream
from csom_mapper.core import som as som_module
from csom_mapper.core import speedups
from csom_mapper.core.evidence_grid import PyEvidenceGrid
from csom_mapper.core.som import ConstructiveSOM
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
    monkeypatch.setattr(som_module, 'EvidenceGrid', PyEvidenceGrid)
    monkeypatch.setattr(speedups, 'compiled', None)
    som = ConstructiveSOM()
    assert type(som._grid) is PyEvidenceGrid and not som._index[som_module._WP]._compiled
    python = _stream_map(stream_of, 1000)
    doc = json.loads(compiled)
    assert doc['obstacles'] and doc['swept']
    assert doc['state']['refuted_edges'] > 0 or stream_of != 'bench'
    assert compiled == python
