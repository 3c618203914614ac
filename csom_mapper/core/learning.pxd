# The C types of learning.py where Cython compiles it (setup.py): the Python code is the code.
# The Kohonen steps of the winner and its vicinity read the node store's columns (lists) into
# C doubles and call the compiled grid and index directly; the arithmetic is Python's (IEEE,
# in the same order).

import cython
from csom_mapper.core.evidence_grid cimport EvidenceGrid
from csom_mapper.core.node_store cimport NodeStore
from csom_mapper.core.spatial_index cimport GridIndex

cdef class Learner:
    cdef NodeStore _store
    cdef object _linker
    cdef object _lifecycle

    @cython.locals(xs=list, ys=list, zs=list, vx=cython.double, vy=cython.double,
                   nx=cython.double, ny=cython.double, vz=cython.double, grid=EvidenceGrid)
    cpdef _move_toward(self, Py_ssize_t v, double rate, double px, double py, double pz,
                       GridIndex index)

    @cython.locals(adjacency=list, kinds=list, fixed=list, xs=list, ys=list, zs=list,
                   index=GridIndex, least=cython.longlong, r2=cython.double, step=cython.double,
                   v=cython.Py_ssize_t, evidence=cython.longlong, vx=cython.double,
                   vy=cython.double, vz=cython.double, dx=cython.double, dy=cython.double,
                   dz=cython.double, h=cython.double, frontier=list, seen=set, following=list)
    cpdef _update_vicinity(self, Py_ssize_t w, kind, double wx, double wy, double wz,
                           double px, double py, double pz, double rate)
