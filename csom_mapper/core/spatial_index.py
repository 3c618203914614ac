"""Exact nearest-node search that does not slow down as the map grows: a uniform grid per class.

The grid is 2-D (x, y) with square cells of side `cell` (the class's insertion distance);
distances are full 3-D. That is exact: a lower bound on the x-y distance is a lower bound on
the 3-D distance. Ground robots keep z nearly constant, so a 3-D grid would only multiply the
number of empty cells looked at.

- `within(p)`: the nearest node strictly closer than `cell` to p, looking at the 3 x 3 cells
  around p only (every point closer than one cell side is in them): O(1), the winner search
  of `observe`.
- `nearest(p)`: the exact nearest node anywhere, ring by ring outwards; it stops as soon as the
  best distance found is below the distance to the unsearched rings, and falls back to brute
  force when the rings would hold more cells than the class has nodes (a sparse or far query).

Both agree exactly with `brute_force_nearest`, ties included (lowest id wins): every
candidate's squared distance is computed with the same expression, and a ring search only
stops with a safety margin far above rounding error.

Positions are not copied: the index reads the owner's coordinate lists by node id, and the
owner calls `move` after changing a node's coordinates. Compiled by Cython where it is built
(its types in spatial_index.pxd; csom_mapper/core/speedups.py), the same code.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

__all__ = ['GridIndex', 'brute_force_nearest']

# Cell (ix, iy) is the dict key (ix mod 2**32) * 2**32 + (iy mod 2**32), a 64-bit int (a C one
# where compiled). Two cells only collide when 2**32 cells apart (4 km at the finest cell); a
# collision merely adds candidates, it never hides one.
_FOLD = 0xFFFFFFFF
_MARGIN = 1e-9
#: The coordinates (m) and cells the index takes: a cell index then stays far inside an int64
#: (floor(x / cell) is a C integer where compiled); the map's coordinates are within 1e7 m and
#: its insertion distances at least 1e-6 m (core/checks.py, core/params.py).
_MAX_COORDINATE = 1e12
_MIN_CELL = 1e-6


def _squared_distance(xs: Sequence[float], ys: Sequence[float], zs: Sequence[float], i: int,
        px: float, py: float, pz: float) -> float:
    dx = xs[i] - px
    dy = ys[i] - py
    dz = zs[i] - pz
    return dx * dx + dy * dy + dz * dz


def brute_force_nearest(ids: Iterable[int], xs: Sequence[float], ys: Sequence[float],
                        zs: Sequence[float], p: Sequence[float]) -> int:
    """The id nearest to p among `ids` (lowest id on a tie), or -1 when there are none."""
    px, py, pz = p
    best = -1
    best_d2 = math.inf
    for i in ids:
        d2 = _squared_distance(xs, ys, zs, i, px, py, pz)
        if d2 < best_d2 or (d2 == best_d2 and i < best):
            best, best_d2 = i, d2
    return best


class GridIndex:
    """A uniform grid over the nodes of one class; see the module docstring."""

    __slots__ = ('_cell_of', '_cells', '_inverse_cell', 'cell', 'xs', 'ys', 'zs')

    def __init__(self, cell: float, xs: Sequence[float], ys: Sequence[float],
                 zs: Sequence[float]) -> None:
        if not _MIN_CELL <= cell <= _MAX_COORDINATE:
            raise ValueError(f'cell size must be a number of 1e-06 to 1e12 m, got {cell!r}')
        self.cell = float(cell)
        self._inverse_cell = 1.0 / self.cell
        self.xs = xs
        self.ys = ys
        self.zs = zs
        self._cells: dict[int, list[int]] = {}
        self._cell_of: dict[int, int] = {}

    def __len__(self) -> int:
        return len(self._cell_of)

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._cell_of

    def ids(self) -> list[int]:
        """Every indexed id, ascending."""
        return sorted(self._cell_of)

    def _key(self, x: float, y: float) -> int:
        inverse = self._inverse_cell
        if not (abs(x) <= _MAX_COORDINATE and abs(y) <= _MAX_COORDINATE):
            raise ValueError(f'the spatial index takes coordinates within 1e12 m, got {x!r}, {y!r}')
        i = math.floor(x * inverse)
        j = math.floor(y * inverse)
        return ((i & _FOLD) << 32) | (j & _FOLD)

    def insert(self, node_id: int) -> None:
        """Index a node at its current position."""
        self._file(node_id, self._key(self.xs[node_id], self.ys[node_id]))

    def move(self, node_id: int) -> None:
        """Re-file a node after its coordinates changed (cheap when it stays in its cell)."""
        key = self._key(self.xs[node_id], self.ys[node_id])
        old = self._cell_of[node_id]
        if key == old:
            return
        cell = self._cells[old]
        cell.remove(node_id)
        if not cell:
            del self._cells[old]
        self._file(node_id, key)

    def remove(self, node_id: int) -> None:
        """Forget one node (a merged or discarded victim); nothing when it is not indexed."""
        key = self._cell_of.pop(node_id, None)
        if key is None:
            return
        cell = self._cells[key]
        cell.remove(node_id)
        if not cell:
            del self._cells[key]

    def _file(self, node_id: int, key: int) -> None:
        """Put a node in the cell of `key` (the last of that cell's nodes)."""
        self._cell_of[node_id] = key
        cell = self._cells.get(key)
        if cell is None:
            self._cells[key] = [node_id]
        else:
            cell.append(node_id)

    def clear(self) -> None:
        """Forget every node."""
        self._cells.clear()
        self._cell_of.clear()

    def within(self, px: float, py: float, pz: float) -> int:
        """The nearest id strictly closer than `cell` to p (lowest id on a tie), else -1."""
        if not (abs(px) <= _MAX_COORDINATE and abs(py) <= _MAX_COORDINATE):
            raise ValueError(f'the spatial index takes coordinates within 1e12 m, got {px!r}, '
                             f'{py!r}')
        inv, s = self._inverse_cell, self.cell
        # floor(x * inv) is monotonic in x, so these bounds hold every node with |x - px| < s
        # even where rounding moves a product across a cell border (normally 3 x 3 cells).
        ix0 = math.floor((px - s) * inv)
        ix1 = math.floor((px + s) * inv)
        iy0 = math.floor((py - s) * inv)
        iy1 = math.floor((py + s) * inv) + 1
        cells = self._cells
        xs, ys, zs = self.xs, self.ys, self.zs
        best = -1
        best_d2 = s * s
        for ix in range(ix0, ix1 + 1):
            base = (ix & _FOLD) << 32
            for iy in range(iy0, iy1):
                members = cells.get(base | (iy & _FOLD))
                if members is None:
                    continue
                for i in members:
                    x = xs[i]  # a float of the node's own (a C double where compiled)
                    y = ys[i]
                    z = zs[i]
                    dx = x - px
                    dy = y - py
                    dz = z - pz
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 < best_d2 or (d2 == best_d2 and i < best):
                        best, best_d2 = i, d2
        return best

    def nearest(self, px: float, py: float, pz: float) -> int:
        """The exact nearest id to p (lowest id on a tie), or -1 when the index is empty."""
        n = len(self._cell_of)
        if n == 0:
            return -1
        inv, s = self._inverse_cell, self.cell
        if not (abs(px) <= _MAX_COORDINATE and abs(py) <= _MAX_COORDINATE):
            raise ValueError(f'the spatial index takes coordinates within 1e12 m, got {px!r}, '
                             f'{py!r}')
        cx = math.floor(px * inv)
        cy = math.floor(py * inv)
        cells = self._cells
        xs, ys, zs = self.xs, self.ys, self.zs
        best = -1
        best_d2 = math.inf
        r = 0
        while True:
            side = 2 * r + 1
            if side * side > 4 * n + 16:
                # More cells than nodes: a scan of all nodes is cheaper, and exact.
                return brute_force_nearest(self._cell_of, xs, ys, zs, (px, py, pz))
            for ix in range(cx - r, cx + r + 1):
                edge_x = ix in (cx - r, cx + r)
                step = 1 if edge_x else 2 * r
                iy = cy - r
                while iy <= cy + r:
                    members = cells.get(((ix & _FOLD) << 32) | (iy & _FOLD))
                    if members is not None:
                        for i in members:
                            d2 = _squared_distance(xs, ys, zs, i, px, py, pz)
                            if d2 < best_d2 or (d2 == best_d2 and i < best):
                                best, best_d2 = i, d2
                    iy += step
            # Every unsearched node lies outside the (2r+1)^2 block around p's cell.
            # The margin covers the rounding of the cell arithmetic, far above it.
            bound = min(px - (cx - r) * s, (cx + r + 1) * s - px,
                        py - (cy - r) * s, (cy + r + 1) * s - py)
            bound -= _MARGIN * (abs(px) + abs(py) + s)
            if best >= 0 and bound > 0.0 and best_d2 < bound * bound:
                return best
            r += 1
