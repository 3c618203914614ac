"""The core: the constructive SOM, its parameters, observations, spatial index, graph queries,
planning and geodesy.

May import: the standard library, numpy and scipy; nothing else of the project (a test,
test/test_layers.py, fails when it does). Everything above builds on it.
"""

# first: CSOM_SPEEDUPS chooses the compiled or the Python hot paths before they are imported
from csom_mapper.core import speedups  # noqa: F401
from csom_mapper.core.errors import CsomError, ObservationError
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams, ParamSpec
from csom_mapper.core.som import ENTRANCE, ConstructiveSOM, ObserveResult
from csom_mapper.core.state import Edge, MapState, Node, PriorEdge, PriorNode

__all__ = [
    'ENTRANCE',
    'ConstructiveSOM',
    'CsomError',
    'CsomParams',
    'Edge',
    'MapState',
    'Node',
    'NodeClass',
    'Observation',
    'ObservationError',
    'ObserveResult',
    'ParamSpec',
    'PriorEdge',
    'PriorNode',
]
