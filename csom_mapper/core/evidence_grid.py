"""The grid of the CSOM's obstacle and swept-path evidence (docs/architecture.md).

Cells of side `obstacle_cell` m: (i, j) holds the points with floor(x / cell) = i and
floor(y / cell) = j (computed as floor(x * (1 / cell)), the map's rule since the evidence
came in). Two sets of cells:

- walls: cell -> how many range-sensor hits fell in it (`add_hits`);
- swept: the cells whose centre lay within chord_tolerance + half a cell of a step of the
  robot's body (`sweep`): free space, whatever a sensor said.

`blocked(a, b)` walks segment ab at two samples per cell length and says whether a sample
falls in a wall cell not swept (or, asked with `swept=True`, in any cell not swept or on the
swept band's rim; with `margin`, beside a wall cell), the end cells excepted. The rules are
the map's (module csom_mapper.core.som); this module holds them apart because they are most
of observe()'s cost (`csom bench core`), and kept them bit for bit as they were when they
lived in som.py (`test/test_evidence_grid.py` holds that reference).

Two implementations, one behaviour: `PyEvidenceGrid`, in Python, the reference, and
`CompiledEvidenceGrid`, its cells and walks in C (csom_mapper/core/_speedups.c), 5-8x faster on
`csom bench core`'s streams; `EvidenceGrid` is the compiled one wherever it is built
(module csom_mapper.core.speedups). Besides the rules above they answer, in one call each,
the questions the map's hot loops asked of `blocked` in Python: `moves_inside` (a node's move
keeps its edges inside the swept band), `clear_way` (the string pulling's way) and
`sight_clear` (a line of sight short of the person). `test/test_evidence_grid.py` holds both
to a plain reference of the rules; `test/test_speedups.py` maps real runs both ways.

Speed in Python, without changing one result:
- A cell is one int, `i * _KEY_BASE + j` (unique while |j| < _KEY_BASE / 2, far beyond any cell of a
  coordinate within MAX_COORDINATE at the finest cell), so a column of cells is a `range` of
  keys and a capsule's column is marked by one C-level set update. Cells of a loaded map
  beyond that bound (a hand-written file) are kept apart, as tuples, for the snapshot only:
  no computation can reach them.
- The walk skips a sample in the cell of the sample before (the same answer); a node's move
  walks all its edges in one call (`swept_inside_to_all`).

Measured and left out in Python (CPython 3.11, `csom bench core` and a 3 cm stream, both
slower):
certifying that every cell meeting the hull of two end cells (or of two 2 x 2 / 4 x 4 blocks)
is swept, so that walks between them can be skipped for good, and skipping a step's capsule
when a cover of it is swept already. Either is exact, but a test of the 40 to 120 cells of a
hull costs as much as the walk or the capsule it would spare (about 80 ns a cell in a set of
a million), and the pairs recur too rarely for the certificates to pay.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Protocol

from csom_mapper.core import speedups

__all__ = ['BACKEND', 'CompiledEvidenceGrid', 'EvidenceGrid', 'Grid', 'PyEvidenceGrid',
           'beside', 'cell_runs', 'cells_of', 'sight_end']

#: Key of cell (i, j): i * _KEY_BASE + j. _KEY_BASE > 2 * 2**34 keeps keys unique for |j| < 2**34 (a
#: coordinate of 1e7 m plus a chord of 100 m at the 1 mm finest cell is ~1e10 cells); its odd
#: low part spreads neighbouring columns over a set's table.
_KEY_BASE = (1 << 35) + 0x9E3779B1
_HALF_KEY_BASE = _KEY_BASE // 2
#: Cells beyond this (in i or j) are not keyed; only a loaded file can hold them.
_KEY_LIMIT = 1 << 34


#: Key offsets of a cell's eight neighbours.
_NEIGHBOURS = (_KEY_BASE, -_KEY_BASE, 1, -1, _KEY_BASE + 1, _KEY_BASE - 1, -_KEY_BASE + 1,
               -_KEY_BASE - 1)


def _key(i: int, j: int) -> int:
    return i * _KEY_BASE + j


def _cell(key: int) -> tuple[int, int]:
    i = (key + _HALF_KEY_BASE) // _KEY_BASE
    return i, key - i * _KEY_BASE


def _keyable(i: int, j: int) -> bool:
    return -_KEY_LIMIT < i < _KEY_LIMIT and -_KEY_LIMIT < j < _KEY_LIMIT


def sight_end(ax: float, ay: float, vx: float, vy: float,
              r: float) -> tuple[float, float] | None:
    """Where the line of sight from a to a person at v meets the body (the point r short of
    v), or None when a is that close already: the end of the walks of `sight_clear` (its
    compiled twin computes it alike) and of the map's refutation of sight lines."""
    d = math.hypot(ax - vx, ay - vy)
    if d <= r:
        return None
    t = r / d
    return vx + t * (ax - vx), vy + t * (ay - vy)


def beside(keys: Iterable[int]) -> set[int]:
    """The cells `keys` and the eight around each."""
    out = set(keys)
    out.update([k + d for k in out for d in _NEIGHBOURS])
    return out


def cells_of(keys: Iterable[int]) -> list[tuple[int, int]]:
    """The (i, j) of each cell key."""
    return [_cell(k) for k in keys]


def cell_runs(cells: Iterable[tuple[int, int]]) -> list[list[int]]:
    """Sorted cells as runs [i, j_first, j_last] of consecutive j in one column i: how the
    map file and the typed map carry the swept cells."""
    out: list[list[int]] = []
    for i, j in cells:
        if out and out[-1][0] == i and out[-1][2] == j - 1:
            out[-1][2] = j
        else:
            out.append([i, j, j])
    return out


class PyEvidenceGrid:
    """Obstacle hits and swept cells on one grid, in Python: the reference of
    CompiledEvidenceGrid; see the module docstring."""

    __slots__ = ('_disc', '_far_swept', '_far_walls', '_last_disc', 'active', 'cell',
                 'chord_tolerance', 'has_walls', 'swept', 'walls')

    def __init__(self, cell: float, chord_tolerance: float) -> None:
        self.cell = cell
        self.chord_tolerance = chord_tolerance
        self.walls: dict[int, int] = {}
        self.swept: set[int] = set()
        self._far_walls: dict[tuple[int, int], int] = {}
        self._far_swept: set[tuple[int, int]] = set()
        # the cell whose disc was marked last: a shortcut only (idempotent adds)
        self._last_disc: int | None = None
        self._disc: tuple[tuple[int, int], ...] | None = None
        #: any evidence at all, and any obstacle hit (a cell is never taken back but by
        #: clear and load)
        self.active = False
        self.has_walls = False

    # ------------------------------------------------------------- snapshot

    def load(self, obstacles: Iterable[tuple[int, int, int]],
             swept: Iterable[tuple[int, int]]) -> None:
        """Replace the evidence by a snapshot's: (i, j, hits) and (i, j) cells."""
        self.clear()
        self.add_cells(obstacles, swept)

    def add_cells(self, obstacles: Iterable[tuple[int, int, int]],
                  swept: Iterable[tuple[int, int]]) -> None:
        """Set the hits of the cells (i, j, hits) and mark the cells (i, j) swept, every other
        cell kept: what `load` of the union would hold (a grid that only gains cells, the
        team merge's, grows without being loaded again)."""
        for i, j, n in obstacles:
            if _keyable(i, j):
                self.walls[_key(i, j)] = n
            else:
                self._far_walls[(i, j)] = n
        for i, j in swept:
            if _keyable(i, j):
                self.swept.add(_key(i, j))
            else:
                self._far_swept.add((i, j))
        self.active = bool(self)
        self.has_walls = bool(self.walls or self._far_walls)

    def clear(self) -> None:
        """Forget all evidence."""
        self.walls.clear()
        self.swept.clear()
        self._far_walls.clear()
        self._far_swept.clear()
        self._last_disc = None
        self.active = False
        self.has_walls = False

    def obstacles(self) -> tuple[tuple[int, int, int], ...]:
        """Every wall cell as (i, j, hits), sorted."""
        cells = [(*_cell(k), n) for k, n in self.walls.items()]
        cells.extend((i, j, n) for (i, j), n in self._far_walls.items())
        return tuple(sorted(cells))

    def swept_cells(self) -> tuple[tuple[int, int], ...]:
        """Every swept cell as (i, j), sorted."""
        cells = [_cell(k) for k in self.swept]
        cells.extend(self._far_swept)
        return tuple(sorted(cells))

    def n_walls(self) -> int:
        """How many cells hold a hit."""
        return len(self.walls) + len(self._far_walls)

    def n_swept(self) -> int:
        """How many cells are swept."""
        return len(self.swept) + len(self._far_swept)

    def __bool__(self) -> bool:
        return bool(self.walls or self.swept or self._far_walls or self._far_swept)

    # ------------------------------------------------------------- evidence

    def add_hits(self, points: Sequence[tuple[float, float]]) -> list[int]:
        """One hit in the cell of each point (the points are checked by the caller); the keys
        of the cells that held no hit before and were never swept (a wall seen only now)."""
        inv = 1.0 / self.cell
        walls = self.walls
        swept = self.swept
        floor = math.floor
        fresh: list[int] = []
        for x, y in points:
            key = floor(x * inv) * _KEY_BASE + floor(y * inv)
            n = walls.get(key, 0)
            walls[key] = n + 1
            if n == 0 and key not in swept:
                fresh.append(key)
        if points:
            self.active = self.has_walls = True
        return fresh

    beside = staticmethod(beside)
    cells_of = staticmethod(cells_of)

    def _disc_columns(self) -> tuple[tuple[int, int], ...]:
        """The cells whose centres lie within chord_tolerance (+ half a cell) of a cell's, as
        key ranges relative to that cell's key, one per column."""
        if self._disc is None:
            r = self.chord_tolerance / self.cell + 0.5
            n = math.ceil(r)
            columns = []
            for di in range(-n, n + 1):
                dj = [dj for dj in range(-n, n + 1) if di * di + dj * dj <= r * r]
                if dj:
                    columns.append((di * _KEY_BASE + dj[0], di * _KEY_BASE + dj[-1] + 1))
            self._disc = tuple(columns)
        return self._disc

    def sweep(self, ax: float, ay: float, bx: float, by: float) -> None:
        """Mark the cells within chord_tolerance of the step from a to b: free space the
        robot's body swept (a = b for a first or discontinuous observation)."""
        self.active = True
        cell = self.cell
        inv = 1.0 / cell
        swept = self.swept
        floor = math.floor
        ia, ja = floor(ax * inv), floor(ay * inv)
        ib, jb = floor(bx * inv), floor(by * inv)
        if ia == ib and ja == jb:
            base = ib * _KEY_BASE + jb
            if base == self._last_disc:
                return  # the same cell as the step before: its disc is marked
            self._last_disc = base
            for lo, hi in self._disc_columns():
                swept.update(range(base + lo, base + hi))
            return
        self._last_disc = None
        self._sweep_capsule(ax, ay, bx, by)

    def _sweep_capsule(self, ax: float, ay: float, bx: float, by: float) -> None:
        """Every cell whose centre lies within r = chord_tolerance + half a cell of segment ab:
        column by column, the slice of that capsule (the band along the segment and the discs
        at its ends) is one interval of y. The float operations are the map's since the
        evidence came in, in the same order: the same cells to the last rounding."""
        cell = self.cell
        inv = 1.0 / cell
        swept = self.swept
        floor, ceil, sqrt = math.floor, math.ceil, math.sqrt
        inf = math.inf
        r = self.chord_tolerance + 0.5 * cell
        rr = r * r
        ex, ey = bx - ax, by - ay
        ee = ex * ex + ey * ey
        re = r * sqrt(ee)
        x0 = bx if bx < ax else ax  # min(ax, bx), max(ax, bx)
        x1 = bx if bx > ax else ax
        for i in range(floor((x0 - r) * inv), floor((x1 + r) * inv) + 1):
            cx = (i + 0.5) * cell - ax
            lo, hi = inf, -inf
            # the end discs, at (0, 0) and (ex, ey) relative to a
            if cx * cx <= rr:
                h = sqrt(rr - cx * cx)
                lo, hi = 0.0 - h, 0.0 + h  # min(inf, 0.0 - h), max(-inf, 0.0 + h)
            dx = cx - ex
            if dx * dx <= rr:
                h = sqrt(rr - dx * dx)
                y = ey - h
                if y < lo:
                    lo = y
                y = ey + h
                if y > hi:
                    hi = y
            # the band: 0 <= p.e <= |e|^2 and |p x e| <= r |e|, at p = (cx, y)
            blo, bhi = -inf, inf
            m = cx * ex
            k0, k1 = -m, ee - m
            if ey == 0.0:
                if not k0 <= 0.0 <= k1:
                    blo, bhi = inf, -inf
            else:
                y0, y1 = k0 / ey, k1 / ey
                if y1 < y0:
                    y0, y1 = y1, y0
                if y0 > blo:
                    blo = y0
                if y1 < bhi:
                    bhi = y1
            m = cx * ey
            k0, k1 = m - re, m + re
            if ex == 0.0:
                if not k0 <= 0.0 <= k1:
                    blo, bhi = inf, -inf
            else:
                y0, y1 = k0 / ex, k1 / ex
                if y1 < y0:
                    y0, y1 = y1, y0
                if y0 > blo:
                    blo = y0
                if y1 < bhi:
                    bhi = y1
            if blo <= bhi:
                if blo < lo:
                    lo = blo
                if bhi > hi:
                    hi = bhi
            if lo > hi:
                continue
            base = i * _KEY_BASE
            swept.update(range(base + ceil((lo + ay) * inv - 0.5),
                               base + floor((hi + ay) * inv - 0.5) + 1))

    # ---------------------------------------------------------------- tests

    def blocked(self, ax: float, ay: float, bx: float, by: float, *, swept: bool,
                inner: bool = False, margin: bool = False) -> bool:
        """A cell with an obstacle hit lies on segment ab, or (with `swept`) a cell the robot
        never swept or a cell on the rim of the swept band (one of its four neighbours
        unswept) with a hit, or (with `inner` too) any cell on that rim. A hit in a swept cell
        does not count, the rim's excepted: the robot's body was there, so the hit is the
        noise of the pose; the rim reaches half a cell past the body, where a hit is a wall's
        edge (a thin wall between two passes 0.3 m apart lies on both bands' rims). For the
        same reason the end cells are excepted (a node or the robot stands there). With
        `margin` (and not `swept`), a hit not swept in one of the eight cells around a cell
        of the walk blocks too: the segment grazes what the sensor saw."""
        walls = self.walls
        free = self.swept
        if not (walls or self._far_walls or (swept and (free or self._far_swept))):
            return False
        for key in self._walk(ax, ay, bx, by):
            if swept:
                if key not in free:
                    return True
                if (inner or key in walls) and not (
                        key + _KEY_BASE in free and key - _KEY_BASE in free and key + 1 in free
                        and key - 1 in free):
                    return True
            elif key in walls and key not in free:
                return True
            elif margin:
                for d in _NEIGHBOURS:
                    if key + d in walls and key + d not in free:
                        return True
        return False

    def swept_inside_to_all(self, ax: float, ay: float, xs: Sequence[float],
                            ys: Sequence[float], ids: Iterable[int]) -> bool:
        """`blocked(a, (xs[u], ys[u]), swept=True, inner=True)` is False for every u of ids:
        the same walks in one call (a node's move checks all its edges, `moves_inside`)."""
        free = self.swept
        if not (self.walls or self._far_walls or free or self._far_swept):
            return True
        inv = 1.0 / self.cell
        floor, hypot = math.floor, math.hypot
        ia, ja = floor(ax * inv), floor(ay * inv)
        for u in ids:
            bx, by = xs[u], ys[u]
            ib, jb = floor(bx * inv), floor(by * inv)
            ex, ey = bx - ax, by - ay
            steps = int(hypot(ex, ey) * inv * 2.0) + 1
            pi = pj = None
            for k in range(1, steps):
                t = k / steps
                i = floor((ax + t * ex) * inv)
                j = floor((ay + t * ey) * inv)
                if i == pi and j == pj:
                    continue
                pi, pj = i, j
                if (i == ia and j == ja) or (i == ib and j == jb):
                    continue
                key = i * _KEY_BASE + j
                if not (key in free and key + _KEY_BASE in free and key - _KEY_BASE in free
                        and key + 1 in free and key - 1 in free):
                    return False
        return True

    def moves_inside(self, ox: float, oy: float, nx: float, ny: float, xs: Sequence[float],
                     ys: Sequence[float], ids: Iterable[int]) -> bool:
        """A node moving from o to n keeps its edges, to (xs[u], ys[u]) for u of ids, inside
        the swept band: at once while n stays in o's cell (the edges were clear from
        somewhere in it, and the evidence has no finer grain), else
        `swept_inside_to_all(n, ...)` (the move rule of `Learner._move_toward`)."""
        inv = 1.0 / self.cell
        if (math.floor(nx * inv) == math.floor(ox * inv)
                and math.floor(ny * inv) == math.floor(oy * inv)):
            return True
        return self.swept_inside_to_all(nx, ny, xs, ys, ids)

    def clear_way(self, ax: float, ay: float, bx: float, by: float,
                  pts: list[tuple[float, float, float]], i: int, k: int, tol2: float,
                  swept: bool, walls: bool) -> bool:
        """Segment ab is not `blocked` (with `swept`; not asked without `walls`) and the
        points pts[i:k] lie within sqrt(tol2) of it (`Linker._clear_way`)."""
        if walls and self.blocked(ax, ay, bx, by, swept=swept):
            return False
        ex, ey = bx - ax, by - ay
        ee = ex * ex + ey * ey
        for j in range(i, k):
            qx, qy = pts[j][0] - ax, pts[j][1] - ay
            t = 0.0 if ee == 0.0 else min(1.0, max(0.0, (qx * ex + qy * ey) / ee))
            dx, dy = qx - t * ex, qy - t * ey
            if dx * dx + dy * dy > tol2:
                return False
        return True

    def sight_clear(self, ax: float, ay: float, vx: float, vy: float, r: float,
                    margin: bool) -> bool:
        """The line of sight from a to a person at v, up to r short of v (the body), is not
        `blocked` (swept=False, with `margin`); clear when a is within r of v
        (`Linker.sight_clear`)."""
        if not (self.walls or self._far_walls):
            return True  # blocked(swept=False) finds nothing without a hit
        end = sight_end(ax, ay, vx, vy, r)
        return end is None or not self.blocked(ax, ay, end[0], end[1], swept=False,
                                               margin=margin)

    def crosses(self, ax: float, ay: float, bx: float, by: float, keys: set[int]) -> bool:
        """Segment ab passes through one of the cells `keys`, its end cells excepted (walked as
        `blocked` walks it, so an edge `blocked` would refuse now is the edge found)."""
        return any(key in keys for key in self._walk(ax, ay, bx, by))

    def _walk(self, ax: float, ay: float, bx: float, by: float) -> Iterator[int]:
        """The keys of the cells of segment ab, sampled at two points per cell length, each
        once in a row, the end cells left out: the walk of `blocked` and `crosses`
        (`swept_inside_to_all` repeats it inline, the hot path of `csom bench core`)."""
        inv = 1.0 / self.cell
        floor = math.floor
        ia, ja = floor(ax * inv), floor(ay * inv)
        ib, jb = floor(bx * inv), floor(by * inv)
        ex, ey = bx - ax, by - ay
        steps = int(math.hypot(ex, ey) * inv * 2.0) + 1
        pi = pj = None
        for k in range(1, steps):
            t = k / steps
            i = floor((ax + t * ex) * inv)
            j = floor((ay + t * ey) * inv)
            if i == pi and j == pj:
                continue  # the cell of the sample before
            pi, pj = i, j
            if (i == ia and j == ja) or (i == ib and j == jb):
                continue
            yield i * _KEY_BASE + j


# ------------------------------------------------------------------ the compiled grid

try:  # built or not, whatever CSOM_SPEEDUPS says: the tests check it against the reference
    from csom_mapper.core._speedups import KEY_BASE as _COMPILED_KEY_BASE
    from csom_mapper.core._speedups import Cells as _Cells
except ImportError:  # not built (no C compiler at install): the Python grid serves
    _Cells = None  # type: ignore[assignment,misc]
    _COMPILED_KEY_BASE = _KEY_BASE


if _Cells is not None:
    class CompiledEvidenceGrid(_Cells):
        """PyEvidenceGrid with its cells and walks in C (module _speedups, built by
        setup.py): the same cells and answers, bit for bit, several times faster. The cells
        beyond the keyed range (a hand-written file's) are kept here, as PyEvidenceGrid
        keeps them; the C walks only need to know they exist."""

        __slots__ = ('_far_swept_cells', '_far_wall_cells')

        beside = staticmethod(beside)
        cells_of = staticmethod(cells_of)

        def __init__(self, cell: float, chord_tolerance: float) -> None:
            super().__init__(cell, chord_tolerance)
            self._far_wall_cells: dict[tuple[int, int], int] = {}
            self._far_swept_cells: set[tuple[int, int]] = set()

        def load(self, obstacles: Iterable[tuple[int, int, int]],
                 swept: Iterable[tuple[int, int]]) -> None:
            """Replace the evidence by a snapshot's: (i, j, hits) and (i, j) cells."""
            self.clear()
            self.add_cells(obstacles, swept)

        def add_cells(self, obstacles: Iterable[tuple[int, int, int]],
                      swept: Iterable[tuple[int, int]]) -> None:
            """Set the hits of the cells (i, j, hits) and mark the cells (i, j) swept, every
            other cell kept (PyEvidenceGrid.add_cells)."""
            for i, j, n in obstacles:
                if _keyable(i, j):
                    self._put_wall(i, j, n)
                else:
                    self._far_wall_cells[(i, j)] = n
            for i, j in swept:
                if _keyable(i, j):
                    self._put_swept(i, j)
                else:
                    self._far_swept_cells.add((i, j))
            self._far_walls = bool(self._far_wall_cells)
            self._far_swept = bool(self._far_swept_cells)
            self.active = bool(self)
            self.has_walls = self.n_walls() > 0

        def clear(self) -> None:
            """Forget all evidence."""
            self._clear_cells()
            self._far_wall_cells.clear()
            self._far_swept_cells.clear()

        def obstacles(self) -> tuple[tuple[int, int, int], ...]:
            """Every wall cell as (i, j, hits), sorted."""
            cells = [(*_cell(k), n) for k, n in self._wall_items()]
            cells.extend((i, j, n) for (i, j), n in self._far_wall_cells.items())
            return tuple(sorted(cells))

        def swept_cells(self) -> tuple[tuple[int, int], ...]:
            """Every swept cell as (i, j), sorted."""
            cells = self._keyed_swept_cells()
            cells.extend(self._far_swept_cells)
            return tuple(sorted(cells))

        def n_walls(self) -> int:
            """How many cells hold a hit."""
            return self._counts()[0] + len(self._far_wall_cells)

        def n_swept(self) -> int:
            """How many cells are swept."""
            return self._counts()[1] + len(self._far_swept_cells)

        def __bool__(self) -> bool:
            return self.n_walls() + self.n_swept() > 0
else:
    CompiledEvidenceGrid = None  # type: ignore[assignment,misc]


class Grid(Protocol):
    """What the map asks of its evidence grid: PyEvidenceGrid and CompiledEvidenceGrid."""

    cell: float
    chord_tolerance: float
    active: bool
    has_walls: bool

    def load(self, obstacles: Iterable[tuple[int, int, int]],
             swept: Iterable[tuple[int, int]]) -> None: ...
    def add_cells(self, obstacles: Iterable[tuple[int, int, int]],
                  swept: Iterable[tuple[int, int]]) -> None: ...
    def clear(self) -> None: ...
    def obstacles(self) -> tuple[tuple[int, int, int], ...]: ...
    def swept_cells(self) -> tuple[tuple[int, int], ...]: ...
    def n_walls(self) -> int: ...
    def n_swept(self) -> int: ...
    def __bool__(self) -> bool: ...
    def add_hits(self, points: Sequence[tuple[float, float]]) -> list[int]: ...
    def sweep(self, ax: float, ay: float, bx: float, by: float) -> None: ...
    def blocked(self, ax: float, ay: float, bx: float, by: float, *, swept: bool,
                inner: bool = False, margin: bool = False) -> bool: ...
    def swept_inside_to_all(self, ax: float, ay: float, xs: Sequence[float],
                            ys: Sequence[float], ids: Iterable[int]) -> bool: ...
    def moves_inside(self, ox: float, oy: float, nx: float, ny: float, xs: Sequence[float],
                     ys: Sequence[float], ids: Iterable[int]) -> bool: ...
    def clear_way(self, ax: float, ay: float, bx: float, by: float,
                  pts: list[tuple[float, float, float]], i: int, k: int, tol2: float,
                  swept: bool, walls: bool) -> bool: ...
    def sight_clear(self, ax: float, ay: float, vx: float, vy: float, r: float,
                    margin: bool) -> bool: ...
    def crosses(self, ax: float, ay: float, bx: float, by: float, keys: set[int]) -> bool: ...


def _choose() -> Callable[[float, float], Grid]:
    """The compiled grid unless it is not built (or was built for other keys) or
    CSOM_SPEEDUPS=off asks for the Python one (module csom_mapper.core.speedups)."""
    if CompiledEvidenceGrid is None or speedups.compiled is None or _COMPILED_KEY_BASE != _KEY_BASE:
        return PyEvidenceGrid
    return CompiledEvidenceGrid


#: The grid the map uses: CompiledEvidenceGrid when built, else PyEvidenceGrid.
EvidenceGrid = _choose()
#: 'compiled' or 'python': which one EvidenceGrid is (`csom bench core` prints it).
BACKEND = 'python' if EvidenceGrid is PyEvidenceGrid else 'compiled'
