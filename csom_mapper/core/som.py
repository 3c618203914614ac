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
- Victim lifecycle (issue 10, the rules in csom_mapper.core.victims): each victim node has a
  state and a support; only active and confirmed ones are shown (routes, `reachable_victims`,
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
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

from csom_mapper.core import graph, speedups
from csom_mapper.core.checks import MAX_COORDINATE, check_datum
from csom_mapper.core.errors import ObservationError, VictimError
from csom_mapper.core.evidence_grid import EvidenceGrid, Grid, cells_of, sight_end
from csom_mapper.core.evidence_grid import beside as cells_beside
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.spatial_index import GridIndex
from csom_mapper.core.state import Edge, MapState, Node, PriorEdge, PriorNode
from csom_mapper.core.victims import CameraView, VictimBook, VictimRecord, VictimState, in_view

__all__ = ['ENTRANCE', 'ConstructiveSOM', 'Edge', 'Node', 'ObserveResult']

ENTRANCE = 0
_Edges = tuple[list[int], list[int], list[float]]  # rows, cols, weights of directed edges
_WP = NodeClass.WAYPOINT
_VI = NodeClass.VICTIM

UPDATED = 'updated'
INSERTED = 'inserted'
IGNORED = 'ignored'
_R_WON = 'winner within insertion distance'
_R_NEW = 'no node of this class within insertion distance'
_R_LOW = 'victim confidence below victim_confidence_threshold'
#: The longest trail of positions kept for `_link_path` (at 10 Hz, several metres).
_TRAIL_MAX = 200
_R_WALL = 'the waypoints within insertion distance are behind an obstacle seen'
_R_DISCARDED = 'within discard_radius of a discarded victim'
_R_OVERRIDE = 'near a discarded victim, past victim_discard_support'
#: The most cells the edges of a prior graph may mark as swept (`add_prior`): 64 times what
#: Nav2's AWS warehouse graph marks with the defaults (15,586). A graph beyond it is refused
#: rather than filling the memory: one edge of 100 km would mark ten million cells.
MAX_PRIOR_SWEPT_CELLS = 1_000_000


class ObserveResult(NamedTuple):
    """What one observation did: 'updated' | 'inserted' | 'ignored', which node, and why."""

    action: str
    node_id: int | None
    reason: str


def _check_frame(frame: object) -> str:
    if not isinstance(frame, str) or not frame:
        raise ValueError(f'frame must be a non-empty string, got {frame!r}')
    return frame


def _check_position(position: Any, what: str = 'position') -> tuple[float, float, float]:
    try:
        p = tuple(float(v) for v in position)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f'{what} must be 3 numbers, got {position!r}') from None
    if len(p) != 3 or not all(math.isfinite(v) and abs(v) <= MAX_COORDINATE for v in p):
        raise ValueError(f'{what} must be 3 finite numbers within {MAX_COORDINATE:g} m of the '
                         f'origin, got {position!r}')
    return (p[0], p[1], p[2])


class ConstructiveSOM:
    """A constructive SOM of waypoints and victims; see the module docstring for the rules."""

    def __init__(self, params: CsomParams | None = None, *, frame: str = 'map',
                 datum: Sequence[float] | None = None) -> None:
        if params is None:
            params = CsomParams()
        if not isinstance(params, CsomParams):
            raise TypeError(f'params must be a CsomParams, got {type(params).__name__}')
        self._params = params
        self._frame = _check_frame(frame)
        self._datum = check_datum(datum)
        self._kinds: list[NodeClass] = []
        self._xs: list[float] = []
        self._ys: list[float] = []
        self._zs: list[float] = []
        self._hits: list[int] = []
        self._conf: list[float] = []
        self._fixed: list[bool] = []
        self._adj: list[dict[int, int]] = []
        self._index: dict[NodeClass, GridIndex] = {}
        self._victims = VictimBook()
        self._make_indexes()
        self._clear()
        self._add_node(_WP, 0.0, 0.0, 0.0, hits=0, confidence=1.0, fixed=True)

    # ----------------------------------------------------------------- state

    def _make_indexes(self) -> None:
        p = self._params
        self._index = {
            _WP: GridIndex(p.waypoint_insertion_distance, self._xs, self._ys, self._zs),
            _VI: GridIndex(p.victim_insertion_distance, self._xs, self._ys, self._zs),
        }
        for i, kind in enumerate(self._kinds):
            if kind is _WP or self._victims.live(i):
                self._index[kind].insert(i)

    def _clear(self) -> None:
        for lst in (self._kinds, self._xs, self._ys, self._zs, self._hits, self._conf,
                    self._fixed, self._adj):
            lst.clear()
        for index in self._index.values():
            index.clear()
        self._victims.clear()
        self._last_wp = -1
        self._last_pos = (0.0, 0.0, 0.0)
        # obstacle hits and the cells the robot's body swept
        self._grid: Grid = EvidenceGrid(self._params.obstacle_cell, self._params.chord_tolerance)
        # waypoint observations since the robot entered the last winner's region
        self._trail: list[tuple[float, float, float]] = []
        self._n_obs = 0
        self._n_ins = 0
        self._n_upd = 0
        self._n_ign = 0
        self._n_edges = 0
        self._n_refuted = 0
        self._version = 0
        self._nodes_cache: tuple[int, tuple[Node, ...]] = (-1, ())
        self._graph_cache: tuple[int, _Edges] = (-1, ([], [], []))

    def _add_node(self, kind: NodeClass, x: float, y: float, z: float, *, hits: int,
                  confidence: float, fixed: bool) -> int:
        i = len(self._kinds)
        self._kinds.append(kind)
        self._xs.append(x)
        self._ys.append(y)
        self._zs.append(z)
        self._hits.append(hits)
        self._conf.append(confidence)
        self._fixed.append(fixed)
        self._adj.append({})
        self._index[kind].insert(i)
        return i

    def _add_evidence(self, a: int, b: int, amount: int = 1) -> None:
        ev = self._adj[a].get(b, 0)
        if ev == 0:
            self._n_edges += 1
        ev += amount
        self._adj[a][b] = ev
        self._adj[b][a] = ev

    def _refute_edge(self, a: int, b: int) -> None:
        """Drop edge a-b on evidence against it, counted in stats['refuted_edges']."""
        del self._adj[a][b]
        del self._adj[b][a]
        self._n_edges -= 1
        self._n_refuted += 1

    def reset(self) -> None:
        """Back to the single fixed entrance node; parameters, frame and datum are kept."""
        self._clear()
        self._add_node(_WP, 0.0, 0.0, 0.0, hits=0, confidence=1.0, fixed=True)

    # -------------------------------------------------------------- learning

    def observe(self, obs: Observation) -> ObserveResult:
        """Learn from one observation (the rules of the module docstring)."""
        if not isinstance(obs, Observation):
            raise ObservationError(f'expected an Observation, got {type(obs).__name__}')
        p = self._params
        px, py, pz = obs.position
        conf = obs.confidence
        self._n_obs += 1
        if obs.kind is _VI:
            if conf < p.victim_confidence_threshold:
                self._n_ign += 1
                return ObserveResult(IGNORED, None, _R_LOW)
            node = self._index[_VI].within(px, py, pz)
            support = None
            if node >= 0:
                self._learn(node, _VI, px, py, pz, conf, conf)
                result = ObserveResult(UPDATED, node, _R_WON)
            else:
                area, support = self._discarded_area(px, py, pz, conf)
                if area >= 0 and support is None:
                    self._version += 1
                    return ObserveResult(IGNORED, area, _R_DISCARDED)
                node = self._insert(_VI, px, py, pz, conf)
                result = ObserveResult(INSERTED, node, _R_NEW if area < 0 else _R_OVERRIDE)
            node = self._victim_seen(node, result.action == INSERTED, conf, obs.stamp, support)
            last = self._last_wp
            if last >= 0:
                r = p.victim_link_radius
                if self._dist2(node, last) <= r * r:
                    self._link_victim(last, node)
        else:
            last = self._last_wp
            linked = last >= 0 and obs.continuous
            lx, ly, lz = self._last_pos
            if linked and not obs.tracked:
                dx, dy, dz = px - lx, py - ly, pz - lz
                linked = dx * dx + dy * dy + dz * dz <= p.max_step * p.max_step
            if p.obstacle_cell > 0.0 and p.chord_tolerance > 0.0:
                self._grid.sweep(lx if linked else px, ly if linked else py, px, py)
            node, reason = self._waypoint_winner(px, py, pz)
            if node >= 0:
                self._learn(node, _WP, px, py, pz, conf, 1.0)
                result = ObserveResult(UPDATED, node, _R_WON)
            else:
                node = self._insert(_WP, px, py, pz, conf)
                result = ObserveResult(INSERTED, node, reason)
            if linked and last != node and self._dist2(node, last) <= p.link_radius ** 2:
                self._link_path(last, node, [*self._trail, (px, py, pz)], conf)
            trail = self._trail
            if node != last or not linked:
                trail.clear()
            elif len(trail) >= _TRAIL_MAX:
                del trail[0]
            trail.append((px, py, pz))
            self._last_wp = node
            self._last_pos = (px, py, pz)
        self._version += 1
        return result

    def see_obstacles(self, points: Sequence[tuple[float, float]]) -> None:
        """Evidence of obstacles: points (m, map frame, ground plane) where a range sensor hit
        something (see `csom_mapper.core.params`: obstacle_cell). A segment through a cell with
        a hit, unless the robot swept that cell, is not traversable: no edge along it, no
        winner behind it."""
        cell = self._params.obstacle_cell
        if cell == 0.0 or not points:
            return
        bad = [(x, y) for x, y in points
               if not (math.isfinite(x) and math.isfinite(y)
                       and abs(x) <= MAX_COORDINATE and abs(y) <= MAX_COORDINATE)]
        if bad:  # refused whole, before any hit is kept
            raise ObservationError(f'obstacle point must be finite and within '
                                   f'{MAX_COORDINATE:g} m of the origin, got {bad[0]}')
        fresh = self._grid.add_hits(points)
        if fresh and self._index[_VI]:
            self._refute_sight_lines(fresh)
        self._version += 1

    def _refute_sight_lines(self, fresh: list[int]) -> None:
        """Drop the victim edges that run through an obstacle cell seen only now.

        A victim edge stands for a line of sight, checked against the obstacle evidence of the
        moment it was seen (`_link_victim`); a wall the IR sees later between the two nodes
        is evidence against it (issue 9: most edges through walls were sight lines past a
        corner the IR saw afterwards). Waypoint edges need no such check: they run through
        swept cells only, where a hit does not count. Dropped edges are counted
        (`stats['refuted_edges']`); the next sighting from a clear place links again. A wall
        seen beside a line makes it grazing (`_link_victim`): it goes too when its victim has
        a clean line seen more often than it, and trusted (a line on the evidence of one
        sighting can be refuted in turn; GPS alone, which smears the hits, split a victim
        off that way).
        """
        cell = self._params.obstacle_cell
        xs, ys, adj = self._xs, self._ys, self._adj
        cells = cells_of(fresh)
        # the box of the fresh cells and the cells beside them
        lo_i = min(i for i, _ in cells) - 1
        hi_i = max(i for i, _ in cells) + 1
        lo_j = min(j for _, j in cells) - 1
        hi_j = max(j for _, j in cells) + 1
        targets = set(fresh)
        beside = cells_beside(fresh)
        inv = 1.0 / cell
        for v in self._index[_VI].ids():
            vx, vy = xs[v], ys[v]
            for w in list(adj[v]):
                wx, wy = xs[w], ys[w]
                # cells are floor(coordinate / cell): a segment outside their box misses all
                if (max(vx, wx) * inv < lo_i or min(vx, wx) * inv >= hi_i + 1
                        or max(vy, wy) * inv < lo_j or min(vy, wy) * inv >= hi_j + 1):
                    continue
                end = self._sight_end(wx, wy, vx, vy)
                if end is None or not self._grid.crosses(wx, wy, end[0], end[1], beside):
                    continue
                if self._grid.crosses(wx, wy, end[0], end[1], targets) or \
                        self._has_clean_sight(v, but=w, over=adj[v][w]):
                    self._refute_edge(v, w)

    def _link_path(self, a: int, b: int, path: list[tuple[float, float, float]],
                   conf: float) -> None:
        """Link a to b as the robot went: its path since it entered a's region (and on to b).

        The straight edge a-b stands for that path only if every point of it after its
        closest approach to a (up to the last, the robot's position now, in b's region) lies
        within chord_tolerance of the segment and the segment
        crosses no obstacle evidence. Else the path is simplified greedily ("string
        pulling"): a waypoint is inserted at the farthest point that still satisfies this
        from the previous one, and so on to b. When not even the first point after the closest
        approach is clear of a, the pulling starts again from where the robot entered a's
        region: a won there, so the way to it was clear (a node of an earlier pass wins on a
        later one that never comes near it; its closest approach is then the far end of the
        trail, across space the robot never swept: issue 9's one split). Gives up (no link)
        when neither start is clear, which obstacle evidence on the robot's own path can do.
        """
        xs, ys = self._xs, self._ys
        tol = self._params.chord_tolerance
        if tol == 0.0 and not self._grid.has_walls:
            self._add_evidence(a, b)
            return
        if tol == 0.0:
            self._pull(a, b, [], conf)
            return
        ax, ay = xs[a], ys[a]
        i0 = min(range(len(path)), key=lambda i: (path[i][0] - ax) ** 2 + (path[i][1] - ay) ** 2)
        if not self._pull(a, b, path[i0 + 1:], conf) and i0 > 0:
            self._pull(a, b, path, conf)

    def _pull(self, a: int, b: int, pts: list[tuple[float, float, float]],
              conf: float) -> bool:
        """String pulling from a through pts to b (`_link_path`); False when not even the
        first step from a is clear (nothing was linked), else True."""
        xs, ys = self._xs, self._ys
        bx, by = xs[b], ys[b]
        anchor, i = a, 0
        for _ in range(len(pts) + 1):
            ax, ay = xs[anchor], ys[anchor]
            if self._clear_way(ax, ay, bx, by, pts, i, len(pts)):
                self._add_evidence(anchor, b)
                return True
            best = -1
            for k in range(i, len(pts)):
                if self._clear_way(ax, ay, pts[k][0], pts[k][1], pts, i, k):
                    best = k
                elif best >= 0:
                    break
            if best < 0:
                return anchor != a
            tx, ty, tz = pts[best]
            if (tx, ty) == (bx, by):  # b stands where the robot is: no second node there
                self._add_evidence(anchor, b)
                return True
            node = self._insert(_WP, tx, ty, tz, conf)
            self._add_evidence(anchor, node)
            anchor, i = node, best + 1
        return True

    def _clear_way(self, ax: float, ay: float, bx: float, by: float,
                   pts: list[tuple[float, float, float]], i: int, k: int, *,
                   swept: bool = True, walls: bool = True) -> bool:
        """Segment ab crosses no obstacle evidence (and, with `swept`, only cells the robot
        swept; without `walls`, the caller checked the evidence), and pts[i:k] lie within
        chord_tolerance of it."""
        return self._grid.clear_way(ax, ay, bx, by, pts, i, k,
                                    self._params.chord_tolerance ** 2, swept, walls)

    def _link_victim(self, w: int, v: int) -> None:
        """A victim seen from the robot, where waypoint w won last: the edge w-v stands for
        the line of sight only if the robot (its latest waypoint observation) was within
        chord_tolerance of it and it crosses no obstacle evidence; else a waypoint is put
        where the robot was, linked to w as the robot went, and the victim to it.

        A line that passes within one cell of a hit grazes a wall (`_sight_clear` with
        `margin`): the IR sees a wall's near face only, so such a line may run through the
        wall's far half (issue 9: the victim edges through walls that remained after the
        refutation clipped the unseen half of a wall end by 0.06-0.1 m). A clean line is
        taken first, the shortcut's, then the robot's own; a grazing line links a victim
        only while it has no clean one (weak evidence of a way beats none: GPS alone smears
        the hits over 0.2 m), and the victim's first clean line drops its grazing ones
        (counted with the refuted edges).
        """
        xs, ys = self._xs, self._ys
        rx, ry, rz = self._last_pos
        vx, vy = xs[v], ys[v]
        # a line of sight is not swept by the robot's body: obstacle evidence only, short of
        # the person's body (victim_body_radius)
        short = self._sight_clear(xs[w], ys[w], vx, vy) and self._clear_way(
            xs[w], ys[w], vx, vy, [self._last_pos], 0, 1, swept=False, walls=False)
        if short and self._sight_clear(xs[w], ys[w], vx, vy, margin=True):
            self._link_sight(w, v, clean=True)
            return
        own = self._sight_clear(rx, ry, vx, vy)
        if not own:
            if short and not self._has_clean_sight(v):
                self._link_sight(w, v, clean=False)
            return  # else not even from where the robot stood: no evidence of a way
        clean = self._sight_clear(rx, ry, vx, vy, margin=True)
        if not clean and self._has_clean_sight(v):
            return
        if short and not clean:
            self._link_sight(w, v, clean=False)
            return
        node = self._insert(_WP, rx, ry, rz, self._conf[w])
        self._link_path(w, node, self._trail or [self._last_pos], self._conf[w])
        self._link_sight(node, v, clean=clean)
        self._last_wp = node
        self._trail = [self._last_pos]

    def _has_clean_sight(self, v: int, but: int = -1, over: int = 0) -> bool:
        """Victim v has an edge (other than the one to `but`) whose line of sight grazes no
        hit; with `over`, one of more evidence than that and trusted (min_edge_evidence)."""
        xs, ys, vx, vy = self._xs, self._ys, self._xs[v], self._ys[v]
        m = max(over + 1, self._params.min_edge_evidence) if over else 0
        sight, r = self._grid.sight_clear, self._params.victim_body_radius  # _sight_clear
        return any(sight(xs[u], ys[u], vx, vy, r, True)
                   for u, ev in self._adj[v].items() if u != but and ev >= m)

    def _link_sight(self, w: int, v: int, *, clean: bool) -> None:
        """One more sighting of victim v over the line from w; a clean line drops v's
        grazing ones (`_link_victim`)."""
        if clean:
            xs, ys, vx, vy = self._xs, self._ys, self._xs[v], self._ys[v]
            sight, r = self._grid.sight_clear, self._params.victim_body_radius  # _sight_clear
            for u in list(self._adj[v]):
                if u != w and not sight(xs[u], ys[u], vx, vy, r, True):
                    self._refute_edge(v, u)
        self._add_evidence(w, v)

    def _sight_end(self, ax: float, ay: float, vx: float,
                   vy: float) -> tuple[float, float] | None:
        """Where the line of sight from a to victim node v meets the person's body (the
        point victim_body_radius short of v), or None when a is that close already."""
        return sight_end(ax, ay, vx, vy, self._params.victim_body_radius)

    def _sight_clear(self, ax: float, ay: float, vx: float, vy: float, *,
                     margin: bool = False) -> bool:
        """The line of sight from a to victim node v crosses no obstacle evidence short of
        the person's body (with `margin`, none in a cell beside the line either)."""
        # = the segment from a to _sight_end(a, v) not blocked (swept=False, with margin)
        return self._grid.sight_clear(ax, ay, vx, vy, self._params.victim_body_radius, margin)

    def _waypoint_winner(self, px: float, py: float, pz: float) -> tuple[int, str]:
        """The nearest waypoint within insertion distance that is not behind an obstacle seen
        from p; failing that the previous winner when it is within reach; else -1."""
        node = self._index[_WP].within(px, py, pz)
        if node < 0 or not self._grid.has_walls:
            return node, _R_NEW
        xs, ys = self._xs, self._ys
        blocked = self._grid.blocked
        if not blocked(px, py, xs[node], ys[node], swept=False):
            return node, _R_NEW
        last = self._last_wp
        d = self._params.waypoint_insertion_distance
        if last >= 0 and last != node:
            dx, dy, dz = xs[last] - px, ys[last] - py, self._zs[last] - pz
            if dx * dx + dy * dy + dz * dz < d * d and not blocked(px, py, xs[last], ys[last],
                                                                   swept=False):
                return last, _R_NEW
        return -1, _R_WALL

    def _dist2(self, a: int, b: int) -> float:
        xs, ys, zs = self._xs, self._ys, self._zs
        dx = xs[a] - xs[b]
        dy = ys[a] - ys[b]
        dz = zs[a] - zs[b]
        return dx * dx + dy * dy + dz * dz

    def _insert(self, kind: NodeClass, px: float, py: float, pz: float, conf: float) -> int:
        p = self._params
        self._n_ins += 1
        fixed = p.fix_hits <= 1 and conf >= p.fix_confidence
        return self._add_node(kind, px, py, pz, hits=1, confidence=conf, fixed=fixed)

    def _learn(self, w: int, kind: NodeClass, px: float, py: float, pz: float, conf: float,
               scale: float) -> None:
        """Kohonen update of winner w and its vicinity, then hits, confidence, fix rule."""
        p = self._params
        xs, ys, zs = self._xs, self._ys, self._zs
        fixed = self._fixed
        self._n_upd += 1
        wx, wy, wz = xs[w], ys[w], zs[w]
        a = p.learning_rate * scale
        if not fixed[w]:
            nx, ny = wx + a * (px - wx), wy + a * (py - wy)
            # The move rule (here and in _update_vicinity): a node moves only where each of
            # its edges stays on the swept path, clear of obstacle evidence (a node never
            # drags an edge through a wall the sensors saw) and off the swept band's rim. The
            # band takes every cell whose centre lies within chord_tolerance + half a cell of
            # the path, so its rim cells reach 0.16 m from it with the defaults, past the
            # clearance a robot keeps from a wall's end its IR never saw; a node dragged there
            # by Kohonen steps took its edges through those ends (issue 9: most edges through
            # walls that remained after the sight lines were refuted). Checked only when the
            # move takes the node into another cell of obstacle_cell: the edges were clear
            # from somewhere in this cell, and the evidence has no finer grain
            # (EvidenceGrid.moves_inside).
            grid = self._grid
            if not grid.active or grid.moves_inside(wx, wy, nx, ny, xs, ys, self._adj[w]):
                xs[w] = nx
                ys[w] = ny
                zs[w] = wz + a * (pz - wz)
                self._index[kind].move(w)
        if p.vicinity_hops > 0 and self._adj[w]:
            self._update_vicinity(w, kind, wx, wy, wz, px, py, pz, a)
        h = self._hits[w] + 1
        self._hits[w] = h
        c = self._conf[w]
        c += (conf - c) / h
        self._conf[w] = c
        if not fixed[w] and h >= p.fix_hits and c >= p.fix_confidence:
            fixed[w] = True

    def _update_vicinity(self, w: int, kind: NodeClass, wx: float, wy: float, wz: float,
                         px: float, py: float, pz: float, a: float) -> None:
        """Move same-class, variable nodes up to vicinity_hops trusted hops from w."""
        p = self._params
        adj, kinds, fixed = self._adj, self._kinds, self._fixed
        xs, ys, zs = self._xs, self._ys, self._zs
        index = self._index[kind]
        min_ev = p.min_edge_evidence
        r2 = p.vicinity_radius * p.vicinity_radius
        # The default, 1 hop: the winner's direct neighbours, no search. The same result as
        # the loop below, kept apart because it saves ~12 % of observe() (csom bench core).
        grid = self._grid  # the move rule of _learn: grid.moves_inside
        if p.vicinity_hops == 1:
            step = p.neighbour_factor * a
            if step == 0.0:
                return
            if index.compiled and speedups.compiled.vicinity(  # type: ignore[union-attr]
                    adj[w], adj, kinds, fixed, xs, ys, zs, kind, min_ev, r2, step, wx, wy, wz,
                    px, py, pz, grid if grid.active else None, index, index.filing()) is None:
                return  # the loop below, compiled (NotImplemented: a Python grid)
            for v, ev in adj[w].items():
                if ev < min_ev or kinds[v] is not kind or fixed[v]:
                    continue
                vx, vy, vz = xs[v], ys[v], zs[v]
                dx, dy, dz = vx - wx, vy - wy, vz - wz
                if dx * dx + dy * dy + dz * dz > r2:
                    continue
                nx, ny = vx + step * (px - vx), vy + step * (py - vy)
                if grid.active and not grid.moves_inside(vx, vy, nx, ny, xs, ys, adj[v]):
                    continue
                xs[v] = nx
                ys[v] = ny
                zs[v] = vz + step * (pz - vz)
                index.move(v)
            return
        frontier = [w]
        seen = {w}  # membership only, never iterated: order stays deterministic
        h = 1.0
        for _ in range(p.vicinity_hops):
            h *= p.neighbour_factor
            if h == 0.0:
                return
            step = h * a
            nxt = []
            for u in frontier:
                for v, ev in adj[u].items():
                    if ev < min_ev or v in seen:
                        continue
                    seen.add(v)
                    if kinds[v] is not kind:
                        continue  # victims are dead ends, and never moved by waypoints
                    nxt.append(v)
                    if fixed[v]:
                        continue
                    vx, vy, vz = xs[v], ys[v], zs[v]
                    dx, dy, dz = vx - wx, vy - wy, vz - wz
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    nx, ny = vx + step * (px - vx), vy + step * (py - vy)
                    if grid.active and not grid.moves_inside(vx, vy, nx, ny, xs, ys, adj[v]):
                        continue
                    xs[v] = nx
                    ys[v] = ny
                    zs[v] = vz + step * (pz - vz)
                    index.move(v)
            if not nxt:
                return
            frontier = nxt

    # ------------------------------------------------------------ properties

    @property
    def params(self) -> CsomParams:
        """The parameters in force."""
        return self._params

    @property
    def frame(self) -> str:
        """The frame of every position (ROS frame id)."""
        return self._frame

    @property
    def datum(self) -> tuple[float, float, float] | None:
        """(latitude, longitude, altitude) of the local origin (the entrance), or None."""
        return self._datum

    def set_frame(self, frame: str) -> None:
        """Name the frame the positions are in (e.g. 'odom' for a map built from odometry)."""
        self._frame = _check_frame(frame)

    def set_datum(self, datum: Sequence[float] | None) -> None:
        """Set (or clear) the geodetic datum; ValueError when it is not a valid one."""
        self._datum = check_datum(datum)

    def set_params(self, params: CsomParams) -> None:
        """Change the parameters live; the map is kept, the indexes rebuilt if needed."""
        if not isinstance(params, CsomParams):
            raise TypeError(f'params must be a CsomParams, got {type(params).__name__}')
        old = self._params
        self._params = params
        if (old.waypoint_insertion_distance != params.waypoint_insertion_distance
                or old.victim_insertion_distance != params.victim_insertion_distance):
            self._make_indexes()
        if (old.obstacle_cell, old.chord_tolerance) != (params.obstacle_cell,
                                                        params.chord_tolerance):
            # binned in the old cells; new evidence rebuilds them
            self._grid = EvidenceGrid(params.obstacle_cell, params.chord_tolerance)
        self._version += 1

    def with_params(self, params: CsomParams) -> ConstructiveSOM:
        """A copy of this map with other parameters (this map is unchanged)."""
        copy = ConstructiveSOM.from_state(self.state())
        copy.set_params(params)
        return copy

    def __len__(self) -> int:
        return len(self._kinds)

    @property
    def nodes(self) -> tuple[Node, ...]:
        """Every node, ordered by id (a snapshot, cached until the map changes)."""
        version, cached = self._nodes_cache
        if version != self._version or len(cached) != len(self._kinds):
            cached = tuple(self.node(i) for i in range(len(self._kinds)))
            self._nodes_cache = (self._version, cached)
        return cached

    def node(self, node_id: int) -> Node:
        """The node with this id; KeyError when there is none."""
        if isinstance(node_id, bool) or not isinstance(node_id, int) \
                or not 0 <= node_id < len(self._kinds):
            raise KeyError(f'no node with id {node_id!r}')
        i = node_id
        return Node(i, self._kinds[i], (self._xs[i], self._ys[i], self._zs[i]),
                    self._hits[i], self._conf[i], self._fixed[i])

    @property
    def edges(self) -> tuple[Edge, ...]:
        """Every edge (trusted or not) as Edge(a, b, evidence), a < b, sorted."""
        out = []
        for a, nbrs in enumerate(self._adj):
            for b in sorted(nbrs):
                if b > a:
                    out.append(Edge(a, b, nbrs[b]))
        return tuple(out)

    def trusted_edges(self) -> tuple[Edge, ...]:
        """The edges with evidence >= min_edge_evidence: the ones queries use."""
        m = self._params.min_edge_evidence
        return tuple(e for e in self.edges if e.evidence >= m)

    def neighbours(self, node_id: int, *, trusted: bool = True) -> list[int]:
        """Ids linked to a node (over trusted edges unless trusted=False), ascending."""
        self.node(node_id)
        m = self._params.min_edge_evidence if trusted else 1
        return sorted(v for v, ev in self._adj[node_id].items() if ev >= m)

    @property
    def last_waypoint(self) -> int | None:
        """The waypoint node of the latest waypoint observation (where the robot is), or None."""
        return None if self._last_wp < 0 else self._last_wp

    @property
    def stats(self) -> dict[str, int]:
        """Counters of what observe() did, and the size of the map."""
        n_vi = len(self._index[_VI])
        m = self._params.min_edge_evidence
        trusted = sum(1 for a, nbrs in enumerate(self._adj)
                      for b, ev in nbrs.items() if b > a and ev >= m)
        return {
            'observations': self._n_obs,
            'inserted': self._n_ins,
            'updated': self._n_upd,
            'ignored_low_confidence': self._n_ign,
            'nodes': len(self._kinds),
            'waypoints': len(self._index[_WP]),
            'victims': n_vi,
            'shown_victims': len(self.shown_victims()),
            'fixed': sum(self._fixed),
            'edges': self._n_edges,
            'trusted_edges': trusted,
            'obstacle_cells': self._grid.n_walls(),
            'swept_cells': self._grid.n_swept(),
            'refuted_edges': self._n_refuted,
        }

    # --------------------------------------------------------------- queries

    def nearest(self, kind: NodeClass | str, position: Sequence[float]) -> Node | None:
        """The node of this class nearest to position (lowest id on a tie), None if none."""
        kind = NodeClass(kind)
        px, py, pz = _check_position(position)
        i = self._index[kind].nearest(px, py, pz)
        return None if i < 0 else self.node(i)

    def _routing_edges(self) -> _Edges:
        """Directed trusted edges: waypoint <-> waypoint, waypoint -> victim (cached)."""
        if self._graph_cache[0] == self._version:
            return self._graph_cache[1]
        m = self._params.min_edge_evidence
        rows: list[int] = []
        cols: list[int] = []
        weights: list[float] = []
        kinds = self._kinds
        shown = self._victims.shown
        for a, nbrs in enumerate(self._adj):
            if kinds[a] is not _WP:
                continue
            for b, ev in nbrs.items():
                if ev >= m and (kinds[b] is _WP or shown(b)):
                    rows.append(a)
                    cols.append(b)
                    weights.append(math.sqrt(self._dist2(a, b)))
        out = (rows, cols, weights)
        self._graph_cache = (self._version, out)
        return out

    def _shortest_from(self, source: int) -> tuple[graph.Distances, graph.Predecessors]:
        rows, cols, weights = self._routing_edges()
        if self._kinds[source] is _VI:  # a route may start at a victim: its edges out
            m = self._params.min_edge_evidence
            extra = [(b, ev) for b, ev in self._adj[source].items() if ev >= m]
            rows = rows + [source] * len(extra)
            cols = cols + [b for b, _ in extra]
            weights = weights + [math.sqrt(self._dist2(source, b)) for b, _ in extra]
        return graph.shortest_from(len(self._kinds), rows, cols, weights, source)

    def route(self, a_id: int, b_id: int) -> list[int] | None:
        """Shortest route a -> b over trusted edges (Euclidean lengths), None if unreachable."""
        self.node(a_id)
        self.node(b_id)
        if a_id == b_id:
            return [a_id]
        dist, pred = self._shortest_from(a_id)
        return graph.extract_path(dist, pred, a_id, b_id)

    def route_length(self, path: Sequence[int]) -> float:
        """The length (m) of a route given as node ids."""
        return sum(math.sqrt(self._dist2(a, b)) for a, b in itertools.pairwise(path))

    def nearest_waypoint_id(self, position: Sequence[float]) -> int:
        """The id of the waypoint nearest to a position (the entrance always exists)."""
        px, py, pz = _check_position(position, 'start')
        return self._index[_WP].nearest(px, py, pz)

    def route_to_victim(self, victim_id: int | None = None,
                        start: Sequence[float] | None = None) -> list[int] | None:
        """Route from the entrance (or the waypoint nearest to `start`) to a victim.

        victim_id None: the victim with the shortest route (lowest id on a tie). The path
        ends with the victim node; None when no (such) victim is reachable.
        """
        if victim_id is not None and self.node(victim_id).kind is not _VI:
            raise KeyError(f'node {victim_id} is not a victim')
        source = ENTRANCE if start is None else self.nearest_waypoint_id(start)
        dist, pred = self._shortest_from(source)
        if victim_id is None:
            best, best_d = -1, math.inf
            for i in self._index[_VI].ids():
                d = float(dist[i])
                if d < best_d:
                    best, best_d = i, d
            if best < 0:
                return None
            victim_id = best
        return graph.extract_path(dist, pred, source, victim_id)

    def reachable_victims(self) -> list[int]:
        """Ids of the victims with a trusted route from the entrance, ascending."""
        victims = self._index[_VI].ids()
        if not victims:
            return []
        dist, _ = self._shortest_from(ENTRANCE)
        return [i for i in victims if math.isfinite(float(dist[i]))]

    # ----------------------------------------------------------- prior graph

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
        MAX_PRIOR_SWEPT_CELLS cells.
        """
        if not (merge_distance >= 0.0 and math.isfinite(merge_distance)):
            raise ValueError(f'merge_distance must be a number >= 0, got {merge_distance!r}')
        for rn in nodes:
            _check_position((rn.x, rn.y, rn.z), f'prior node {rn.id}')
        self._check_prior_sweep(nodes, edges)
        mapping: dict[int, int] = {}
        for rn in nodes:
            kind, z = rn.kind, rn.z
            existing = self._index[kind].nearest(rn.x, rn.y, z)
            if existing >= 0:
                dx, dy, dz = (self._xs[existing] - rn.x, self._ys[existing] - rn.y,
                              self._zs[existing] - z)
                if dx * dx + dy * dy + dz * dz <= merge_distance * merge_distance:
                    mapping[rn.id] = existing
                    if self._hits[existing] == 0:  # never observed (a fresh entrance)
                        self._hits[existing] = rn.hits
                        self._conf[existing] = rn.confidence
                        self._fixed[existing] = self._fixed[existing] or rn.fixed
                    continue
            mapping[rn.id] = self._add_node(kind, float(rn.x), float(rn.y), z, hits=rn.hits,
                                            confidence=rn.confidence, fixed=rn.fixed)
        sweep = self._params.obstacle_cell > 0.0 and self._params.chord_tolerance > 0.0
        for re in edges:
            a, b = mapping[re.start], mapping[re.end]
            if a == b:
                continue
            have = self._adj[a].get(b, 0)
            if re.evidence > have:
                self._add_evidence(a, b, re.evidence - have)
            if sweep:  # a known way is free space, as if the robot had driven it
                self._grid.sweep(self._xs[a], self._ys[a], self._xs[b], self._ys[b])
        self._adopt_victims()
        self._version += 1
        return mapping

    def _check_prior_sweep(self, nodes: Sequence[PriorNode], edges: Sequence[PriorEdge]) -> None:
        """ValueError when the prior edges would mark more than MAX_PRIOR_SWEPT_CELLS cells."""
        p = self._params
        if p.obstacle_cell == 0.0 or p.chord_tolerance == 0.0:
            return
        at = {rn.id: (rn.x, rn.y) for rn in nodes}
        r = p.chord_tolerance + 0.5 * p.obstacle_cell
        cells = 0.0
        for re in edges:
            if re.start in at and re.end in at:  # an edge to an unknown node fails below
                length = math.dist(at[re.start], at[re.end])
                cells += (length + 2.0 * r) / p.obstacle_cell * (2.0 * r / p.obstacle_cell + 1.0)
        if cells > MAX_PRIOR_SWEPT_CELLS:
            raise ValueError(f'the prior edges would mark about {cells:.3g} cells of '
                             f'obstacle_cell {p.obstacle_cell:g} m as swept, more than '
                             f'{MAX_PRIOR_SWEPT_CELLS:,} (edges too long for the grid)')

    # ------------------------------------------------------------- snapshot

    def state(self) -> MapState:
        """Everything the map needs to continue learning exactly where it stopped (a copy)."""
        return MapState(
            frame=self._frame,
            datum=self._datum,
            params=self._params,
            nodes=list(self.nodes),
            edges=[(e.a, e.b, e.evidence) for e in self.edges],
            last_waypoint=self.last_waypoint,
            last_position=self._last_pos if self._last_wp >= 0 else None,
            counters={'observations': self._n_obs, 'inserted': self._n_ins,
                      'updated': self._n_upd, 'ignored_low_confidence': self._n_ign,
                      'refuted_edges': self._n_refuted},
            obstacles=self._grid.obstacles(),
            trail=tuple(self._trail),
            swept=self._grid.swept_cells(),
            victims=self._victims.records(),
        )

    @classmethod
    def from_state(cls, data: MapState) -> ConstructiveSOM:
        """The map a `state()` snapshot describes (the map file's loader builds on this)."""
        som = cls(data.params, frame=data.frame, datum=data.datum)
        som._clear()
        for n in data.nodes:
            som._add_node(n.kind, *n.position, hits=n.hits, confidence=n.confidence,
                          fixed=n.fixed)
        for a, b, ev in data.edges:
            som._add_evidence(a, b, ev)
        som._last_wp = -1 if data.last_waypoint is None else data.last_waypoint
        if data.last_position is not None:
            som._last_pos = data.last_position
        som._n_obs = data.counters['observations']
        som._n_ins = data.counters['inserted']
        som._n_upd = data.counters['updated']
        som._n_ign = data.counters['ignored_low_confidence']
        som._n_refuted = data.counters.get('refuted_edges', 0)  # absent before issue 9
        som._trail = list(data.trail)
        som._grid.load(data.obstacles, data.swept)
        som._restore_victims(data.victims)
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
                         f' {self._victims.state(i).value}, {state} from the entrance')
        return '\n'.join(lines)

    # ------------------------------------------------------- victim lifecycle

    def _restore_victims(self, records: Sequence[VictimRecord]) -> None:
        """The victim records of a snapshot (see `_adopt_victims` for nodes without one)."""
        self._victims.restore(records)
        self._adopt_victims()

    def _adopt_victims(self) -> None:
        """A record for each victim node without one (a map file from before victim states,
        a prior graph): it was reported there, so it is active, with the support of its hits;
        and out of the index each victim that is discarded or merged."""
        p = self._params
        book = self._victims
        for i, kind in enumerate(self._kinds):
            if kind is not _VI:
                continue
            if i not in book:
                support = max(p.victim_activation_support,
                              min(p.victim_support_max, self._hits[i] * self._conf[i]))
                book.add(i, support, None, p, cause='loaded')
            if not book.live(i):
                self._index[_VI].remove(i)

    def _discarded_area(self, px: float, py: float, pz: float,
                        conf: float) -> tuple[int, float | None]:
        """A detection that would make a new node: the nearest discarded victim within
        discard_radius (-1: none) and, when the detections there now pass
        victim_discard_support, their total support for the new node (else None)."""
        book = self._victims
        discarded = book.discarded()
        if not discarded:
            return -1, None
        r2 = self._params.discard_radius ** 2
        xs, ys, zs = self._xs, self._ys, self._zs
        best, best_d2 = -1, r2
        for i in discarded:
            d2 = (xs[i] - px) ** 2 + (ys[i] - py) ** 2 + (zs[i] - pz) ** 2
            if d2 <= best_d2 and (best < 0 or d2 < best_d2):
                best, best_d2 = i, d2
        if best < 0:
            return -1, None
        return best, book.suppress(best, conf, self._params)

    def _victim_seen(self, node: int, new: bool, conf: float, stamp: float,
                     support: float | None) -> int:
        """Positive evidence on victim `node` (new: its record), then the merge of a
        duplicate within victim_merge_radius; the id that stands for the person."""
        p = self._params
        book = self._victims
        if new:
            book.add(node, conf if support is None else support, stamp, p,
                     cause='detection' if support is None else 'override')
        else:
            book.detected(node, conf, stamp, p)
        r = p.victim_merge_radius
        if r == 0.0:
            return node
        confirmed = book.state(node) is VictimState.CONFIRMED
        for other in book.mergeable():
            if other == node or not book.live(other) or self._dist2(node, other) >= r * r:
                continue  # (merged in this loop already, or apart)
            other_confirmed = book.state(other) is VictimState.CONFIRMED
            if confirmed and other_confirmed:
                continue  # the operator said both are people
            keep, gone = (node, other) if confirmed or (node < other and not other_confirmed) \
                else (other, node)
            self._merge_victims(keep, gone, stamp)
            node, confirmed = keep, confirmed or other_confirmed
        return node

    def _merge_victims(self, keep: int, gone: int, stamp: float | None) -> None:
        """Victim `gone` is `keep`'s person: hits-weighted position (unless keep is fixed),
        summed hits, mean confidence, its edges; `gone` stays, frozen and unindexed."""
        xs, ys, zs = self._xs, self._ys, self._zs
        hk, hg = self._hits[keep], self._hits[gone]
        total = hk + hg
        w = hg / total if total else 0.5
        if not self._fixed[keep]:
            xs[keep] += w * (xs[gone] - xs[keep])
            ys[keep] += w * (ys[gone] - ys[keep])
            zs[keep] += w * (zs[gone] - zs[keep])
            self._index[_VI].move(keep)
        self._conf[keep] += w * (self._conf[gone] - self._conf[keep])
        self._hits[keep] = total
        p = self._params
        if total >= p.fix_hits and self._conf[keep] >= p.fix_confidence:
            self._fixed[keep] = True
        for b, ev in sorted(self._adj[gone].items()):
            del self._adj[b][gone]
            self._n_edges -= 1
            if b != keep:
                self._add_evidence(keep, b, ev)
        self._adj[gone].clear()
        self._fixed[gone] = True
        self._index[_VI].remove(gone)
        self._victims.merge(keep, gone, stamp, p)
        self._version += 1

    def look(self, view: CameraView, seen: Sequence[Sequence[float]],
             stamp: float | None = None) -> tuple[int, ...]:
        """Negative evidence of one camera frame (csom_mapper.core.victims): `view` is where
        the camera looked, `seen` the frame's detections (m, map frame, any confidence; empty:
        it saw nobody). Each candidate or active victim in view, with no detection within
        victim_insertion_distance and a sight line the map knows clear (`_sees`), loses
        victim_negative_support. Returns those nodes' ids. Nothing in robot mode."""
        if not isinstance(view, CameraView):
            raise ObservationError(f'expected a CameraView, got {type(view).__name__}')
        p = self._params
        if p.victim_negative_support == 0.0 or p.victim_position_mode == 'robot':
            return ()
        points = [(float(q[0]), float(q[1]), float(q[2])) for q in seen]
        r2 = p.victim_insertion_distance ** 2
        xs, ys, zs = self._xs, self._ys, self._zs
        distances = None
        out = []
        for v in self._victims.watched():
            vx, vy, vz = xs[v], ys[v], zs[v]
            if not in_view(view, (vx, vy, vz), p):
                continue
            if any((vx - q[0]) ** 2 + (vy - q[1]) ** 2 + (vz - q[2]) ** 2 < r2 for q in points):
                continue
            if distances is None:
                distances = self._waypoint_distances()
            if not self._sees(view, v, distances):
                continue
            self._victims.unseen(v, stamp, p)
            out.append(v)
        if out:
            self._version += 1
        return tuple(out)

    def refute(self, points: Sequence[Sequence[float]], radius: float,
               stamp: float | None = None) -> tuple[int, ...]:
        """Detections measured larger than a person at `points` (m, map frame, ground plane):
        each candidate or active victim within `radius` of one is refuted (inactive, support
        0; csom_mapper.core.victims). Returns those nodes' ids. Nothing in robot mode, without
        negative evidence, or at radius 0."""
        p = self._params
        if p.victim_negative_support == 0.0 or p.victim_position_mode == 'robot' \
                or not radius > 0.0:
            return ()
        where = [(float(q[0]), float(q[1])) for q in points]
        r2 = float(radius) ** 2
        xs, ys = self._xs, self._ys
        out = []
        for v in self._victims.watched():
            if any((xs[v] - qx) ** 2 + (ys[v] - qy) ** 2 <= r2 for qx, qy in where):
                self._victims.refute(v, stamp)
                out.append(v)
        if out:
            self._version += 1
        return tuple(out)

    def _waypoint_distances(self) -> graph.Distances | None:
        """Route lengths from the robot's waypoint to every node (None: no waypoint yet)."""
        if self._last_wp < 0:
            return None
        return self._shortest_from(self._last_wp)[0]

    def _sees(self, view: CameraView, v: int, distances: graph.Distances | None) -> bool:
        """The map knows nothing between the camera and victim v: no IR hit on the sight line,
        and a route from the robot's waypoint (where it is) to v, over the trusted edges and
        a waypoint linked to v, at most victim_view_route_factor times their straight
        distance, + waypoint_insertion_distance (a longer way round says the graph knows of
        a wall between; no route, that it knows nothing)."""
        xs, ys = self._xs, self._ys
        if distances is None or self._grid.blocked(view.x, view.y, xs[v], ys[v], swept=False):
            return False
        p = self._params
        last = self._last_wp
        m = p.min_edge_evidence
        via = min((float(distances[w]) + math.sqrt(self._dist2(w, v))
                   for w, ev in self._adj[v].items() if ev >= m and self._kinds[w] is _WP),
                  default=math.inf)
        straight = math.sqrt(self._dist2(last, v))
        return via <= p.victim_view_route_factor * straight + p.waypoint_insertion_distance

    def victim_command(self, node_id: int, command: str, stamp: float | None = None) -> bool:
        """The operator's 'confirm', 'discard' or 'reset' of a victim node (see
        csom_mapper.core.victims); True when anything changed, False for a repeat.
        VictimError for an id that is no node, a waypoint, a merged node, a bad command."""
        if isinstance(node_id, bool) or not isinstance(node_id, int) \
                or not 0 <= node_id < len(self._kinds):
            raise VictimError(f'no node with id {node_id!r}')
        if self._kinds[node_id] is not _VI:
            raise VictimError(f'node {node_id} is a waypoint, not a victim')
        book = self._victims
        was_live = book.live(node_id)
        if not book.command(node_id, command, stamp, self._params):
            return False
        state = book.state(node_id)
        p = self._params
        self._fixed[node_id] = state in (VictimState.CONFIRMED, VictimState.DISCARDED) or (
            self._hits[node_id] >= p.fix_hits and self._conf[node_id] >= p.fix_confidence)
        live = book.live(node_id)
        if live and not was_live:
            self._index[_VI].insert(node_id)
        elif was_live and not live:
            self._index[_VI].remove(node_id)
        self._version += 1
        return True

    def victim(self, node_id: int) -> VictimRecord:
        """The lifecycle record of a victim node (VictimError: no such victim)."""
        if isinstance(node_id, bool) or not isinstance(node_id, int) or node_id not in \
                self._victims:
            raise VictimError(f'node {node_id!r} is not a victim')
        return self._victims.record(node_id)

    @property
    def victims(self) -> tuple[VictimRecord, ...]:
        """Every victim node's record, by id (shown or not)."""
        return self._victims.records()

    def is_shown(self, node_id: int) -> bool:
        """A waypoint, or a victim that is reported (active or confirmed, not merged)."""
        return self.node(node_id).kind is _WP or self._victims.shown(node_id)

    def shown_victims(self) -> list[int]:
        """The ids of the reported victims (active or confirmed, not merged), ascending."""
        return [i for i in self._index[_VI].ids() if self._victims.shown(i)]

