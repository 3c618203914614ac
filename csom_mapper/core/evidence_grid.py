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
lived in som.py (`test/test_evidence_grid.py` holds that reference). Besides the rules above
it answers, in one call each, the questions the map's hot loops ask of `blocked`:
`moves_inside` (a node's move keeps its edges inside the swept band), `clear_way` (the string
pulling's way) and `sight_clear` (a line of sight short of the person).

One source, compiled where it can be: setup.py compiles this file with Cython (its types are
in evidence_grid.pxd, beside it; the Python here is the code, not a model of it), and where it
is not compiled it runs as it is, the same cells and answers, slower
(csom_mapper/core/speedups.py; `test/test_speedups.py` maps real runs both ways). Hence the
style: every float operation is written once, in the order the rules fix; math.floor and
math.sqrt are libc's where compiled (exact, and correctly rounded, as Python's), each floor
stored in an integer; the walk's step count is `_steps`, which takes CPython's math.hypot
(whose rounding libm's does not share) where its last bits could matter; and every
coordinate is checked to be within _MAX_COORDINATE, where the compiled integers hold it.

How the cells are kept, for speed in both forms and the same results:
- A cell key, `i * _KEY_BASE + j`, names the wall cells (their hit counts) and what
  `add_hits` returns; cells beyond |i|, |j| < _KEY_LIMIT (only a hand-written file holds them)
  are kept apart, as tuples, for the snapshot only: no computation can reach them.
- The swept cells and the cells of hits are also 8 x 8 blocks of bits, a dict from the block
  key `(i >> 3) * _BLOCK_BASE + (j >> 3)` to a 64-bit int, bit (i & 7) * 8 + (j & 7): a walk's
  cells and their neighbours share few blocks, and a million swept cells take ~30,000 entries
  where a set of cells takes 100 MB (a cache miss a test). Each block's inner cells (its cells
  whose four neighbours are swept too: inside the band, off its rim) are kept while valid; a
  new swept bit voids those of its block and of the four blocks beside it.
- The walk skips a sample in the cell of the sample before (the same answer) and reads a
  block once while its samples stay in it; a node's move walks all its edges in one call
  (`swept_inside_to_all`).

Measured and left out (CPython 3.11, `csom bench core` and a 3 cm stream, both slower):
certifying that every cell meeting the hull of two end cells is swept, so that walks between
them can be skipped for good, and skipping a step's capsule when a cover of it is swept
already. Either is exact, but a test of the 40 to 120 cells of a hull costs as much as the
walk or the capsule it would spare, and the pairs recur too rarely for the certificates to
pay.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from math import hypot as _py_hypot
from typing import Protocol

__all__ = ['EvidenceGrid', 'Grid', 'beside', 'cell_runs', 'cells_of', 'sight_end']

#: Key of cell (i, j): i * _KEY_BASE + j. _KEY_BASE > 2 * 2**34 keeps keys unique for |j| < 2**34 (a
#: coordinate of 1e7 m plus a chord of 100 m at the 1 mm finest cell is ~1e10 cells); its odd
#: low part spreads neighbouring columns over a set's table.
_KEY_BASE = (1 << 35) + 0x9E3779B1
_HALF_KEY_BASE = _KEY_BASE // 2
#: Cells beyond this (in i or j) are not keyed; only a loaded file can hold them.
_KEY_LIMIT = 1 << 34
#: Key of the block of 8 x 8 cells (i >> 3, j >> 3): bi * _BLOCK_BASE + bj, unique and within
#: an int64 for the keyed cells (|bi|, |bj| < 2**31).
_BLOCK_BASE = 1 << 32
#: Coordinates beyond this (m) are refused: the map's are within 1e7 m (core/checks.py), and
#: at the finest cell a cell index then stays far inside an int64.
_MAX_COORDINATE = 1e12
_MIN_CELL = 1e-6
#: The bounds of the walk's step count around sqrt(ex^2 + ey^2) (`_steps`).
_LOW = 1.0 - 16.0 * sys.float_info.epsilon
_HIGH = 1.0 + 16.0 * sys.float_info.epsilon
#: A block's bits: all, the cells of j & 7 == 0 and == 7, of i & 7 == 0 and == 7, and the rest.
_ALL = 0xFFFFFFFFFFFFFFFF
_COL0 = 0x0101010101010101
_COL7 = 0x8080808080808080
_ROW0 = 0x00000000000000FF
_ROW7 = 0xFF00000000000000
_NOT_COL0 = _ALL ^ _COL0
_NOT_COL7 = _ALL ^ _COL7
#: 1, to shift into a block's bits (a 64-bit one where compiled)
_ONE = 1
_INF = math.inf
#: Slots of a grid's cache of the blocks read lately (a power of 2: 16,384 blocks of 0.4 m at
#: the default cell, a 50 m square), and the multiplier of its hash.
_RECENT = 1 << 14
_SPREAD = 1031
#: What a walk looks for (`_walk_finds`): a wall cell not swept; that or one beside the cell;
#: a cell not swept or a wall cell on the band's rim; any cell not inside the band.
_WALLS = 0
_MARGIN = 1
_SWEPT = 2
_INSIDE = 3

#: Key offsets of a cell's eight neighbours.
_NEIGHBOURS = (_KEY_BASE, -_KEY_BASE, 1, -1, _KEY_BASE + 1, _KEY_BASE - 1, -_KEY_BASE + 1,
               -_KEY_BASE - 1)
#: (di, dj) of a cell's eight neighbours.
_RING = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


def _key(i: int, j: int) -> int:
    return i * _KEY_BASE + j


def _cell(key: int) -> tuple[int, int]:
    i = (key + _HALF_KEY_BASE) // _KEY_BASE
    return i, key - i * _KEY_BASE


def _keyable(i: int, j: int) -> bool:
    return -_KEY_LIMIT < i < _KEY_LIMIT and -_KEY_LIMIT < j < _KEY_LIMIT


def _refuse(*values: float) -> None:
    """ValueError for the first of `values` that is not a grid coordinate: finite and within
    _MAX_COORDINATE (the compiled walks' integers hold no more)."""
    bad = next(v for v in values if not abs(v) <= _MAX_COORDINATE)  # NaN too
    raise ValueError(f'the evidence grid takes finite coordinates within 1e12 m, got {bad!r}')


def _steps(ex: float, ey: float, inv: float) -> int:
    """The walk's sample count, int(math.hypot(ex, ey) * inv * 2.0) + 1: sqrt(ex^2 + ey^2) is
    within 2 ulps of the length and CPython's hypot within 1, so when every length within 16
    epsilons of it gives the same count, so does CPython's; else (a length within ~1e-15 of a
    whole number of half cells) math.hypot is asked."""
    h = math.sqrt(ex * ex + ey * ey)
    lo = int(h * _LOW * inv * 2.0)
    hi = int(h * _HIGH * inv * 2.0)
    if lo == hi:
        return lo + 1
    return int(_py_hypot(ex, ey) * inv * 2.0) + 1


def sight_end(ax: float, ay: float, vx: float, vy: float,
              r: float) -> tuple[float, float] | None:
    """Where the line of sight from a to a person at v meets the body (the point r short of
    v), or None when a is that close already: the end of the walks of `sight_clear` and of
    the map's refutation of sight lines."""
    d = _py_hypot(ax - vx, ay - vy)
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


class _Block:
    """8 x 8 cells (i >> 3, j >> 3) of the grid, cell (i, j) at bit (i & 7) * 8 + (j & 7): which
    are swept, which hold hits, and which are inner (swept, and their four neighbours too:
    inside the band, off its rim), the last valid while `known`."""

    __slots__ = ('inner', 'key', 'known', 'swept', 'walls')

    def __init__(self, key: int) -> None:
        self.key = key
        self.swept = 0
        self.walls = 0
        self.inner = 0
        self.known = False


def _swept_cells(blocks: dict[int, _Block]) -> list[tuple[int, int]]:
    """Every swept cell of the blocks as (i, j), unsorted."""
    out = []
    half = _BLOCK_BASE // 2
    for key, block in blocks.items():
        bits = block.swept
        bi = (key + half) // _BLOCK_BASE
        bj = key - bi * _BLOCK_BASE
        for b in range(64):
            if (bits >> b) & 1:
                out.append((bi * 8 + b // 8, bj * 8 + b % 8))
    return out


class EvidenceGrid:
    """Obstacle hits and swept cells on one grid; see the module docstring."""

    __slots__ = ('_blocks', '_disc', '_far_swept', '_far_walls', '_has_swept', '_last_disc',
                 '_last_i', '_last_j', '_recent', 'active', 'cell', 'chord_tolerance',
                 'has_walls', 'walls')

    def __init__(self, cell: float, chord_tolerance: float) -> None:
        if not (cell == 0.0 or _MIN_CELL <= cell <= _MAX_COORDINATE) \
                or not 0.0 <= chord_tolerance <= _MAX_COORDINATE:
            raise ValueError(f'the evidence grid needs a cell of 0 (off) or 1e-06 to 1e12 m and '
                             f'a chord_tolerance of 0 to 1e12 m, got {cell:g} and '
                             f'{chord_tolerance:g}')
        self.cell = cell
        self.chord_tolerance = chord_tolerance
        #: cell key -> hits in that cell
        self.walls: dict[int, int] = {}
        #: block key -> its cells (_Block), for every block with a swept cell or a hit
        self._blocks: dict[int, _Block] = {}
        self._has_swept = False
        #: the blocks read lately, by a hash of their keys (`_find`)
        self._recent: list[_Block | None] = [None] * _RECENT
        self._far_walls: dict[tuple[int, int], int] = {}
        self._far_swept: set[tuple[int, int]] = set()
        # the cell whose disc was marked last: a shortcut only (idempotent adds)
        self._last_disc = False
        self._last_i = 0
        self._last_j = 0
        #: the disc of one cell: (di, dj_first, dj_last + 1) of each column
        self._disc: list[tuple[int, int, int]] = []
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
                block = self._block((i >> 3) * _BLOCK_BASE + (j >> 3))
                block.walls |= _ONE << ((i & 7) * 8 + (j & 7))
            else:
                self._far_walls[(i, j)] = n
        for i, j in swept:
            if _keyable(i, j):
                self._put_swept((i >> 3) * _BLOCK_BASE + (j >> 3), _ONE << ((i & 7) * 8 + (j & 7)))
            else:
                self._far_swept.add((i, j))
        self.active = bool(self)
        self.has_walls = bool(self.walls or self._far_walls)

    def clear(self) -> None:
        """Forget all evidence."""
        self.walls.clear()
        self._blocks.clear()
        self._has_swept = False
        self._recent = [None] * _RECENT
        self._far_walls.clear()
        self._far_swept.clear()
        self._last_disc = False
        self.active = False
        self.has_walls = False

    def obstacles(self) -> tuple[tuple[int, int, int], ...]:
        """Every wall cell as (i, j, hits), sorted."""
        cells = [(*_cell(k), n) for k, n in self.walls.items()]
        cells.extend((i, j, n) for (i, j), n in self._far_walls.items())
        return tuple(sorted(cells))

    def swept_cells(self) -> tuple[tuple[int, int], ...]:
        """Every swept cell as (i, j), sorted."""
        cells = _swept_cells(self._blocks)
        cells.extend(self._far_swept)
        return tuple(sorted(cells))

    def n_walls(self) -> int:
        """How many cells hold a hit."""
        return len(self.walls) + len(self._far_walls)

    def n_swept(self) -> int:
        """How many cells are swept."""
        n = len(self._far_swept)
        for block in self._blocks.values():
            n += bin(block.swept).count('1')
        return n

    def __bool__(self) -> bool:
        return bool(self.walls or self._has_swept or self._far_walls or self._far_swept)

    # ------------------------------------------------------------- evidence

    def add_hits(self, points: Sequence[tuple[float, float]]) -> list[int]:
        """One hit in the cell of each point (the points are checked by the caller); the keys
        of the cells that held no hit before and were never swept (a wall seen only now)."""
        inv = 1.0 / self.cell
        walls = self.walls
        fresh: list[int] = []
        for x, y in points:
            if not (abs(x) <= _MAX_COORDINATE and abs(y) <= _MAX_COORDINATE):
                _refuse(x, y)
            i = math.floor(x * inv)
            j = math.floor(y * inv)
            key = _key(i, j)
            n = walls.get(key, 0)
            walls[key] = n + 1
            if n == 0:
                block = self._block((i >> 3) * _BLOCK_BASE + (j >> 3))
                bit = _ONE << ((i & 7) * 8 + (j & 7))
                block.walls |= bit
                if not block.swept & bit:
                    fresh.append(key)
        if points:
            self.active = self.has_walls = True
        return fresh

    beside = staticmethod(beside)
    cells_of = staticmethod(cells_of)

    def _make_disc(self) -> None:
        """The cells whose centres lie within chord_tolerance (+ half a cell) of a cell's, as
        (di, dj_first, dj_last + 1) relative to that cell, one per column."""
        r = self.chord_tolerance / self.cell + 0.5
        n = math.ceil(r)
        for di in range(-n, n + 1):
            lo = 0
            hi = -1
            for dj in range(-n, n + 1):
                if di * di + dj * dj <= r * r:
                    if hi < lo:
                        lo = dj
                    hi = dj
            if hi >= lo:
                self._disc.append((di, lo, hi + 1))

    def _find(self, key: int) -> _Block | None:
        """The block of key `key`, None when it has no cell: looked for among the blocks read
        lately (a walk's and a capsule's recur), then in the dict."""
        slot = ((key >> 32) * _SPREAD + key) & (_RECENT - 1)
        block = self._recent[slot]
        if block is not None and block.key == key:
            return block
        block = self._blocks.get(key)
        if block is not None:
            self._recent[slot] = block
        return block

    def _block(self, key: int) -> _Block:
        """The block of key `key`, made empty when it has no cell yet."""
        block = self._find(key)
        if block is None:
            block = self._blocks[key] = _Block(key)
            self._recent[((key >> 32) * _SPREAD + key) & (_RECENT - 1)] = block
        return block

    def _put_swept(self, key: int, bits: int) -> None:
        """Mark the cells `bits` of block `key` swept. A new one voids the block's inner cells,
        and those of the block beside it when it lies on their shared border (theirs there
        may have gained a neighbour)."""
        block = self._block(key)
        fresh = bits & ~block.swept
        if fresh:
            block.swept |= fresh
            block.known = False
            self._has_swept = True
            if fresh & _COL7:
                other = self._find(key + 1)
                if other is not None:
                    other.known = False
            if fresh & _COL0:
                other = self._find(key - 1)
                if other is not None:
                    other.known = False
            if fresh & _ROW7:
                other = self._find(key + _BLOCK_BASE)
                if other is not None:
                    other.known = False
            if fresh & _ROW0:
                other = self._find(key - _BLOCK_BASE)
                if other is not None:
                    other.known = False

    def _put_column(self, i: int, j0: int, j1: int) -> None:
        """Mark cells (i, j0) .. (i, j1 - 1) swept, a block's row at a time."""
        base = (i >> 3) * _BLOCK_BASE
        row = (i & 7) * 8
        j = j0
        while j < j1:
            end = (j & -8) + 8
            if end > j1:
                end = j1
            part = (_ONE << (end - j)) - 1
            self._put_swept(base + (j >> 3), (part << (j & 7)) << row)
            j = end

    def sweep(self, ax: float, ay: float, bx: float, by: float) -> None:
        """Mark the cells within chord_tolerance of the step from a to b: free space the
        robot's body swept (a = b for a first or discontinuous observation)."""
        if not (abs(ax) <= _MAX_COORDINATE and abs(ay) <= _MAX_COORDINATE
                and abs(bx) <= _MAX_COORDINATE and abs(by) <= _MAX_COORDINATE):
            _refuse(ax, ay, bx, by)
        self.active = True
        inv = 1.0 / self.cell
        ia = math.floor(ax * inv)
        ja = math.floor(ay * inv)
        ib = math.floor(bx * inv)
        jb = math.floor(by * inv)
        if ia == ib and ja == jb:
            if self._last_disc and ib == self._last_i and jb == self._last_j:
                return  # the same cell as the step before: its disc is marked
            self._last_disc = True
            self._last_i = ib
            self._last_j = jb
            if not self._disc:
                self._make_disc()
            for di, lo, hi in self._disc:
                self._put_column(ib + di, jb + lo, jb + hi)
            return
        self._last_disc = False
        self._sweep_capsule(ax, ay, bx, by)

    def _sweep_capsule(self, ax: float, ay: float, bx: float, by: float) -> None:
        """Every cell whose centre lies within r = chord_tolerance + half a cell of segment ab:
        column by column, the slice of that capsule (the band along the segment and the discs
        at its ends) is one interval of y. The float operations are the map's since the
        evidence came in, in the same order: the same cells to the last rounding."""
        cell = self.cell
        inv = 1.0 / cell
        inf = _INF
        r = self.chord_tolerance + 0.5 * cell
        rr = r * r
        ex = bx - ax
        ey = by - ay
        ee = ex * ex + ey * ey
        re = r * math.sqrt(ee)
        x0 = bx if bx < ax else ax  # min(ax, bx), max(ax, bx)
        x1 = bx if bx > ax else ax
        i0 = math.floor((x0 - r) * inv)
        i1 = math.floor((x1 + r) * inv) + 1
        for i in range(i0, i1):
            cx = (i + 0.5) * cell - ax
            lo = inf
            hi = -inf
            # the end discs, at (0, 0) and (ex, ey) relative to a
            if cx * cx <= rr:
                h = math.sqrt(rr - cx * cx)
                lo = 0.0 - h  # min(inf, 0.0 - h), max(-inf, 0.0 + h)
                hi = 0.0 + h
            dx = cx - ex
            if dx * dx <= rr:
                h = math.sqrt(rr - dx * dx)
                y = ey - h
                if y < lo:
                    lo = y
                y = ey + h
                if y > hi:
                    hi = y
            # the band: 0 <= p.e <= |e|^2 and |p x e| <= r |e|, at p = (cx, y)
            blo = -inf
            bhi = inf
            m = cx * ex
            k0 = -m
            k1 = ee - m
            if ey == 0.0:
                if not k0 <= 0.0 <= k1:
                    blo = inf
                    bhi = -inf
            else:
                y0 = k0 / ey
                y1 = k1 / ey
                if y1 < y0:
                    y0, y1 = y1, y0
                if y0 > blo:
                    blo = y0
                if y1 < bhi:
                    bhi = y1
            m = cx * ey
            k0 = m - re
            k1 = m + re
            if ex == 0.0:
                if not k0 <= 0.0 <= k1:
                    blo = inf
                    bhi = -inf
            else:
                y0 = k0 / ex
                y1 = k1 / ex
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
            j0 = math.ceil((lo + ay) * inv - 0.5)
            j1 = math.floor((hi + ay) * inv - 0.5) + 1
            self._put_column(i, j0, j1)

    # ---------------------------------------------------------------- tests

    def _swept_bits(self, key: int) -> int:
        """The swept cells of block `key` (none when it has no cell)."""
        block = self._find(key)
        return 0 if block is None else block.swept

    def _inner_bits(self, block: _Block, key: int) -> int:
        """The inner cells of block `block` (of key `key`), computed again when void."""
        if block.known:
            return block.inner
        s = block.swept
        jp = self._swept_bits(key + 1)
        jm = self._swept_bits(key - 1)
        ip = self._swept_bits(key + _BLOCK_BASE)
        im = self._swept_bits(key - _BLOCK_BASE)
        jp = ((s >> 1) & _NOT_COL7) | ((jp & _COL0) << 7)
        jm = ((s << 1) & _NOT_COL0) | ((jm & _COL7) >> 7)
        ip = (s >> 8) | ((ip & _ROW0) << 56)
        im = ((s << 8) & _ALL) | ((im & _ROW7) >> 56)
        block.inner = s & jp & jm & ip & im
        block.known = True
        return block.inner

    def _walls_beside(self, i: int, j: int) -> bool:
        """One of the eight cells around (i, j) holds a hit and is not swept."""
        for di, dj in _RING:
            u = i + di
            w = j + dj
            block = self._find((u >> 3) * _BLOCK_BASE + (w >> 3))
            if block is not None:
                bit = (u & 7) * 8 + (w & 7)
                if (block.walls >> bit) & 1 and not (block.swept >> bit) & 1:
                    return True
        return False

    def _walk_finds(self, ax: float, ay: float, bx: float, by: float, rule: int) -> bool:
        """The walk of segment ab (`walk_keys`) meets a cell `rule` looks for (_WALLS,
        _MARGIN, _SWEPT or _INSIDE); the one walk of every test."""
        inv = 1.0 / self.cell
        ia = math.floor(ax * inv)
        ja = math.floor(ay * inv)
        ib = math.floor(bx * inv)
        jb = math.floor(by * inv)
        ex = bx - ax
        ey = by - ay
        steps = _steps(ex, ey, inv)
        seen = False
        pi = pj = 0
        # the block read last: its key, its cells (None: no cell), and its bits
        key_read = 0
        read = False
        block: _Block | None = None
        free = 0
        wall = 0
        for k in range(1, steps):
            t = k / steps
            i = math.floor((ax + t * ex) * inv)
            j = math.floor((ay + t * ey) * inv)
            if seen and i == pi and j == pj:
                continue  # the cell of the sample before
            seen = True
            pi = i
            pj = j
            if (i == ia and j == ja) or (i == ib and j == jb):
                continue
            key = (i >> 3) * _BLOCK_BASE + (j >> 3)
            bit = (i & 7) * 8 + (j & 7)
            if not read or key != key_read:
                key_read = key
                read = True
                block = self._find(key)
                free = wall = 0
                if block is not None:
                    free = block.swept
                    wall = block.walls
            if rule >= _SWEPT:
                if not (free >> bit) & 1:
                    return True
                if (rule == _INSIDE or (wall >> bit) & 1) \
                        and not (self._inner_bits(block, key) >> bit) & 1:  # type: ignore[arg-type]
                    return True
            elif ((wall >> bit) & 1 and not (free >> bit) & 1) \
                    or (rule == _MARGIN and self._walls_beside(i, j)):
                return True
        return False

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
        return self._blocked(ax, ay, bx, by, swept, inner, margin)

    def _blocked(self, ax: float, ay: float, bx: float, by: float, swept: bool, inner: bool,
                 margin: bool) -> bool:
        """`blocked`, its flags positional (what the grid's own tests call)."""
        if not (abs(ax) <= _MAX_COORDINATE and abs(ay) <= _MAX_COORDINATE
                and abs(bx) <= _MAX_COORDINATE and abs(by) <= _MAX_COORDINATE):
            _refuse(ax, ay, bx, by)
        if not (self.walls or self._far_walls
                or (swept and (self._has_swept or self._far_swept))):
            return False
        rule = (_INSIDE if inner else _SWEPT) if swept else (_MARGIN if margin else _WALLS)
        return self._walk_finds(ax, ay, bx, by, rule)

    def swept_inside_to_all(self, ax: float, ay: float, xs: Sequence[float],
                            ys: Sequence[float], ids: Iterable[int]) -> bool:
        """`blocked(a, (xs[u], ys[u]), swept=True, inner=True)` is False for every u of ids:
        the same walks in one call (a node's move checks all its edges, `moves_inside`)."""
        if not (abs(ax) <= _MAX_COORDINATE and abs(ay) <= _MAX_COORDINATE):
            _refuse(ax, ay)
        if not (self.walls or self._far_walls or self._has_swept or self._far_swept):
            return True
        for u in ids:
            bx = xs[u]
            by = ys[u]
            if not (abs(bx) <= _MAX_COORDINATE and abs(by) <= _MAX_COORDINATE):
                _refuse(bx, by)
            if self._walk_finds(ax, ay, bx, by, _INSIDE):
                return False
        return True

    def moves_inside(self, ox: float, oy: float, nx: float, ny: float, xs: Sequence[float],
                     ys: Sequence[float], ids: Iterable[int]) -> bool:
        """A node moving from o to n keeps its edges, to (xs[u], ys[u]) for u of ids, inside
        the swept band: at once while n stays in o's cell (the edges were clear from
        somewhere in it, and the evidence has no finer grain), else
        `swept_inside_to_all(n, ...)` (the move rule of `Learner._move_toward`)."""
        if not (abs(ox) <= _MAX_COORDINATE and abs(oy) <= _MAX_COORDINATE
                and abs(nx) <= _MAX_COORDINATE and abs(ny) <= _MAX_COORDINATE):
            _refuse(ox, oy, nx, ny)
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
        if walls and self._blocked(ax, ay, bx, by, swept, False, False):
            return False
        ex = bx - ax
        ey = by - ay
        ee = ex * ex + ey * ey
        for n in range(i, k):
            p = pts[n]
            qx = p[0] - ax
            qy = p[1] - ay
            t = 0.0
            if ee != 0.0:  # min(1.0, max(0.0, (qx * ex + qy * ey) / ee))
                t = (qx * ex + qy * ey) / ee
                if not t > 0.0:
                    t = 0.0
                if not t < 1.0:
                    t = 1.0
            dx = qx - t * ex
            dy = qy - t * ey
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
        return end is None or not self._blocked(ax, ay, end[0], end[1], False, False, margin)

    def crosses(self, ax: float, ay: float, bx: float, by: float, keys: set[int]) -> bool:
        """Segment ab passes through one of the cells `keys`, its end cells excepted (walked as
        `blocked` walks it, so an edge `blocked` would refuse now is the edge found)."""
        return any(key in keys for key in self.walk_keys(ax, ay, bx, by))

    def walk_keys(self, ax: float, ay: float, bx: float, by: float) -> list[int]:
        """The keys of the cells of segment ab, sampled at two points per cell length, each
        once in a row, the end cells left out: the walk of `blocked` and `crosses`
        (`_walk_finds` walks it, the hot path of `csom bench core`)."""
        if not (abs(ax) <= _MAX_COORDINATE and abs(ay) <= _MAX_COORDINATE
                and abs(bx) <= _MAX_COORDINATE and abs(by) <= _MAX_COORDINATE):
            _refuse(ax, ay, bx, by)
        inv = 1.0 / self.cell
        ia = math.floor(ax * inv)
        ja = math.floor(ay * inv)
        ib = math.floor(bx * inv)
        jb = math.floor(by * inv)
        ex = bx - ax
        ey = by - ay
        steps = _steps(ex, ey, inv)
        out: list[int] = []
        seen = False
        pi = pj = 0
        for k in range(1, steps):
            t = k / steps
            i = math.floor((ax + t * ex) * inv)
            j = math.floor((ay + t * ey) * inv)
            if seen and i == pi and j == pj:
                continue  # the cell of the sample before
            seen = True
            pi = i
            pj = j
            if (i == ia and j == ja) or (i == ib and j == jb):
                continue
            out.append(_key(i, j))
        return out


class Grid(Protocol):
    """What the map asks of its evidence grid (EvidenceGrid, compiled or not)."""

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
