"""Routing (`Router`): the map's graph queries over trusted edges, with Euclidean lengths.

A route may end (or start) at a victim, never pass through one: a victim seen from two
waypoints is no passage between them. Only shown victims (active or confirmed, not merged;
csom_mapper.core.victims) are routed to. The shortest paths are `graph.py`'s; this module
decides which edges exist, from the node store, and caches them until the map changes.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

from csom_mapper.core import graph
from csom_mapper.core.checks import check_position
from csom_mapper.core.node_store import ENTRANCE, NodeStore
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.state import Node

__all__ = ['Router']

#: rows, cols, weights of directed edges
_DirectedEdges = tuple[list[int], list[int], list[float]]
_WAYPOINT = NodeClass.WAYPOINT
_VICTIM = NodeClass.VICTIM


class Router:
    """Nearest nodes and shortest routes over a node store's trusted edges."""

    __slots__ = ('_cache', '_store')

    def __init__(self, store: NodeStore) -> None:
        self._store = store
        self._cache: tuple[int, _DirectedEdges] = (-1, ([], [], []))

    def nearest(self, kind: NodeClass | str, position: Sequence[float]) -> Node | None:
        """The node of this class nearest to position (lowest id on a tie), None if none."""
        kind = NodeClass(kind)
        px, py, pz = check_position(position)
        i = self._store.indexes[kind].nearest(px, py, pz)
        return None if i < 0 else self._store.node(i)

    def nearest_waypoint_id(self, position: Sequence[float]) -> int:
        """The id of the waypoint nearest to a position (the entrance always exists)."""
        px, py, pz = check_position(position, 'start')
        return self._store.indexes[_WAYPOINT].nearest(px, py, pz)

    def _routing_edges(self) -> _DirectedEdges:
        """Directed trusted edges: waypoint <-> waypoint, waypoint -> victim (cached)."""
        store = self._store
        if self._cache[0] == store.version:
            return self._cache[1]
        least = store.params.min_edge_evidence
        rows: list[int] = []
        cols: list[int] = []
        weights: list[float] = []
        kinds = store.kinds
        shown = store.victims.shown
        for a, neighbours in enumerate(store.adjacency):
            if kinds[a] is not _WAYPOINT:
                continue
            for b, evidence in neighbours.items():
                if evidence >= least and (kinds[b] is _WAYPOINT or shown(b)):
                    rows.append(a)
                    cols.append(b)
                    weights.append(math.sqrt(store.squared_distance(a, b)))
        out = (rows, cols, weights)
        self._cache = (store.version, out)
        return out

    def shortest_from(self, source: int) -> tuple[graph.Distances, graph.Predecessors]:
        """Route lengths and predecessors from `source` to every node."""
        store = self._store
        rows, cols, weights = self._routing_edges()
        if store.kinds[source] is _VICTIM:  # a route may start at a victim: its edges out
            least = store.params.min_edge_evidence
            extra = [(b, evidence) for b, evidence in store.adjacency[source].items()
                     if evidence >= least]
            rows = rows + [source] * len(extra)
            cols = cols + [b for b, _ in extra]
            weights = weights + [math.sqrt(store.squared_distance(source, b)) for b, _ in extra]
        return graph.shortest_from(len(store.kinds), rows, cols, weights, source)

    def route(self, a_id: int, b_id: int) -> list[int] | None:
        """Shortest route a -> b over trusted edges (Euclidean lengths), None if unreachable."""
        self._store.node(a_id)
        self._store.node(b_id)
        if a_id == b_id:
            return [a_id]
        distances, predecessors = self.shortest_from(a_id)
        return graph.extract_path(distances, predecessors, a_id, b_id)

    def route_length(self, path: Sequence[int]) -> float:
        """The length (m) of a route given as node ids."""
        distance2 = self._store.squared_distance
        return sum(math.sqrt(distance2(a, b)) for a, b in itertools.pairwise(path))

    def route_to_victim(self, victim_id: int | None = None,
                        start: Sequence[float] | None = None) -> list[int] | None:
        """Route from the entrance (or the waypoint nearest to `start`) to a victim.

        victim_id None: the victim with the shortest route (lowest id on a tie). The path
        ends with the victim node; None when no (such) victim is reachable.
        """
        store = self._store
        if victim_id is not None and store.node(victim_id).kind is not _VICTIM:
            raise KeyError(f'node {victim_id} is not a victim')
        source = ENTRANCE if start is None else self.nearest_waypoint_id(start)
        distances, predecessors = self.shortest_from(source)
        if victim_id is None:
            best, best_distance = -1, math.inf
            for i in store.indexes[_VICTIM].ids():
                d = float(distances[i])
                if d < best_distance:
                    best, best_distance = i, d
            if best < 0:
                return None
            victim_id = best
        return graph.extract_path(distances, predecessors, source, victim_id)

    def reachable_victims(self) -> list[int]:
        """Ids of the victims with a trusted route from the entrance, ascending."""
        victims = self._store.indexes[_VICTIM].ids()
        if not victims:
            return []
        distances, _ = self.shortest_from(ENTRANCE)
        return [i for i in victims if math.isfinite(float(distances[i]))]
