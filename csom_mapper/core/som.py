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

Where the paper is silent (README "Decisions"; docs/architecture.md says where each lives):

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
with one job: learning (`Learner`), linking and sight evidence (`Linker`), routing
(routing.py), persistence (persistence.py) and the victim lifecycle (victim_lifecycle.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from csom_mapper.core import persistence, speedups
from csom_mapper.core.checks import MAX_COORDINATE, check_datum, check_frame
from csom_mapper.core.errors import ObservationError
from csom_mapper.core.evidence_grid import beside, cells_of, sight_end
from csom_mapper.core.node_store import ENTRANCE, NodeStore
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.routing import Router
from csom_mapper.core.spatial_index import GridIndex
from csom_mapper.core.state import Edge, MapState, Node, PriorEdge, PriorNode
from csom_mapper.core.victim_lifecycle import VictimLifecycle
from csom_mapper.core.victims import CameraView, VictimRecord

__all__ = ['ENTRANCE', 'ConstructiveSOM', 'Edge', 'Node', 'ObserveResult']

_WAYPOINT = NodeClass.WAYPOINT
_VICTIM = NodeClass.VICTIM


class Linker:
    """The edges of a node store from the robot's moves and sightings, and their refutation."""

    __slots__ = ('_store',)

    def __init__(self, store: NodeStore) -> None:
        self._store = store

    # ----------------------------------------------------------- obstacle evidence

    def see_obstacles(self, points: Sequence[tuple[float, float]]) -> None:
        """Evidence of obstacles: points (m, map frame, ground plane) where a range sensor hit
        something (see `csom_mapper.core.params`: obstacle_cell). A segment through a cell with
        a hit, unless the robot swept that cell, is not traversable: no edge along it, no
        winner behind it."""
        store = self._store
        cell = store.params.obstacle_cell
        if cell == 0.0 or not points:
            return
        bad = [(x, y) for x, y in points
               if not (math.isfinite(x) and math.isfinite(y)
                       and abs(x) <= MAX_COORDINATE and abs(y) <= MAX_COORDINATE)]
        if bad:  # refused whole, before any hit is kept
            raise ObservationError(f'obstacle point must be finite and within '
                                   f'{MAX_COORDINATE:g} m of the origin, got {bad[0]}')
        fresh = store.grid.add_hits(points)
        if fresh and store.indexes[_VICTIM]:
            self._refute_sight_lines(fresh)
        store.version += 1

    def _refute_sight_lines(self, fresh: list[int]) -> None:
        """Drop the victim edges that run through an obstacle cell seen only now.

        A victim edge stands for a line of sight, checked against the obstacle evidence of the
        moment it was seen (`link_victim`); a wall the IR sees later between the two nodes is
        evidence against it (most edges through walls were sight lines past a corner the IR
        saw only afterwards). Waypoint edges need no such check: they run through swept cells
        only, where a hit does not count. Dropped edges are counted
        (`stats['refuted_edges']`); the next sighting from a clear place links again. A wall
        seen beside a line makes it grazing (`link_victim`): it goes too when its victim has
        a clean line seen more often than it, and trusted (a line on the evidence of one
        sighting can be refuted in turn; GPS alone, which smears the hits, split a victim
        off that way).
        """
        store = self._store
        inverse = 1.0 / store.params.obstacle_cell
        xs, ys, adjacency, grid = store.xs, store.ys, store.adjacency, store.grid
        cells = cells_of(fresh)
        # the box of the fresh cells and the cells beside them
        lo_i = min(i for i, _ in cells) - 1
        hi_i = max(i for i, _ in cells) + 1
        lo_j = min(j for _, j in cells) - 1
        hi_j = max(j for _, j in cells) + 1
        targets = set(fresh)
        around = beside(fresh)
        for v in store.indexes[_VICTIM].ids():
            vx, vy = xs[v], ys[v]
            for w in list(adjacency[v]):
                wx, wy = xs[w], ys[w]
                # cells are floor(coordinate / cell): a segment outside their box misses all
                if (max(vx, wx) * inverse < lo_i or min(vx, wx) * inverse >= hi_i + 1
                        or max(vy, wy) * inverse < lo_j or min(vy, wy) * inverse >= hi_j + 1):
                    continue
                end = self.sight_end(wx, wy, vx, vy)
                if end is None or not grid.crosses(wx, wy, end[0], end[1], around):
                    continue
                if grid.crosses(wx, wy, end[0], end[1], targets) or \
                        self._has_clean_sight(v, but=w, over=adjacency[v][w]):
                    store.refute_edge(v, w)

    # ----------------------------------------------------------- waypoint edges

    def link_path(self, a: int, b: int, path: list[tuple[float, float, float]],
                  confidence: float) -> None:
        """Link a to b as the robot went: its path since it entered a's region (and on to b).

        The straight edge a-b stands for that path only if every point of it after its
        closest approach to a (up to the last, the robot's position now, in b's region) lies
        within chord_tolerance of the segment and the segment crosses no obstacle evidence.
        Else the path is simplified greedily ("string pulling"): a waypoint is inserted at
        the farthest point that still satisfies this from the previous one, and so on to b.
        When not even the first point after the closest approach is clear of a, the pulling
        starts again from where the robot entered a's region: a won there, so the way to it
        was clear (a node of an earlier pass wins on a later one that never comes near it;
        its closest approach is then the far end of the trail, across space the robot never
        swept, which once split a map in two). Gives up (no link) when neither start is
        clear, which obstacle evidence on the robot's own path can do.
        """
        store = self._store
        tolerance = store.params.chord_tolerance
        if tolerance == 0.0 and not store.grid.has_walls:
            store.add_evidence(a, b)
            return
        if tolerance == 0.0:
            self._pull(a, b, [], confidence)
            return
        ax, ay = store.xs[a], store.ys[a]
        i0 = min(range(len(path)), key=lambda i: (path[i][0] - ax) ** 2 + (path[i][1] - ay) ** 2)
        if not self._pull(a, b, path[i0 + 1:], confidence) and i0 > 0:
            self._pull(a, b, path, confidence)

    def _pull(self, a: int, b: int, points: list[tuple[float, float, float]],
              confidence: float) -> bool:
        """String pulling from a through `points` to b (`link_path`); False when not even the
        first step from a is clear (nothing was linked), else True."""
        store = self._store
        xs, ys = store.xs, store.ys
        bx, by = xs[b], ys[b]
        anchor, i = a, 0
        for _ in range(len(points) + 1):
            ax, ay = xs[anchor], ys[anchor]
            if self._clear_way(ax, ay, bx, by, points, i, len(points)):
                store.add_evidence(anchor, b)
                return True
            best = -1
            for k in range(i, len(points)):
                if self._clear_way(ax, ay, points[k][0], points[k][1], points, i, k):
                    best = k
                elif best >= 0:
                    break
            if best < 0:
                return anchor != a
            tx, ty, tz = points[best]
            if (tx, ty) == (bx, by):  # b stands where the robot is: no second node there
                store.add_evidence(anchor, b)
                return True
            node = store.insert(_WAYPOINT, tx, ty, tz, confidence)
            store.add_evidence(anchor, node)
            anchor, i = node, best + 1
        return True

    def _clear_way(self, ax: float, ay: float, bx: float, by: float,
                   points: list[tuple[float, float, float]], i: int, k: int, *,
                   swept: bool = True, walls: bool = True) -> bool:
        """Segment ab crosses no obstacle evidence (and, with `swept`, only cells the robot
        swept; without `walls`, the caller checked the evidence), and points[i:k] lie within
        chord_tolerance of it."""
        store = self._store
        return store.grid.clear_way(ax, ay, bx, by, points, i, k,
                                    store.params.chord_tolerance ** 2, swept, walls)

    # ----------------------------------------------------------- victim edges

    def link_victim(self, w: int, v: int) -> None:
        """A victim seen from the robot, where waypoint w won last: the edge w-v stands for
        the line of sight only if the robot (its latest waypoint observation) was within
        chord_tolerance of it and it crosses no obstacle evidence; else a waypoint is put
        where the robot was, linked to w as the robot went, and the victim to it.

        A line that passes within one cell of a hit grazes a wall (`sight_clear` with
        `margin`): the IR sees a wall's near face only, so such a line may run through the
        wall's far half (the victim edges through walls left after the refutation clipped
        the unseen half of a wall's end by 0.06-0.1 m). A clean line is taken first, the
        shortcut's, then the robot's own; a grazing line links a victim only while it has no
        clean one (weak evidence of a way beats none: GPS alone smears the hits over 0.2 m),
        and the victim's first clean line drops its grazing ones (counted with the refuted
        edges).
        """
        store = self._store
        xs, ys = store.xs, store.ys
        robot = store.last_position
        rx, ry, rz = robot
        vx, vy = xs[v], ys[v]
        # a line of sight is not swept by the robot's body: obstacle evidence only, short of
        # the person's body (victim_body_radius)
        short = self.sight_clear(xs[w], ys[w], vx, vy) and self._clear_way(
            xs[w], ys[w], vx, vy, [robot], 0, 1, swept=False, walls=False)
        if short and self.sight_clear(xs[w], ys[w], vx, vy, margin=True):
            self._link_sight(w, v, clean=True)
            return
        own = self.sight_clear(rx, ry, vx, vy)
        if not own:
            if short and not self._has_clean_sight(v):
                self._link_sight(w, v, clean=False)
            return  # else not even from where the robot stood: no evidence of a way
        clean = self.sight_clear(rx, ry, vx, vy, margin=True)
        if not clean and self._has_clean_sight(v):
            return
        if short and not clean:
            self._link_sight(w, v, clean=False)
            return
        confidence = store.confidences[w]
        node = store.insert(_WAYPOINT, rx, ry, rz, confidence)
        self.link_path(w, node, store.trail or [robot], confidence)
        self._link_sight(node, v, clean=clean)
        store.last_waypoint = node
        store.trail = [robot]

    def _has_clean_sight(self, v: int, but: int = -1, over: int = 0) -> bool:
        """Victim v has an edge (other than the one to `but`) whose line of sight grazes no
        hit; with `over`, one of more evidence than that and trusted (min_edge_evidence)."""
        store = self._store
        xs, ys, vx, vy = store.xs, store.ys, store.xs[v], store.ys[v]
        least = max(over + 1, store.params.min_edge_evidence) if over else 0
        # sight_clear with margin, unrolled
        sight, radius = store.grid.sight_clear, store.params.victim_body_radius
        return any(sight(xs[u], ys[u], vx, vy, radius, True)
                   for u, evidence in store.adjacency[v].items()
                   if u != but and evidence >= least)

    def _link_sight(self, w: int, v: int, *, clean: bool) -> None:
        """One more sighting of victim v over the line from w; a clean line drops v's
        grazing ones (`link_victim`)."""
        store = self._store
        if clean:
            xs, ys, vx, vy = store.xs, store.ys, store.xs[v], store.ys[v]
            # sight_clear with margin, unrolled
            sight, radius = store.grid.sight_clear, store.params.victim_body_radius
            for u in list(store.adjacency[v]):
                if u != w and not sight(xs[u], ys[u], vx, vy, radius, True):
                    store.refute_edge(v, u)
        store.add_evidence(w, v)

    def sight_end(self, ax: float, ay: float, vx: float,
                  vy: float) -> tuple[float, float] | None:
        """Where the line of sight from a to victim node v meets the person's body (the
        point victim_body_radius short of v), or None when a is that close already."""
        return sight_end(ax, ay, vx, vy, self._store.params.victim_body_radius)

    def sight_clear(self, ax: float, ay: float, vx: float, vy: float, *,
                    margin: bool = False) -> bool:
        """The line of sight from a to victim node v crosses no obstacle evidence short of
        the person's body (with `margin`, none in a cell beside the line either)."""
        # = the segment from a to sight_end(a, v) not blocked (swept=False, with margin)
        store = self._store
        return store.grid.sight_clear(ax, ay, vx, vy, store.params.victim_body_radius, margin)


UPDATED = 'updated'
INSERTED = 'inserted'
IGNORED = 'ignored'
_REASON_WON = 'winner within insertion distance'
_REASON_NEW = 'no node of this class within insertion distance'
_REASON_LOW_CONFIDENCE = 'victim confidence below victim_confidence_threshold'
_REASON_WALL = 'the waypoints within insertion distance are behind an obstacle seen'
_REASON_DISCARDED = 'within discard_radius of a discarded victim'
_REASON_OVERRIDE = 'near a discarded victim, past victim_discard_support'
#: The longest trail of positions kept for `Linker.link_path` (at 10 Hz, several metres).
_TRAIL_MAX = 200


class ObserveResult(NamedTuple):
    """What one observation did: 'updated' | 'inserted' | 'ignored', which node, and why."""

    action: str
    node_id: int | None
    reason: str


class Learner:
    """The learning rules on a node store; linking and the victims' records are delegated."""

    __slots__ = ('_lifecycle', '_linker', '_store')

    def __init__(self, store: NodeStore, linker: Linker, lifecycle: VictimLifecycle) -> None:
        self._store = store
        self._linker = linker
        self._lifecycle = lifecycle

    def observe(self, obs: Observation) -> ObserveResult:
        """Learn from one observation (the rules of som.py's module docstring)."""
        if not isinstance(obs, Observation):
            raise ObservationError(f'expected an Observation, got {type(obs).__name__}')
        store = self._store
        params = store.params
        px, py, pz = obs.position
        confidence = obs.confidence
        store.observations += 1
        if obs.kind is _VICTIM:
            if confidence < params.victim_confidence_threshold:
                store.ignored_low_confidence += 1
                return ObserveResult(IGNORED, None, _REASON_LOW_CONFIDENCE)
            node = store.indexes[_VICTIM].within(px, py, pz)
            support = None
            if node >= 0:
                self._learn(node, _VICTIM, px, py, pz, confidence, confidence)
                result = ObserveResult(UPDATED, node, _REASON_WON)
            else:
                area, support = self._lifecycle.discarded_area(px, py, pz, confidence)
                if area >= 0 and support is None:
                    store.version += 1
                    return ObserveResult(IGNORED, area, _REASON_DISCARDED)
                node = store.insert(_VICTIM, px, py, pz, confidence)
                result = ObserveResult(INSERTED, node,
                                       _REASON_NEW if area < 0 else _REASON_OVERRIDE)
            node = self._lifecycle.seen(node, result.action == INSERTED, confidence, obs.stamp,
                                        support)
            last = store.last_waypoint
            if last >= 0:
                r = params.victim_link_radius
                if store.squared_distance(node, last) <= r * r:
                    self._linker.link_victim(last, node)
        else:
            last = store.last_waypoint
            linked = last >= 0 and obs.continuous
            lx, ly, lz = store.last_position
            if linked and not obs.tracked:
                dx, dy, dz = px - lx, py - ly, pz - lz
                linked = dx * dx + dy * dy + dz * dz <= params.max_step * params.max_step
            if params.obstacle_cell > 0.0 and params.chord_tolerance > 0.0:
                store.grid.sweep(lx if linked else px, ly if linked else py, px, py)
            node, reason = self._waypoint_winner(px, py, pz)
            if node >= 0:
                self._learn(node, _WAYPOINT, px, py, pz, confidence, 1.0)
                result = ObserveResult(UPDATED, node, _REASON_WON)
            else:
                node = store.insert(_WAYPOINT, px, py, pz, confidence)
                result = ObserveResult(INSERTED, node, reason)
            if linked and last != node \
                    and store.squared_distance(node, last) <= params.link_radius ** 2:
                self._linker.link_path(last, node, [*store.trail, (px, py, pz)], confidence)
            trail = store.trail
            if node != last or not linked:
                trail.clear()
            elif len(trail) >= _TRAIL_MAX:
                del trail[0]
            trail.append((px, py, pz))
            store.last_waypoint = node
            store.last_position = (px, py, pz)
        store.version += 1
        return result

    def _waypoint_winner(self, px: float, py: float, pz: float) -> tuple[int, str]:
        """The nearest waypoint within insertion distance that is not behind an obstacle seen
        from p; failing that the previous winner when it is within reach; else -1."""
        store = self._store
        node = store.indexes[_WAYPOINT].within(px, py, pz)
        if node < 0 or not store.grid.has_walls:
            return node, _REASON_NEW
        xs, ys = store.xs, store.ys
        blocked = store.grid.blocked
        if not blocked(px, py, xs[node], ys[node], swept=False):
            return node, _REASON_NEW
        last = store.last_waypoint
        d = store.params.waypoint_insertion_distance
        if last >= 0 and last != node:
            dx, dy, dz = xs[last] - px, ys[last] - py, store.zs[last] - pz
            if dx * dx + dy * dy + dz * dz < d * d and not blocked(px, py, xs[last], ys[last],
                                                                   swept=False):
                return last, _REASON_NEW
        return -1, _REASON_WALL

    def _learn(self, w: int, kind: NodeClass, px: float, py: float, pz: float,
               confidence: float, scale: float) -> None:
        """Kohonen update of winner w and its vicinity, then hits, confidence, fix rule."""
        store = self._store
        params = store.params
        fixed = store.fixed
        store.updated += 1
        wx, wy, wz = store.xs[w], store.ys[w], store.zs[w]
        rate = params.learning_rate * scale
        if not fixed[w]:
            self._move_toward(w, rate, px, py, pz, store.indexes[kind])
        if params.vicinity_hops > 0 and store.adjacency[w]:
            self._update_vicinity(w, kind, wx, wy, wz, px, py, pz, rate)
        hits = store.hits[w] + 1
        store.hits[w] = hits
        c = store.confidences[w]
        c += (confidence - c) / hits
        store.confidences[w] = c
        if not fixed[w] and hits >= params.fix_hits and c >= params.fix_confidence:
            fixed[w] = True

    def _move_toward(self, v: int, rate: float, px: float, py: float, pz: float,
                     index: GridIndex) -> None:
        """Kohonen's step of node v, `rate` of the way to p, under the move rule; `index`
        (v's class's) re-files it. The one move step of the winner and of its vicinity.

        The move rule: a node moves only where each of its edges stays on the swept path,
        clear of obstacle evidence (a node never drags an edge through a wall the sensors
        saw) and off the swept band's rim. The band takes every cell whose centre lies within
        chord_tolerance + half a cell of the path, so its rim cells reach 0.16 m from it with
        the defaults, past the clearance a robot keeps from a wall's end its IR never saw; a
        node dragged there by Kohonen steps took its edges through those ends (most of the
        edges through walls left once the sight lines were refuted). Checked only when the
        move takes the node into another cell of obstacle_cell: the edges were clear from
        somewhere in this cell, and the evidence has no finer grain (`moves_inside`).
        """
        store = self._store
        xs, ys, zs = store.xs, store.ys, store.zs
        vx, vy = xs[v], ys[v]
        nx, ny = vx + rate * (px - vx), vy + rate * (py - vy)
        grid = store.grid
        if grid.active and not grid.moves_inside(vx, vy, nx, ny, xs, ys, store.adjacency[v]):
            return
        xs[v] = nx
        ys[v] = ny
        vz = zs[v]
        zs[v] = vz + rate * (pz - vz)
        index.move(v)

    def _update_vicinity(self, w: int, kind: NodeClass, wx: float, wy: float, wz: float,
                         px: float, py: float, pz: float, rate: float) -> None:
        """Move same-class, variable nodes up to vicinity_hops trusted hops from w (at wx, wy,
        wz before its own step) by neighbour_factor ** hops times `rate`."""
        store = self._store
        params = store.params
        adjacency, kinds, fixed = store.adjacency, store.kinds, store.fixed
        xs, ys, zs = store.xs, store.ys, store.zs
        index = store.indexes[kind]
        least = params.min_edge_evidence
        r2 = params.vicinity_radius * params.vicinity_radius
        move = self._move_toward
        grid = store.grid
        # The default, 1 hop: the winner's direct neighbours, no search. The same result as
        # the loop below, kept apart because it saves ~12 % of observe() (csom bench core).
        if params.vicinity_hops == 1:
            step = params.neighbour_factor * rate
            if step == 0.0:
                return
            if index.compiled and speedups.compiled.vicinity(  # type: ignore[union-attr]
                    adjacency[w], adjacency, kinds, fixed, xs, ys, zs, kind, least, r2, step,
                    wx, wy, wz, px, py, pz, grid if grid.active else None, index,
                    index.filing()) is None:
                return  # the loop below, compiled (NotImplemented: a Python grid)
            for v, evidence in adjacency[w].items():
                if evidence < least or kinds[v] is not kind or fixed[v]:
                    continue
                dx, dy, dz = xs[v] - wx, ys[v] - wy, zs[v] - wz
                if dx * dx + dy * dy + dz * dz > r2:
                    continue
                move(v, step, px, py, pz, index)
            return
        frontier = [w]
        seen = {w}  # membership only, never iterated: order stays deterministic
        h = 1.0
        for _ in range(params.vicinity_hops):
            h *= params.neighbour_factor
            if h == 0.0:
                return
            step = h * rate
            following = []
            for u in frontier:
                for v, evidence in adjacency[u].items():
                    if evidence < least or v in seen:
                        continue
                    seen.add(v)
                    if kinds[v] is not kind:
                        continue  # victims are dead ends, and never moved by waypoints
                    following.append(v)
                    if fixed[v]:
                        continue
                    dx, dy, dz = xs[v] - wx, ys[v] - wy, zs[v] - wz
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    move(v, step, px, py, pz, index)
            if not following:
                return
            frontier = following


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
