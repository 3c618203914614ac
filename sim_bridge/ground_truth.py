"""Ground truth of a world, for evaluation and for planning the scripted path only.

Obstacles are the exact floor footprints of walls and rubble (oriented rectangles), the
victims (circles) and the decoys (rectangles or circles). From them: an occupancy grid at a
few centimetres, exact clearances, a segment-crosses-obstacle test, and true shortest path
lengths over free space inflated by the robot radius (8-connected Dijkstra on the grid,
then line-of-sight shortening). Nothing here is ever given to the mapper.

Decoys are marked apart from the victims (`decoys`, `decoy_distance`), so the evaluation
tells a victim node on a person from one on person-coloured debris. Like the victims they
block the robot (clearance, occupancy, paths) but are not walls: `victims=True` includes
them, and the wall metrics (`inside_obstacle`, `segment_inside_length`) leave them out, since
a victim node may sit on what it saw.
"""

from __future__ import annotations

import itertools
import math
from collections import OrderedDict
from typing import Final

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from sim_bridge.world_spec import Box, Decoy, Vec2, Victim, WorldSpec

#: Clearances further than this from every obstacle are stored as this value (metres).
CLEARANCE_CAP: Final = 1.0
#: An end point inside an inflated obstacle is moved to the nearest free cell within this.
MAX_SNAP: Final = 0.5
#: Footprints closer than this (m) touch rather than overlap.
_TOUCH: Final = 1e-9
#: A segment runs through a wall when more than this much of it (m) lies inside obstacle
#: footprints: a 0.1 m wall crossed square-on is through it, a corner cut by 3 cm is not.
THROUGH_WALL_M: Final = 0.05
#: Searches from a start kept for the next ask (`GroundTruth._search`): a medium world's at
#: 2 cm is some 10 MB (distances and predecessors of every free cell).
SEARCHES_KEPT: Final = 4


class GroundTruth:
    """Exact obstacle geometry plus a cached occupancy/clearance grid of one world."""

    def __init__(self, world: WorldSpec, *, resolution: float = 0.02) -> None:
        self.world = world
        self.resolution = float(resolution)
        self.entrance = world.entrance
        self.victims: tuple[Victim, ...] = world.victims
        boxes = [('wall', k, b) for k, b in enumerate(world.walls)]
        boxes += [('rubble', k, b) for k, b in enumerate(world.rubble)]
        self.rect_names = [f'{kind} {k}' for kind, k, _ in boxes]
        rects = [_footprint(b) for _, _, b in boxes]
        #: (N, 5) rectangles: cx, cy, half x, half y, yaw (floor footprints of walls, rubble).
        self.rects = np.array(rects, dtype=float).reshape(-1, 5)
        #: (M, 3) circles: x, y, radius (victims).
        self.circles = np.array([(v.x, v.y, v.radius) for v in world.victims],
                                dtype=float).reshape(-1, 3)
        self.decoys: tuple[Decoy, ...] = world.decoys
        boxy = [k for k, d in enumerate(world.decoys) if d.shape != 'cylinder']
        round_ = [k for k, d in enumerate(world.decoys) if d.shape == 'cylinder']
        #: Decoy footprints: box decoys as rectangles, cylinders as circles, with their names.
        self.decoy_rects = np.array([_footprint(world.decoys[k]) for k in boxy],
                                    dtype=float).reshape(-1, 5)
        self.decoy_circles = np.array(
            [(world.decoys[k].center[0], world.decoys[k].center[1], world.decoys[k].radius)
             for k in round_], dtype=float).reshape(-1, 3)
        self._decoy_order = np.array([*boxy, *round_], dtype=np.int64)
        self._decoy_names = [f'decoy {k}' for k in self._decoy_order]
        xmin, ymin, xmax, ymax = world.bounds
        self.origin: Vec2 = (xmin, ymin)
        self.shape = (math.ceil((ymax - ymin) / resolution),
                      math.ceil((xmax - xmin) / resolution))
        self._xs = xmin + (np.arange(self.shape[1]) + 0.5) * resolution
        self._ys = ymin + (np.arange(self.shape[0]) + 0.5) * resolution
        #: Clearance (m, capped at CLEARANCE_CAP) of every cell centre; <= 0 inside obstacles.
        self.clearance_grid = self._rasterise()
        #: Occupancy grid, indexed [iy, ix]: True where a wall, rubble or victim is.
        self.occupancy = self.clearance_grid <= 0.0
        self._cache: dict[float, tuple[np.ndarray, np.ndarray, object, np.ndarray]] = {}
        # the last searches from a start node (_search): (inflate key, node) -> (dist, pred)
        self._searches: OrderedDict[tuple[float, int], tuple[np.ndarray, np.ndarray]] = \
            OrderedDict()

    # ------------------------------------------------------------------ geometry

    def _rect_sdf(self, px: np.ndarray, py: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Signed distance of points to one rectangle r = (cx, cy, hx, hy, yaw)."""
        c, s = math.cos(r[4]), math.sin(r[4])
        dx, dy = px - r[0], py - r[1]
        qx = np.abs(c * dx + s * dy) - r[2]
        qy = np.abs(-s * dx + c * dy) - r[3]
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        return outside + np.minimum(np.maximum(qx, qy), 0.0)

    def _rasterise(self) -> np.ndarray:
        """Clearance of every grid cell, computed exactly near each obstacle."""
        grid = np.full(self.shape, CLEARANCE_CAP)
        res, (x0, y0) = self.resolution, self.origin
        shapes = [(r, math.hypot(r[2], r[3])) for r in (*self.rects, *self.decoy_rects)]
        shapes += [(c, c[2]) for c in (*self.circles, *self.decoy_circles)]
        for sh, reach in shapes:
            ext = reach + CLEARANCE_CAP
            i0 = max(0, int((sh[0] - ext - x0) / res))
            i1 = min(self.shape[1], int((sh[0] + ext - x0) / res) + 2)
            j0 = max(0, int((sh[1] - ext - y0) / res))
            j1 = min(self.shape[0], int((sh[1] + ext - y0) / res) + 2)
            if i0 >= i1 or j0 >= j1:
                continue
            px, py = np.meshgrid(self._xs[i0:i1], self._ys[j0:j1])
            if len(sh) == 5:
                d = self._rect_sdf(px, py, sh)
            else:
                d = np.hypot(px - sh[0], py - sh[1]) - sh[2]
            np.minimum(grid[j0:j1, i0:i1], d, out=grid[j0:j1, i0:i1])
        return grid

    def _names(self, victims: bool) -> list[str]:
        """Obstacle names in the order of `_distances` and `_segment_distances`."""
        if not victims:
            return list(self.rect_names)
        return [*self.rect_names, *(f'victim {k}' for k in range(len(self.circles))),
                *self._decoy_names]

    def _distances(self, x: float, y: float, victims: bool) -> tuple[np.ndarray, list[str]]:
        d = _point_rect_distances(self.rects, x, y)
        if victims:
            d = np.concatenate([d, _point_circle_distances(self.circles, x, y),
                                self._decoy_distances(x, y)])
        return d, self._names(victims)

    def _decoy_distances(self, x: float, y: float) -> np.ndarray:
        """Signed distance to every decoy footprint, in `_decoy_names` order."""
        return np.concatenate([_point_rect_distances(self.decoy_rects, x, y),
                               _point_circle_distances(self.decoy_circles, x, y)])

    def decoy_distances(self, x: float, y: float) -> np.ndarray:
        """Distance (m) from a point to each decoy's footprint (0 inside), by decoy index."""
        out = np.empty(len(self.decoys))
        out[self._decoy_order] = np.maximum(self._decoy_distances(x, y), 0.0)
        return out

    def decoy_distance(self, x: float, y: float) -> float:
        """Distance (m) from a point to the nearest decoy's footprint (0 inside; inf: none)."""
        d = self._decoy_distances(x, y)
        return max(0.0, float(d.min())) if d.size else math.inf

    def decoy_overlap(self, k: int) -> str | None:
        """Name of a wall, rubble, victim or other decoy that decoy k's footprint overlaps.

        Touching is allowed (a decoy may lean on a wall); None when it overlaps nothing.
        """
        own, d = f'decoy {k}', self.decoys[k]
        n_rect = len(self.decoy_rects)
        rects = np.concatenate([self.rects, self.decoy_rects])
        rect_names = [*self.rect_names, *self._decoy_names[:n_rect]]
        circles = np.concatenate([self.circles, self.decoy_circles])
        circle_names = [*(f'victim {i}' for i in range(len(self.circles))),
                        *self._decoy_names[n_rect:]]
        if d.shape == 'cylinder':
            x, y, r = d.center[0], d.center[1], d.radius
            hit_rect = _point_rect_distances(rects, x, y) < r - _TOUCH
            hit_circle = _point_circle_distances(circles, x, y) < r - _TOUCH
        else:
            fp = np.array(_footprint(d))
            hit_rect = np.array([_rects_overlap(fp, other) for other in rects], dtype=bool)
            hit_circle = np.array([_point_rect_distances(fp[None, :], c[0], c[1])[0]
                                   < c[2] - _TOUCH for c in circles], dtype=bool)
        hits = [name for name, hit in (*zip(rect_names, hit_rect, strict=True),
                                       *zip(circle_names, hit_circle, strict=True))
                if hit and name != own]
        return hits[0] if hits else None

    def obstacle_clearance(self, x: float, y: float, *, victims: bool = True) -> float:
        """Exact distance (m) from a point to the nearest obstacle; negative inside one.

        `victims` includes the victims and the decoys (what stands on the floor but is no wall).
        """
        d, _ = self._distances(x, y, victims)
        return float(d.min()) if d.size else math.inf

    def clearance(self, x: float, y: float) -> float:
        """Exact distance from a point to the nearest wall, rubble, victim or decoy."""
        return self.obstacle_clearance(x, y, victims=True)

    def inside_obstacle(self, p: Vec2) -> bool:
        """True when point p lies strictly inside a wall or rubble footprint (not a victim)."""
        return self.obstacle_clearance(float(p[0]), float(p[1]), victims=False) < 0.0

    def nearest_obstacle(self, x: float, y: float, *, victims: bool = True) -> tuple[str, float]:
        """Name ('wall 3', 'rubble 0', 'victim 2', 'decoy 1') and signed distance of the nearest
        obstacle."""
        d, names = self._distances(x, y, victims)
        if not d.size:
            return 'nothing', math.inf
        k = int(np.argmin(d))
        return names[k], float(d[k])

    def is_free(self, x: float, y: float, *, inflate: float = 0.0) -> bool:
        """True when a disc of radius `inflate` at (x, y) touches no obstacle and is in bounds."""
        xmin, ymin, xmax, ymax = self.world.bounds
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            return False
        return self.clearance(x, y) > inflate

    def _rect_frames(self, a: Vec2, b: Vec2,
                     rects: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """End points a and b in every rectangle's own frame: lax, lay, lbx, lby (N each)."""
        r = self.rects if rects is None else rects
        c, s = np.cos(r[:, 4]), np.sin(r[:, 4])
        dax, day = float(a[0]) - r[:, 0], float(a[1]) - r[:, 1]
        dbx, dby = float(b[0]) - r[:, 0], float(b[1]) - r[:, 1]
        return c * dax + s * day, -s * dax + c * day, c * dbx + s * dby, -s * dbx + c * dby

    def _clip(self, lax: np.ndarray, lay: np.ndarray, lbx: np.ndarray,
              lby: np.ndarray, rects: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Liang-Barsky: the parameters [t0, t1] of segment ab inside each rectangle.

        t runs from 0 at a to 1 at b; t0 > t1 where the segment misses the rectangle. Touching
        it (a boundary point, or a stretch of a side) gives t0 <= t1.
        """
        r = self.rects if rects is None else rects
        hx, hy = r[:, 2], r[:, 3]
        t0, t1 = np.zeros(len(hx)), np.ones(len(hx))
        for p0, d, h in ((lax, lbx - lax, hx), (lay, lby - lay, hy)):
            small = np.abs(d) < 1e-12
            with np.errstate(divide='ignore', invalid='ignore'):
                ta, tb = (-h - p0) / d, (h - p0) / d
            lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
            t0 = np.where(small, t0, np.maximum(t0, lo))
            t1 = np.where(small, np.where(np.abs(p0) <= h, t1, -1.0), np.minimum(t1, hi))
        return t0, t1

    def segment_inside_length(self, a: Vec2, b: Vec2) -> float:
        """Length (m) of segment ab inside the union of the wall and rubble footprints.

        Each rectangle clips the segment to one interval (`_clip`); overlapping intervals are
        merged, so where footprints overlap (two walls meeting at a corner) the segment is
        counted once. Victims are not obstacles here.
        """
        if not len(self.rects):
            return 0.0
        t0, t1 = self._clip(*self._rect_frames(a, b))
        hits = sorted((lo, hi) for lo, hi in zip(t0.tolist(), t1.tolist(), strict=True)
                      if hi > lo)
        inside, end = 0.0, 0.0
        for lo, hi in hits:
            inside += max(0.0, hi - max(lo, end))
            end = max(end, hi)
        return inside * math.dist(a, b)

    def through_wall(self, a: Vec2, b: Vec2) -> bool:
        """True when segment ab runs more than THROUGH_WALL_M inside the obstacle footprints."""
        return self.segment_inside_length(a, b) > THROUGH_WALL_M

    def _segment_rect_distances(self, a: Vec2, b: Vec2, rects: np.ndarray) -> np.ndarray:
        """Exact distances from segment ab to each rectangle; 0 where it touches or enters."""
        if not len(rects):
            return np.zeros(0)
        lax, lay, lbx, lby = self._rect_frames(a, b, rects)
        hx, hy = rects[:, 2], rects[:, 3]
        t0, t1 = self._clip(lax, lay, lbx, lby, rects)
        crossing = t0 <= t1  # the segment touches or enters the box: distance 0

        def point_box(px: np.ndarray, py: np.ndarray) -> np.ndarray:
            return np.hypot(np.maximum(np.abs(px) - hx, 0), np.maximum(np.abs(py) - hy, 0))

        dist = np.minimum(point_box(lax, lay), point_box(lbx, lby))
        ex, ey = lbx - lax, lby - lay
        ll = np.maximum(ex * ex + ey * ey, 1e-18)
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            cx, cy = sx * hx, sy * hy
            t = np.clip(((cx - lax) * ex + (cy - lay) * ey) / ll, 0, 1)
            dist = np.minimum(dist, np.hypot(lax + t * ex - cx, lay + t * ey - cy))
        return np.where(crossing, 0.0, dist)

    def _segment_distances(self, a: Vec2, b: Vec2, victims: bool) -> np.ndarray:
        """Exact distances from segment ab to every obstacle of `_names(victims)`; 0 if crossing."""
        out = [self._segment_rect_distances(a, b, self.rects)]
        if victims:
            out += [_segment_circle_distances(self.circles, a, b),
                    self._segment_rect_distances(a, b, self.decoy_rects),
                    _segment_circle_distances(self.decoy_circles, a, b)]
        return np.concatenate(out)

    def segment_obstacle(self, a: Vec2, b: Vec2, *, inflate: float = 0.0,
                         victims: bool = False) -> str | None:
        """Name of the first obstacle within `inflate` of segment ab, or None."""
        d = self._segment_distances(a, b, victims)
        hits = np.nonzero(d <= inflate)[0]
        if not hits.size:
            return None
        k = int(hits[np.argmin(d[hits])])
        return self._names(victims)[k]

    def segment_crosses_obstacle(self, a: Vec2, b: Vec2, *, inflate: float = 0.0,
                                 victims: bool = False) -> bool:
        """True when segment ab passes through (or within `inflate` of) a wall or rubble.

        Victims and decoys count only with `victims=True`: an edge may end at a victim's
        position.
        """
        return self.segment_obstacle(a, b, inflate=inflate, victims=victims) is not None

    # ------------------------------------------------------------------ grid search

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """Grid index (iy, ix) of a point (clipped to the grid)."""
        ix = int(np.clip((x - self.origin[0]) / self.resolution, 0, self.shape[1] - 1))
        iy = int(np.clip((y - self.origin[1]) / self.resolution, 0, self.shape[0] - 1))
        return iy, ix

    def cell_center(self, iy: int, ix: int) -> Vec2:
        """Map coordinates of a grid cell's centre."""
        return float(self._xs[ix]), float(self._ys[iy])

    def _prepared(self, inflate: float) -> tuple[np.ndarray, np.ndarray, object, np.ndarray]:
        """Free mask, cell->node index, sparse graph and nearest-free-cell indices (cached)."""
        key = round(float(inflate), 6)
        if key not in self._cache:
            free = self.clearance_grid > inflate
            idx = np.full(self.shape, -1, dtype=np.int64)
            idx[free] = np.arange(int(free.sum()))
            h, w = self.shape
            rows, cols, wts = [], [], []
            res = self.resolution
            for dy, dx, cost in ((0, 1, res), (1, 0, res), (1, 1, res * math.sqrt(2)),
                                 (1, -1, res * math.sqrt(2))):
                src = idx[0:h - dy, max(0, -dx):w - max(0, dx)]
                dst = idx[dy:h, max(0, dx):w - max(0, -dx)]
                ok = (src >= 0) & (dst >= 0)
                rows.append(src[ok])
                cols.append(dst[ok])
                wts.append(np.full(int(ok.sum()), cost))
            n = int(free.sum())
            graph = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
                               shape=(n, n)).tocsr()
            _, nearest = ndimage.distance_transform_edt(~free, return_indices=True)
            self._cache[key] = (free, idx, graph, nearest)
        return self._cache[key]

    def _snap(self, p: Vec2, inflate: float) -> tuple[int, int, float] | None:
        """Grid cell of p, or of the nearest free cell within MAX_SNAP; with the snap distance."""
        free, _, _, nearest = self._prepared(inflate)
        iy, ix = self.cell_of(*p)
        if not free[iy, ix]:
            iy, ix = int(nearest[0][iy, ix]), int(nearest[1][iy, ix])
            if not free[iy, ix]:
                return None
        cx, cy = self.cell_center(iy, ix)
        d = math.hypot(p[0] - cx, p[1] - cy)
        if d > MAX_SNAP:
            return None
        return iy, ix, d

    def reachable_mask(self, start: Vec2, *, inflate: float | None = None) -> np.ndarray:
        """Grid cells a robot of radius `inflate` (default: the world's) reaches from start."""
        inflate = self.world.robot_radius if inflate is None else inflate
        free, _, _, _ = self._prepared(inflate)
        s = self._snap(start, inflate)
        if s is None:
            return np.zeros(self.shape, dtype=bool)
        labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
        return labels == labels[s[0], s[1]]

    def region_reachable(self, mask: np.ndarray, x0: float, y0: float, x1: float,
                         y1: float) -> bool:
        """True when any cell of the axis-aligned box [x0, x1] x [y0, y1] is set in mask."""
        j0, i0 = self.cell_of(x0, y0)
        j1, i1 = self.cell_of(x1, y1)
        return bool(mask[j0:j1 + 1, i0:i1 + 1].any())

    def victim_reachable(self, mask: np.ndarray, victim: Victim, clearance: float,
                         reach: float = 0.25) -> bool:
        """True when a reachable cell lies within `reach` of the victim's surface + clearance."""
        r = victim.radius + clearance + reach
        j0, i0 = self.cell_of(victim.x - r, victim.y - r)
        j1, i1 = self.cell_of(victim.x + r, victim.y + r)
        sub = mask[j0:j1 + 1, i0:i1 + 1]
        px, py = np.meshgrid(self._xs[i0:i1 + 1], self._ys[j0:j1 + 1])
        near = np.hypot(px - victim.x, py - victim.y) <= r
        return bool((sub & near).any())

    def shortest_path(self, a: Vec2, b: Vec2, *, inflate: float | None = None) -> list[Vec2]:
        """Grid shortest path from a to b (cell centres, ends replaced by a and b); [] if none.

        A b inside an (inflated) obstacle, such as a victim's centre, is reached from the
        free cells nearest to it on the side the path comes from (`_approach`).
        """
        inflate = self.world.robot_radius if inflate is None else inflate
        _, idx, graph, _ = self._prepared(inflate)
        sa, sb = self._snap(a, inflate), self._snap(b, inflate)
        if sa is None or sb is None:
            return []
        na = int(idx[sa[0], sa[1]])
        dist, pred = self._search(inflate, na, graph)
        nb = self._approach(b, sb, idx, dist)
        if not math.isfinite(dist[nb]):
            return []
        cells = np.argwhere(idx >= 0)  # node k -> (iy, ix), in index order
        chain = [nb]
        while chain[-1] != na:
            chain.append(int(pred[chain[-1]]))
        pts = [self.cell_center(int(cells[k][0]), int(cells[k][1])) for k in reversed(chain)]
        return [(float(a[0]), float(a[1])), *pts[1:-1], (float(b[0]), float(b[1]))]

    def _search(self, inflate: float, node: int, graph: object) -> tuple[np.ndarray, np.ndarray]:
        """Dijkstra's distances and predecessors from `node`, kept for the last SEARCHES_KEPT
        starts: plan_tour asks for the way from one place to every goal left, then drives the
        nearest's way from there, and the scoring asks from the entrance to every victim, each
        a whole search before (a tenth of a second on a medium world). The same search gives
        the same arrays, so a kept one gives the same paths to the bit."""
        key = (round(float(inflate), 6), node)
        found = self._searches.get(key)
        if found is None:
            found = dijkstra(graph, directed=False, indices=node, return_predecessors=True)
            self._searches[key] = found
            while len(self._searches) > SEARCHES_KEPT:
                self._searches.popitem(last=False)
        else:
            self._searches.move_to_end(key)
        return found

    def _approach(self, b: Vec2, snapped: tuple[int, int, float], idx: np.ndarray,
                  dist: np.ndarray) -> int:
        """The last node of a path to b: b's cell when free, else, of the free cells nearest
        to b (within a cell and a half of the nearest), the one the path reaches first.

        The nearest free cell alone is any point of the ring around an obstacle (the
        distance transform picks one), so a path would go round a victim to its far side.
        """
        iy, ix, d = snapped
        node = int(idx[iy, ix])
        if idx[self.cell_of(*b)] >= 0:
            return node
        reach = d + 1.5 * self.resolution
        j0, i0 = self.cell_of(b[0] - reach, b[1] - reach)
        j1, i1 = self.cell_of(b[0] + reach, b[1] + reach)
        sub = idx[j0:j1 + 1, i0:i1 + 1]
        px, py = np.meshgrid(self._xs[i0:i1 + 1], self._ys[j0:j1 + 1])
        ring = sub[(sub >= 0) & (np.hypot(px - b[0], py - b[1]) <= reach)]
        best = int(ring[np.argmin(dist[ring])])
        return best if math.isfinite(dist[best]) else node

    def segment_clear_on_grid(self, a: Vec2, b: Vec2, inflate: float) -> bool:
        """Fast conservative test: True only if segment ab surely keeps `inflate` clearance.

        Samples every half cell and looks up the clearance grid with one cell of margin
        (covering both the lookup and the sampling error), so True is never wrong.
        """
        n = max(2, int(math.dist(a, b) / (self.resolution / 2)) + 2)
        t = np.linspace(0.0, 1.0, n)
        xs = a[0] + t * (b[0] - a[0])
        ys = a[1] + t * (b[1] - a[1])
        ix = ((xs - self.origin[0]) / self.resolution).astype(int)
        iy = ((ys - self.origin[1]) / self.resolution).astype(int)
        if ix.min() < 0 or iy.min() < 0 or ix.max() >= self.shape[1] or iy.max() >= self.shape[0]:
            return False
        return bool((self.clearance_grid[iy, ix] > inflate + self.resolution).all())

    def simplify_path(self, path: list[Vec2], *, inflate: float | None = None) -> list[Vec2]:
        """Drop points while the straight segment surely keeps `inflate` clearance."""
        inflate = self.world.robot_radius if inflate is None else inflate
        if len(path) <= 2:
            return list(path)
        out = [path[0]]
        i = 0
        while i < len(path) - 1:
            j = i + 1
            while j + 1 < len(path) and self.segment_clear_on_grid(path[i], path[j + 1], inflate):
                j += 1
            out.append(path[j])
            i = j
        return out

    def shortest_path_length(self, a: Vec2, b: Vec2, *, inflate: float | None = None) -> float:
        """True shortest route length (m) from a to b for a robot of radius `inflate`; inf if none.

        The 8-connected grid path is shortened by line of sight, so the value is close to the
        Euclidean-optimal route (within a grid cell or two), not the grid's zig-zag length.
        """
        inflate = self.world.robot_radius if inflate is None else inflate
        path = self.shortest_path(a, b, inflate=inflate)
        if not path:
            return math.inf
        path = self.simplify_path(path, inflate=inflate - self.resolution)
        return float(sum(math.dist(p, q) for p, q in itertools.pairwise(path)))


# --------------------------------------------------------------------------- footprints

def _footprint(shape: Box | Decoy) -> tuple[float, float, float, float, float]:
    """The floor footprint (cx, cy, half x, half y, yaw) of a box-like shape."""
    hx, hy = shape.footprint_half_extents()
    return (shape.center[0], shape.center[1], hx, hy, shape.yaw)


def _point_rect_distances(rects: np.ndarray, x: float, y: float) -> np.ndarray:
    """Signed distance of one point to each rectangle (cx, cy, hx, hy, yaw); < 0 inside."""
    c, s = np.cos(rects[:, 4]), np.sin(rects[:, 4])
    dx, dy = x - rects[:, 0], y - rects[:, 1]
    qx = np.abs(c * dx + s * dy) - rects[:, 2]
    qy = np.abs(-s * dx + c * dy) - rects[:, 3]
    return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(
        np.maximum(qx, qy), 0.0)


def _point_circle_distances(circles: np.ndarray, x: float, y: float) -> np.ndarray:
    """Signed distance of one point to each circle (x, y, radius); < 0 inside."""
    return np.hypot(x - circles[:, 0], y - circles[:, 1]) - circles[:, 2]


def _segment_circle_distances(circles: np.ndarray, a: Vec2, b: Vec2) -> np.ndarray:
    """Distance from segment ab to each circle (x, y, radius); 0 where it touches or enters."""
    ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
    ex, ey = bx - ax, by - ay
    ll = max(ex * ex + ey * ey, 1e-18)
    t = np.clip(((circles[:, 0] - ax) * ex + (circles[:, 1] - ay) * ey) / ll, 0, 1)
    d = np.hypot(ax + t * ex - circles[:, 0], ay + t * ey - circles[:, 1]) - circles[:, 2]
    return np.maximum(d, 0.0)


def _corners(r: np.ndarray) -> np.ndarray:
    """The four corners (4 x 2) of a rectangle (cx, cy, hx, hy, yaw)."""
    c, s = math.cos(r[4]), math.sin(r[4])
    local = np.array([(-r[2], -r[3]), (r[2], -r[3]), (r[2], r[3]), (-r[2], r[3])])
    return np.column_stack([r[0] + c * local[:, 0] - s * local[:, 1],
                            r[1] + s * local[:, 0] + c * local[:, 1]])


def _rects_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """True when two rectangles share more than a boundary (separating axis test)."""
    ca, cb = _corners(a), _corners(b)
    for yaw in (a[4], b[4]):
        for axis in ((math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))):
            pa, pb = ca @ axis, cb @ axis
            if min(pa.max(), pb.max()) - max(pa.min(), pb.min()) <= _TOUCH:
                return False
    return True
