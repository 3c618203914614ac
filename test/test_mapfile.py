"""The map file: round trips, atomic save, and load errors that say what is wrong."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

import pytest

from csom_mapper import ConstructiveSOM, CsomParams, MapFileError, NodeClass, Observation
from csom_mapper.cli import synthetic
from csom_mapper.formats.mapfile import (
    SCHEMA_VERSION,
    load_som,
    save_som,
    som_from_dict,
    som_to_dict,
)


def sample_map() -> ConstructiveSOM:
    som = ConstructiveSOM(CsomParams(fix_hits=5), frame='odom', datum=(48.0, 11.0, 500.5))
    for obs in synthetic.synthetic_run(seed=3)[:400]:
        som.observe(obs)
    return som


def test_save_load_save_identical(tmp_path: Path) -> None:
    """save -> load -> save gives the identical bytes and the same map."""
    som = sample_map()
    first, second = tmp_path / 'a.json', tmp_path / 'b.json'
    save_som(som, first)
    loaded = load_som(first)
    save_som(loaded, second)
    assert first.read_bytes() == second.read_bytes()
    assert loaded.nodes == som.nodes and loaded.edges == som.edges
    assert (loaded.params, loaded.frame, loaded.datum) == (som.params, som.frame, som.datum)
    assert loaded.stats == som.stats
    d = json.loads(first.read_text())
    assert d['schema_version'] == SCHEMA_VERSION
    assert list(d) == ['schema', 'schema_version', 'frame', 'datum', 'params', 'state',
                       'nodes', 'edges', 'obstacles', 'trail', 'swept', 'victims']


def test_loaded_map_continues_like_the_original(tmp_path: Path) -> None:
    """A map saved mid-run and loaded learns the rest of the run exactly like the original."""
    run = synthetic.synthetic_run(seed=4)
    a = ConstructiveSOM()
    for obs in run[:300]:
        a.observe(obs)
    save_som(a, tmp_path / 'mid.json')
    b = load_som(tmp_path / 'mid.json')
    for obs in run[300:]:
        a.observe(obs)
        b.observe(obs)
    assert som_to_dict(a) == som_to_dict(b)


def test_save_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A failed write leaves the old file intact and no temporary file behind."""
    target = tmp_path / 'map.json'
    save_som(ConstructiveSOM(), target)
    old = target.read_bytes()

    def crash(src: Any, dst: Any) -> None:
        raise OSError('disk on fire')

    monkeypatch.setattr(os, 'replace', crash)
    with pytest.raises(OSError, match='disk on fire'):
        save_som(sample_map(), target)
    assert target.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ['map.json']


def test_save_into_missing_folder(tmp_path: Path) -> None:
    """Saving into a folder that does not exist says so."""
    with pytest.raises(MapFileError, match='does not exist'):
        save_som(ConstructiveSOM(), tmp_path / 'nope' / 'map.json')


def good_dict() -> dict[str, Any]:
    som = ConstructiveSOM()
    som.observe(Observation(NodeClass.WAYPOINT, (0.3, 0.0, 0.0)))
    som.observe(Observation(NodeClass.WAYPOINT, (0.6, 0.0, 0.0)))
    som.observe(Observation(NodeClass.VICTIM, (1.0, 0.0, 0.0), 0.8))
    return som_to_dict(som)


def set_path(d: dict[str, Any], path: list[Any], value: Any) -> dict[str, Any]:
    target: Any = d
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return d


@pytest.mark.parametrize(('path', 'value', 'match'), [
    (['schema_version'], 5, r'schema version 5 is not supported \(this version reads 1, 2, 3, '
                            r'4\)'),
    (['schema'], 'something', 'not a csom_mapper map file'),
    (['nodes'], KeyError, r'missing key\(s\): nodes'),
    (['colour'], 'red', r'unknown key\(s\): colour'),
    (['frame'], '', 'frame: must be a non-empty string'),
    (['datum'], {'latitude': 1.0}, 'datum: must be null or'),
    (['params', 'learning_rate'], 7.0, r'params: learning_rate must be a number in \(0, 1\]'),
    (['params', 'learnig_rate'], 0.1, r'params: unknown parameter\(s\) learnig_rate'),
    (['params', 'min_edge_evidence'], KeyError, r'params: missing parameter\(s\) min_edge_evid'),
    (['nodes', 1, 'id'], 5, r'nodes\[1\]: id must be 1'),
    (['nodes', 1, 'kind'], 'rubble', r"nodes\[1\]: unknown kind 'rubble'"),
    (['nodes', 1, 'position'], [0.0, 1.0], r'nodes\[1\]: position must be 3 finite numbers'),
    (['nodes', 1, 'confidence'], 1.5, r'nodes\[1\]: confidence must be in \[0, 1\]'),
    (['nodes', 1, 'hits'], -1, r'nodes\[1\]: hits must be an integer >= 0'),
    (['nodes', 0, 'fixed'], False, r'nodes\[0\]: must be the entrance'),
    (['edges', 0, 'b'], 99, r'edges\[0\]: needs node ids a < b below'),
    (['edges', 0, 'evidence'], 0, r'edges\[0\]: evidence must be an integer >= 1'),
    (['state', 'last_waypoint'], 3, r'state.last_waypoint: 3 is not a waypoint id'),
])
def test_load_errors_say_what_is_wrong(tmp_path: Path, path: list[Any], value: Any,
                                       match: str) -> None:
    """Each kind of damage gets its own message, with the file and the place."""
    file = tmp_path / 'bad.json'
    file.write_text(json.dumps(set_path(good_dict(), path, value)))
    with pytest.raises(MapFileError, match=match):
        load_som(file)


def test_load_rejects_nan_and_duplicate_edges(tmp_path: Path) -> None:
    """NaN (which Python's json accepts) and duplicated edges are errors."""
    d = good_dict()
    d['nodes'][1]['position'][0] = float('nan')
    file = tmp_path / 'nan.json'
    file.write_text(json.dumps(d))
    with pytest.raises(MapFileError, match='position must be 3 finite numbers'):
        load_som(file)
    d = good_dict()
    d['edges'].append(dict(d['edges'][0]))
    with pytest.raises(MapFileError, match='duplicated or out of order'):
        som_from_dict(d)


def test_load_truncated_empty_missing(tmp_path: Path) -> None:
    """A truncated, empty, non-JSON or missing file: a MapFileError naming the problem."""
    file = tmp_path / 'map.json'
    save_som(sample_map(), file)
    data = file.read_bytes()
    file.write_bytes(data[: len(data) // 2])
    with pytest.raises(MapFileError, match=r'not valid JSON \(truncated or corrupt\?\)'):
        load_som(file)
    file.write_bytes(b'')
    with pytest.raises(MapFileError, match='the map file is empty'):
        load_som(file)
    file.write_text('[1, 2]')
    with pytest.raises(MapFileError, match='a map file is a JSON object, got list'):
        load_som(file)
    with pytest.raises(MapFileError, match='no such map file'):
        load_som(tmp_path / 'missing.json')


def test_synthetic_run_writes_map_and_route_graph(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    """`csom synthetic` finds every victim reachable and writes both files."""
    assert synthetic.run(argparse.Namespace(out=tmp_path / 'demo', seed=0)) == 0
    text = capsys.readouterr().out
    assert text.count('reachable from the entrance') == 3 and 'NOT reachable' not in text
    som = load_som(tmp_path / 'demo' / 'map.json')
    assert som.stats['victims'] == 3 and som.stats['ignored_low_confidence'] > 0
    assert (tmp_path / 'demo' / 'map.geojson').is_file()


# Regressions: inputs the fuzz tests (test_fuzz_formats.py) found, each raised something
# other than MapFileError, or hung, before the loader was fixed.
@pytest.mark.parametrize(('path', 'value', 'match'), [
    (['nodes', 1, 'kind'], [0.0, 0.0, 0.0], r"nodes\[1\]: unknown kind \[0.0"),  # TypeError
    (['params', 'learning_rate'], 10**400, 'params: learning_rate must be'),  # OverflowError
    (['datum'], {'latitude': 10**400, 'longitude': 0.0, 'altitude': 0.0},
     'datum: values must be finite numbers'),  # OverflowError
    (['nodes', 1, 'position'], [1e308, 0.0, 0.0], r'nodes\[1\]: position must be 3 finite '
                                                   r'numbers within 1e\+07 m'),  # OverflowError
    (['trail'], [[0.0, -1.7e308, 0.0]], 'trail: must be a list of'),
    (['swept'], [[0, 0, 10**12]], r'swept: lists more than 10,000,000 cells'),  # hung
    (['victims', 0, 'history'], [[0.0, ['active'], 'detection']],
     'history must be a list of'),  # TypeError: unhashable type: 'list'
], ids=['kind-list', 'param-10e400', 'datum-10e400', 'position-1e308', 'trail-1e308',
        'swept-10e12', 'history-state-list'])
def test_fuzz_found_inputs_raise_map_file_error(path: list[Any], value: Any, match: str) -> None:
    """Each input the fuzzing found is a MapFileError that says what is wrong, at once."""
    with pytest.raises(MapFileError, match=match):
        som_from_dict(set_path(good_dict(), path, value))


@pytest.mark.parametrize(('text', 'match'), [
    ('[' * 100_000, 'nested too deeply'),  # RecursionError
    ('{"schema": ' + '9' * 5000 + '}', 'Exceeds the limit'),  # ValueError of int()
], ids=['nested', 'digits'])
def test_json_beyond_python_raises_map_file_error(tmp_path: Path, text: str, match: str) -> None:
    """Deep nesting and integers of thousands of digits are a MapFileError, not a crash."""
    file = tmp_path / 'map.json'
    file.write_text(text)
    with pytest.raises(MapFileError, match=match):
        load_som(file)
