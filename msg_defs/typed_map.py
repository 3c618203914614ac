"""The map as csom_msgs messages: the typed graph, the victims and their routes.

The interface package (msg_defs/csom_msgs, docs/interfaces.md) is the typed contract of the
map's services; this module fills its messages from a ConstructiveSOM, the one place where
they meet the core. `CsomTypes()` imports the generated classes when it is made, so importing
this module needs no built interface package.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Final

from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.victims import VictimState

__all__ = ['VICTIM_COMMANDS', 'CsomTypes', 'graph_message', 'state_code', 'victim_message',
           'victims_message']

#: A VictimState's code in GraphNode.victim_state and Victim.state.
STATE_CODES: Final = {VictimState.CANDIDATE: 1, VictimState.ACTIVE: 2, VictimState.INACTIVE: 3,
                      VictimState.CONFIRMED: 4, VictimState.DISCARDED: 5}
#: SetVictimState's command codes -> the map's command words.
VICTIM_COMMANDS: Final = {1: 'confirm', 2: 'discard', 3: 'reset'}


class CsomTypes:
    """The generated csom_msgs classes, imported when made (ImportError: not built)."""

    def __init__(self) -> None:
        msg = importlib.import_module('csom_msgs.msg')
        srv = importlib.import_module('csom_msgs.srv')
        self.Graph: Any = msg.Graph
        self.GraphNode: Any = msg.GraphNode
        self.GraphEdge: Any = msg.GraphEdge
        self.Victim: Any = msg.Victim
        self.VictimArray: Any = msg.VictimArray
        self.GetGraph: Any = srv.GetGraph
        self.GetVictims: Any = srv.GetVictims
        self.PlanVictimRoute: Any = srv.PlanVictimRoute
        self.SetVictimState: Any = srv.SetVictimState


def state_code(state: VictimState | None) -> int:
    """GraphNode.STATE_* of a victim's state; STATE_NONE (0) for a waypoint."""
    return 0 if state is None else STATE_CODES[state]


def _header(header: Any, frame: str, stamp_ns: int) -> None:
    header.frame_id = frame
    header.stamp.sec, header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)


def _time(t: Any, seconds: float | None) -> None:
    if seconds is None or not math.isfinite(seconds) or seconds < 0.0:
        return
    ns = round(seconds * 1e9)
    t.sec, t.nanosec = divmod(ns, 1_000_000_000)


def graph_message(som: ConstructiveSOM, types: CsomTypes, stamp_ns: int) -> Any:
    """csom_msgs/Graph of the whole map: every node and edge, the datum and the frame."""
    graph = types.Graph()
    _header(graph.header, som.frame, stamp_ns)
    datum = som.datum
    graph.has_datum = datum is not None
    lat, lon, alt = datum if datum is not None else (math.nan,) * 3
    graph.datum_latitude, graph.datum_longitude, graph.datum_altitude = lat, lon, alt
    victim_states = {r.id: r.state for r in som.victims}
    nodes = []
    for n in som.nodes:
        node = types.GraphNode()
        node.id = n.id
        victim = n.kind is NodeClass.VICTIM
        node.kind = node.KIND_VICTIM if victim else node.KIND_WAYPOINT
        node.position.x, node.position.y, node.position.z = (float(v) for v in n.position)
        node.hits = int(n.hits)
        node.confidence = float(n.confidence)
        node.fixed = bool(n.fixed)
        node.victim_state = state_code(victim_states.get(n.id, VictimState.ACTIVE)
                                       if victim else None)
        nodes.append(node)
    least = som.params.min_edge_evidence
    edges = []
    for a, b, evidence in som.edges:
        edge = types.GraphEdge()
        edge.a, edge.b = (a, b) if a < b else (b, a)
        edge.evidence = int(evidence)
        edge.trusted = evidence >= least
        edges.append(edge)
    graph.nodes, graph.edges = nodes, edges
    return graph


def victim_message(som: ConstructiveSOM, types: CsomTypes, node_id: int) -> Any:
    """csom_msgs/Victim of victim node `node_id` (VictimError: no such victim)."""
    record = som.victim(node_id)
    node = som.node(node_id)
    v = types.Victim()
    v.id = node_id
    v.state = state_code(record.state)
    x, y, z = node.position
    v.position.x, v.position.y, v.position.z = float(x), float(y), float(z)
    v.confidence = float(node.confidence)
    v.support = float(record.support)
    v.hits = int(node.hits)
    _time(v.first_seen, record.first_seen)
    _time(v.last_seen, record.last_seen)
    datum = som.datum
    v.has_geodetic = datum is not None
    lat, lon, alt = (EnuFrame(*datum).to_geodetic(x, y, z) if datum is not None
                     else (math.nan,) * 3)
    v.latitude, v.longitude, v.altitude = lat, lon, alt
    path = som.route_to_victim(node_id) if som.is_shown(node_id) else None
    v.has_route = path is not None
    v.route_length = math.nan if path is None else float(som.route_length(path))
    v.route_node_ids = [] if path is None else [int(i) for i in path]
    return v


def victims_message(som: ConstructiveSOM, types: CsomTypes, stamp_ns: int) -> Any:
    """csom_msgs/VictimArray of the victims the map reports (active or confirmed)."""
    array = types.VictimArray()
    _header(array.header, som.frame, stamp_ns)
    array.victims = [victim_message(som, types, i) for i in som.shown_victims()]
    return array
