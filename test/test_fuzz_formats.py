"""Fuzz: random JSON, mutated map files and mutated Nav2 route graphs into the loaders.

Every case either loads or raises the format's documented error (MapFileError,
RouteGraphError); whatever loads is a map that saves, loads back the same and goes on
mapping. The mutated documents start from a real map and the shared Nav2 graphs.
"""

from __future__ import annotations

import functools
import json
from typing import Any

import pytest
from conftest import SHARED_DATA
from fuzz_strategies import fuzz, json_values, mutated
from hypothesis import example, given
from hypothesis import strategies as st

from csom_mapper import ConstructiveSOM, CsomParams, MapFileError, NodeClass, Observation
from csom_mapper.formats.mapfile import encode_map, load_som, som_from_dict, som_to_dict
from csom_mapper.formats.route_graph import (
    RouteGraphError,
    load_route_graph,
    parse_route_graph,
    route_graph_dict,
    som_from_route_graph,
)

pytestmark = pytest.mark.slow

NAV2_GRAPHS = ('aws_graph.geojson', 'sample_graph.geojson', 'turtlebot3_graph.geojson')


def _base_map() -> dict[str, Any]:
    """A small map with every part a file can have: datum, victim, edges, obstacles, trail."""
    som = ConstructiveSOM(CsomParams(fix_hits=3), datum=(48.0, 11.0, 500.0))
    for k in range(8):
        som.observe(Observation(NodeClass.WAYPOINT, (0.3 * k, 0.02 * k, 0.0), 0.9, k * 0.1))
    som.see_obstacles([(1.0, 0.6), (2.0, -0.5)])
    som.observe(Observation(NodeClass.VICTIM, (2.0, 1.0, 0.0), 0.8, 1.0))
    return som_to_dict(som)


BASE_MAP = _base_map()


def _still_a_map(som: ConstructiveSOM) -> None:
    """What loaded saves without NaN, loads back equal and takes observations."""
    d = som_to_dict(som)
    again = som_from_dict(json.loads(encode_map(d)))
    assert som_to_dict(again) == d
    som.observe(Observation(NodeClass.WAYPOINT, (0.1, 0.1, 0.0), 0.9, 99.0))
    som.observe(Observation(NodeClass.VICTIM, (0.4, 0.2, 0.0), 0.9, 99.1))
    som.see_obstacles([(0.3, -0.2)])
    som.reachable_victims()
    encode_map(som_to_dict(som))


def _load_map(doc: Any) -> None:
    try:
        som = som_from_dict(doc)
    except MapFileError:
        return
    _still_a_map(som)


@fuzz(250)
@given(mutated(BASE_MAP))
def test_mutated_map_files_load_or_raise_map_file_error(doc: Any) -> None:
    """A map file with values replaced, keys dropped or added: loads, or MapFileError."""
    _load_map(doc)


@fuzz(100)
@given(json_values())
def test_random_json_into_the_map_loader(doc: Any) -> None:
    """Any JSON document: MapFileError unless it is a map."""
    _load_map(doc)


@fuzz(60)
@given(st.one_of(st.binary(max_size=200).map(lambda b: b.decode('latin-1')),
                 st.text(max_size=200),
                 st.sampled_from([json.dumps(BASE_MAP)[:n] for n in (1, 50, 400, 900)])))
@example('[' * 100_000)
@example('{"schema": ' + '9' * 5000 + '}')
def test_random_text_into_load_som(tmp_path_factory: pytest.TempPathFactory, text: str) -> None:
    """Garbage, truncated files, deep nesting, huge numbers on disk: MapFileError."""
    path = tmp_path_factory.mktemp('map') / 'map.json'
    path.write_text(text, encoding='utf-8')
    try:
        som = load_som(path)
    except MapFileError:
        return
    _still_a_map(som)


@functools.cache
def _graph_doc(name: str) -> Any:
    """A shared Nav2 graph (read in place, never copied), or our own export of BASE_MAP."""
    if name == 'export':
        return route_graph_dict(som_from_dict(BASE_MAP))
    return json.loads((SHARED_DATA / 'nav2_route' / name).read_text())


def _load_graph(doc: Any) -> None:
    try:
        graph = parse_route_graph(doc)
        som = som_from_route_graph(graph)
    except RouteGraphError:
        return
    assert all(e.cost >= 0.0 for e in graph.edges)
    _still_a_map(som)


@fuzz(150)
@given(st.sampled_from((*NAV2_GRAPHS, 'export')).map(_graph_doc).flatmap(mutated))
def test_mutated_route_graphs_load_or_raise_route_graph_error(doc: Any) -> None:
    """A Nav2 graph with values replaced, keys dropped or added: loads, or RouteGraphError."""
    _load_graph(doc)


@fuzz(100)
@given(json_values())
def test_random_json_into_the_route_graph_loader(doc: Any) -> None:
    """Any JSON document: RouteGraphError unless it is a route graph."""
    _load_graph(doc)


@fuzz(40)
@given(st.one_of(st.binary(max_size=200).map(lambda b: b.decode('latin-1')),
                 st.text(max_size=200)))
@example('[' * 100_000)
def test_random_text_into_load_route_graph(tmp_path_factory: pytest.TempPathFactory,
                                           text: str) -> None:
    """Garbage on disk: RouteGraphError."""
    path = tmp_path_factory.mktemp('graph') / 'graph.geojson'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(RouteGraphError):
        load_route_graph(path)
