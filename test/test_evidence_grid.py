"""The evidence grid (csom_mapper/core/evidence_grid.py) marks and tests the very cells the map's
rules, as first written in som.py (the swept band's rim rules included), did: a plain
reference (tuple cells, one set add per cell, a walk of every sample) against the grid, on
random steps and segments, borders and far coordinates included. Both grids, the Python one
the module run as Python and the same module compiled by Cython (setup.py), are held to it."""

from __future__ import annotations

import math
import os
import random
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from csom_mapper.core import evidence_grid, speedups
from csom_mapper.core.evidence_grid import Grid

Cell = tuple[int, int]

GRIDS = ['python', 'compiled']


#: The module run as Python, whatever is built: the compiled one is held to the same rules.
PYTHON_GRID = speedups.python_module('evidence_grid')


def make_grid(which: str, cell: float, tol: float) -> Grid:
    """The grid named `which`: evidence_grid.py run as Python, or the module the map imports,
    which must be the compiled one wherever a C compiler is (test_the_compiled_code_is_built),
    so a missing build fails rather than skips."""
    if which == 'python':
        grid: Grid = PYTHON_GRID.EvidenceGrid(cell, tol)
        return grid
    assert speedups.is_compiled(evidence_grid), \
        'csom_mapper/core/evidence_grid.py is not compiled: pip install -e . builds it'
    return evidence_grid.EvidenceGrid(cell, tol)


def grid_key_base(which: str) -> int:
    """The grid's key of cell (i, j) is i * base + j: base read from the fresh keys of two
    cells."""
    grid = make_grid(which, 1.0, 0.0)
    a, b = sorted(grid.add_hits([(0.5, 0.5), (1.5, 0.5)]))
    return b - a


class Reference:
    """The swept and wall cells as som.py kept them before the grid: tuples, one add each."""

    def __init__(self, cell: float, tol: float) -> None:
        self.cell, self.tol = cell, tol
        self.walls: dict[Cell, int] = {}
        self.swept: set[Cell] = set()

    def sweep(self, ax: float, ay: float, bx: float, by: float) -> None:
        inv = 1.0 / self.cell
        if math.floor(ax * inv) == math.floor(bx * inv) and \
                math.floor(ay * inv) == math.floor(by * inv):
            i, j = math.floor(bx * inv), math.floor(by * inv)
            r = self.tol / self.cell + 0.5
            n = math.ceil(r)
            self.swept.update((i + di, j + dj) for di in range(-n, n + 1)
                              for dj in range(-n, n + 1) if di * di + dj * dj <= r * r)
            return
        r = self.tol + 0.5 * self.cell
        ex, ey = bx - ax, by - ay
        ee = ex * ex + ey * ey
        re = r * math.sqrt(ee)
        for i in range(math.floor((min(ax, bx) - r) * inv),
                       math.floor((max(ax, bx) + r) * inv) + 1):
            cx = (i + 0.5) * self.cell - ax
            lo, hi = math.inf, -math.inf
            for dx, oy in ((cx, 0.0), (cx - ex, ey)):
                if dx * dx <= r * r:
                    h = math.sqrt(r * r - dx * dx)
                    lo, hi = min(lo, oy - h), max(hi, oy + h)
            blo, bhi = -math.inf, math.inf
            for k0, k1, slope in ((-cx * ex, ee - cx * ex, ey), (cx * ey - re, cx * ey + re, ex)):
                if slope == 0.0:
                    if not k0 <= 0.0 <= k1:
                        blo, bhi = math.inf, -math.inf
                    continue
                y0, y1 = sorted((k0 / slope, k1 / slope))
                blo, bhi = max(blo, y0), min(bhi, y1)
            if blo <= bhi:
                lo, hi = min(lo, blo), max(hi, bhi)
            if lo > hi:
                continue
            for j in range(math.ceil((lo + ay) * inv - 0.5), math.floor((hi + ay) * inv - 0.5) + 1):
                self.swept.add((i, j))

    def add_hits(self, points: list[tuple[float, float]]) -> list[Cell]:
        inv = 1.0 / self.cell
        fresh = []
        for x, y in points:
            key = (math.floor(x * inv), math.floor(y * inv))
            n = self.walls.get(key, 0)
            self.walls[key] = n + 1
            if n == 0 and key not in self.swept:
                fresh.append(key)
        return fresh

    def crosses(self, ax: float, ay: float, bx: float, by: float, cells: set[Cell]) -> bool:
        inv = 1.0 / self.cell
        ends = ((math.floor(ax * inv), math.floor(ay * inv)),
                (math.floor(bx * inv), math.floor(by * inv)))
        steps = int(math.hypot(bx - ax, by - ay) * inv * 2.0) + 1
        for k in range(1, steps):
            t = k / steps
            key = (math.floor((ax + t * (bx - ax)) * inv), math.floor((ay + t * (by - ay)) * inv))
            if key in cells and key not in ends:
                return True
        return False

    def blocked(self, ax: float, ay: float, bx: float, by: float, swept: bool,
                inner: bool = False, margin: bool = False) -> bool:
        free = self.swept if swept else None
        if not self.walls and not free:
            return False
        inv = 1.0 / self.cell
        a = (math.floor(ax * inv), math.floor(ay * inv))
        b = (math.floor(bx * inv), math.floor(by * inv))
        steps = int(math.hypot(bx - ax, by - ay) * inv * 2.0) + 1
        for k in range(1, steps):
            t = k / steps
            key = (math.floor((ax + t * (bx - ax)) * inv), math.floor((ay + t * (by - ay)) * inv))
            if key in (a, b):
                continue
            if free is not None:
                if key not in free:
                    return True
                if inner or key in self.walls:
                    i, j = key
                    if ((i + 1, j) not in free or (i - 1, j) not in free
                            or (i, j + 1) not in free or (i, j - 1) not in free):
                        return True
            elif key in self.walls and key not in self.swept:
                return True
            elif margin:
                i, j = key
                for n in ((i + di, j + dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)):
                    if n in self.walls and n not in self.swept:
                        return True
        return False


def _chord_holds(ax: float, ay: float, bx: float, by: float,
                 pts: list[tuple[float, float, float]], tol2: float) -> bool:
    """Every point within sqrt(tol2) of segment ab (som.py's rule before the grid held it)."""
    ex, ey = bx - ax, by - ay
    ee = ex * ex + ey * ey
    for px, py, _ in pts:
        qx, qy = px - ax, py - ay
        t = 0.0 if ee == 0.0 else min(1.0, max(0.0, (qx * ex + qy * ey) / ee))
        dx, dy = qx - t * ex, qy - t * ey
        if dx * dx + dy * dy > tol2:
            return False
    return True


def _point(rnd: random.Random, scale: float, cell: float) -> tuple[float, float]:
    x, y = rnd.uniform(-scale, scale), rnd.uniform(-scale, scale)
    if rnd.random() < 0.3:  # on a cell border, where rounding decides
        x = round(x / cell) * cell
    if rnd.random() < 0.3:
        y = round(y / cell) * cell
    return x, y


@pytest.mark.parametrize('which', GRIDS)
@pytest.mark.parametrize(('cell', 'tol', 'scale'), [
    (0.05, 0.1, 3.0), (0.02, 0.3, 2.0), (0.1, 0.05, 5.0), (0.05, 0.1, 1e6), (0.001, 0.01, 0.3),
])
def test_the_grid_marks_and_tests_the_cells_of_before(which: str, cell: float, tol: float,
                                                      scale: float) -> None:
    """A random walk of short and long steps with hits beside it: the same swept, wall and
    fresh cells, the same answer of every walk (the rim rules too), and swept_inside_to_all
    that of the walks it stands for."""
    rnd = random.Random(f'{cell} {tol} {scale}')
    grid_p = grid_key_base(which)
    grid, ref = make_grid(which, cell, tol), Reference(cell, tol)
    ox, oy = _point(rnd, scale, cell)
    x, y = ox, oy
    for _ in range(300):
        step = rnd.choice((0.0, 0.6, 6.0, 20.0)) * cell * rnd.random()  # up to 20 cells
        h = rnd.uniform(-math.pi, math.pi)
        nx, ny = x + step * math.cos(h), y + step * math.sin(h)
        if rnd.random() < 0.2:
            nx = round(nx / cell) * cell
        grid.sweep(x, y, nx, ny)
        ref.sweep(x, y, nx, ny)
        x, y = nx, ny
        hits = [(x + rnd.uniform(-10, 10) * cell, y + rnd.uniform(-10, 10) * cell)
                for _ in range(rnd.randint(0, 3))]
        fresh = grid.add_hits(hits)
        assert grid.cells_of(fresh) == ref.add_hits(hits)
        reach = 24 * cell
        others = [(x + rnd.uniform(-reach, reach), y + rnd.uniform(-reach, reach))
                  for _ in range(3)]
        walls = list(ref.walls)
        cells = set(rnd.sample(walls, min(len(walls), 5)))
        keys = {i * grid_p + j for i, j in cells}
        for bx, by in others:
            for swept, inner, margin in ((True, False, False), (True, True, False),
                                         (False, False, False), (False, False, True)):
                assert grid.blocked(x, y, bx, by, swept=swept, inner=inner, margin=margin) == \
                    ref.blocked(x, y, bx, by, swept, inner, margin)
            assert grid.crosses(x, y, bx, by, keys) == ref.crosses(x, y, bx, by, cells)
        xs, ys = [p[0] for p in others], [p[1] for p in others]
        inside = not any(ref.blocked(x, y, bx, by, True, True) for bx, by in others)
        assert grid.swept_inside_to_all(x, y, xs, ys, range(3)) == inside
        # a move from (px, py) to here: free within one cell, else the walks decide
        px, py = x + rnd.uniform(-2, 2) * cell, y + rnd.uniform(-2, 2) * cell
        assert grid.moves_inside(px, py, x, y, xs, ys, range(3)) == \
            ((math.floor(px * (1.0 / cell)) == math.floor(x * (1.0 / cell))
              and math.floor(py * (1.0 / cell)) == math.floor(y * (1.0 / cell))) or inside)
        for (bx, by), margin in zip(others, (False, True, True), strict=True):
            body = rnd.choice((0.0, 0.15, 30 * cell))
            d = math.hypot(x - bx, y - by)
            want = d <= body or not ref.blocked(
                x, y, bx + body / d * (x - bx), by + body / d * (y - by), False, False, margin)
            assert grid.sight_clear(x, y, bx, by, body, margin) == want
        # a way to each other point past a few points near the segment (the string pulling)
        for bx, by in others:
            pts = [(x + f * (bx - x) + rnd.uniform(-2, 2) * tol,
                    y + f * (by - y) + rnd.uniform(-2, 2) * tol, 0.0)
                   for f in sorted(rnd.random() for _ in range(rnd.randint(0, 4)))]
            i, k = rnd.randint(0, len(pts)), len(pts)
            for swept, walls in ((True, True), (False, True), (True, False)):
                want = not (walls and ref.blocked(x, y, bx, by, swept)) and \
                    _chord_holds(x, y, bx, by, pts[i:k], tol * tol)
                assert grid.clear_way(x, y, bx, by, pts, i, k, tol * tol, swept, walls) == want
    assert grid.swept_cells() == tuple(sorted(ref.swept))
    assert grid.obstacles() == tuple(sorted((i, j, n) for (i, j), n in ref.walls.items()))
    assert (grid.n_swept(), grid.n_walls()) == (len(ref.swept), len(ref.walls))


@pytest.mark.parametrize('which', GRIDS)
def test_a_snapshot_loads_back_far_cells_included(which: str) -> None:
    """Cells beyond the keyed range (only a hand-written file holds them) round-trip and count,
    and make the grid hold evidence, as they did."""
    grid = make_grid(which, 0.05, 0.1)
    assert not grid.active and not grid
    far = 1 << 40
    obstacles = ((-far, 3, 2), (-1, -1, 1), (5, far, 4))
    swept = ((-far, 0), (-2, 7), (0, 0), (far, -far))
    grid.load(obstacles, swept)
    assert grid.active and grid.has_walls
    assert grid.obstacles() == tuple(sorted(obstacles))
    assert grid.swept_cells() == tuple(sorted(swept))
    assert (grid.n_walls(), grid.n_swept()) == (3, 4)
    grid.clear()
    assert not grid and grid.swept_cells() == () and grid.obstacles() == ()
    grid.load((), ((far, 0),))  # far cells only: the walks still run, and find every cell free
    assert grid.blocked(0.0, 0.0, 1.0, 0.0, swept=True)


@pytest.mark.parametrize('which', GRIDS)
def test_cells_added_to_a_grid_are_the_load_of_the_union(which: str) -> None:
    """add_cells (the team merge's grid growing) leaves the grid holding what load of all the
    cells gives: the same cells, hits, flags and walls, far cells included; a cell added again
    takes its new hits."""
    rnd = random.Random(3)
    far = 1 << 40
    first = [(rnd.randint(-30, 30), rnd.randint(-30, 30), rnd.randint(1, 5)) for _ in range(80)]
    walls = {(i, j): n for i, j, n in first}
    swept = {(rnd.randint(-30, 30), rnd.randint(-30, 30)) for _ in range(300)}
    grown = make_grid(which, 0.1, 0.1)
    grown.load(sorted((i, j, n) for (i, j), n in walls.items()), sorted(swept))
    more = [(rnd.randint(-30, 30), rnd.randint(-30, 30), rnd.randint(1, 5)) for _ in range(40)]
    more += [(-far, 2, 3), (*next(iter(walls)), 9)]
    more_swept = [(rnd.randint(-30, 30), rnd.randint(-30, 30)) for _ in range(200)] + [(far, 1)]
    grown.add_cells(more, more_swept)
    walls.update({(i, j): n for i, j, n in more})
    swept.update(more_swept)
    loaded = make_grid(which, 0.1, 0.1)
    loaded.load(sorted((i, j, n) for (i, j), n in walls.items()), sorted(swept))
    assert grown.obstacles() == loaded.obstacles()
    assert grown.swept_cells() == loaded.swept_cells()
    assert (grown.n_walls(), grown.n_swept(), grown.has_walls, grown.active) == \
        (loaded.n_walls(), loaded.n_swept(), loaded.has_walls, loaded.active)
    for _ in range(300):
        a = (rnd.uniform(-3, 3), rnd.uniform(-3, 3), rnd.uniform(-3, 3), rnd.uniform(-3, 3))
        for kw in ({'swept': False}, {'swept': True}, {'swept': False, 'margin': True}):
            assert grown.blocked(*a, **kw) == loaded.blocked(*a, **kw)
    empty = make_grid(which, 0.1, 0.1)
    empty.add_cells([], [(0, 0)])
    assert empty.active and not empty.has_walls
    empty.add_cells([(1, 1, 1)], [])
    assert empty.has_walls


def _near_whole_steps(rnd: random.Random, cell: float) -> tuple[float, float, float, float]:
    """A segment whose length is within a few ulps of a whole number of half cells, where the
    walk's step count int(hypot * 2 / cell) + 1 turns on hypot's last bits (CPython's
    math.hypot rounds differently from libm's)."""
    n = rnd.randint(1, 200)
    h = rnd.uniform(-math.pi, math.pi)
    length = n * cell / 2.0
    for _ in range(rnd.randint(0, 3)):
        length = math.nextafter(length, rnd.choice((0.0, math.inf)))
    ax, ay = rnd.uniform(-5, 5), rnd.uniform(-5, 5)
    return ax, ay, ax + length * math.cos(h), ay + length * math.sin(h)


@pytest.mark.slow
@pytest.mark.parametrize('cell', [0.05, 0.1, 0.02, 0.001])
def test_the_compiled_walk_visits_the_cells_of_the_python_walk(cell: float) -> None:
    """The compiled walk tests the same cells, in the same order, as the Python one's on
    segments near a whole number of steps (where hypot's rounding decides), on Pythagorean
    ones (3-4-5 scaled: hypot exact in both) and on random ones."""
    rnd = random.Random(f'walk {cell}')
    py = make_grid('python', cell, 0.1)
    compiled = make_grid('compiled', cell, 0.1)
    segments = [_near_whole_steps(rnd, cell) for _ in range(3000)]
    for k in range(1, 200):
        s = k * cell / 10.0
        segments.append((0.0, 0.0, 3 * s, 4 * s))
        segments.append((1.0, -2.0, 1.0 - 5 * s, -2.0 + 12 * s))
    segments += [(rnd.uniform(-9, 9), rnd.uniform(-9, 9), rnd.uniform(-9, 9),
                  rnd.uniform(-9, 9)) for _ in range(1000)]
    for seg in segments:
        assert compiled.walk_keys(*seg) == py.walk_keys(*seg), seg  # type: ignore[attr-defined]


@pytest.mark.parametrize('which', GRIDS)
def test_the_grid_refuses_what_it_cannot_hold(which: str) -> None:
    """A coordinate that is not finite is an error, not a wrong cell (the map checks its
    inputs first; the grid does not guess)."""
    grid = make_grid(which, 0.05, 0.1)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises((ValueError, OverflowError)):  # Python's floor: either
            grid.sweep(0.0, 0.0, bad, 1.0)
        with pytest.raises((ValueError, OverflowError)):
            grid.add_hits([(bad, 0.0)])
    grid.add_hits([(1.0, 1.0)])
    with pytest.raises((ValueError, OverflowError)):
        grid.blocked(0.0, 0.0, math.nan, 1.0, swept=False)


@pytest.mark.parametrize('which', GRIDS)
def test_the_grid_refuses_bad_arguments_with_clear_errors(which: str) -> None:
    """Both forms refuse the same arguments, with the method's name or the range."""
    grid = make_grid(which, 0.05, 0.1)
    with pytest.raises(TypeError, match='sweep'):
        grid.sweep(0.0, 0.0, 1.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match=r'argument.*swept'):
        grid.blocked(0.0, 0.0, 1.0, 1.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match='unexpected keyword'):
        grid.blocked(0.0, 0.0, 1.0, 1.0, swept=True, wide=True)  # type: ignore[call-arg]
    with pytest.raises(ValueError, match='1e-06'):
        make_grid(which, 1e-300, 0.1)
    with pytest.raises(ValueError, match='chord_tolerance'):
        make_grid(which, 0.05, -1.0)
    with pytest.raises(ValueError, match='within'):
        grid.sweep(0.0, 0.0, 1e13, 0.0)
    with pytest.raises(ZeroDivisionError):
        make_grid(which, 0.0, 0.0).sweep(0.0, 0.0, 1.0, 0.0)
    grid.add_hits([(1.0, 1.0)])
    with pytest.raises(ValueError, match='within'):
        grid.moves_inside(0.0, 0.0, 1.0, 1.0, [1e13], [0.0], [0])
    with pytest.raises(IndexError):
        grid.swept_inside_to_all(0.0, 0.0, [1.0], [1.0], [5])
    with pytest.raises(ValueError, match='unpack'):
        grid.add_hits([(1.0, 2.0, 3.0)])


def test_the_compiled_code_is_built() -> None:
    """Where a C compiler is, `pip install` compiles the hot paths' modules and the map uses
    them; the Python code serves only where none is (or CSOM_SPEEDUPS=off asks for it)."""
    cc = (sysconfig.get_config_var('CC') or 'cc').split()[0]
    if shutil.which(cc) is None:
        pytest.skip(f'no C compiler ({cc}): the Python code serves')
    headers = Path(sysconfig.get_paths()['include']) / 'Python.h'
    if not headers.exists():
        pytest.skip(f'no Python headers ({headers}; python3-dev): the Python code serves')
    wanted = 'python' if os.environ.get('CSOM_SPEEDUPS') == 'off' else 'compiled'
    assert wanted == speedups.BACKEND, \
        f'{cc} is here but the core is not compiled (setup.py, Cython): pip install -e .'
    assert speedups.is_compiled(evidence_grid) == (wanted == 'compiled')


@pytest.mark.parametrize(('setting', 'backend'), [('on', 'compiled'), ('off', 'python')])
def test_csom_speedups_chooses_the_code(setting: str, backend: str) -> None:
    """CSOM_SPEEDUPS=on (the default) imports the compiled modules, off their .py: the grid,
    the spatial index, the node store and the learning step all follow it."""
    env = {**os.environ, 'CSOM_SPEEDUPS': setting}
    probe = ('from csom_mapper.core import evidence_grid, learning, node_store, spatial_index,'
             ' speedups;'
             'print(speedups.BACKEND, *(m.__file__.endswith(".py") for m in'
             ' (evidence_grid, learning, node_store, spatial_index)))')
    done = subprocess.run([sys.executable, '-c', probe], env=env, capture_output=True,
                          text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [backend, *[str(backend == 'python')] * 4]


def test_a_bad_speedups_setting_is_refused_at_import() -> None:
    """CSOM_SPEEDUPS takes 'on' or 'off'; anything else stops the import with a message that
    says so."""
    env = {**os.environ, 'CSOM_SPEEDUPS': 'fast'}
    done = subprocess.run([sys.executable, '-c', 'import csom_mapper.core.som'], env=env,
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode != 0
    assert "CSOM_SPEEDUPS must be 'on' or 'off', not 'fast'" in done.stderr
