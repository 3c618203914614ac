"""The map's shared state (`NodeStore`): the nodes' columns, the edges' evidence, the per-class
indexes, the victims' records, the evidence grid, where the robot is, and the counters.

Every part of the map (learning.py, linking.py, routing.py, persistence.py,
victim_lifecycle.py) reads and changes this one object; `ConstructiveSOM` (som.py) is their
facade. The columns are parallel lists by node id that are cleared in place, never replaced,
so a part may hold them in locals (the grid, the indexes and the parameters are replaced).
`version` grows with every change the queries' caches depend on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from csom_mapper.core.evidence_grid import EvidenceGrid, Grid
from csom_mapper.core.observation import NodeClass
from csom_mapper.core.params import CsomParams
from csom_mapper.core.spatial_index import GridIndex
from csom_mapper.core.state import Edge, Node
from csom_mapper.core.victims import VictimBook

__all__ = ['ENTRANCE', 'NodeStore', 'Walk']

#: The id of the entrance: the fixed waypoint at (0, 0, 0) every map starts from.
ENTRANCE = 0
_WAYPOINT = NodeClass.WAYPOINT
_VICTIM = NodeClass.VICTIM


@dataclass(slots=True)
class Walk:
    """What the map keeps of one robot's walk, not of the world: the waypoint it won last
    and where it was (-1, the origin: no waypoint yet), its trail since it entered that
    waypoint's region, and its camera frame under way (the separation rule). A new Walk is
    the walk of a map that has just started. One map fed several robots keeps one per robot
    (`NodeStore.swap_walk`): each robot's moves link its own waypoints, never another's."""

    last_waypoint: int = -1
    last_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    trail: list[tuple[float, float, float]] = field(default_factory=list)
    victim_frame: tuple[float, list[tuple[int, float, float, float]]] | None = None


class NodeStore:
    """The state every part of the map shares; see the module docstring."""

    __slots__ = ('_nodes_cache', 'adjacency', 'confidences', 'datum', 'edge_count', 'fixed',
                 'frame', 'grid', 'hits', 'ignored_low_confidence', 'indexes', 'inserted',
                 'kinds', 'last_position', 'last_waypoint', 'observations', 'params',
                 'refuted_edges', 'trail', 'updated', 'version', 'victim_frame', 'victims', 'xs',
                 'ys', 'zs')

    def __init__(self, params: CsomParams, frame: str,
                 datum: tuple[float, float, float] | None) -> None:
        self.params = params
        self.frame = frame
        self.datum = datum
        self.kinds: list[NodeClass] = []
        self.xs: list[float] = []
        self.ys: list[float] = []
        self.zs: list[float] = []
        self.hits: list[int] = []
        self.confidences: list[float] = []
        self.fixed: list[bool] = []
        #: adjacency[a][b]: the evidence of edge a-b (kept on both ends)
        self.adjacency: list[dict[int, int]] = []
        self.indexes: dict[NodeClass, GridIndex] = {}
        self.victims = VictimBook()
        self.version = 0
        self.make_indexes()
        self.reset()

    # ---------------------------------------------------------------- whole map

    def make_indexes(self) -> None:
        """One index per class at its insertion distance, holding every waypoint and every
        victim still in play."""
        params = self.params
        self.indexes = {
            _WAYPOINT: GridIndex(params.waypoint_insertion_distance, self.xs, self.ys, self.zs),
            _VICTIM: GridIndex(params.victim_insertion_distance, self.xs, self.ys, self.zs),
        }
        for i, kind in enumerate(self.kinds):
            if kind is _WAYPOINT or self.victims.live(i):
                self.indexes[kind].insert(i)

    def clear(self) -> None:
        """No node, no edge, no evidence, no counts; parameters, frame and datum are kept."""
        for column in (self.kinds, self.xs, self.ys, self.zs, self.hits, self.confidences,
                       self.fixed, self.adjacency):
            column.clear()
        for index in self.indexes.values():
            index.clear()
        self.victims.clear()
        self.last_waypoint = -1
        self.last_position = (0.0, 0.0, 0.0)
        # obstacle hits and the cells the robot's body swept
        self.grid: Grid = EvidenceGrid(self.params.obstacle_cell, self.params.chord_tolerance)
        # waypoint observations since the robot entered the last winner's region
        self.trail: list[tuple[float, float, float]] = []
        # the camera frame under way: its stamp and the victim nodes its detections won, each
        # with the detection (node, x, y, z): the separation rule's memory (victim_lifecycle)
        self.victim_frame: tuple[float, list[tuple[int, float, float, float]]] | None = None
        self.observations = 0
        self.inserted = 0
        self.updated = 0
        self.ignored_low_confidence = 0
        self.edge_count = 0
        self.refuted_edges = 0
        self.version += 1
        self._nodes_cache: tuple[int, tuple[Node, ...]] = (-1, ())

    def reset(self) -> None:
        """Back to the single fixed entrance node."""
        self.clear()
        self.add_node(_WAYPOINT, 0.0, 0.0, 0.0, hits=0, confidence=1.0, fixed=True)

    def set_params(self, params: CsomParams) -> None:
        """Other parameters, the map kept: the indexes rebuilt for other insertion distances,
        the evidence dropped for another grid."""
        old = self.params
        self.params = params
        if (old.waypoint_insertion_distance != params.waypoint_insertion_distance
                or old.victim_insertion_distance != params.victim_insertion_distance):
            self.make_indexes()
        if (old.obstacle_cell, old.chord_tolerance) != (params.obstacle_cell,
                                                        params.chord_tolerance):
            # binned in the old cells; new evidence rebuilds them
            self.grid = EvidenceGrid(params.obstacle_cell, params.chord_tolerance)
        self.version += 1

    # ---------------------------------------------------------------- changes

    def add_node(self, kind: NodeClass, x: float, y: float, z: float, *, hits: int,
                 confidence: float, fixed: bool) -> int:
        """A node at (x, y, z), indexed in its class; its id."""
        i = len(self.kinds)
        self.kinds.append(kind)
        self.xs.append(x)
        self.ys.append(y)
        self.zs.append(z)
        self.hits.append(hits)
        self.confidences.append(confidence)
        self.fixed.append(fixed)
        self.adjacency.append({})
        self.indexes[kind].insert(i)
        return i

    def insert(self, kind: NodeClass, px: float, py: float, pz: float,
               confidence: float) -> int:
        """A new node of one observation (hits 1; fixed at once when fix_hits is 1 and the
        confidence is enough), counted in stats['inserted']."""
        params = self.params
        self.inserted += 1
        fixed = params.fix_hits <= 1 and confidence >= params.fix_confidence
        return self.add_node(kind, px, py, pz, hits=1, confidence=confidence, fixed=fixed)

    def add_evidence(self, a: int, b: int, amount: int = 1) -> None:
        """`amount` more evidence of edge a-b (the edge made at its first)."""
        evidence = self.adjacency[a].get(b, 0)
        if evidence == 0:
            self.edge_count += 1
        evidence += amount
        self.adjacency[a][b] = evidence
        self.adjacency[b][a] = evidence

    def refute_edge(self, a: int, b: int) -> None:
        """Drop edge a-b on evidence against it, counted in stats['refuted_edges']."""
        del self.adjacency[a][b]
        del self.adjacency[b][a]
        self.edge_count -= 1
        self.refuted_edges += 1

    def swap_walk(self, walk: Walk) -> Walk:
        """Make `walk` the one the map follows and hand back the one it followed: its very
        objects, moved, not copied, so that swapping back continues it exactly. The nodes,
        edges and evidence are the world's and stay; no query's cache depends on the walk."""
        previous = Walk(self.last_waypoint, self.last_position, self.trail, self.victim_frame)
        if walk.last_waypoint >= len(self.kinds):
            raise ValueError(f'walk at waypoint {walk.last_waypoint}: the map has '
                             f'{len(self.kinds)} nodes')
        self.last_waypoint = walk.last_waypoint
        self.last_position = walk.last_position
        self.trail = walk.trail
        self.victim_frame = walk.victim_frame
        return previous

    # ---------------------------------------------------------------- reading

    def squared_distance(self, a: int, b: int) -> float:
        """The squared distance (m^2) between nodes a and b."""
        xs, ys, zs = self.xs, self.ys, self.zs
        dx = xs[a] - xs[b]
        dy = ys[a] - ys[b]
        dz = zs[a] - zs[b]
        return dx * dx + dy * dy + dz * dz

    def node(self, node_id: int) -> Node:
        """The node with this id; KeyError when there is none."""
        if isinstance(node_id, bool) or not isinstance(node_id, int) \
                or not 0 <= node_id < len(self.kinds):
            raise KeyError(f'no node with id {node_id!r}')
        i = node_id
        return Node(i, self.kinds[i], (self.xs[i], self.ys[i], self.zs[i]), self.hits[i],
                    self.confidences[i], self.fixed[i])

    def nodes(self) -> tuple[Node, ...]:
        """Every node by id (a snapshot, cached until the map changes)."""
        version, cached = self._nodes_cache
        if version != self.version or len(cached) != len(self.kinds):
            cached = tuple(self.node(i) for i in range(len(self.kinds)))
            self._nodes_cache = (self.version, cached)
        return cached

    def edges(self) -> tuple[Edge, ...]:
        """Every edge (trusted or not) as Edge(a, b, evidence), a < b, sorted."""
        out = []
        for a, neighbours in enumerate(self.adjacency):
            for b in sorted(neighbours):
                if b > a:
                    out.append(Edge(a, b, neighbours[b]))
        return tuple(out)
