"""Nav2 Route Server graphs (GeoJSON): export of a learned map, import of a prior graph.

The format is the one Nav2's `GeoJsonGraphFileLoader` reads (reference files: the shared
`nav2_route/*.geojson`): a FeatureCollection whose nodes are `Point` features with
`properties.id` (and `frame`, `metadata`) and whose directed edges are `MultiLineString`
features (`LineString` is accepted on import, as Nav2 does) with `properties.id`, `startid`,
`endid` and optional `cost`, `overridable`, `metadata`. Node and edge ids share one id space;
coordinates are metres in the map frame, [x, y].

Export: every node of the map is a Point with id = the map's node id, `frame`, and metadata
{kind, z, hits, confidence, fixed}, a victim's also {state, support, first_seen, last_seen,
merged_into} (csom_mapper.core.victims; stamps in seconds or null); every *trusted* edge
(evidence >= min_edge_evidence) is two directed edges (a -> b, b -> a) with cost = Euclidean
length and metadata {evidence}, except the edges of a victim that is not reported (a
candidate, inactive, discarded or merged one): Nav2 must not route to it.
Edge ids follow the largest node id. Victims are included (Nav2 can route to them; they are
dead ends in the map, a route never passes through one). Nothing time-dependent is written,
so the same map gives the same file.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from csom_mapper.core.checks import MAX_COORDINATE, is_coordinate, is_finite_number, is_int
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import PriorEdge, PriorNode
from csom_mapper.formats.errors import RouteGraphError
from csom_mapper.formats.io import read_json, write_atomic

__all__ = [
    'RouteEdge',
    'RouteGraph',
    'RouteNode',
    'add_route_graph',
    'export_route_graph',
    'load_route_graph',
    'parse_route_graph',
    'priors_from_route_graph',
    'route_graph_dict',
    'som_from_route_graph',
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
        metadata: dict[str, Any] = {'kind': n.kind.value, 'z': z, 'hits': n.hits,
                                    'confidence': n.confidence, 'fixed': n.fixed}
        if n.kind is NodeClass.VICTIM:
            r = som.victim(n.id)
            metadata.update({'state': r.state.value, 'support': r.support,
                             'first_seen': r.first_seen, 'last_seen': r.last_seen,
                             'merged_into': r.merged_into})
        features.append({
            'type': 'Feature',
            'properties': {
                'id': n.id, 'frame': som.frame,
                'metadata': metadata,
            },
            'geometry': {'type': 'Point', 'coordinates': [x, y]},
        })
    edges = [e for e in (som.trusted_edges() if trusted_only else som.edges)
             if som.is_shown(e.a) and som.is_shown(e.b)]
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
    d = read_json(path, what='route-graph file', error=RouteGraphError)
    return parse_route_graph(d, source=str(path))


def parse_route_graph(d: Any, *, source: str = 'route graph') -> RouteGraph:
    """Validate a GeoJSON dict as a Nav2 route graph."""
    if not isinstance(d, dict) or d.get('type') != 'FeatureCollection':
        raise RouteGraphError(f'{source}: not a GeoJSON FeatureCollection')
    features = d.get('features')
    if not isinstance(features, list):
        raise RouteGraphError(f'{source}: "features" must be a list')
    nodes: list[RouteNode] = []
    raw_edges: list[tuple[int, int, int, float | None, Mapping[str, Any], int]] = []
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
        if not is_int(fid):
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
                    or not all(is_coordinate(v) for v in coords[:2]):
                raise RouteGraphError(f'{where}: a Point needs coordinates [x, y] (finite, '
                                      f'|v| <= {MAX_COORDINATE:g} m), got {coords!r}')
            frame = props.get('frame')
            if frame is not None and not isinstance(frame, str):
                raise RouteGraphError(f'{where}: properties.frame must be a string')
            nodes.append(RouteNode(fid, float(coords[0]), float(coords[1]), frame, md))
        elif gtype in _EDGE_TYPES:
            start, end = props.get('startid'), props.get('endid')
            if not (is_int(start) and is_int(end)):
                raise RouteGraphError(f'{where}: an edge needs integer startid and endid, '
                                      f'got {start!r}, {end!r}')
            cost = props.get('cost')
            if cost is not None and (not is_finite_number(cost) or cost < 0):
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


def priors_from_route_graph(route_graph: RouteGraph, *, fixed: bool = True,
                            evidence: int = 1) -> tuple[list[PriorNode], list[PriorEdge]]:
    """A route graph as prior nodes and edges for `ConstructiveSOM.add_prior`.

    Each route node becomes a waypoint (a victim when its metadata says kind 'victim', as our
    own export writes) at (x, y, metadata z or 0); hits, confidence and fixed come from the
    node's metadata when present (our export), else 0, 1.0 and `fixed`. Directed route edges
    become undirected prior edges with the metadata's evidence, else `evidence`.
    """
    if isinstance(evidence, bool) or not isinstance(evidence, int) or evidence < 1:
        raise ValueError(f'evidence must be an integer >= 1, got {evidence!r}')
    nodes: list[PriorNode] = []
    for rn in route_graph.nodes:
        md = rn.metadata if isinstance(rn.metadata, Mapping) else {}
        kind = NodeClass.VICTIM if md.get('kind') == NodeClass.VICTIM.value else NodeClass.WAYPOINT
        z = md.get('z', 0.0)
        z = float(z) if is_finite_number(z) else 0.0
        hits = md.get('hits', 0)
        hits = hits if is_int(hits) and hits >= 0 else 0
        conf = md.get('confidence', 1.0)
        conf = float(conf) if is_finite_number(conf) and 0.0 <= conf <= 1.0 else 1.0
        is_fixed = md.get('fixed', fixed)
        is_fixed = is_fixed if isinstance(is_fixed, bool) else fixed
        nodes.append(PriorNode(rn.id, kind, float(rn.x), float(rn.y), z, hits, conf, is_fixed))
    edges: list[PriorEdge] = []
    for re in route_graph.edges:
        md = re.metadata if isinstance(re.metadata, Mapping) else {}
        ev = md.get('evidence', evidence)
        if not is_int(ev) or ev < 1:
            ev = evidence
        edges.append(PriorEdge(re.start, re.end, ev))
    return nodes, edges


def add_route_graph(som: ConstructiveSOM, route_graph: RouteGraph, *, fixed: bool = True,
                    evidence: int | None = None,
                    merge_distance: float = 1e-6) -> dict[int, int]:
    """Import a route graph into `som` as prior nodes and edges (`priors_from_route_graph`);
    `evidence` defaults to min_edge_evidence (trusted). Returns route node id -> map node id.
    RouteGraphError when the map refuses the graph (edges too long for its obstacle grid)."""
    if evidence is None:
        evidence = som.params.min_edge_evidence
    nodes, edges = priors_from_route_graph(route_graph, fixed=fixed, evidence=evidence)
    if not (merge_distance >= 0.0 and math.isfinite(merge_distance)):  # misuse, not the file
        raise ValueError(f'merge_distance must be a number >= 0, got {merge_distance!r}')
    try:
        return som.add_prior(nodes, edges, merge_distance=merge_distance)
    except ValueError as exc:
        raise RouteGraphError(f'the route graph cannot be added to the map: {exc}') from None


def som_from_route_graph(route_graph: RouteGraph | str | os.PathLike[str],
                         params: CsomParams | None = None, *, frame: str | None = None,
                         datum: Sequence[float] | None = None, fixed: bool = True,
                         evidence: int | None = None) -> ConstructiveSOM:
    """A new map (entrance + the graph as prior), from a RouteGraph or a GeoJSON path."""
    if isinstance(route_graph, (str, os.PathLike)):
        route_graph = load_route_graph(route_graph)
    if frame is None:
        frames = [n.frame for n in route_graph.nodes if n.frame]
        frame = frames[0] if frames else 'map'
    som = ConstructiveSOM(params, frame=frame, datum=datum)
    add_route_graph(som, route_graph, fixed=fixed, evidence=evidence)
    return som
