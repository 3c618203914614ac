"""csom_mapper: a constructive self-organizing map of waypoints and victims (no rclpy here).

The core API: `ConstructiveSOM` learns from `Observation`s with `CsomParams`; the route-graph
functions export the learned map to (and import priors from) Nav2 Route Server GeoJSON.
"""

from csom_mapper.errors import CsomError, MapFileError, ObservationError, RouteGraphError
from csom_mapper.observation import NodeClass, Observation
from csom_mapper.params import CsomParams, ParamSpec
from csom_mapper.route_graph import RouteGraph, export_route_graph, load_route_graph
from csom_mapper.som import ENTRANCE, ConstructiveSOM, Edge, Node, ObserveResult

__all__ = [
    'ENTRANCE',
    'ConstructiveSOM',
    'CsomError',
    'CsomParams',
    'Edge',
    'MapFileError',
    'Node',
    'NodeClass',
    'Observation',
    'ObservationError',
    'ObserveResult',
    'ParamSpec',
    'RouteGraph',
    'RouteGraphError',
    'export_route_graph',
    'load_route_graph',
]
