"""The constructive self-organizing map (CSOM) of waypoints and victims (docs/architecture.md).

Rules of the paper, as implemented by `ConstructiveSOM.observe`:

- Start: node 0, a fixed WAYPOINT at (0, 0, 0): the entrance (hits 0, confidence 1.0).
- The winner is the nearest node *of the observation's class only* (`GridIndex`, exact).
- Victim observations with confidence below `victim_confidence_threshold` are counted
  (`stats['ignored_low_confidence']`) and change nothing else.
- Winner closer than the class's insertion distance (strictly): Kohonen's rule
  `w += h * alpha * (p - w)` on the winner (h = 1) and on its graph neighbours up to
  `vicinity_hops` away over *trusted* edges (h = neighbour_factor ** hops), same class only,
  never a fixed node, never a neighbour farther than `vicinity_radius` from the winner. Victim
  steps are multiplied by the observation's confidence; waypoint steps are not (the paper
  weights victims only). The winner's hits grow by one and its average confidence is the
  running mean of the confidences of the observations it won. Otherwise a new node of the
  observation's class is created there (hits 1, confidence = the observation's).
- Fix rule: a node with hits >= fix_hits and average confidence >= fix_confidence becomes
  fixed and never moves again (it still wins, counts hits and links).
- Victim lifecycle (the rules in csom_mapper.core.victims): each victim node has a state
  and a support; only active and confirmed ones are shown (routes, `reachable_victims`,
  `summary`); `look` applies a camera frame's negative evidence, `victim_command` the
  operator's confirm / discard / reset; duplicates merge; discarded nodes win nothing and
  hold back new nodes within discard_radius.

Where the paper is silent (docs/decisions.md; docs/architecture.md says where each lives):

- Edges come from evidence only. Waypoint-waypoint: when the waypoint node of this
  observation (winner or new node) differs from the previous one, they lie within
  `link_radius`, and the move was continuous (`Observation.continuous`: no re-initialised
  estimate in between) and, for an untracked pose (a raw fix: `Observation.tracked` False),
  at most `max_step` long (more is a GPS jump, not a traversal), their edge gains 1 evidence
  (one transition = one piece of evidence). A tracked estimate (the fused filter) is not held
  to max_step: its steps follow the noise level (GPS alone at 0.3 m moves 0.5 m between two
  observations often), and it reports its jumps itself.
  Victim-waypoint: each accepted victim observation adds 1 evidence to the edge between its
  victim node and the last waypoint node (where the robot was), if within `victim_link_radius`.
  Such an edge is a line of sight checked against the obstacles seen so far; an obstacle cell
  seen later on it refutes it (the edge is dropped, `stats['refuted_edges']`).
- Edges with evidence below `min_edge_evidence` (default 1, see `csom_mapper.core.params` for
  why) are kept (and saved) but not trusted: neither the Kohonen vicinity nor the graph
  queries use them.
- Queries run over trusted edges with the Euclidean length as the edge cost. Victims are dead
  ends: a route may end (or start) at a victim, never pass through one (a victim seen from two
  waypoints is no passage between them).

Determinism: no randomness, no iteration over sets; the same observations give the same map
bit for bit, and a saved map continues learning exactly as the original would.

Speed: observe() is O(1) in the map size (grid lookup of 3 x 3 cells, the winner's
neighbours), with pure-Python floats; scipy is used only by the graph queries.

`ConstructiveSOM` is a facade over parts that share one `NodeStore` (node_store.py), each
with one job: learning (learning.py), linking and sight evidence (linking.py), routing
(routing.py), persistence (persistence.py) and the victim lifecycle (victim_lifecycle.py).
"""

from __future__ import annotations

from collections.abc import Sequence

from csom_mapper.core import graph, persistence
from csom_mapper.core.checks import check_datum, check_frame
from csom_mapper.core.evidence_grid import Grid
from csom_mapper.core.learning import Learner, ObserveResult
from csom_mapper.core.linking import Linker
from csom_mapper.core.node_store import ENTRANCE, NodeStore, Walk
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.routing import Router
from csom_mapper.core.state import Edge, MapState, Node, PriorEdge, PriorNode
from csom_mapper.core.victim_lifecycle import VictimLifecycle
from csom_mapper.core.victims import CameraView, VictimRecord

__all__ = ['ENTRANCE', 'ConstructiveSOM', 'Edge', 'Node', 'ObserveResult', 'Walk']

_VICTIM = NodeClass.VICTIM


class ConstructiveSOM:
    """A constructive SOM of waypoints and victims; see the module docstring for the rules."""

    def __init__(self, params: CsomParams | None = None, *, frame: str = 'map',
                 datum: Sequence[float] | None = None) -> None:
        if params is None:
            params = CsomParams()
        if not isinstance(params, CsomParams):
            raise TypeError(f'params must be a CsomParams, got {type(params).__name__}')
        store = NodeStore(params, check_frame(frame), check_datum(datum))
        self._store = store
        self._router = Router(store)
        self._lifecycle = VictimLifecycle(store, self._router)
        self._linker = Linker(store)
        self._learner = Learner(store, self._linker, self._lifecycle)

    def reset(self) -> None:
        """Back to the single fixed entrance node; parameters, frame and datum are kept."""
        self._store.reset()

    # -------------------------------------------------------------- learning

    def observe(self, obs: Observation) -> ObserveResult:
        """Learn from one observation (the rules of the module docstring)."""
        return self._learner.observe(obs)

    def see_obstacles(self, points: Sequence[tuple[float, float]]) -> None:
        """Evidence of obstacles: points (m, map frame, ground plane) where a range sensor hit
        something (see `csom_mapper.core.params`: obstacle_cell). A segment through a cell with
        a hit, unless the robot swept that cell, is not traversable: no edge along it, no
        winner behind it; a victim edge it crosses is refuted (`Linker.see_obstacles`)."""
        self._linker.see_obstacles(points)

    # ------------------------------------------------------------ properties

    @property
    def params(self) -> CsomParams:
        """The parameters in force."""
        return self._store.params

    @property
    def frame(self) -> str:
        """The frame of every position (ROS frame id)."""
        return self._store.frame

    @property
    def datum(self) -> tuple[float, float, float] | None:
        """(latitude, longitude, altitude) of the local origin (the entrance), or None."""
        return self._store.datum

    def set_frame(self, frame: str) -> None:
        """Name the frame the positions are in (e.g. 'odom' for a map built from odometry)."""
        self._store.frame = check_frame(frame)

    def set_datum(self, datum: Sequence[float] | None) -> None:
        """Set (or clear) the geodetic datum; ValueError when it is not a valid one."""
        self._store.datum = check_datum(datum)

    def set_params(self, params: CsomParams) -> None:
        """Change the parameters live; the map is kept, the indexes rebuilt if needed."""
        if not isinstance(params, CsomParams):
            raise TypeError(f'params must be a CsomParams, got {type(params).__name__}')
        self._store.set_params(params)

    def with_params(self, params: CsomParams) -> ConstructiveSOM:
        """A copy of this map with other parameters (this map is unchanged)."""
        copy = ConstructiveSOM.from_state(self.state())
        copy.set_params(params)
        return copy

    def __len__(self) -> int:
        return len(self._store.kinds)

    @property
    def nodes(self) -> tuple[Node, ...]:
        """Every node, ordered by id (a snapshot, cached until the map changes)."""
        return self._store.nodes()

    def node(self, node_id: int) -> Node:
        """The node with this id; KeyError when there is none."""
        return self._store.node(node_id)

    @property
    def edges(self) -> tuple[Edge, ...]:
        """Every edge (trusted or not) as Edge(a, b, evidence), a < b, sorted."""
        return self._store.edges()

    def trusted_edges(self) -> tuple[Edge, ...]:
        """The edges with evidence >= min_edge_evidence: the ones queries use."""
        least = self._store.params.min_edge_evidence
        return tuple(e for e in self.edges if e.evidence >= least)

    def neighbours(self, node_id: int, *, trusted: bool = True) -> list[int]:
        """Ids linked to a node (over trusted edges unless trusted=False), ascending."""
        store = self._store
        store.node(node_id)
        least = store.params.min_edge_evidence if trusted else 1
        return sorted(v for v, evidence in store.adjacency[node_id].items()
                      if evidence >= least)

    @property
    def last_waypoint(self) -> int | None:
        """The waypoint node of the latest waypoint observation (where the robot is), or None."""
        last = self._store.last_waypoint
        return None if last < 0 else last

    def swap_walk(self, walk: Walk) -> Walk:
        """Follow another robot's walk (`Walk`: its last waypoint, trail and camera frame)
        and hand back the one followed until now, to swap back later: one map learning from
        several robots, each robot's moves linking its own way. `Walk()` is a robot that has
        not moved yet. ValueError for a walk at a node the map does not have."""
        return self._store.swap_walk(walk)

    @property
    def stats(self) -> dict[str, int]:
        """Counters of what observe() did, and the size of the map."""
        store = self._store
        least = store.params.min_edge_evidence
        trusted = sum(1 for a, neighbours in enumerate(store.adjacency)
                      for b, evidence in neighbours.items() if b > a and evidence >= least)
        return {
            'observations': store.observations,
            'inserted': store.inserted,
            'updated': store.updated,
            'ignored_low_confidence': store.ignored_low_confidence,
            'nodes': len(store.kinds),
            'waypoints': len(store.indexes[NodeClass.WAYPOINT]),
            'victims': len(store.indexes[_VICTIM]),
            'shown_victims': len(self.shown_victims()),
            'fixed': sum(store.fixed),
            'edges': store.edge_count,
            'trusted_edges': trusted,
            'obstacle_cells': store.grid.n_walls(),
            'swept_cells': store.grid.n_swept(),
            'refuted_edges': store.refuted_edges,
        }

    # --------------------------------------------------------------- queries

    def nearest(self, kind: NodeClass | str, position: Sequence[float]) -> Node | None:
        """The node of this class nearest to position (lowest id on a tie), None if none."""
        return self._router.nearest(kind, position)

    def route(self, a_id: int, b_id: int) -> list[int] | None:
        """Shortest route a -> b over trusted edges (Euclidean lengths), None if unreachable."""
        return self._router.route(a_id, b_id)

    def route_length(self, path: Sequence[int]) -> float:
        """The length (m) of a route given as node ids."""
        return self._router.route_length(path)

    def nearest_waypoint_id(self, position: Sequence[float]) -> int:
        """The id of the waypoint nearest to a position (the entrance always exists)."""
        return self._router.nearest_waypoint_id(position)

    def route_to_victim(self, victim_id: int | None = None,
                        start: Sequence[float] | None = None) -> list[int] | None:
        """Route from the entrance (or the waypoint nearest to `start`) to a victim.

        victim_id None: the victim with the shortest route (lowest id on a tie). The path
        ends with the victim node; None when no (such) victim is reachable.
        """
        return self._router.route_to_victim(victim_id, start)

    def reachable_victims(self) -> list[int]:
        """Ids of the victims with a trusted route from the entrance, ascending."""
        return self._router.reachable_victims()

    def shortest_from(self, source: int) -> tuple[graph.Distances, graph.Predecessors]:
        """Route lengths (m, inf: no route) and predecessors from node `source` to every node,
        over the edges `route` uses: one search for many targets (csom_mapper.core.frontiers)."""
        self._store.node(source)
        return self._router.shortest_from(source)

    @property
    def evidence(self) -> Grid:
        """The grid of obstacle hits and swept cells (csom_mapper.core.evidence_grid), to read:
        only the map writes it."""
        return self._store.grid

    # ------------------------------------------------- prior graph, snapshot

    def add_prior(self, nodes: Sequence[PriorNode], edges: Sequence[PriorEdge], *,
                  merge_distance: float = 1e-6) -> dict[int, int]:
        """Add prior nodes and edges (a graph known before the run, e.g. a Nav2 route graph).

        A prior node maps to an existing node of its class within merge_distance (default:
        the same point, e.g. the entrance at the origin), which then takes the prior's hits
        and confidence if it was never observed; else it becomes a new node. Prior edges are
        undirected; an edge gets at least the prior's evidence. Reading a file's metadata into
        `PriorNode`s is the formats layer's job (`csom_mapper.formats.route_graph`).
        Returns prior node id -> map node id. ValueError, before anything is added, for a
        position beyond MAX_COORDINATE or edges that would sweep more than
        MAX_PRIOR_SWEPT_CELLS cells (csom_mapper.core.persistence).
        """
        return persistence.add_prior(self._store, nodes, edges, merge_distance=merge_distance)

    def state(self) -> MapState:
        """Everything the map needs to continue learning exactly where it stopped (a copy)."""
        return persistence.snapshot(self._store)

    @classmethod
    def from_state(cls, data: MapState) -> ConstructiveSOM:
        """The map a `state()` snapshot describes (the map file's loader builds on this)."""
        som = cls(data.params, frame=data.frame, datum=data.datum)
        persistence.restore(som._store, som._lifecycle, data)
        return som

    def summary(self) -> str:
        """A few lines for people: sizes, victims and whether they are reachable."""
        s = self.stats
        reachable = set(self.reachable_victims())
        lines = [
            f'map: {s["waypoints"]} waypoints, {s["victims"]} victims, {s["fixed"]} fixed, '
            f'{s["edges"]} edges ({s["trusted_edges"]} trusted)',
            f'observations: {s["observations"]} ({s["inserted"]} inserted, {s["updated"]} '
            f'updated, {s["ignored_low_confidence"]} ignored as low-confidence victims)',
        ]
        for i in self.shown_victims():
            n = self.node(i)
            x, y, z = n.position
            state = 'reachable' if i in reachable else 'NOT reachable'
            lines.append(f'victim {i}: ({x:.2f}, {y:.2f}, {z:.2f}) hits {n.hits} '
                         f'confidence {n.confidence:.2f} {"fixed" if n.fixed else "variable"},'
                         f' {self._store.victims.state(i).value}, {state} from the entrance')
        return '\n'.join(lines)

    # ------------------------------------------------------- victim lifecycle

    def look(self, view: CameraView, seen: Sequence[Sequence[float]],
             stamp: float | None = None) -> tuple[int, ...]:
        """Negative evidence of one camera frame (csom_mapper.core.victims): `view` is where
        the camera looked, `seen` the frame's detections (m, map frame, any confidence; empty:
        it saw nobody). Each candidate or active victim in view, with no detection within
        victim_insertion_distance and a sight line the map knows clear, loses
        victim_negative_support (`VictimLifecycle.look`). Returns those nodes' ids. Nothing
        in robot mode."""
        return self._lifecycle.look(view, seen, stamp)

    def refute(self, points: Sequence[Sequence[float]], radius: float,
               stamp: float | None = None) -> tuple[int, ...]:
        """Detections measured larger than a person at `points` (m, map frame, ground plane):
        each candidate or active victim within `radius` of one is refuted (inactive, support
        0; csom_mapper.core.victims). Returns those nodes' ids. Nothing in robot mode, without
        negative evidence, or at radius 0."""
        return self._lifecycle.refute(points, radius, stamp)

    def victim_command(self, node_id: int, command: str, stamp: float | None = None) -> bool:
        """The operator's 'confirm', 'discard' or 'reset' of a victim node (see
        csom_mapper.core.victims); True when anything changed, False for a repeat.
        VictimError for an id that is no node, a waypoint, a merged node, a bad command."""
        return self._lifecycle.command(node_id, command, stamp)

    def victim(self, node_id: int) -> VictimRecord:
        """The lifecycle record of a victim node (VictimError: no such victim)."""
        return self._lifecycle.record(node_id)

    @property
    def victims(self) -> tuple[VictimRecord, ...]:
        """Every victim node's record, by id (shown or not)."""
        return self._store.victims.records()

    def is_shown(self, node_id: int) -> bool:
        """A waypoint, or a victim that is reported (active or confirmed, not merged)."""
        return self._lifecycle.is_shown(node_id)

    def shown_victims(self) -> list[int]:
        """The ids of the reported victims (active or confirmed, not merged), ascending."""
        return self._lifecycle.shown_victims()
