# The C types of evidence_grid.py where Cython compiles it (setup.py): the Python code is the
# code; this file only says which of its names are C values. `math` is _libm.pxd's here
# (floor, ceil and sqrt from C, rounding as Python's; each floor stored in a C integer, which
# the module's range checks guarantee holds it); the module calls CPython's own math.hypot
# (_py_hypot) where its rounding, which libm's does not share, could matter. Cell keys stay
# Python ints (they reach past an int64); block keys and bits are C integers.

import cython
from csom_mapper.core cimport _libm as math

cdef long long _BLOCK_BASE
cdef double _MAX_COORDINATE, _MIN_CELL, _LOW, _HIGH, _INF
cdef unsigned long long _ALL, _COL0, _COL7, _ROW0, _ROW7, _NOT_COL0, _NOT_COL7, _ONE
cdef int _WALLS, _MARGIN, _SWEPT, _INSIDE
cdef long long _RECENT, _SPREAD

@cython.locals(h=cython.double, lo=cython.longlong, hi=cython.longlong)
cdef long long _steps(double ex, double ey, double inv) except? -1

cdef object _key(object i, object j)

cdef class _Block:
    cdef long long key
    cdef unsigned long long swept
    cdef unsigned long long walls
    cdef unsigned long long inner
    cdef bint known

@cython.locals(block=_Block, bits=cython.ulonglong, key=cython.longlong, half=cython.longlong,
               bi=cython.longlong, bj=cython.longlong, b=cython.int)
cpdef list _swept_cells(dict blocks)

cdef class EvidenceGrid:
    cdef public double cell
    cdef public double chord_tolerance
    cdef public dict walls
    cdef dict _blocks
    cdef bint _has_swept
    cdef list _recent
    cdef dict _far_walls
    cdef set _far_swept
    cdef bint _last_disc
    cdef long long _last_i
    cdef long long _last_j
    cdef list _disc
    cdef public bint active
    cdef public bint has_walls

    @cython.locals(block=_Block)
    cpdef add_cells(self, obstacles, swept)

    @cython.locals(inv=cython.double, walls=dict, fresh=list, x=cython.double,
                   y=cython.double, i=cython.longlong, j=cython.longlong, block=_Block,
                   bit=cython.ulonglong)
    cpdef list add_hits(self, points)

    @cython.locals(r=cython.double, n=cython.longlong, di=cython.longlong,
                   dj=cython.longlong, lo=cython.longlong, hi=cython.longlong)
    cdef int _make_disc(self) except -1

    @cython.locals(n=cython.Py_ssize_t, block=_Block)
    cpdef Py_ssize_t n_swept(self) except -1

    @cython.locals(slot=cython.longlong, block=_Block)
    cdef _Block _find(self, long long key)

    @cython.locals(block=_Block)
    cdef _Block _block(self, long long key)

    @cython.locals(block=_Block, fresh=cython.ulonglong, other=_Block)
    cdef int _put_swept(self, long long key, unsigned long long bits) except -1

    @cython.locals(base=cython.longlong, row=cython.int, j=cython.longlong,
                   end=cython.longlong, part=cython.ulonglong)
    cdef int _put_column(self, long long i, long long j0, long long j1) except -1

    @cython.locals(inv=cython.double, ia=cython.longlong, ja=cython.longlong,
                   ib=cython.longlong, jb=cython.longlong, di=cython.longlong,
                   lo=cython.longlong, hi=cython.longlong)
    cpdef sweep(self, double ax, double ay, double bx, double by)

    @cython.locals(cell=cython.double, inv=cython.double, inf=cython.double, r=cython.double,
                   rr=cython.double, ex=cython.double, ey=cython.double, ee=cython.double,
                   re=cython.double, x0=cython.double, x1=cython.double, i=cython.longlong,
                   i0=cython.longlong, i1=cython.longlong, j0=cython.longlong,
                   j1=cython.longlong,
                   cx=cython.double, lo=cython.double, hi=cython.double, h=cython.double,
                   dx=cython.double, y=cython.double, blo=cython.double, bhi=cython.double,
                   m=cython.double, k0=cython.double, k1=cython.double, y0=cython.double,
                   y1=cython.double)
    cdef int _sweep_capsule(self, double ax, double ay, double bx, double by) except -1

    @cython.locals(block=_Block)
    cdef unsigned long long _swept_bits(self, long long key) except? 0

    @cython.locals(s=cython.ulonglong, jp=cython.ulonglong, jm=cython.ulonglong,
                   ip=cython.ulonglong, im=cython.ulonglong)
    cdef unsigned long long _inner_bits(self, _Block block, long long key) except? 0

    @cython.locals(u=cython.longlong, w=cython.longlong, di=cython.longlong,
                   dj=cython.longlong, block=_Block, bit=cython.int)
    cdef bint _walls_beside(self, long long i, long long j) except -1

    @cython.locals(inv=cython.double, ia=cython.longlong, ja=cython.longlong,
                   ib=cython.longlong, jb=cython.longlong, ex=cython.double, ey=cython.double,
                   steps=cython.longlong, seen=cython.bint, pi=cython.longlong,
                   pj=cython.longlong, key_read=cython.longlong, read=cython.bint,
                   block=_Block, free=cython.ulonglong, wall=cython.ulonglong,
                   k=cython.longlong, t=cython.double, i=cython.longlong, j=cython.longlong,
                   key=cython.longlong, bit=cython.int)
    cdef bint _walk_finds(self, double ax, double ay, double bx, double by,
                          int rule) except -1

    @cython.locals(rule=cython.int)
    cdef bint _blocked(self, double ax, double ay, double bx, double by, bint swept,
                       bint inner, bint margin) except -1

    @cython.locals(u=cython.Py_ssize_t, bx=cython.double, by=cython.double)
    cpdef bint swept_inside_to_all(self, double ax, double ay, xs, ys, ids) except -1

    @cython.locals(inv=cython.double)
    cpdef bint moves_inside(self, double ox, double oy, double nx, double ny, xs, ys,
                            ids) except -1

    @cython.locals(ex=cython.double, ey=cython.double, ee=cython.double, n=cython.Py_ssize_t,
                   qx=cython.double, qy=cython.double, t=cython.double, dx=cython.double,
                   dy=cython.double)
    cpdef bint clear_way(self, double ax, double ay, double bx, double by, list pts,
                         Py_ssize_t i, Py_ssize_t k, double tol2, bint swept,
                         bint walls) except -1

    cpdef bint sight_clear(self, double ax, double ay, double vx, double vy, double r,
                           bint margin) except -1

    @cython.locals(inv=cython.double, ia=cython.longlong, ja=cython.longlong,
                   ib=cython.longlong, jb=cython.longlong, ex=cython.double, ey=cython.double,
                   steps=cython.longlong, out=list, seen=cython.bint, pi=cython.longlong,
                   pj=cython.longlong, k=cython.longlong, t=cython.double, i=cython.longlong,
                   j=cython.longlong)
    cpdef list walk_keys(self, double ax, double ay, double bx, double by)
