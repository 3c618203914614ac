"""csom_mapper: a constructive self-organizing map of waypoints and victims (no rclpy here).

The package is layered; `docs/architecture.md` says what each layer is and may import:
`core` (the CSOM, numpy/scipy only) <- `formats` and `bags` <- `pipeline` <- `ros` and
`evaluation` <- `cli`. This module re-exports the core API and the map-file functions.
"""

from csom_mapper.core import (
    ENTRANCE,
    ConstructiveSOM,
    CsomError,
    CsomParams,
    Edge,
    Node,
    NodeClass,
    Observation,
    ObservationError,
    ObserveResult,
    ParamSpec,
)
from csom_mapper.formats import (
    MapFileError,
    RouteGraph,
    RouteGraphError,
    export_route_graph,
    load_route_graph,
    load_som,
    save_som,
    som_from_dict,
    som_from_route_graph,
    som_to_dict,
)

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
    'load_som',
    'save_som',
    'som_from_dict',
    'som_from_route_graph',
    'som_to_dict',
]
