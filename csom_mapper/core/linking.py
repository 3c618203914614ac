"""Linking and sight evidence (`Linker`): the edges a move or a sighting earns, and the
obstacle evidence that refuses or refutes them (som.py's module docstring has the rules).

A waypoint edge stands for the robot's path (string pulling inserts waypoints where the path
bends away from the straight segment); a victim edge stands for a line of sight, checked
against the obstacle hits of the moment and refuted by a hit seen later on it. The cells
and walks are the evidence grid's (evidence_grid.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from csom_mapper.core.checks import MAX_COORDINATE
from csom_mapper.core.errors import ObservationError
from csom_mapper.core.evidence_grid import beside, cells_of, sight_end
from csom_mapper.core.node_store import NodeStore
from csom_mapper.core.observation import NodeClass

__all__ = ['Linker']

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

    def sights_stay_clear(self, v: int, nx: float, ny: float) -> bool:
        """Victim v may move to n: at once while n stays in v's cell of obstacle_cell (as
        `moves_inside`), else while the line of sight from each of its waypoints to n crosses
        no obstacle evidence short of the person's body (`sight_clear`, the rule that linked
        them). The swept band's rule held a victim in its first cell once it had an edge (its
        lines of sight are never swept), so a node placed behind the wall its person stands
        against by an early pose error stayed there, and the wall's hits refuted every line
        of sight to it."""
        store = self._store
        vx, vy = store.xs[v], store.ys[v]
        inv = 1.0 / store.params.obstacle_cell
        if math.floor(nx * inv) == math.floor(vx * inv) and \
                math.floor(ny * inv) == math.floor(vy * inv):
            return True
        xs, ys = store.xs, store.ys
        sight, radius = store.grid.sight_clear, store.params.victim_body_radius
        return all(sight(xs[u], ys[u], nx, ny, radius, False) for u in store.adjacency[v])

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
