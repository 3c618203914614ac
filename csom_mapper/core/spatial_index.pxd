# The C types of spatial_index.py where Cython compiles it (setup.py): the Python code is the
# code. `math` is _libm.pxd's (floor exact, into a C integer: the module's range checks
# guarantee it fits); cell keys are 64-bit unsigned C integers; the distances are C doubles,
# computed as Python computes them (IEEE, in the same order).

import cython
from csom_mapper.core cimport _libm as math

cdef double _MAX_COORDINATE, _MIN_CELL
cdef unsigned long long _FOLD

cdef class GridIndex:
    cdef public double cell
    cdef public object xs
    cdef public object ys
    cdef public object zs
    cdef readonly dict _cells
    cdef readonly dict _cell_of
    cdef double _inverse_cell

    @cython.locals(inverse=cython.double, i=cython.longlong, j=cython.longlong)
    cpdef unsigned long long _key(self, double x, double y) except? 0

    @cython.locals(old=object, cell=list)
    cpdef move(self, node_id)

    @cython.locals(cell=list)
    cpdef _file(self, node_id, key)

    @cython.locals(inv=cython.double, s=cython.double, ix0=cython.longlong, ix1=cython.longlong,
                   iy0=cython.longlong, iy1=cython.longlong, ix=cython.longlong,
                   iy=cython.longlong, base=cython.ulonglong, cells=dict, best=cython.Py_ssize_t,
                   best_d2=cython.double, members=list, i=cython.Py_ssize_t, x=cython.double,
                   y=cython.double, z=cython.double, dx=cython.double, dy=cython.double,
                   dz=cython.double, d2=cython.double)
    cpdef Py_ssize_t within(self, double px, double py, double pz) except? -2
