"""Nav2 Route Server GeoJSON: the shared reference graphs, export -> import, errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from csom_mapper import ConstructiveSOM, NodeClass, RouteGraphError
from csom_mapper.cli import synthetic
from csom_mapper.formats.route_graph import (
    export_route_graph,
    load_route_graph,
    parse_route_graph,
    som_from_route_graph,
)

# file, nodes, directed edges, undirected links after import
REFERENCE = [
    ('aws_graph.geojson', 40, 84, 58),
    ('turtlebot3_graph.geojson', 20, 65, 32),
    ('sample_graph.geojson', 9, 24, 12),
]


@pytest.mark.parametrize(('name', 'n_nodes', 'n_edges', 'n_links'), REFERENCE)
def test_reference_graphs_load(shared_data: Path, name: str, n_nodes: int, n_edges: int,
                               n_links: int) -> None:
    """The three Nav2 graphs load with their node and edge counts, and import as priors."""
    graph = load_route_graph(shared_data / 'nav2_route' / name)
    assert (len(graph.nodes), len(graph.edges)) == (n_nodes, n_edges)
    by_id = {n.id: n for n in graph.nodes}
    for e in graph.edges:
        assert e.start in by_id and e.end in by_id and e.cost >= 0
    som = som_from_route_graph(shared_data / 'nav2_route' / name)
    merged = sum(1 for n in graph.nodes if (n.x, n.y) == (0.0, 0.0))  # onto the entrance
    assert len(som.nodes) == 1 + n_nodes - merged
    assert len(som.edges) == n_links
    assert all(n.kind is NodeClass.WAYPOINT and n.fixed for n in som.nodes)
    assert len(som.trusted_edges()) == n_links


def test_reference_costs(shared_data: Path) -> None:
    """A given cost is kept; a missing one is the Euclidean length (as Nav2 does)."""
    graph = load_route_graph(shared_data / 'nav2_route' / 'sample_graph.geojson')
    first = next(e for e in graph.edges if e.id == 9)
    assert first.cost == 10.0
    nodes = {n.id: n for n in graph.nodes}
    other = next(e for e in graph.edges if e.id == 10)
    a, b = nodes[other.start], nodes[other.end]
    assert other.cost == pytest.approx(math.hypot(a.x - b.x, a.y - b.y))


def learned_map() -> ConstructiveSOM:
    som = ConstructiveSOM(frame='map')
    for obs in synthetic.synthetic_run(seed=1):
        som.observe(obs)
    return som


def test_export_structure(tmp_path: Path) -> None:
    """The export has the reference files' structure: Points and directed MultiLineStrings."""
    som = learned_map()
    path = export_route_graph(som, tmp_path / 'map.geojson')
    d = json.loads(path.read_text())
    assert d['type'] == 'FeatureCollection'
    points = [f for f in d['features'] if f['geometry']['type'] == 'Point']
    lines = [f for f in d['features'] if f['geometry']['type'] == 'MultiLineString']
    assert len(points) + len(lines) == len(d['features'])
    assert len(points) == len(som.nodes)
    assert len(lines) == 2 * len(som.trusted_edges())
    ids = [f['properties']['id'] for f in d['features']]
    assert len(ids) == len(set(ids))  # one id space
    assert all(p['properties']['frame'] == 'map' for p in points)
    nodes = {n.id: n for n in som.nodes}
    for f in lines:
        pr = f['properties']
        a, b = nodes[pr['startid']], nodes[pr['endid']]
        assert pr['cost'] == pytest.approx(math.dist(a.position, b.position))
        assert f['geometry']['coordinates'] == [[list(a.position[:2]), list(b.position[:2])]]
    export_route_graph(som, tmp_path / 'again.geojson')
    assert (tmp_path / 'again.geojson').read_bytes() == path.read_bytes()


def test_export_import_round_trip(tmp_path: Path) -> None:
    """Export -> import gives back the nodes (class, position, hits) and the trusted edges."""
    som = learned_map()
    graph = load_route_graph(export_route_graph(som, tmp_path / 'map.geojson'))
    assert [(n.id, n.x, n.y) for n in graph.nodes] == [
        (n.id, n.position[0], n.position[1]) for n in som.nodes
    ]
    back = som_from_route_graph(graph)
    assert back.nodes == som.nodes
    assert back.edges == som.trusted_edges()
    assert back.route_to_victim() == som.route_to_victim()


def bad(features: list[dict[str, Any]]) -> dict[str, Any]:
    return {'type': 'FeatureCollection', 'features': features}


def point(fid: Any, x: float = 0.0, y: float = 0.0) -> dict[str, Any]:
    return {'type': 'Feature', 'properties': {'id': fid},
            'geometry': {'type': 'Point', 'coordinates': [x, y]}}


def line(fid: int, start: Any, end: Any, **props: Any) -> dict[str, Any]:
    return {'type': 'Feature', 'properties': {'id': fid, 'startid': start, 'endid': end,
                                              **props},
            'geometry': {'type': 'MultiLineString', 'coordinates': [[[0, 0], [1, 0]]]}}


@pytest.mark.parametrize(('data', 'match'), [
    ({'type': 'Feature'}, 'not a GeoJSON FeatureCollection'),
    ({'type': 'FeatureCollection', 'features': {}}, '"features" must be a list'),
    (bad([point('a')]), r'features\[0\]: properties.id must be an integer'),
    (bad([point(1), point(1)]), r'features\[1\]: id 1 is used twice'),
    (bad([point(1), line(2, 1, 7)]), r'features\[1\]: endid 7 is not a node'),
    (bad([point(1), line(2, 1, None)]), 'needs integer startid and endid'),
    (bad([point(1), point(2), line(3, 1, 2, cost=-1)]), 'cost must be a number >= 0'),
    (bad([{'type': 'Feature', 'properties': {'id': 1},
           'geometry': {'type': 'Polygon', 'coordinates': []}}]),
     "unsupported geometry type 'Polygon'"),
    (bad([{'type': 'Feature', 'properties': {'id': 1},
           'geometry': {'type': 'Point', 'coordinates': [1.0]}}]),
     r'a Point needs coordinates \[x, y\]'),
    (bad([{'type': 'Feature', 'geometry': {'type': 'Point'}}]), 'missing "properties"'),
])
def test_parse_errors(data: dict[str, Any], match: str) -> None:
    """A graph that is not a Nav2 route graph: RouteGraphError saying why."""
    with pytest.raises(RouteGraphError, match=match):
        parse_route_graph(data)


def test_file_errors(tmp_path: Path) -> None:
    """Missing and truncated files say so."""
    with pytest.raises(RouteGraphError, match='no such route-graph file'):
        load_route_graph(tmp_path / 'none.geojson')
    file = tmp_path / 'cut.geojson'
    file.write_text('{"type": "FeatureCollection", "features": [')
    with pytest.raises(RouteGraphError, match='not valid JSON'):
        load_route_graph(file)


# Regressions: inputs the fuzz tests (test_fuzz_formats.py) found; each raised something
# other than RouteGraphError, or ran out of memory, before the loader was fixed.
def test_fuzz_found_coordinates_beyond_the_map(tmp_path: Path) -> None:
    """A node at 1e308 m (OverflowError in the spatial index) is a RouteGraphError."""
    with pytest.raises(RouteGraphError, match=r'features\[1\]: a Point needs coordinates'):
        parse_route_graph(bad([point(0), point(1, 1e308, 0.0)]))


def test_fuzz_found_an_edge_too_long_for_the_obstacle_grid() -> None:
    """A 1000 km edge would mark 10^8 cells as swept (MemoryError): a RouteGraphError."""
    graph = parse_route_graph(bad([point(0), point(1, 1e6, 0.0), line(2, 0, 1)]))
    with pytest.raises(RouteGraphError, match='edges too long for the grid'):
        som_from_route_graph(graph)


def test_fuzz_found_metadata_numbers_beyond_float() -> None:
    """metadata z = 10**400 (OverflowError in is_finite_number) is ignored, as any bad z is."""
    feature = point(1, 1.0, 0.0)
    feature['properties']['metadata'] = {'z': 10**400, 'confidence': 10**400}
    som = som_from_route_graph(parse_route_graph(bad([point(0), feature])))
    assert som.node(1).position == (1.0, 0.0, 0.0) and som.node(1).confidence == 1.0


def test_fuzz_found_deep_nesting(tmp_path: Path) -> None:
    """A file of 100,000 '[' (RecursionError in json) is a RouteGraphError."""
    file = tmp_path / 'graph.geojson'
    file.write_text('[' * 100_000)
    with pytest.raises(RouteGraphError, match='nested too deeply'):
        load_route_graph(file)
