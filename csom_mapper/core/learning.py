"""Learning (`Learner`): each observation's winner, Kohonen's rule on it and on its vicinity,
new nodes and the fix rule; then the edge the move or the sighting earns (linking.py) and
the victim's record (victim_lifecycle.py). som.py's module docstring has the rules.

The hot path of `csom bench core`: compiled by Cython where it is built (its types in
learning.pxd; csom_mapper/core/speedups.py), the same code.
"""

from __future__ import annotations

from typing import NamedTuple

from csom_mapper.core.errors import ObservationError
from csom_mapper.core.linking import Linker
from csom_mapper.core.node_store import NodeStore
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.spatial_index import GridIndex
from csom_mapper.core.victim_lifecycle import VictimLifecycle

__all__ = ['IGNORED', 'INSERTED', 'UPDATED', 'Learner', 'ObserveResult']

_WAYPOINT = NodeClass.WAYPOINT
_VICTIM = NodeClass.VICTIM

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
            frame = obs.frame
            others: tuple[int, ...] = ()
            if frame is not None:
                node, others = self._lifecycle.separate(node, px, py, pz, frame)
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
            self._lifecycle.set_apart(node, others)
            node = self._lifecycle.seen(node, result.action == INSERTED, confidence, obs.stamp,
                                        support)
            if frame is not None:
                self._lifecycle.remember(node, px, py, pz, frame)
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
        somewhere in this cell, and the evidence has no finer grain (`moves_inside`). A victim
        placed where the camera saw it (`projected`) has lines of sight for edges, which the
        robot never sweeps: it moves where each of them stays clear by the sight rule
        (`Linker.sights_stay_clear`). A victim where the robot stood ('robot') stands on the
        swept path, and the band's rule holds it there.
        """
        store = self._store
        xs, ys, zs = store.xs, store.ys, store.zs
        vx = xs[v]
        vy = ys[v]
        nx = vx + rate * (px - vx)
        ny = vy + rate * (py - vy)
        grid = store.grid
        if grid.active:
            if store.kinds[v] is _VICTIM and store.params.victim_position_mode == 'projected':
                if not self._linker.sights_stay_clear(v, nx, ny):
                    return
            elif not grid.moves_inside(vx, vy, nx, ny, xs, ys, store.adjacency[v]):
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
        # The default, 1 hop: the winner's direct neighbours, no search. The same result as
        # the loop below, kept apart because it saves ~12 % of observe() (csom bench core).
        if params.vicinity_hops == 1:
            step = params.neighbour_factor * rate
            if step == 0.0:
                return
            for v, evidence in adjacency[w].items():
                if evidence < least or kinds[v] is not kind or fixed[v]:
                    continue
                vx = xs[v]  # floats (C doubles where compiled)
                vy = ys[v]
                vz = zs[v]
                dx = vx - wx
                dy = vy - wy
                dz = vz - wz
                if dx * dx + dy * dy + dz * dz > r2:
                    continue
                self._move_toward(v, step, px, py, pz, index)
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
                    vx = xs[v]
                    vy = ys[v]
                    vz = zs[v]
                    dx = vx - wx
                    dy = vy - wy
                    dz = vz - wz
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    self._move_toward(v, step, px, py, pz, index)
            if not following:
                return
            frontier = following
