"""The map file: JSON with a schema version; atomic save; load errors that say what is wrong.

Layout (schema 'csom_mapper.map', version 4; version 1 files, which have no obstacles,
version 2 files, which have no victim states, and version 3 files, which have no
victim_separation and no apart_from, are read too), keys in this order:

    schema, schema_version, frame, datum (null or {latitude, longitude, altitude}),
    params (CsomParams by name), state ({last_waypoint, last_position, observations,
    inserted, updated, ignored_low_confidence, victim_frame}: what the map needs to continue
    learning exactly where it stopped; last_position is the latest waypoint observation's
    position; victim_frame, version 4, only once a frame's detection won a node: {stamp,
    wins: [[victim id, x, y, z]]}, the camera frame under way for victim_separation),
    nodes ([{id, kind, position: [x, y, z], hits, confidence, fixed}], ids 0..n-1 in order,
    node 0 the entrance, a fixed waypoint), edges ([{a, b, evidence}], a < b, sorted),
    obstacles ([[i, j, hits]]: the cells of params.obstacle_cell where range sensors hit
    something, sorted; version 2), trail ([[x, y, z]]: the waypoint observations since the
    last winner changed, oldest first; version 2), swept ([[i, j_first, j_last]]: the
    cells the robot's body swept, as runs along j; version 2), victims ([{id, state, support,
    first_seen, last_seen, suppressed, merged_into, merged_from, history, apart_from}]: one
    per victim node, by id, csom_mapper.core.victims' record; stamps in seconds or null;
    history [[stamp, state, cause]]; version 3; apart_from, the victims one camera frame saw
    apart from it, version 4). A version 1 or 2 file's victims were all reported
    then: they load active, with support = hits x confidence (at least the activation
    support, at most victim_support_max), and no stamps.

`params` names every parameter: save_som writes them all, and a map continued with a default
in place of the value it was built with (another min_edge_evidence, victim_position_mode,
...) would learn by other rules than it shows, so a missing one is a MapFileError naming it.
Version 1 and 2 files predate some parameters; what they lack takes its default. A parameter added
to CsomParams later therefore comes with a new schema version (older files: its default).

The top level is indented, each node, edge and obstacle cell is one line. Floats are written
with Python's shortest round-trip repr, so save -> load -> save gives the identical bytes.
`write_atomic` writes a temporary file in the target's folder, fsyncs it, `os.replace`s it
over the target and fsyncs the folder: a crash mid-write leaves the old file or the new one,
never a broken one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from csom_mapper.core.checks import (
    MAX_COORDINATE,
    check_datum,
    is_coordinate,
    is_finite_number,
    is_int,
)
from csom_mapper.core.evidence_grid import cell_runs
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import MapState, Node
from csom_mapper.core.victims import CAUSES, VictimRecord, VictimState
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.io import read_json, write_atomic

__all__ = [
    'COUNTERS',
    'SCHEMA',
    'SCHEMA_VERSION',
    'MapData',
    'encode_map',
    'load_som',
    'map_to_dict',
    'parse_map',
    'read_map',
    'save_map',
    'save_som',
    'som_from_dict',
    'som_to_dict',
]

SCHEMA = 'csom_mapper.map'
SCHEMA_VERSION = 4
#: The versions this module reads (1: before obstacle evidence, 2: before victim states, 3:
#: before victim_separation).
READABLE_VERSIONS: tuple[int, ...] = (1, 2, 3, 4)
#: refuted_edges is younger than the other counters: a file without it (of any version) reads
#: it as 0.
COUNTERS: tuple[str, ...] = ('observations', 'inserted', 'updated', 'ignored_low_confidence',
                             'refuted_edges')
_KEYS = ('schema', 'schema_version', 'frame', 'datum', 'params', 'state', 'nodes', 'edges',
         'obstacles', 'trail', 'swept', 'victims')
#: The keys of each readable version.
_VERSION_KEYS = {1: _KEYS[:-4], 2: _KEYS[:-1], 3: _KEYS, 4: _KEYS}
_LISTS = ('nodes', 'edges', 'obstacles', 'trail', 'swept', 'victims')
#: The most swept cells a map file may list: a hundred times an hour's run of the paper's
#: robot, and a bound on what a run [i, j_first, j_last] of a broken file expands to.
MAX_SWEPT_CELLS = 10_000_000


#: A map file's content, validated: the core's snapshot of a map.
MapData = MapState


def map_to_dict(data: MapData) -> dict[str, Any]:
    """The JSON-ready dict of a map (the schema above)."""
    datum = None
    if data.datum is not None:
        lat, lon, alt = data.datum
        datum = {'latitude': lat, 'longitude': lon, 'altitude': alt}
    last_pos = None if data.last_position is None else list(data.last_position)
    state: dict[str, Any] = {'last_waypoint': data.last_waypoint, 'last_position': last_pos}
    state.update({name: data.counters.get(name, 0) for name in COUNTERS})
    if data.victim_frame is not None:
        stamp, wins = data.victim_frame
        state['victim_frame'] = {'stamp': stamp, 'wins': [list(w) for w in wins]}

    return {
        'schema': SCHEMA,
        'schema_version': SCHEMA_VERSION,
        'frame': data.frame,
        'datum': datum,
        'params': data.params.to_dict(),
        'state': state,
        'nodes': [
            {'id': n.id, 'kind': n.kind.value, 'position': list(n.position), 'hits': n.hits,
             'confidence': n.confidence, 'fixed': n.fixed}
            for n in data.nodes
        ],
        'edges': [{'a': a, 'b': b, 'evidence': ev} for a, b, ev in data.edges],
        'obstacles': [[i, j, n] for i, j, n in data.obstacles],
        'trail': [list(t) for t in data.trail],
        'swept': cell_runs(data.swept),
        'victims': [_victim_dict(r) for r in data.victims],
    }


def _victim_dict(r: VictimRecord) -> dict[str, Any]:
    return {'id': r.id, 'state': r.state.value, 'support': r.support,
            'first_seen': r.first_seen, 'last_seen': r.last_seen, 'suppressed': r.suppressed,
            'merged_into': r.merged_into, 'merged_from': list(r.merged_from),
            'history': [list(h) for h in r.history], 'apart_from': list(r.apart_from)}


def encode_map(d: Mapping[str, Any]) -> bytes:
    """The file's bytes: top level indented, one node or edge per line, trailing newline."""
    parts = []
    for key, value in d.items():
        if key in _LISTS and value:
            items = ',\n'.join('    ' + json.dumps(x, allow_nan=False) for x in value)
            text = '[\n' + items + '\n  ]'
        else:
            text = json.dumps(value, indent=2, allow_nan=False).replace('\n', '\n  ')
        parts.append(f'  {json.dumps(key)}: {text}')
    return ('{\n' + ',\n'.join(parts) + '\n}\n').encode('utf-8')


def save_map(d: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Encode a map dict and write it atomically; MapFileError when the folder is missing."""
    try:
        return write_atomic(path, encode_map(d))
    except FileNotFoundError as exc:
        raise MapFileError(str(exc)) from None


def read_map(path: str | os.PathLike[str]) -> MapData:
    """Read and validate a map file; MapFileError says what is wrong and where."""
    return parse_map(read_json(path, what='map file', error=MapFileError), source=str(path))


def _fail(source: str, where: str, what: str) -> MapFileError:
    return MapFileError(f'{source}: {where}: {what}')


def parse_map(d: Any, *, source: str = 'map') -> MapData:
    """Validate a map dict (as loaded from JSON) and return its content."""
    if not isinstance(d, dict):
        raise MapFileError(f'{source}: a map file is a JSON object, got {type(d).__name__}')
    if d.get('schema') != SCHEMA:
        raise MapFileError(
            f'{source}: not a csom_mapper map file (schema {d.get("schema")!r}, '
            f'expected {SCHEMA!r})'
        )
    version = d.get('schema_version')
    if not is_int(version) or version not in READABLE_VERSIONS:
        raise MapFileError(
            f'{source}: map schema version {version!r} is not supported '
            f'(this version reads {", ".join(map(str, READABLE_VERSIONS))})'
        )
    keys = _VERSION_KEYS[version]
    missing = [k for k in keys if k not in d]
    if missing:
        raise MapFileError(f'{source}: missing key(s): {", ".join(missing)}')
    unknown = sorted(set(d) - set(keys))
    if unknown:
        raise MapFileError(f'{source}: unknown key(s): {", ".join(unknown)}')

    frame = d['frame']
    if not isinstance(frame, str) or not frame:
        raise _fail(source, 'frame', f'must be a non-empty string, got {frame!r}')
    datum = _parse_datum(d['datum'], source)
    if not isinstance(d['params'], dict):
        raise _fail(source, 'params', 'must be an object')
    absent = [spec.name for spec in CsomParams.specs() if spec.name not in d['params']]
    if absent and version == SCHEMA_VERSION:
        raise _fail(source, 'params', f'missing parameter(s) {", ".join(absent)} (a map file '
                                      'lists every parameter it was built with)')
    try:
        params = CsomParams.from_dict(d['params'])
    except (ValueError, TypeError) as exc:
        raise _fail(source, 'params', str(exc)) from None

    nodes = _parse_nodes(d['nodes'], source)
    edges = _parse_edges(d['edges'], len(nodes), source)

    state = d['state']
    if not isinstance(state, dict):
        raise _fail(source, 'state', 'must be an object')
    known = {'last_waypoint', 'last_position', *COUNTERS}
    extra = sorted(set(state) - (known | {'victim_frame'} if version >= 4 else known))
    if extra:
        raise _fail(source, 'state', f'unknown key(s): {", ".join(extra)}')
    last = state.get('last_waypoint')
    if last is not None and (
        not is_int(last) or not 0 <= last < len(nodes)
        or nodes[last].kind is not NodeClass.WAYPOINT
    ):
        raise _fail(source, 'state.last_waypoint', f'{last!r} is not a waypoint id')
    raw_pos = state.get('last_position')
    last_pos = None
    if raw_pos is not None:
        if not isinstance(raw_pos, list) or len(raw_pos) != 3 \
                or not all(is_coordinate(v) for v in raw_pos):
            raise _fail(source, 'state.last_position',
                        f'must be null or 3 finite numbers{_WITHIN}, got {raw_pos!r}')
        last_pos = (float(raw_pos[0]), float(raw_pos[1]), float(raw_pos[2]))
    if (last is None) != (last_pos is None):
        raise _fail(source, 'state', 'last_waypoint and last_position must both be null or set')
    counters = {}
    for name in COUNTERS:
        value = state.get(name, 0)
        if not is_int(value) or value < 0:
            raise _fail(source, f'state.{name}', f'must be an integer >= 0, got {value!r}')
        counters[name] = value
    obstacles = _parse_obstacles(d.get('obstacles', []), source)
    raw_trail = d.get('trail', [])
    if not isinstance(raw_trail, list) or not all(
            isinstance(t, list) and len(t) == 3 and all(is_coordinate(v) for v in t)
            for t in raw_trail):
        raise _fail(source, 'trail', f'must be a list of [x, y, z] finite numbers{_WITHIN}')
    trail = tuple((float(t[0]), float(t[1]), float(t[2])) for t in raw_trail)
    swept = _parse_runs(d.get('swept', []), source)
    victims = (_parse_victims(d['victims'], nodes, source, version) if 'victims' in d
               else ())
    frame_memory = _parse_victim_frame(state.get('victim_frame'), victims, source)
    return MapData(frame, datum, params, nodes, edges, last, last_pos, counters, obstacles,
                   trail, swept, victims, frame_memory)


def _parse_victim_frame(raw: Any, victims: tuple[VictimRecord, ...], source: str,
                        ) -> tuple[float, tuple[tuple[int, float, float, float], ...]] | None:
    """state.victim_frame: null, or {stamp, wins: [[victim id, x, y, z]]}."""
    if raw is None:
        return None
    where = 'state.victim_frame'
    ids = {r.id for r in victims}
    if not isinstance(raw, dict) or set(raw) != {'stamp', 'wins'} \
            or not is_finite_number(raw['stamp']) or not isinstance(raw['wins'], list):
        raise _fail(source, where, 'must be null or {stamp: a finite number, wins: a list}')
    wins = []
    for w in raw['wins']:
        if not (isinstance(w, list) and len(w) == 4 and is_int(w[0]) and w[0] in ids
                and all(is_coordinate(v) for v in w[1:])):
            raise _fail(source, where, f'each win must be [victim id, x, y, z]{_WITHIN}, '
                                       f'got {w!r}')
        wins.append((int(w[0]), float(w[1]), float(w[2]), float(w[3])))
    return float(raw['stamp']), tuple(wins)


_VICTIM_KEYS = ('id', 'state', 'support', 'first_seen', 'last_seen', 'suppressed',
                'merged_into', 'merged_from', 'history', 'apart_from')
#: A version 3 record's keys (no apart_from: nothing was set apart then).
_VICTIM_KEYS_3 = _VICTIM_KEYS[:-1]


def _stamp(v: object) -> bool:
    return v is None or is_finite_number(v)


def _parse_victims(raw: Any, nodes: list[Node], source: str,
                   version: int) -> tuple[VictimRecord, ...]:
    """One record per victim node, by id (see the layout above)."""
    keys = set(_VICTIM_KEYS if version >= 4 else _VICTIM_KEYS_3)
    victim_ids = [n.id for n in nodes if n.kind is NodeClass.VICTIM]
    if not isinstance(raw, list) or len(raw) != len(victim_ids):
        raise _fail(source, 'victims', f'must list one record per victim node '
                                       f'({len(victim_ids)}), in id order')
    states = {s.value: s for s in VictimState}
    is_victim = set(victim_ids)
    out = []
    for k, (r, node_id) in enumerate(zip(raw, victim_ids, strict=True)):
        where = f'victims[{k}]'
        if not isinstance(r, dict) or set(r) != keys:
            raise _fail(source, where, f'keys must be {", ".join(sorted(keys))}')
        if r['id'] != node_id or not is_int(r['id']):
            raise _fail(source, where, f'id must be {node_id} (the victim nodes in id order), '
                                       f'got {r["id"]!r}')
        if not isinstance(r['state'], str) or r['state'] not in states:
            raise _fail(source, where, f'unknown state {r["state"]!r} (allowed: '
                                       f'{", ".join(states)})')
        for name in ('support', 'suppressed'):
            if not is_finite_number(r[name]) or r[name] < 0:
                raise _fail(source, where, f'{name} must be a number >= 0, got {r[name]!r}')
        for name in ('first_seen', 'last_seen'):
            if not _stamp(r[name]):
                raise _fail(source, where, f'{name} must be null or a finite number, got '
                                           f'{r[name]!r}')
        into = r['merged_into']
        if into is not None and (not is_int(into) or into not in is_victim or into == node_id):
            raise _fail(source, where, f'merged_into must be null or another victim id, got '
                                       f'{into!r}')
        merged_from = r['merged_from']
        if not isinstance(merged_from, list) or not all(
                is_int(i) and i in is_victim and i != node_id for i in merged_from):
            raise _fail(source, where, 'merged_from must be a list of other victim ids')
        apart = r.get('apart_from', [])
        if not isinstance(apart, list) or not all(
                is_int(i) and i in is_victim and i != node_id for i in apart):
            raise _fail(source, where, 'apart_from must be a list of other victim ids')
        history = r['history']
        if not isinstance(history, list) or not all(
                isinstance(h, list) and len(h) == 3 and _stamp(h[0])
                and isinstance(h[1], str) and h[1] in states
                and h[2] in CAUSES for h in history):
            raise _fail(source, where, 'history must be a list of [stamp or null, state, '
                                       f'cause] (causes: {", ".join(CAUSES)})')
        out.append(VictimRecord(
            node_id, states[r['state']], float(r['support']),
            None if r['first_seen'] is None else float(r['first_seen']),
            None if r['last_seen'] is None else float(r['last_seen']),
            float(r['suppressed']), into, tuple(merged_from),
            tuple((None if h[0] is None else float(h[0]), h[1], h[2]) for h in history),
            tuple(apart)))
    return tuple(out)


#: Where a coordinate must lie, for the messages.
_WITHIN = f' within {MAX_COORDINATE:g} m of the origin'


def _parse_runs(raw: object, source: str) -> tuple[tuple[int, int], ...]:
    if not isinstance(raw, list):
        raise _fail(source, 'swept', 'must be a list of [i, j_first, j_last]')
    cells: list[tuple[int, int]] = []
    for k, run in enumerate(raw):
        if not (isinstance(run, list) and len(run) == 3 and all(is_int(v) for v in run)
                and run[1] <= run[2]):
            raise _fail(source, f'swept[{k}]', f'must be [i, j_first <= j_last], got {run!r}')
        if len(cells) + run[2] - run[1] >= MAX_SWEPT_CELLS:  # before it is expanded
            raise _fail(source, 'swept', f'lists more than {MAX_SWEPT_CELLS:,} cells')
        cells.extend((run[0], j) for j in range(run[1], run[2] + 1))
    if cells != sorted(set(cells)):
        raise _fail(source, 'swept', 'runs must be sorted and must not overlap')
    return tuple(cells)


def _parse_obstacles(raw: Any, source: str) -> tuple[tuple[int, int, int], ...]:
    if not isinstance(raw, list):
        raise _fail(source, 'obstacles', 'must be a list of [i, j, hits]')
    out: list[tuple[int, int, int]] = []
    for k, cell in enumerate(raw):
        if not (isinstance(cell, list) and len(cell) == 3 and all(is_int(v) for v in cell)
                and cell[2] >= 1):
            raise _fail(source, f'obstacles[{k}]', f'must be [i, j, hits >= 1], got {cell!r}')
        out.append((cell[0], cell[1], cell[2]))
    if len({(i, j) for i, j, _ in out}) != len(out):
        raise _fail(source, 'obstacles', 'a cell is listed twice')
    return tuple(out)


def _parse_datum(raw: Any, source: str) -> tuple[float, float, float] | None:
    if raw is None:
        return None
    if not isinstance(raw, dict) or set(raw) != {'latitude', 'longitude', 'altitude'}:
        raise _fail(source, 'datum', 'must be null or {latitude, longitude, altitude}')
    values = (raw['latitude'], raw['longitude'], raw['altitude'])
    if not all(is_finite_number(v) for v in values):  # JSON numbers, not strings or booleans
        raise _fail(source, 'datum', f'values must be finite numbers, got {raw!r}')
    try:
        return check_datum(values)
    except ValueError as exc:
        raise MapFileError(f'{source}: {exc}') from None


def _parse_nodes(raw: Any, source: str) -> list[Node]:
    if not isinstance(raw, list) or not raw:
        raise _fail(source, 'nodes', 'must be a non-empty list (node 0 is the entrance)')
    kinds = {c.value: c for c in NodeClass}
    out = []
    for i, n in enumerate(raw):
        where = f'nodes[{i}]'
        if not isinstance(n, dict):
            raise _fail(source, where, 'must be an object')
        keys = {'id', 'kind', 'position', 'hits', 'confidence', 'fixed'}
        if set(n) != keys:
            raise _fail(source, where, f'keys must be {", ".join(sorted(keys))}, '
                                       f'got {", ".join(sorted(n))}')
        if n['id'] != i or not is_int(n['id']):
            raise _fail(source, where, f'id must be {i} (ids are 0..n-1 in order), '
                                       f'got {n["id"]!r}')
        if not isinstance(n['kind'], str) or n['kind'] not in kinds:
            raise _fail(source, where, f'unknown kind {n["kind"]!r} '
                                       f'(allowed: {", ".join(kinds)})')
        pos = n['position']
        if not isinstance(pos, list) or len(pos) != 3 or not all(is_coordinate(v) for v in pos):
            raise _fail(source, where, f'position must be 3 finite numbers{_WITHIN}, got {pos!r}')
        if not is_int(n['hits']) or n['hits'] < 0:
            raise _fail(source, where, f'hits must be an integer >= 0, got {n["hits"]!r}')
        conf = n['confidence']
        if not is_finite_number(conf) or not 0.0 <= conf <= 1.0:
            raise _fail(source, where, f'confidence must be in [0, 1], got {conf!r}')
        if not isinstance(n['fixed'], bool):
            raise _fail(source, where, f'fixed must be true or false, got {n["fixed"]!r}')
        out.append(Node(i, kinds[n['kind']], (float(pos[0]), float(pos[1]),
                                                     float(pos[2])),
                              n['hits'], float(conf), n['fixed']))
    if out[0].kind is not NodeClass.WAYPOINT or not out[0].fixed:
        raise _fail(source, 'nodes[0]', 'must be the entrance: a fixed waypoint')
    return out


def _parse_edges(raw: Any, n_nodes: int, source: str) -> list[tuple[int, int, int]]:
    if not isinstance(raw, list):
        raise _fail(source, 'edges', 'must be a list')
    out: list[tuple[int, int, int]] = []
    for i, e in enumerate(raw):
        where = f'edges[{i}]'
        if not isinstance(e, dict) or set(e) != {'a', 'b', 'evidence'}:
            raise _fail(source, where, 'must be an object with keys a, b, evidence')
        a, b, ev = e['a'], e['b'], e['evidence']
        if not (is_int(a) and is_int(b) and 0 <= a < b < n_nodes):
            raise _fail(source, where, f'needs node ids a < b below {n_nodes}, got {a!r}, {b!r}')
        if not is_int(ev) or ev < 1:
            raise _fail(source, where, f'evidence must be an integer >= 1, got {ev!r}')
        if out and (a, b) <= out[-1][:2]:
            raise _fail(source, where, f'edge ({a}, {b}) is duplicated or out of order')
        out.append((a, b, ev))
    return out


def som_to_dict(som: ConstructiveSOM) -> dict[str, Any]:
    """The map as a JSON-ready dict: the map-file schema above."""
    return map_to_dict(som.state())


def som_from_dict(d: Any, *, source: str = 'map') -> ConstructiveSOM:
    """A map from a map-file dict; MapFileError when it is not a valid one."""
    return ConstructiveSOM.from_state(parse_map(d, source=source))


def save_som(som: ConstructiveSOM, path: str | os.PathLike[str]) -> Path:
    """Write the map file of `som` atomically (fsync'd temporary file + os.replace)."""
    return save_map(som_to_dict(som), path)


def load_som(path: str | os.PathLike[str]) -> ConstructiveSOM:
    """Read a map file; MapFileError says what is wrong with a bad one."""
    return ConstructiveSOM.from_state(read_map(path))
