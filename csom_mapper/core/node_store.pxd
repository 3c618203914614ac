# The C layout of node_store.py's NodeStore where Cython compiles it (setup.py): the Python
# code is the code. Its attributes are fields the compiled learning step reads directly (the
# columns as lists, the rest as Python objects, the same values as in Python).

cdef class NodeStore:
    cdef public list kinds
    cdef public list xs
    cdef public list ys
    cdef public list zs
    cdef public list hits
    cdef public list confidences
    cdef public list fixed
    cdef public list adjacency
    cdef public list trail
    cdef public object _nodes_cache
    cdef public object datum
    cdef public object edge_count
    cdef public object frame
    cdef public object grid
    cdef public object ignored_low_confidence
    cdef public object indexes
    cdef public object inserted
    cdef public object last_position
    cdef public object last_waypoint
    cdef public object observations
    cdef public object params
    cdef public object refuted_edges
    cdef public object updated
    cdef public object version
    cdef public object victim_frame
    cdef public object victims
