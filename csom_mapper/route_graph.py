"""Nav2 Route Server graphs (GeoJSON): export of a learned map, import of a prior graph.

The format is the one Nav2's `GeoJsonGraphFileLoader` reads (reference files: the shared
`nav2_route/*.geojson`): a FeatureCollection whose nodes are `Point` features with
`properties.id` (and `frame`, `metadata`) and whose directed edges are `MultiLineString`
features (`LineString` is accepted on import, as Nav2 does) with `properties.id`, `startid`,
`endid` and optional `cost`, `overridable`, `metadata`. Node and edge ids share one id space;
coordinates are metres in the map frame, [x, y].

Export: every node of the map is a Point with id = the map's node id, `frame`, and metadata
{kind, z, hits, confidence, fixed}; every *trusted* edge (evidence >= min_edge_evidence) is
two directed edges (a -> b, b -> a) with cost = Euclidean length and metadata {evidence}.
Edge ids follow the largest node id. Victims are included (Nav2 can route to them; they are
dead ends in the map, a route never passes through one). Nothing time-dependent is written,
so the same map gives the same file.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from csom_mapper.errors import RouteGraphError
from csom_mapper.mapfile import write_atomic

if TYPE_CHECKING:
    from csom_mapper.som import ConstructiveSOM

__all__ = [
    'RouteEdge',
    'RouteGraph',
    'RouteNode',
    'export_route_graph',
    'load_route_graph',
    'parse_route_graph',
    'route_graph_dict',
]

_CRS = {'type': 'name', 'properties': {'name': 'urn:ogc:def:crs:EPSG::3857'}}
_EDGE_TYPES = ('MultiLineString', 'LineString')


class RouteNode(NamedTuple):
    """A route-graph node: id, x, y (m), frame (or None), metadata (may be empty)."""

    id: int
    x: float
    y: float
    frame: str | None
    metadata: Mapping[str, Any]


class RouteEdge(NamedTuple):
    """A directed route-graph edge; cost is the file's, or the Euclidean length if absent."""

    id: int
    start: int
    end: int
    cost: float
    metadata: Mapping[str, Any]


class RouteGraph(NamedTuple):
    """A route graph: nodes and directed edges, in file order."""

    nodes: tuple[RouteNode, ...]
    edges: tuple[RouteEdge, ...]


def route_graph_dict(som: ConstructiveSOM, *, name: str = 'graph',
                     trusted_only: bool = True) -> dict[str, Any]:
    """The GeoJSON FeatureCollection of a map (see the module docstring)."""
    features: list[dict[str, Any]] = []
    nodes = som.nodes
    for n in nodes:
        x, y, z = n.position
        features.append({
            'type': 'Feature',
            'properties': {
                'id': n.id, 'frame': som.frame,
                'metadata': {'kind': n.kind.value, 'z': z, 'hits': n.hits,
                             'confidence': n.confidence, 'fixed': n.fixed},
            },
            'geometry': {'type': 'Point', 'coordinates': [x, y]},
        })
    edges = som.trusted_edges() if trusted_only else som.edges
    next_id = len(nodes)
    for e in edges:
        pa, pb = nodes[e.a].position, nodes[e.b].position
        length = math.dist(pa, pb)
        for start, end, p0, p1 in ((e.a, e.b, pa, pb), (e.b, e.a, pb, pa)):
            features.append({
                'type': 'Feature',
                'properties': {'id': next_id, 'startid': start, 'endid': end, 'cost': length,
                               'metadata': {'evidence': e.evidence}},
                'geometry': {'type': 'MultiLineString',
                             'coordinates': [[[p0[0], p0[1]], [p1[0], p1[1]]]]},
            })
            next_id += 1
    return {'type': 'FeatureCollection', 'name': name, 'crs': _CRS, 'features': features}


def export_route_graph(som: ConstructiveSOM, path: str | os.PathLike[str], *,
                       name: str = 'graph', trusted_only: bool = True) -> Path:
    """Write the map's route graph GeoJSON atomically; returns the path."""
    d = route_graph_dict(som, name=name, trusted_only=trusted_only)
    lines = ',\n'.join('    ' + json.dumps(f, allow_nan=False) for f in d['features'])
    head = {k: v for k, v in d.items() if k != 'features'}
    text = json.dumps(head, allow_nan=False)[:-1]
    text += ', "features": [\n' + lines + '\n  ]}\n' if lines else ', "features": []}\n'
    return write_atomic(path, text.encode('utf-8'))


def load_route_graph(path: str | os.PathLike[str]) -> RouteGraph:
    """Read a Nav2 route-graph GeoJSON file; RouteGraphError says what is wrong."""
    try:
        text = Path(path).read_text(encoding='utf-8')
    except FileNotFoundError:
        raise RouteGraphError(f'{path}: no such route-graph file') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RouteGraphError(f'{path}: cannot read route-graph file: {exc}') from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RouteGraphError(
            f'{path}: not valid JSON (truncated or corrupt?): {exc.msg} '
            f'at line {exc.lineno} column {exc.colno}'
        ) from None
    return parse_route_graph(d, source=str(path))


def _is_id(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def parse_route_graph(d: Any, *, source: str = 'route graph') -> RouteGraph:
    """Validate a GeoJSON dict as a Nav2 route graph."""
    if not isinstance(d, dict) or d.get('type') != 'FeatureCollection':
        raise RouteGraphError(f'{source}: not a GeoJSON FeatureCollection')
    features = d.get('features')
    if not isinstance(features, list):
        raise RouteGraphError(f'{source}: "features" must be a list')
    nodes: list[RouteNode] = []
    raw_edges: list[tuple[int, int, int, Any, Mapping[str, Any], int]] = []
    ids: dict[int, int] = {}
    for i, f in enumerate(features):
        where = f'{source}: features[{i}]'
        if not isinstance(f, dict):
            raise RouteGraphError(f'{where}: must be an object')
        props, geom = f.get('properties'), f.get('geometry')
        if not isinstance(props, dict):
            raise RouteGraphError(f'{where}: missing "properties"')
        if not isinstance(geom, dict) or not isinstance(geom.get('type'), str):
            raise RouteGraphError(f'{where}: missing "geometry" with a "type"')
        fid = props.get('id')
        if not _is_id(fid):
            raise RouteGraphError(f'{where}: properties.id must be an integer, got {fid!r}')
        if fid in ids:
            raise RouteGraphError(f'{where}: id {fid} is used twice '
                                  f'(also by features[{ids[fid]}])')
        ids[fid] = i
        md = props.get('metadata', {})
        if not isinstance(md, dict):
            raise RouteGraphError(f'{where}: properties.metadata must be an object')
        gtype = geom['type']
        if gtype == 'Point':
            coords = geom.get('coordinates')
            if not isinstance(coords, list) or len(coords) < 2 \
                    or not all(_is_num(v) for v in coords[:2]):
                raise RouteGraphError(f'{where}: a Point needs coordinates [x, y], '
                                      f'got {coords!r}')
            frame = props.get('frame')
            if frame is not None and not isinstance(frame, str):
                raise RouteGraphError(f'{where}: properties.frame must be a string')
            nodes.append(RouteNode(fid, float(coords[0]), float(coords[1]), frame, md))
        elif gtype in _EDGE_TYPES:
            start, end = props.get('startid'), props.get('endid')
            if not (_is_id(start) and _is_id(end)):
                raise RouteGraphError(f'{where}: an edge needs integer startid and endid, '
                                      f'got {start!r}, {end!r}')
            cost = props.get('cost')
            if cost is not None and (not _is_num(cost) or cost < 0):
                raise RouteGraphError(f'{where}: cost must be a number >= 0, got {cost!r}')
            raw_edges.append((fid, start, end, cost, md, i))
        else:
            raise RouteGraphError(f'{where}: unsupported geometry type {gtype!r} '
                                  f'(nodes are Point, edges MultiLineString or LineString)')
    by_id = {n.id: n for n in nodes}
    edges = []
    for fid, start, end, cost, md, i in raw_edges:
        for end_name, nid in (('startid', start), ('endid', end)):
            if nid not in by_id:
                raise RouteGraphError(f'{source}: features[{i}]: {end_name} {nid} is not a '
                                      f'node of the graph')
        if cost is None:
            a, b = by_id[start], by_id[end]
            cost = math.hypot(b.x - a.x, b.y - a.y)
        edges.append(RouteEdge(fid, start, end, float(cost), md))
    return RouteGraph(tuple(nodes), tuple(edges))
