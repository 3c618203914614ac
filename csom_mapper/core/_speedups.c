/* The map's hot paths compiled (csom_mapper.core._speedups): the evidence grid's cells and
 * walks (Cells), the spatial index's winner search and re-filing (within, refile), and the
 * vicinity's Kohonen step (Vicinity, bound once to what it reads and moves), each the Python
 * code's, which stays their reference. _speedups.pyi declares this interface, and
 * test/test_speedups.py holds it to the Grid protocol and to this module.
 *
 * The same cells and the same answers as the Python code (PyEvidenceGrid in
 * csom_mapper/core/evidence_grid.py, GridIndex in spatial_index.py, Learner in
 * learning.py), bit for bit: every float operation is the Python code's, in the same order, in
 * IEEE double; the build turns off contraction into fused multiply-adds (-ffp-contract=off
 * in setup.py), which would round differently. The one libm call whose rounding Python does
 * not share is hypot (CPython has its own); where the walk's step count could depend on its
 * last ulps, the interpreter's math.hypot is asked. test/test_evidence_grid.py checks both
 * grids against a plain reference of the rules, test/test_speedups.py whole maps both ways.
 *
 * The swept cells and the cells of hits are sets of 8 x 8 blocks of bits in open-addressing
 * tables (linear probing, `Bits`); the hits' counts are a dict keyed as PyEvidenceGrid keys
 * cells, i * KEY_BASE + j (read only when a hit comes or a snapshot is taken). Cells beyond
 * the keyed range (a loaded file's) stay in Python (CompiledEvidenceGrid); the flags far_walls
 * and far_swept tell the walks they exist.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* evidence_grid._KEY_BASE: the key of cell (i, j) is i * KEY_BASE + j */
#define KEY_BASE ((int64_t)(((int64_t)1 << 35) + 0x9E3779B1LL))
/* |i| below this: i * KEY_BASE + j fits an int64 */
#define KEY_FAST ((int64_t)1 << 27)
#define EMPTY INT64_MIN

/* inlined where the walks call it (gcc and clang leave some of these out of line) */
#if defined(__GNUC__) || defined(__clang__)
#define HOT static inline __attribute__((always_inline))
#else
#define HOT static inline
#endif
#define MIN_SLOTS 64 /* a table's first size; it doubles when half full */

/* The hash of block (i, j): multiplies and xor-shifts, so neighbouring blocks spread over a
 * table (linear probing wants no runs of filled slots). */
static inline uint64_t
mix(int64_t i, int64_t j)
{
    uint64_t h = (uint64_t)i * 0x9E3779B97F4A7C15ULL + (uint64_t)j * 0xC2B2AE3D27D4EB4FULL;
    h ^= h >> 32;
    h *= 0xD6E8FEB86659FD93ULL;
    h ^= h >> 32;
    return h;
}

/* A set of cells as 8 x 8 blocks of bits: block (i >> 3, j >> 3), bit (i & 7) * 8 + (j & 7).
 * A walk's cells and their neighbours share few blocks, and a million swept cells take
 * ~30,000 blocks (1 MB, in cache) where a table of cells takes 100 MB (a cache miss a test). */

typedef struct {
    int64_t bi, bj;
    uint64_t bits;
    /* of the swept set only: the cells of bits whose four neighbours are in the set too
     * (inside the band, off its rim), valid while ok; a new bit here or in a block beside
     * clears ok, the next walk that reads the block computes them again */
    uint64_t inner;
    int64_t ok;
} Block;

typedef struct {
    Block *slots;
    size_t mask;
    size_t used;  /* blocks */
    size_t cells; /* bits set */
} Bits;

static inline int64_t
block_of(int64_t i)
{
    return i >= 0 ? i / 8 : -((-i + 7) / 8); /* floor(i / 8) */
}

static inline unsigned
bit_of(int64_t i, int64_t j)
{
    return (unsigned)(((uint64_t)i & 7u) * 8u + ((uint64_t)j & 7u));
}

static inline unsigned
popcount64(uint64_t v)
{
#if defined(__GNUC__) || defined(__clang__)
    return (unsigned)__builtin_popcountll(v);
#else
    unsigned n = 0;
    for (; v; v &= v - 1) {
        n++;
    }
    return n;
#endif
}

static int
bits_init(Bits *t, size_t n)
{
    Block *s = PyMem_Malloc(n * sizeof(Block));
    if (s == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    for (size_t k = 0; k < n; k++) {
        s[k].bi = EMPTY;
    }
    t->slots = s;
    t->mask = n - 1;
    t->used = 0;
    t->cells = 0;
    return 0;
}

static void
bits_free(Bits *t)
{
    PyMem_Free(t->slots);
    t->slots = NULL;
    t->mask = 0;
    t->used = 0;
    t->cells = 0;
}

HOT int
bits_has(const Bits *t, int64_t i, int64_t j)
{
    int64_t bi = block_of(i), bj = block_of(j);
    size_t k = (size_t)mix(bi, bj) & t->mask;
    for (;;) {
        const Block *s = &t->slots[k];
        if (s->bi == bi && s->bj == bj) {
            return (int)((s->bits >> bit_of(i, j)) & 1u);
        }
        if (s->bi == EMPTY) {
            return 0;
        }
        k = (k + 1) & t->mask;
    }
}

static int
bits_grow(Bits *t)
{
    Bits bigger;
    if (bits_init(&bigger, (t->mask + 1) * 2) < 0) {
        return -1;
    }
    for (size_t k = 0; k <= t->mask; k++) {
        Block *s = &t->slots[k];
        if (s->bi == EMPTY) {
            continue;
        }
        size_t m = (size_t)mix(s->bi, s->bj) & bigger.mask;
        while (bigger.slots[m].bi != EMPTY) {
            m = (m + 1) & bigger.mask;
        }
        bigger.slots[m] = *s;
    }
    bigger.used = t->used;
    bigger.cells = t->cells;
    PyMem_Free(t->slots);
    *t = bigger;
    return 0;
}

/* Set the bits `set` of block (bi, bj): 1 when a bit was new, 0 when not, -1 on no memory. */
static int
bits_or(Bits *t, int64_t bi, int64_t bj, uint64_t set)
{
    size_t k = (size_t)mix(bi, bj) & t->mask;
    for (;;) {
        Block *s = &t->slots[k];
        if (s->bi == bi && s->bj == bj) {
            uint64_t fresh = set & ~s->bits;
            s->bits |= set;
            t->cells += popcount64(fresh);
            return fresh != 0;
        }
        if (s->bi == EMPTY) {
            break;
        }
        k = (k + 1) & t->mask;
    }
    if ((t->used + 1) * 2 > t->mask + 1) {
        if (bits_grow(t) < 0) {
            return -1;
        }
        return bits_or(t, bi, bj, set);
    }
    Block *s = &t->slots[k];
    s->bi = bi;
    s->bj = bj;
    s->bits = set;
    s->inner = 0;
    s->ok = 0;
    t->used++;
    t->cells += popcount64(set);
    return 1;
}

static inline int
bits_put(Bits *t, int64_t i, int64_t j)
{
    return bits_or(t, block_of(i), block_of(j), (uint64_t)1 << bit_of(i, j));
}

HOT Block *
find_block(const Bits *t, int64_t bi, int64_t bj)
{
    size_t k = (size_t)mix(bi, bj) & t->mask;
    for (;;) {
        Block *s = &t->slots[k];
        if (s->bi == bi && s->bj == bj) {
            return s;
        }
        if (s->bi == EMPTY) {
            return NULL;
        }
        k = (k + 1) & t->mask;
    }
}

/* bits_or into the swept set: a new bit voids the inner cells of its block and of the four
 * blocks beside it (theirs on the shared border may have gained a neighbour). */
static int
swept_or(Bits *t, int64_t bi, int64_t bj, uint64_t set)
{
    int fresh = bits_or(t, bi, bj, set);
    if (fresh <= 0) {
        return fresh;
    }
    static const int8_t beside[5][2] = {{0, 0}, {1, 0}, {-1, 0}, {0, 1}, {0, -1}};
    for (int d = 0; d < 5; d++) {
        Block *b = find_block(t, bi + beside[d][0], bj + beside[d][1]);
        if (b != NULL) {
            b->ok = 0;
        }
    }
    return fresh;
}

#define COL0 0x0101010101010101ULL /* the cells of j & 7 == 0 */
#define COL7 0x8080808080808080ULL
#define ROW0 0x00000000000000FFULL /* i & 7 == 0 */
#define ROW7 0xFF00000000000000ULL

static inline uint64_t
block_bits(const Bits *t, int64_t bi, int64_t bj)
{
    const Block *b = find_block(t, bi, bj);
    return b == NULL ? 0 : b->bits;
}

/* b's inner cells (see Block), computed again when void. */
HOT uint64_t
inner_of(const Bits *t, Block *b)
{
    if (!b->ok) {
        uint64_t s = b->bits;
        uint64_t jp = ((s >> 1) & ~COL7) | ((block_bits(t, b->bi, b->bj + 1) & COL0) << 7);
        uint64_t jm = ((s << 1) & ~COL0) | ((block_bits(t, b->bi, b->bj - 1) & COL7) >> 7);
        uint64_t ip = (s >> 8) | ((block_bits(t, b->bi + 1, b->bj) & ROW0) << 56);
        uint64_t im = (s << 8) | ((block_bits(t, b->bi - 1, b->bj) & ROW7) >> 56);
        b->inner = s & jp & jm & ip & im;
        b->ok = 1;
    }
    return b->inner;
}

/* Cells (i, j0) .. (i, j1 - 1) put in the swept set, a block's row at a time. */
static int
bits_put_column(Bits *t, int64_t i, int64_t j0, int64_t j1)
{
    int64_t bi = block_of(i);
    unsigned row = (unsigned)(((uint64_t)i & 7u) * 8u);
    int64_t j = j0;
    while (j < j1) {
        int64_t bj = block_of(j);
        int64_t end = bj * 8 + 8 < j1 ? bj * 8 + 8 : j1; /* this block's part: [j, end) */
        unsigned lo = (unsigned)((uint64_t)j & 7u), n = (unsigned)(end - j);
        uint64_t part = (n == 8 ? 0xFFu : (((uint64_t)1 << n) - 1u)) << lo;
        if (swept_or(t, bi, bj, part << row) < 0) {
            return -1;
        }
        j = end;
    }
    return 0;
}

/* Every cell of t as (i, j). */
static PyObject *
list_bits(const Bits *t)
{
    PyObject *out = PyList_New(0);
    if (out == NULL) {
        return NULL;
    }
    for (size_t k = 0; k <= t->mask; k++) {
        const Block *s = &t->slots[k];
        if (s->bi == EMPTY) {
            continue;
        }
        for (unsigned b = 0; b < 64; b++) {
            if (!((s->bits >> b) & 1u)) {
                continue;
            }
            PyObject *item = Py_BuildValue("(LL)", (long long)(s->bi * 8 + b / 8),
                                           (long long)(s->bj * 8 + b % 8));
            if (item == NULL || PyList_Append(out, item) < 0) {
                Py_XDECREF(item);
                Py_DECREF(out);
                return NULL;
            }
            Py_DECREF(item);
        }
    }
    return out;
}

/* ------------------------------------------------------------------------------ Cells */

typedef struct {
    PyObject_HEAD
    double cell;
    double chord_tolerance;
    PyObject *hits;  /* dict: key i * KEY_BASE + j -> hits in (i, j), PyEvidenceGrid.walls */
    Bits wall_bits;  /* the cells of hits, for the walks */
    Bits swept;
    char active;
    char has_walls;
    char far_walls;
    char far_swept;
    char last_disc_set;
    int64_t last_i, last_j;
    /* the disc of one cell: column di holds dj in [lo, hi) */
    Py_ssize_t n_disc;
    int64_t *disc; /* di, lo, hi triples */
} Cells;

static PyObject *math_hypot; /* the interpreter's math.hypot */

static int
no_cell(const Cells *self)
{
    if (self->cell == 0.0) {
        PyErr_SetString(PyExc_ZeroDivisionError, "the evidence grid's cell is 0");
        return 1;
    }
    return 0;
}

static PyObject *
py_key(int64_t i, int64_t j)
{
    if (i > -KEY_FAST && i < KEY_FAST) {
        return PyLong_FromLongLong(i * KEY_BASE + j);
    }
    PyObject *pi = PyLong_FromLongLong(i);
    PyObject *pp = PyLong_FromLongLong(KEY_BASE);
    PyObject *pj = PyLong_FromLongLong(j);
    PyObject *out = NULL;
    if (pi != NULL && pp != NULL && pj != NULL) {
        PyObject *m = PyNumber_Multiply(pi, pp);
        if (m != NULL) {
            out = PyNumber_Add(m, pj);
            Py_DECREF(m);
        }
    }
    Py_XDECREF(pi);
    Py_XDECREF(pp);
    Py_XDECREF(pj);
    return out;
}

/* floor and ceil as int64: exact (the cast truncates a double that fits, and the test
 * corrects toward -inf or +inf), without a libm call in the walks' inner loop. */
static inline int64_t
ifloor(double x)
{
    int64_t t = (int64_t)x;
    return t - (x < (double)t);
}

static inline int64_t
iceil(double x)
{
    int64_t t = (int64_t)x;
    return t + (x > (double)t);
}

/* Coordinates beyond this (m) are refused: the map's are within 1e7 m (core/checks.py), and
 * at the finest cell (1e-6 m here) a cell index then fits an int64 with room to spare. The
 * messages below spell both out. */
#define MAX_GRID_COORDINATE 1e12
#define MIN_GRID_CELL 1e-6

static int
get_double(PyObject *o, double *out)
{
    double v = PyFloat_CheckExact(o) ? PyFloat_AS_DOUBLE(o) : PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) {
        return -1;
    }
    if (!(fabs(v) <= MAX_GRID_COORDINATE)) { /* NaN too */
        PyErr_Format(PyExc_ValueError,
                     "the evidence grid takes finite coordinates within 1e12 m, got %R", o);
        return -1;
    }
    *out = v;
    return 0;
}

/* TypeError unless a method got `want` positional arguments. */
static int
arity(Py_ssize_t nargs, Py_ssize_t want, const char *name)
{
    if (nargs == want) {
        return 0;
    }
    PyErr_Format(PyExc_TypeError, "%s() takes %zd positional arguments (%zd given)", name,
                 want, nargs);
    return -1;
}

static int
get_doubles(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t want, double *out,
            const char *name)
{
    if (arity(nargs, want, name) < 0) {
        return -1;
    }
    for (Py_ssize_t k = 0; k < want; k++) {
        if (get_double(args[k], &out[k]) < 0) {
            return -1;
        }
    }
    return 0;
}

static PyObject *Cells_clear_cells(Cells *self, PyObject *unused);

/* The tables exist from the start (a method never meets an unset one); __init__ sets the
 * cell and the band and empties them. */
static PyObject *
Cells_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{
    (void)args;
    (void)kwds;
    Cells *self = (Cells *)type->tp_alloc(type, 0);
    if (self == NULL) {
        return NULL;
    }
    self->hits = PyDict_New();
    if (self->hits == NULL || bits_init(&self->wall_bits, MIN_SLOTS) < 0
            || bits_init(&self->swept, MIN_SLOTS) < 0) {
        Py_DECREF(self);
        return NULL;
    }
    return (PyObject *)self;
}

static int
Cells_init(Cells *self, PyObject *args, PyObject *kwds)
{
    static char *names[] = {"cell", "chord_tolerance", NULL};
    double cell, tol;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "dd", names, &cell, &tol)) {
        return -1;
    }
    if (!(cell == 0.0 || (cell >= MIN_GRID_CELL && cell <= MAX_GRID_COORDINATE))
            || !(tol >= 0.0 && tol <= MAX_GRID_COORDINATE)) {
        char text[200]; /* PyErr_Format has no %g */
        snprintf(text, sizeof text,
                 "the evidence grid needs a cell of 0 (off) or 1e-06 to 1e12 m and a "
                 "chord_tolerance of 0 to 1e12 m, got %g and %g", cell, tol);
        PyErr_SetString(PyExc_ValueError, text);
        return -1;
    }
    PyObject *done = Cells_clear_cells(self, NULL);
    if (done == NULL) {
        return -1;
    }
    Py_DECREF(done);
    PyMem_Free(self->disc);
    self->disc = NULL;
    self->n_disc = 0;
    self->cell = cell;
    self->chord_tolerance = tol;
    return 0;
}

static void
Cells_dealloc(Cells *self)
{
    Py_XDECREF(self->hits);
    bits_free(&self->wall_bits);
    bits_free(&self->swept);
    PyMem_Free(self->disc);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* evidence_grid.PyEvidenceGrid._disc_columns */
static int
make_disc(Cells *self)
{
    double r = self->chord_tolerance / self->cell + 0.5;
    int64_t n = iceil(r);
    int64_t *disc = PyMem_Malloc((size_t)(2 * n + 1) * 3 * sizeof(int64_t));
    if (disc == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    Py_ssize_t m = 0;
    for (int64_t di = -n; di <= n; di++) {
        int64_t lo = 0, hi = -1;
        int any = 0;
        for (int64_t dj = -n; dj <= n; dj++) {
            if ((double)(di * di + dj * dj) <= r * r) {
                if (!any) {
                    lo = dj;
                    any = 1;
                }
                hi = dj;
            }
        }
        if (any) {
            disc[3 * m] = di;
            disc[3 * m + 1] = lo;
            disc[3 * m + 2] = hi + 1;
            m++;
        }
    }
    self->disc = disc;
    self->n_disc = m;
    return 0;
}

/* Narrow [blo, bhi] to the y with k0 <= y * slope <= k1 (all y or none when slope is 0): one
 * of the band's two conditions, as _sweep_capsule writes each out. */
static inline void
cut(double k0, double k1, double slope, double *blo, double *bhi)
{
    if (slope == 0.0) {
        if (!(k0 <= 0.0 && 0.0 <= k1)) {
            *blo = INFINITY;
            *bhi = -INFINITY;
        }
        return;
    }
    double y0 = k0 / slope, y1 = k1 / slope;
    if (y1 < y0) {
        double t = y0;
        y0 = y1;
        y1 = t;
    }
    if (y0 > *blo) {
        *blo = y0;
    }
    if (y1 < *bhi) {
        *bhi = y1;
    }
}

/* evidence_grid.PyEvidenceGrid._sweep_capsule, operation for operation */
static int
sweep_capsule(Cells *self, double ax, double ay, double bx, double by)
{
    double cell = self->cell;
    double inv = 1.0 / cell;
    double r = self->chord_tolerance + 0.5 * cell;
    double rr = r * r;
    double ex = bx - ax, ey = by - ay;
    double ee = ex * ex + ey * ey;
    double re = r * sqrt(ee);
    double x0 = bx < ax ? bx : ax;
    double x1 = bx > ax ? bx : ax;
    int64_t i_end = ifloor((x1 + r) * inv);
    for (int64_t i = ifloor((x0 - r) * inv); i <= i_end; i++) {
        double cx = ((double)i + 0.5) * cell - ax;
        double lo = INFINITY, hi = -INFINITY;
        if (cx * cx <= rr) {
            double h = sqrt(rr - cx * cx);
            lo = 0.0 - h;
            hi = 0.0 + h;
        }
        double dx = cx - ex;
        if (dx * dx <= rr) {
            double h = sqrt(rr - dx * dx);
            double y = ey - h;
            if (y < lo) {
                lo = y;
            }
            y = ey + h;
            if (y > hi) {
                hi = y;
            }
        }
        /* the band: 0 <= p.e <= |e|^2 and |p x e| <= r |e|, at p = (cx, y) */
        double blo = -INFINITY, bhi = INFINITY;
        double m = cx * ex;
        cut(-m, ee - m, ey, &blo, &bhi);
        m = cx * ey;
        cut(m - re, m + re, ex, &blo, &bhi);
        if (blo <= bhi) {
            if (blo < lo) {
                lo = blo;
            }
            if (bhi > hi) {
                hi = bhi;
            }
        }
        if (lo > hi) {
            continue;
        }
        int64_t j0 = iceil((lo + ay) * inv - 0.5);
        int64_t j1 = ifloor((hi + ay) * inv - 0.5) + 1;
        if (bits_put_column(&self->swept, i, j0, j1) < 0) {
            return -1;
        }
    }
    return 0;
}

static PyObject *
Cells_sweep(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    double v[4];
    if (get_doubles(args, nargs, 4, v, "sweep") < 0 || no_cell(self)) {
        return NULL;
    }
    double ax = v[0], ay = v[1], bx = v[2], by = v[3];
    self->active = 1;
    double inv = 1.0 / self->cell;
    int64_t ia = ifloor(ax * inv), ja = ifloor(ay * inv);
    int64_t ib = ifloor(bx * inv), jb = ifloor(by * inv);
    if (ia == ib && ja == jb) {
        if (self->last_disc_set && self->last_i == ib && self->last_j == jb) {
            Py_RETURN_NONE;
        }
        self->last_disc_set = 1;
        self->last_i = ib;
        self->last_j = jb;
        if (self->disc == NULL && make_disc(self) < 0) {
            return NULL;
        }
        for (Py_ssize_t c = 0; c < self->n_disc; c++) {
            int64_t *col = &self->disc[3 * c];
            if (bits_put_column(&self->swept, ib + col[0], jb + col[1], jb + col[2]) < 0) {
                return NULL;
            }
        }
        Py_RETURN_NONE;
    }
    self->last_disc_set = 0;
    if (sweep_capsule(self, ax, ay, bx, by) < 0) {
        return NULL;
    }
    Py_RETURN_NONE;
}

/* One more hit in cell (i, j): its key goes into `fresh` when the cell held none and was
 * never swept (PyEvidenceGrid.add_hits). */
static int
add_hit(Cells *self, int64_t i, int64_t j, PyObject *fresh)
{
    PyObject *key = py_key(i, j);
    if (key == NULL) {
        return -1;
    }
    long long n = 0;
    PyObject *had = PyDict_GetItemWithError(self->hits, key); /* borrowed */
    if (had != NULL) {
        n = PyLong_AsLongLong(had);
    }
    PyObject *more = PyErr_Occurred() ? NULL : PyLong_FromLongLong(n + 1);
    int bad = more == NULL || PyDict_SetItem(self->hits, key, more) < 0;
    Py_XDECREF(more);
    if (!bad && n == 0) {
        bad = bits_put(&self->wall_bits, i, j) < 0
              || (!bits_has(&self->swept, i, j) && PyList_Append(fresh, key) < 0);
    }
    Py_DECREF(key);
    return bad ? -1 : 0;
}

static PyObject *
Cells_add_hits(Cells *self, PyObject *points)
{
    PyObject *seq = PySequence_Fast(points, "add_hits() takes a sequence of (x, y) points");
    if (seq == NULL) {
        return NULL;
    }
    PyObject *fresh = PyList_New(0);
    if (fresh == NULL || no_cell(self)) {
        goto fail;
    }
    double inv = 1.0 / self->cell;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *p = PySequence_Fast(PySequence_Fast_GET_ITEM(seq, k),
                                      "add_hits() takes (x, y) points");
        if (p == NULL) {
            goto fail;
        }
        double x, y;
        if (PySequence_Fast_GET_SIZE(p) != 2) {
            PyErr_SetString(PyExc_ValueError, "add_hits() takes (x, y) points");
            Py_DECREF(p);
            goto fail;
        }
        if (get_double(PySequence_Fast_GET_ITEM(p, 0), &x) < 0
                || get_double(PySequence_Fast_GET_ITEM(p, 1), &y) < 0) {
            Py_DECREF(p);
            goto fail;
        }
        Py_DECREF(p);
        int64_t i = ifloor(x * inv), j = ifloor(y * inv);
        if (add_hit(self, i, j, fresh) < 0) {
            goto fail;
        }
    }
    if (n > 0) {
        self->active = self->has_walls = 1;
    }
    Py_DECREF(seq);
    return fresh;
fail:
    Py_DECREF(seq);
    Py_XDECREF(fresh);
    return NULL;
}

/* The walk's step count: int(math.hypot(ex, ey) * inv * 2.0) + 1, as Python computes it.
 * sqrt(ex^2 + ey^2) is within 2 ulps of the true length, and CPython's hypot within 1: when
 * every length within 16 * DBL_EPSILON of it (well over 4 ulps) gives the same count, so does
 * CPython's; else (a length within ~1e-15 of a whole number of half cells) it is asked. */
static int
walk_steps(double ex, double ey, double inv, int64_t *steps)
{
    double h = sqrt(ex * ex + ey * ey);
    double lo = h * (1.0 - 16.0 * DBL_EPSILON) * inv * 2.0;
    double hi = h * (1.0 + 16.0 * DBL_EPSILON) * inv * 2.0;
    if ((int64_t)lo != (int64_t)hi) {
        PyObject *a[2] = {PyFloat_FromDouble(ex), PyFloat_FromDouble(ey)};
        PyObject *res = NULL;
        if (a[0] != NULL && a[1] != NULL) {
            res = PyObject_Vectorcall(math_hypot, a, 2, NULL);
        }
        Py_XDECREF(a[0]);
        Py_XDECREF(a[1]);
        if (res == NULL) {
            return -1;
        }
        h = PyFloat_AsDouble(res);
        Py_DECREF(res);
        if (h == -1.0 && PyErr_Occurred()) {
            return -1;
        }
        *steps = (int64_t)(h * inv * 2.0) + 1;
        return 0;
    }
    *steps = (int64_t)lo + 1;
    return 0;
}

/* The cells of segment ab as _walk yields them: visit(i, j) returns 1 to stop (the answer
 * is then 1), 0 to go on, -1 on an error. */
typedef int (*Visit)(Cells *self, int64_t i, int64_t j, void *data);

#if defined(__GNUC__) || defined(__clang__)
#define INLINE_WALK static inline __attribute__((always_inline)) int
#else
#define INLINE_WALK static inline int
#endif

/* inlined into each caller, so its visit is inlined too (the walk is the hot loop) */
INLINE_WALK
walk(Cells *self, double ax, double ay, double bx, double by, Visit visit, void *data)
{
    double inv = 1.0 / self->cell;
    int64_t ia = ifloor(ax * inv), ja = ifloor(ay * inv);
    int64_t ib = ifloor(bx * inv), jb = ifloor(by * inv);
    double ex = bx - ax, ey = by - ay;
    int64_t steps;
    if (walk_steps(ex, ey, inv, &steps) < 0) {
        return -1;
    }
    int have = 0;
    int64_t pi = 0, pj = 0;
    for (int64_t k = 1; k < steps; k++) {
        double t = (double)k / (double)steps;
        int64_t i = ifloor((ax + t * ex) * inv);
        int64_t j = ifloor((ay + t * ey) * inv);
        if (have && i == pi && j == pj) {
            continue;
        }
        have = 1;
        pi = i;
        pj = j;
        if ((i == ia && j == ja) || (i == ib && j == jb)) {
            continue;
        }
        int r = visit(self, i, j, data);
        if (r != 0) {
            return r;
        }
    }
    return 0;
}

/* The block a walk read last: its cells follow one another, so most tests read no table
 * (no cell is put in while a walk runs, so the pointer stays good). */
typedef struct {
    int64_t bi, bj;
    Block *b;
    int valid;
} BlockCache;

HOT Block *
cached_block(const Bits *t, BlockCache *c, int64_t bi, int64_t bj)
{
    if (!(c->valid && c->bi == bi && c->bj == bj)) {
        c->b = find_block(t, bi, bj);
        c->bi = bi;
        c->bj = bj;
        c->valid = 1;
    }
    return c->b;
}

/* Cell (i, j) is in the swept set `free`; with `inner`, inside the band (its four
 * neighbours swept too, not on the rim). */
HOT int
swept_at(const Bits *free, BlockCache *c, int64_t i, int64_t j, int inner)
{
    Block *b = cached_block(free, c, block_of(i), block_of(j));
    if (b == NULL) {
        return 0;
    }
    uint64_t bits = inner ? inner_of(free, b) : b->bits;
    return (int)((bits >> bit_of(i, j)) & 1u);
}

typedef struct {
    int swept, inner, margin;
    BlockCache free;
} BlockedRule;

static int
visit_blocked(Cells *self, int64_t i, int64_t j, void *data)
{
    BlockedRule *rule = data;
    const Bits *walls = &self->wall_bits, *free = &self->swept;
    if (rule->swept) {
        if (!swept_at(free, &rule->free, i, j, 0)) {
            return 1;
        }
        if ((rule->inner || bits_has(walls, i, j)) && !swept_at(free, &rule->free, i, j, 1)) {
            return 1;
        }
    }
    else if (bits_has(walls, i, j) && !bits_has(free, i, j)) {
        return 1;
    }
    else if (rule->margin) {
        static const int8_t ring[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1},
                                          {1, 1}, {1, -1}, {-1, 1}, {-1, -1}};
        for (int d = 0; d < 8; d++) {
            int64_t u = i + ring[d][0], w = j + ring[d][1];
            if (bits_has(walls, u, w) && !bits_has(free, u, w)) {
                return 1;
            }
        }
    }
    return 0;
}

static int
flag_arg(PyObject *o, int *out)
{
    int v = PyObject_IsTrue(o);
    if (v < 0) {
        return -1;
    }
    *out = v;
    return 0;
}

static PyObject *
Cells_blocked(Cells *self, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames)
{
    double v[4];
    BlockedRule rule = {-1, 0, 0, {0, 0, NULL, 0}};
    if (get_doubles(args, nargs, 4, v, "blocked") < 0) {
        return NULL;
    }
    Py_ssize_t nkw = kwnames == NULL ? 0 : PyTuple_GET_SIZE(kwnames);
    for (Py_ssize_t k = 0; k < nkw; k++) {
        PyObject *name = PyTuple_GET_ITEM(kwnames, k);
        int *slot = NULL;
        if (PyUnicode_CompareWithASCIIString(name, "swept") == 0) {
            slot = &rule.swept;
        }
        else if (PyUnicode_CompareWithASCIIString(name, "inner") == 0) {
            slot = &rule.inner;
        }
        else if (PyUnicode_CompareWithASCIIString(name, "margin") == 0) {
            slot = &rule.margin;
        }
        else {
            PyErr_Format(PyExc_TypeError, "blocked() got an unexpected keyword argument %R",
                         name);
            return NULL;
        }
        if (flag_arg(args[nargs + k], slot) < 0) {
            return NULL;
        }
    }
    if (rule.swept < 0) {
        PyErr_SetString(PyExc_TypeError, "blocked() needs the keyword argument 'swept'");
        return NULL;
    }
    if (!(self->wall_bits.cells || self->far_walls
          || (rule.swept && (self->swept.cells || self->far_swept)))) {
        Py_RETURN_FALSE;
    }
    if (no_cell(self)) {
        return NULL;
    }
    int r = walk(self, v[0], v[1], v[2], v[3], visit_blocked, &rule);
    if (r < 0) {
        return NULL;
    }
    return PyBool_FromLong(r);
}

static int
visit_not_inside(Cells *self, int64_t i, int64_t j, void *data)
{
    return !swept_at(&self->swept, (BlockCache *)data, i, j, 1);
}

static int
item_double(PyObject *seq, Py_ssize_t u, double *out)
{
    PyObject *o;
    if (PyList_CheckExact(seq) && u >= 0 && u < PyList_GET_SIZE(seq)) {
        o = PyList_GET_ITEM(seq, u);
        Py_INCREF(o);
    }
    else {
        o = PySequence_GetItem(seq, u);
        if (o == NULL) {
            return -1;
        }
    }
    int bad = get_double(o, out);
    Py_DECREF(o);
    return bad;
}

/* one edge of swept_inside_to_all: 1 when it leaves the swept band's inside */
static int
edge_leaves(Cells *self, double ax, double ay, PyObject *xs, PyObject *ys, PyObject *u)
{
    Py_ssize_t k = PyLong_AsSsize_t(u);
    if (k == -1 && PyErr_Occurred()) {
        return -1;
    }
    double bx, by;
    if (item_double(xs, k, &bx) < 0 || item_double(ys, k, &by) < 0) {
        return -1;
    }
    BlockCache cache = {0, 0, NULL, 0};
    return walk(self, ax, ay, bx, by, visit_not_inside, &cache);
}

/* swept_inside_to_all(ax, ay, xs, ys, ids), the arguments parsed */
static PyObject *
inside_to_all(Cells *self, double ax, double ay, PyObject *xs, PyObject *ys, PyObject *ids)
{
    if (!(self->wall_bits.cells || self->far_walls || self->swept.cells || self->far_swept)) {
        Py_RETURN_TRUE;
    }
    if (no_cell(self)) {
        return NULL;
    }
    int r = 0;
    if (PyDict_CheckExact(ids)) {
        Py_ssize_t pos = 0;
        PyObject *u, *value;
        while (r == 0 && PyDict_Next(ids, &pos, &u, &value)) {
            Py_INCREF(u);
            r = edge_leaves(self, ax, ay, xs, ys, u);
            Py_DECREF(u);
        }
    }
    else {
        PyObject *it = PyObject_GetIter(ids);
        if (it == NULL) {
            return NULL;
        }
        PyObject *u;
        while (r == 0 && (u = PyIter_Next(it)) != NULL) {
            r = edge_leaves(self, ax, ay, xs, ys, u);
            Py_DECREF(u);
        }
        Py_DECREF(it);
        if (r == 0 && PyErr_Occurred()) {
            return NULL;
        }
    }
    if (r < 0) {
        return NULL;
    }
    return PyBool_FromLong(!r);
}

static PyObject *
Cells_swept_inside_to_all(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    double a[2];
    if (arity(nargs, 5, "swept_inside_to_all") < 0) {
        return NULL;
    }
    if (get_doubles(args, 2, 2, a, "swept_inside_to_all") < 0) {
        return NULL;
    }
    return inside_to_all(self, a[0], a[1], args[2], args[3], args[4]);
}

/* PyEvidenceGrid.moves_inside */
static PyObject *
Cells_moves_inside(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    double v[4];
    if (arity(nargs, 7, "moves_inside") < 0) {
        return NULL;
    }
    if (get_doubles(args, 4, 4, v, "moves_inside") < 0 || no_cell(self)) {
        return NULL;
    }
    double inv = 1.0 / self->cell;
    if (ifloor(v[2] * inv) == ifloor(v[0] * inv) && ifloor(v[3] * inv) == ifloor(v[1] * inv)) {
        Py_RETURN_TRUE;
    }
    return inside_to_all(self, v[2], v[3], args[4], args[5], args[6]);
}

/* PyEvidenceGrid.clear_way */
static PyObject *
Cells_clear_way(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    double v[4], tol2;
    Py_ssize_t i, k;
    int swept, walls;
    if (arity(nargs, 10, "clear_way") < 0) {
        return NULL;
    }
    PyObject *pts = args[4];
    if (get_doubles(args, 4, 4, v, "clear_way") < 0 || !PyList_Check(pts)) {
        if (!PyErr_Occurred()) {
            PyErr_SetString(PyExc_TypeError, "clear_way() takes a list of points");
        }
        return NULL;
    }
    i = PyLong_AsSsize_t(args[5]);
    k = PyLong_AsSsize_t(args[6]);
    if (((i == -1 || k == -1) && PyErr_Occurred()) || get_double(args[7], &tol2) < 0
            || flag_arg(args[8], &swept) < 0 || flag_arg(args[9], &walls) < 0) {
        return NULL;
    }
    double ax = v[0], ay = v[1], bx = v[2], by = v[3];
    if (walls && (self->wall_bits.cells || self->far_walls
                  || (swept && (self->swept.cells || self->far_swept)))) {
        if (no_cell(self)) {
            return NULL;
        }
        BlockedRule rule = {swept, 0, 0, {0, 0, NULL, 0}};
        int r = walk(self, ax, ay, bx, by, visit_blocked, &rule);
        if (r != 0) {
            return r < 0 ? NULL : Py_NewRef(Py_False);
        }
    }
    double ex = bx - ax, ey = by - ay;
    double ee = ex * ex + ey * ey;
    if (i < 0 || k > PyList_GET_SIZE(pts)) {
        PyErr_SetString(PyExc_IndexError, "clear_way(): i or k outside the points");
        return NULL;
    }
    for (Py_ssize_t j = i; j < k; j++) {
        PyObject *p = PyList_GET_ITEM(pts, j);
        double px, py;
        if (!PyTuple_Check(p) || PyTuple_GET_SIZE(p) < 2) {
            PyErr_SetString(PyExc_TypeError, "clear_way() takes (x, y, ...) tuples");
            return NULL;
        }
        if (get_double(PyTuple_GET_ITEM(p, 0), &px) < 0
                || get_double(PyTuple_GET_ITEM(p, 1), &py) < 0) {
            return NULL;
        }
        double qx = px - ax, qy = py - ay;
        double t = 0.0;
        if (ee != 0.0) { /* min(1.0, max(0.0, ...)) */
            double m = (qx * ex + qy * ey) / ee;
            m = m > 0.0 ? m : 0.0;
            t = m < 1.0 ? m : 1.0;
        }
        double dx = qx - t * ex, dy = qy - t * ey;
        if (dx * dx + dy * dy > tol2) {
            Py_RETURN_FALSE;
        }
    }
    Py_RETURN_TRUE;
}

/* PyEvidenceGrid.sight_clear */
static PyObject *
Cells_sight_clear(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    double v[5];
    int margin;
    if (arity(nargs, 6, "sight_clear") < 0) {
        return NULL;
    }
    if (get_doubles(args, 5, 5, v, "sight_clear") < 0 || flag_arg(args[5], &margin) < 0) {
        return NULL;
    }
    if (!(self->wall_bits.cells || self->far_walls)) {
        Py_RETURN_TRUE; /* no hit anywhere: nothing blocks a sight line */
    }
    if (no_cell(self)) {
        return NULL;
    }
    double ax = v[0], ay = v[1], vx = v[2], vy = v[3], r = v[4];
    /* d = math.hypot(ax - vx, ay - vy), the interpreter's, as the end point depends on it */
    PyObject *h[2] = {PyFloat_FromDouble(ax - vx), PyFloat_FromDouble(ay - vy)};
    PyObject *res = NULL;
    if (h[0] != NULL && h[1] != NULL) {
        res = PyObject_Vectorcall(math_hypot, h, 2, NULL);
    }
    Py_XDECREF(h[0]);
    Py_XDECREF(h[1]);
    if (res == NULL) {
        return NULL;
    }
    double d = PyFloat_AsDouble(res);
    Py_DECREF(res);
    if (d == -1.0 && PyErr_Occurred()) {
        return NULL;
    }
    if (d <= r) {
        Py_RETURN_TRUE;
    }
    double t = r / d;
    BlockedRule rule = {0, 0, margin, {0, 0, NULL, 0}};
    int blocked = walk(self, ax, ay, vx + t * (ax - vx), vy + t * (ay - vy), visit_blocked,
                       &rule);
    if (blocked < 0) {
        return NULL;
    }
    return PyBool_FromLong(!blocked);
}

static int
visit_in_keys(Cells *self, int64_t i, int64_t j, void *data)
{
    (void)self;
    PyObject *key = py_key(i, j);
    if (key == NULL) {
        return -1;
    }
    int r = PySequence_Contains((PyObject *)data, key);
    Py_DECREF(key);
    return r;
}

static PyObject *
Cells_crosses(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    double v[4];
    if (arity(nargs, 5, "crosses") < 0) {
        return NULL;
    }
    if (get_doubles(args, 4, 4, v, "crosses") < 0 || no_cell(self)) {
        return NULL;
    }
    int r = walk(self, v[0], v[1], v[2], v[3], visit_in_keys, args[4]);
    if (r < 0) {
        return NULL;
    }
    return PyBool_FromLong(r);
}

static int
visit_append(Cells *self, int64_t i, int64_t j, void *data)
{
    (void)self;
    PyObject *key = py_key(i, j);
    if (key == NULL || PyList_Append((PyObject *)data, key) < 0) {
        Py_XDECREF(key);
        return -1;
    }
    Py_DECREF(key);
    return 0;
}

/* PyEvidenceGrid._walk as a list: what the tests hold the two walks to. */
static PyObject *
Cells_walk_keys(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    double v[4];
    if (get_doubles(args, nargs, 4, v, "_walk_keys") < 0 || no_cell(self)) {
        return NULL;
    }
    PyObject *out = PyList_New(0);
    if (out == NULL) {
        return NULL;
    }
    if (walk(self, v[0], v[1], v[2], v[3], visit_append, out) < 0) {
        Py_DECREF(out);
        return NULL;
    }
    return out;
}

/* ------------------------------------------------------- the keyed cells, for Python */

static int
get_cell(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t want, int64_t *out,
         const char *name)
{
    if (arity(nargs, want, name) < 0) {
        return -1;
    }
    for (Py_ssize_t k = 0; k < want; k++) {
        long long v = PyLong_AsLongLong(args[k]);
        if (v == -1 && PyErr_Occurred()) {
            return -1;
        }
        out[k] = v;
    }
    return 0;
}

static PyObject *
Cells_put_wall(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    int64_t c[3];
    if (get_cell(args, nargs, 3, c, "put_wall") < 0) {
        return NULL;
    }
    PyObject *key = py_key(c[0], c[1]);
    int bad = key == NULL || PyDict_SetItem(self->hits, key, args[2]) < 0
              || bits_put(&self->wall_bits, c[0], c[1]) < 0;
    Py_XDECREF(key);
    if (bad) {
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyObject *
Cells_put_swept(Cells *self, PyObject *const *args, Py_ssize_t nargs)
{
    int64_t c[2];
    if (get_cell(args, nargs, 2, c, "put_swept") < 0) {
        return NULL;
    }
    if (swept_or(&self->swept, block_of(c[0]), block_of(c[1]),
                 (uint64_t)1 << bit_of(c[0], c[1])) < 0) {
        return NULL;
    }
    Py_RETURN_NONE;
}

/* (key, hits) of every wall cell, unsorted: CompiledEvidenceGrid.obstacles makes the cells. */
static PyObject *
Cells_wall_items(Cells *self, PyObject *unused)
{
    (void)unused;
    return PyDict_Items(self->hits);
}

static PyObject *
Cells_keyed_swept_cells(Cells *self, PyObject *unused)
{
    (void)unused;
    return list_bits(&self->swept);
}

static PyObject *
Cells_counts(Cells *self, PyObject *unused)
{
    (void)unused;
    return Py_BuildValue("(nn)", (Py_ssize_t)self->wall_bits.cells, (Py_ssize_t)self->swept.cells);
}

static PyObject *
Cells_clear_cells(Cells *self, PyObject *unused)
{
    (void)unused;
    Bits wall_bits, swept;
    if (bits_init(&wall_bits, MIN_SLOTS) < 0) {
        return NULL;
    }
    if (bits_init(&swept, MIN_SLOTS) < 0) {
        bits_free(&wall_bits);
        return NULL;
    }
    PyDict_Clear(self->hits);
    bits_free(&self->wall_bits);
    bits_free(&self->swept);
    self->wall_bits = wall_bits;
    self->swept = swept;
    self->last_disc_set = 0;
    self->active = self->has_walls = self->far_walls = self->far_swept = 0;
    Py_RETURN_NONE;
}

static PyMethodDef Cells_methods[] = {
    {"sweep", (PyCFunction)(void (*)(void))Cells_sweep, METH_FASTCALL,
     "sweep(ax, ay, bx, by): mark the cells within chord_tolerance of the step a -> b."},
    {"add_hits", (PyCFunction)Cells_add_hits, METH_O,
     "add_hits(points): one hit in the cell of each point; the keys of the fresh walls."},
    {"blocked", (PyCFunction)(void (*)(void))Cells_blocked, METH_FASTCALL | METH_KEYWORDS,
     "blocked(ax, ay, bx, by, *, swept, inner=False, margin=False): evidence on segment ab."},
    {"swept_inside_to_all", (PyCFunction)(void (*)(void))Cells_swept_inside_to_all,
     METH_FASTCALL, "swept_inside_to_all(ax, ay, xs, ys, ids): every edge inside the band."},
    {"moves_inside", (PyCFunction)(void (*)(void))Cells_moves_inside, METH_FASTCALL,
     "moves_inside(ox, oy, nx, ny, xs, ys, ids): a node's move keeps its edges inside."},
    {"clear_way", (PyCFunction)(void (*)(void))Cells_clear_way, METH_FASTCALL,
     "clear_way(ax, ay, bx, by, pts, i, k, tol2, swept, walls): the way a -> b is clear."},
    {"sight_clear", (PyCFunction)(void (*)(void))Cells_sight_clear, METH_FASTCALL,
     "sight_clear(ax, ay, vx, vy, r, margin): the sight line a -> v, r short of v, is clear."},
    {"crosses", (PyCFunction)(void (*)(void))Cells_crosses, METH_FASTCALL,
     "crosses(ax, ay, bx, by, keys): segment ab passes through a cell of keys."},
    {"_walk_keys", (PyCFunction)(void (*)(void))Cells_walk_keys, METH_FASTCALL,
     "_walk_keys(ax, ay, bx, by): the keys of the cells the walks of segment ab test."},
    {"_put_wall", (PyCFunction)(void (*)(void))Cells_put_wall, METH_FASTCALL,
     "_put_wall(i, j, n): cell (i, j) holds n hits."},
    {"_put_swept", (PyCFunction)(void (*)(void))Cells_put_swept, METH_FASTCALL,
     "_put_swept(i, j): cell (i, j) is swept."},
    {"_wall_items", (PyCFunction)Cells_wall_items, METH_NOARGS,
     "_wall_items(): the wall cells as (key, hits), unsorted."},
    {"_keyed_swept_cells", (PyCFunction)Cells_keyed_swept_cells, METH_NOARGS,
     "_keyed_swept_cells(): the swept cells as (i, j), unsorted."},
    {"_counts", (PyCFunction)Cells_counts, METH_NOARGS,
     "_counts(): (wall cells, swept cells)."},
    {"_clear_cells", (PyCFunction)Cells_clear_cells, METH_NOARGS,
     "_clear_cells(): forget every cell and flag."},
    {NULL, NULL, 0, NULL},
};

static PyMemberDef Cells_members[] = {
    {"cell", T_DOUBLE, offsetof(Cells, cell), READONLY, "side of a cell, m"},
    {"chord_tolerance", T_DOUBLE, offsetof(Cells, chord_tolerance), READONLY,
     "half-width of the swept band, m"},
    {"active", T_BOOL, offsetof(Cells, active), 0, "any evidence at all"},
    {"has_walls", T_BOOL, offsetof(Cells, has_walls), 0, "any obstacle hit"},
    {"_far_walls", T_BOOL, offsetof(Cells, far_walls), 0, "wall cells kept in Python"},
    {"_far_swept", T_BOOL, offsetof(Cells, far_swept), 0, "swept cells kept in Python"},
    {NULL, 0, 0, 0, NULL},
};

static PyTypeObject CellsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "csom_mapper.core._speedups.Cells",
    .tp_basicsize = sizeof(Cells),
    .tp_dealloc = (destructor)Cells_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "The evidence grid's wall and swept cells, and its walks, compiled.",
    .tp_methods = Cells_methods,
    .tp_members = Cells_members,
    .tp_init = (initproc)Cells_init,
    .tp_new = Cells_new,
};

/* ------------------------------------------------------ the spatial index's winner search */

/* GridIndex's key of cell (ix, iy) is ix * 2**31 + iy: an int64 while |ix|, |iy| < 2**30
 * (beyond, at an insertion distance of a micrometre 1e3 km out, Python does the work). */
#define INDEX_RANGE 1073741824.0
#define INDEX_K ((int64_t)1 << 31)

/* A list item as a double (a float, or what converts to one). */
static inline int
list_double(PyObject *list, Py_ssize_t i, double *out)
{
    if (i < 0 || i >= PyList_GET_SIZE(list)) {
        PyErr_SetString(PyExc_IndexError, "within(): a node id beyond the coordinate lists");
        return -1;
    }
    PyObject *o = PyList_GET_ITEM(list, i);
    double v = PyFloat_CheckExact(o) ? PyFloat_AS_DOUBLE(o) : PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) {
        return -1;
    }
    *out = v;
    return 0;
}

/* csom_mapper.core.spatial_index.GridIndex.within, operation for operation, on its own dict
 * of cells (key ix * 2**31 + iy -> list of ids) and the owner's coordinate lists. */
static PyObject *
speedups_within(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    (void)module;
    if (arity(nargs, 9, "within") < 0) {
        return NULL;
    }
    PyObject *cells = args[0], *xs = args[1], *ys = args[2], *zs = args[3];
    if (!PyDict_Check(cells) || !PyList_Check(xs) || !PyList_Check(ys) || !PyList_Check(zs)) {
        PyErr_SetString(PyExc_TypeError, "within() takes a dict of cells and three lists");
        return NULL;
    }
    double v[5];
    if (get_doubles(args + 4, 5, 5, v, "within") < 0) {
        return NULL;
    }
    double px = v[0], py = v[1], pz = v[2], inv = v[3], s = v[4];
    if (!(fabs((fabs(px) + s) * inv) < INDEX_RANGE && fabs((fabs(py) + s) * inv) < INDEX_RANGE)) {
        Py_RETURN_NONE; /* keys beyond an int64: the Python search */
    }
    int64_t ix0 = ifloor((px - s) * inv), ix1 = ifloor((px + s) * inv);
    int64_t iy0 = ifloor((py - s) * inv), iy1 = ifloor((py + s) * inv) + 1;
    long long best = -1;
    double best_d2 = s * s;
    for (int64_t ix = ix0; ix <= ix1; ix++) {
        for (int64_t iy = iy0; iy < iy1; iy++) {
            PyObject *key = PyLong_FromLongLong(ix * INDEX_K + iy);
            if (key == NULL) {
                return NULL;
            }
            PyObject *members = PyDict_GetItemWithError(cells, key); /* borrowed */
            Py_DECREF(key);
            if (members == NULL) {
                if (PyErr_Occurred()) {
                    return NULL;
                }
                continue;
            }
            if (!PyList_Check(members)) {
                PyErr_SetString(PyExc_TypeError, "within(): a cell that is not a list");
                return NULL;
            }
            for (Py_ssize_t k = 0; k < PyList_GET_SIZE(members); k++) {
                long long i = PyLong_AsLongLong(PyList_GET_ITEM(members, k));
                if (i == -1 && PyErr_Occurred()) {
                    return NULL;
                }
                double x, y, z;
                if (list_double(xs, (Py_ssize_t)i, &x) < 0 || list_double(ys, (Py_ssize_t)i, &y) < 0
                        || list_double(zs, (Py_ssize_t)i, &z) < 0) {
                    return NULL;
                }
                double dx = x - px, dy = y - py, dz = z - pz;
                double d2 = dx * dx + dy * dy + dz * dz;
                if (d2 < best_d2 || (d2 == best_d2 && i < best)) {
                    best = i;
                    best_d2 = d2;
                }
            }
        }
    }
    return PyLong_FromLongLong(best);
}

/* csom_mapper.core.spatial_index.GridIndex.move: re-file node `id` in the cell of its
 * position; True when done, None when the key is beyond an int64 (Python does it). */
static PyObject *
speedups_refile(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    (void)module;
    if (arity(nargs, 6, "refile") < 0) {
        return NULL;
    }
    PyObject *cells = args[0], *cell_of = args[1], *xs = args[2], *ys = args[3];
    PyObject *id = args[4];
    if (!PyDict_Check(cells) || !PyDict_Check(cell_of) || !PyList_Check(xs)
            || !PyList_Check(ys)) {
        PyErr_SetString(PyExc_TypeError, "refile() takes two dicts and two lists");
        return NULL;
    }
    Py_ssize_t i = PyLong_AsSsize_t(id);
    double inv, x, y;
    if ((i == -1 && PyErr_Occurred()) || get_double(args[5], &inv) < 0
            || list_double(xs, i, &x) < 0 || list_double(ys, i, &y) < 0) {
        return NULL;
    }
    if (!(fabs(x * inv) < INDEX_RANGE && fabs(y * inv) < INDEX_RANGE)) {
        Py_RETURN_NONE;
    }
    PyObject *old = PyDict_GetItemWithError(cell_of, id); /* borrowed */
    if (old == NULL) {
        if (!PyErr_Occurred()) {
            PyErr_SetObject(PyExc_KeyError, id);
        }
        return NULL;
    }
    long long was = PyLong_AsLongLong(old);
    if (was == -1 && PyErr_Occurred()) {
        PyErr_Clear(); /* a key beyond an int64: not this cell */
        was = (long long)INT64_MIN;
    }
    int64_t key = ifloor(x * inv) * INDEX_K + ifloor(y * inv);
    if (key == was) {
        Py_RETURN_TRUE;
    }
    /* out of the old cell (its list loses the id; an empty list goes) */
    PyObject *list = PyDict_GetItemWithError(cells, old);
    if (list == NULL || !PyList_Check(list)) {
        if (!PyErr_Occurred()) {
            PyErr_SetString(PyExc_KeyError, "refile(): the node's cell is not filed");
        }
        return NULL;
    }
    Py_ssize_t at = PySequence_Index(list, id);
    if (at < 0 || PySequence_DelItem(list, at) < 0) {
        return NULL;
    }
    if (PyList_GET_SIZE(list) == 0 && PyDict_DelItem(cells, old) < 0) {
        return NULL;
    }
    /* into the new one, last */
    PyObject *k = PyLong_FromLongLong(key);
    if (k == NULL) {
        return NULL;
    }
    if (PyDict_SetItem(cell_of, id, k) < 0) {
        Py_DECREF(k);
        return NULL;
    }
    PyObject *dest = PyDict_GetItemWithError(cells, k);
    int bad;
    if (dest != NULL) {
        bad = PyList_Append(dest, id);
    }
    else if (PyErr_Occurred()) {
        bad = -1;
    }
    else {
        PyObject *fresh = PyList_New(1);
        if (fresh == NULL) {
            Py_DECREF(k);
            return NULL;
        }
        Py_INCREF(id);
        PyList_SET_ITEM(fresh, 0, id);
        bad = PyDict_SetItem(cells, k, fresh);
        Py_DECREF(fresh);
    }
    Py_DECREF(k);
    if (bad < 0) {
        return NULL;
    }
    Py_RETURN_TRUE;
}

/* ------------------------------------------------------------- the vicinity's Kohonen step */

/* refile() on a GridIndex: `filing` is its (cells, node -> cell, 1 / cell), GridIndex.filing;
 * beyond an int64's keys, its move_python does the work. 0 done, -1 error. */
static int
index_move(PyObject *index, PyObject *filing, PyObject *xs, PyObject *ys, PyObject *id)
{
    PyObject *a[6] = {PyTuple_GET_ITEM(filing, 0), PyTuple_GET_ITEM(filing, 1), xs, ys, id,
                      PyTuple_GET_ITEM(filing, 2)};
    PyObject *res = speedups_refile(NULL, a, 6);
    if (res == Py_None) {
        Py_DECREF(res);
        res = PyObject_CallMethod(index, "move_python", "O", id);
    }
    if (res == NULL) {
        return -1;
    }
    Py_DECREF(res);
    return 0;
}

static int
set_float(PyObject *list, Py_ssize_t i, double v)
{
    PyObject *f = PyFloat_FromDouble(v);
    if (f == NULL) {
        return -1;
    }
    return PyList_SetItem(list, i, f); /* steals f, drops the old value */
}

/* What the vicinity's step reads and moves, bound once by the learning part (Learner._bind in
 * csom_mapper/core/learning.py): the node store's columns (lists by node id: xs, ys, zs,
 * kinds, fixed, and adjacency, each node's dict of neighbour -> evidence), the class whose
 * nodes move and its GridIndex (with its filing, GridIndex.filing), the compiled grid, and
 * the rule's two parameters (min_edge_evidence, vicinity_radius squared). Nothing else of the
 * map reaches C; the learning part binds a new one when the store replaces the grid, an
 * index or the parameters. */
typedef struct {
    PyObject_HEAD
    PyObject *xs, *ys, *zs, *kinds, *fixed, *adjacency;
    PyObject *kind;
    PyObject *index;
    PyObject *filing; /* index.filing(): (cells, node -> cell, 1 / cell) */
    PyObject *grid;   /* a Cells */
    long long min_evidence;
    double radius2;
} Vicinity;

static int
Vicinity_traverse(Vicinity *self, visitproc visit, void *arg)
{
    Py_VISIT(self->xs);
    Py_VISIT(self->ys);
    Py_VISIT(self->zs);
    Py_VISIT(self->kinds);
    Py_VISIT(self->fixed);
    Py_VISIT(self->adjacency);
    Py_VISIT(self->kind);
    Py_VISIT(self->index);
    Py_VISIT(self->filing);
    Py_VISIT(self->grid);
    return 0;
}

static int
Vicinity_clear(Vicinity *self)
{
    Py_CLEAR(self->xs);
    Py_CLEAR(self->ys);
    Py_CLEAR(self->zs);
    Py_CLEAR(self->kinds);
    Py_CLEAR(self->fixed);
    Py_CLEAR(self->adjacency);
    Py_CLEAR(self->kind);
    Py_CLEAR(self->index);
    Py_CLEAR(self->filing);
    Py_CLEAR(self->grid);
    return 0;
}

static void
Vicinity_dealloc(Vicinity *self)
{
    PyObject_GC_UnTrack(self);
    Vicinity_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int
Vicinity_init(Vicinity *self, PyObject *args, PyObject *kwds)
{
    static char *names[] = {"xs", "ys", "zs", "kinds", "fixed", "adjacency", "kind", "index",
                            "grid", "min_evidence", "radius2", NULL};
    PyObject *xs, *ys, *zs, *kinds, *fixed, *adjacency, *kind, *index, *grid, *radius2;
    long long min_evidence;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!O!O!O!O!O!OOO!LO", names, &PyList_Type,
                                     &xs, &PyList_Type, &ys, &PyList_Type, &zs, &PyList_Type,
                                     &kinds, &PyList_Type, &fixed, &PyList_Type, &adjacency,
                                     &kind, &index, &CellsType, &grid, &min_evidence,
                                     &radius2)) {
        return -1;
    }
    double r2;
    if (get_double(radius2, &r2) < 0) {
        return -1;
    }
    PyObject *filing = PyObject_CallMethod(index, "filing", NULL);
    if (filing == NULL) {
        return -1;
    }
    if (!PyTuple_Check(filing) || PyTuple_GET_SIZE(filing) != 3
            || !PyDict_Check(PyTuple_GET_ITEM(filing, 0))
            || !PyDict_Check(PyTuple_GET_ITEM(filing, 1))) {
        Py_DECREF(filing);
        PyErr_SetString(PyExc_TypeError,
                        "Vicinity(): index.filing() must be (dict, dict, 1 / cell)");
        return -1;
    }
    Py_INCREF(xs);
    Py_INCREF(ys);
    Py_INCREF(zs);
    Py_INCREF(kinds);
    Py_INCREF(fixed);
    Py_INCREF(adjacency);
    Py_INCREF(kind);
    Py_INCREF(index);
    Py_INCREF(grid);
    Py_XSETREF(self->xs, xs);
    Py_XSETREF(self->ys, ys);
    Py_XSETREF(self->zs, zs);
    Py_XSETREF(self->kinds, kinds);
    Py_XSETREF(self->fixed, fixed);
    Py_XSETREF(self->adjacency, adjacency);
    Py_XSETREF(self->kind, kind);
    Py_XSETREF(self->index, index);
    Py_XSETREF(self->filing, filing);
    Py_XSETREF(self->grid, grid);
    self->min_evidence = min_evidence;
    self->radius2 = r2;
    return 0;
}

/* Learner._update_vicinity's one-hop loop (its default), operation for operation, with
 * Learner._move_toward's step: every same-class, variable neighbour v of w over an edge of
 * at least min_evidence, within sqrt(radius2) of the winner's position (wx, wy, wz) before
 * its own step, steps `step` of the way to p, unless the grid (while it holds evidence) finds
 * that the move takes one of v's edges off the swept band's inside (moves_inside); the index
 * re-files each node moved. */
static PyObject *
Vicinity_move(Vicinity *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (self->adjacency == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Vicinity.move(): not initialised");
        return NULL;
    }
    if (arity(nargs, 8, "move") < 0) {
        return NULL;
    }
    PyObject *xs = self->xs, *ys = self->ys, *zs = self->zs, *kinds = self->kinds;
    PyObject *fixed = self->fixed, *adj = self->adjacency, *kind = self->kind;
    Py_ssize_t w = PyLong_AsSsize_t(args[0]);
    if (w == -1 && PyErr_Occurred()) {
        return NULL;
    }
    if (w < 0 || w >= PyList_GET_SIZE(adj)) {
        PyErr_SetString(PyExc_IndexError, "Vicinity.move(): a winner beyond adjacency");
        return NULL;
    }
    PyObject *adj_w = PyList_GET_ITEM(adj, w);
    if (!PyDict_Check(adj_w)) {
        PyErr_SetString(PyExc_TypeError, "Vicinity.move(): adjacency holds a non-dict");
        return NULL;
    }
    double a[7];
    if (get_doubles(args + 1, 7, 7, a, "move") < 0) {
        return NULL;
    }
    double step = a[0], wx = a[1], wy = a[2], wz = a[3];
    double px = a[4], py = a[5], pz = a[6];
    long long min_ev = self->min_evidence;
    double r2 = self->radius2;
    Cells *cells = (Cells *)self->grid;
    if (!cells->active) {
        cells = NULL; /* no evidence yet: no move rule */
    }
    if (cells != NULL && no_cell(cells)) {
        return NULL;
    }
    Py_INCREF(adj_w); /* kept while index_move may call back into Python */
    Py_ssize_t pos = 0;
    PyObject *vo, *evo;
    PyObject *result = NULL;
    while (PyDict_Next(adj_w, &pos, &vo, &evo)) {
        long long ev = PyLong_AsLongLong(evo);
        Py_ssize_t vi = PyLong_AsSsize_t(vo);
        if ((ev == -1 || vi == -1) && PyErr_Occurred()) {
            goto done;
        }
        if (vi < 0 || vi >= PyList_GET_SIZE(kinds) || vi >= PyList_GET_SIZE(fixed)) {
            PyErr_SetString(PyExc_IndexError, "Vicinity.move(): a neighbour beyond the lists");
            goto done;
        }
        if (ev < min_ev || PyList_GET_ITEM(kinds, vi) != kind) {
            continue;
        }
        int is_fixed = PyObject_IsTrue(PyList_GET_ITEM(fixed, vi));
        if (is_fixed < 0) {
            goto done;
        }
        if (is_fixed) {
            continue;
        }
        double vx, vy, vz;
        if (list_double(xs, vi, &vx) < 0 || list_double(ys, vi, &vy) < 0
                || list_double(zs, vi, &vz) < 0) {
            goto done;
        }
        double dx = vx - wx, dy = vy - wy, dz = vz - wz;
        if (dx * dx + dy * dy + dz * dz > r2) {
            continue;
        }
        double nx = vx + step * (px - vx), ny = vy + step * (py - vy);
        if (cells != NULL) {
            /* the range test get_double puts moves_inside's arguments to */
            if (!(fabs(nx) <= MAX_GRID_COORDINATE && fabs(ny) <= MAX_GRID_COORDINATE
                  && fabs(vx) <= MAX_GRID_COORDINATE && fabs(vy) <= MAX_GRID_COORDINATE)) {
                PyErr_SetString(PyExc_ValueError,
                                "Vicinity.move(): a move beyond the grid's coordinates");
                goto done;
            }
            double inv = 1.0 / cells->cell;
            if (!(ifloor(nx * inv) == ifloor(vx * inv) && ifloor(ny * inv) == ifloor(vy * inv))) {
                if (vi >= PyList_GET_SIZE(adj)) {
                    PyErr_SetString(PyExc_IndexError, "Vicinity.move(): a node beyond adjacency");
                    goto done;
                }
                PyObject *ok = inside_to_all(cells, nx, ny, xs, ys, PyList_GET_ITEM(adj, vi));
                if (ok == NULL) {
                    goto done;
                }
                int inside = ok == Py_True;
                Py_DECREF(ok);
                if (!inside) {
                    continue;
                }
            }
        }
        Py_INCREF(vo); /* the dict keeps it, but index_move may call back into Python */
        int bad = set_float(xs, vi, nx) < 0 || set_float(ys, vi, ny) < 0
                  || set_float(zs, vi, vz + step * (pz - vz)) < 0
                  || index_move(self->index, self->filing, xs, ys, vo) < 0;
        Py_DECREF(vo);
        if (bad) {
            goto done;
        }
    }
    result = Py_None;
    Py_INCREF(result);
done:
    Py_DECREF(adj_w);
    return result;
}

static PyMethodDef Vicinity_methods[] = {
    {"move", (PyCFunction)(void (*)(void))Vicinity_move, METH_FASTCALL,
     "move(w, step, wx, wy, wz, px, py, pz): the one-hop vicinity of winner w (at wx, wy, wz "
     "before its step) steps `step` of the way to p: Learner._update_vicinity compiled."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject VicinityType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "csom_mapper.core._speedups.Vicinity",
    .tp_basicsize = sizeof(Vicinity),
    .tp_dealloc = (destructor)Vicinity_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "Vicinity(xs, ys, zs, kinds, fixed, adjacency, kind, index, grid, min_evidence, "
              "radius2): the vicinity's Kohonen step, bound to what it reads and moves.",
    .tp_traverse = (traverseproc)Vicinity_traverse,
    .tp_clear = (inquiry)Vicinity_clear,
    .tp_methods = Vicinity_methods,
    .tp_init = (initproc)Vicinity_init,
    .tp_new = PyType_GenericNew,
};

static PyMethodDef module_methods[] = {
    {"within", (PyCFunction)(void (*)(void))speedups_within, METH_FASTCALL,
     "within(cells, xs, ys, zs, px, py, pz, inv, cell): GridIndex.within compiled (None: "
     "beyond its range)."},
    {"refile", (PyCFunction)(void (*)(void))speedups_refile, METH_FASTCALL,
     "refile(cells, cell_of, xs, ys, id, inv): GridIndex.move compiled (None: beyond its "
     "range)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "csom_mapper.core._speedups",
    .m_doc = "The map's hot paths compiled (core/evidence_grid.py, core/spatial_index.py, "
             "core/learning.py).",
    .m_size = -1,
    .m_methods = module_methods,
};

PyMODINIT_FUNC
PyInit__speedups(void)
{
    if (PyType_Ready(&CellsType) < 0 || PyType_Ready(&VicinityType) < 0) {
        return NULL;
    }
    PyObject *math = PyImport_ImportModule("math");
    if (math == NULL) {
        return NULL;
    }
    math_hypot = PyObject_GetAttrString(math, "hypot");
    Py_DECREF(math);
    if (math_hypot == NULL) {
        return NULL;
    }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) {
        return NULL;
    }
    Py_INCREF(&CellsType);
    if (PyModule_AddObject(m, "Cells", (PyObject *)&CellsType) < 0) {
        Py_DECREF(&CellsType);
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&VicinityType);
    if (PyModule_AddObject(m, "Vicinity", (PyObject *)&VicinityType) < 0) {
        Py_DECREF(&VicinityType);
        Py_DECREF(m);
        return NULL;
    }
    PyObject *p = PyLong_FromLongLong(KEY_BASE);
    if (p == NULL || PyModule_AddObject(m, "KEY_BASE", p) < 0) {
        Py_XDECREF(p);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
