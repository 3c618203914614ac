"""Map files and exchange formats: the versioned map JSON, the Nav2 route graph, figures,
and the atomic write every layer saves with.

May import: the core. Matplotlib only inside `plotting` (optional, the `plot` extra).
"""

from csom_mapper.formats.errors import MapFileError, RouteGraphError
from csom_mapper.formats.io import write_atomic, write_text_atomic
from csom_mapper.formats.mapfile import load_som, save_som, som_from_dict, som_to_dict
from csom_mapper.formats.route_graph import (
    RouteGraph,
    add_route_graph,
    export_route_graph,
    load_route_graph,
    som_from_route_graph,
)

__all__ = [
    'MapFileError',
    'RouteGraph',
    'RouteGraphError',
    'add_route_graph',
    'export_route_graph',
    'load_route_graph',
    'load_som',
    'save_som',
    'som_from_dict',
    'som_from_route_graph',
    'som_to_dict',
    'write_atomic',
    'write_text_atomic',
]
