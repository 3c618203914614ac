# The C types of spatial_index.py where Cython compiles it (setup.py): the Python code is the
# code. Cell keys and their bounds stay Python ints (exact at any coordinate); the distances
# are C doubles, computed as Python computes them (IEEE, in the same order).

import cython

cdef class GridIndex:
    cdef public double cell
    cdef public object xs
    cdef public object ys
    cdef public object zs
    cdef readonly dict _cells
    cdef readonly dict _cell_of
    cdef double _inverse_cell

    cpdef object _key(self, double x, double y)

    @cython.locals(old=object, cell=list)
    cpdef move(self, node_id)

    @cython.locals(cell=list)
    cpdef _file(self, node_id, key)

    @cython.locals(inv=cython.double, s=cython.double, cells=dict, best=cython.Py_ssize_t,
                   best_d2=cython.double, members=list, i=cython.Py_ssize_t, x=cython.double,
                   y=cython.double, z=cython.double, dx=cython.double, dy=cython.double,
                   dz=cython.double, d2=cython.double)
    cpdef Py_ssize_t within(self, double px, double py, double pz) except? -2
