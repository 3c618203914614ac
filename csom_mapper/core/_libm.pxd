# The math functions the compiled core takes from C (cimported as `math` by evidence_grid.pxd,
# so `math.floor(x)` in the Python source is C here): each rounds as CPython's does. floor and
# ceil are exact and return the integer (the module stores each in a C integer, its range
# checks guarantee that it fits); sqrt is IEEE's, correctly rounded, as math.sqrt is. hypot is
# not here: libm's rounds differently from CPython's, so math.hypot stays the interpreter's.

cdef extern from *:
    """
    #include <math.h>
    static inline long long csom_floor(double x) { return (long long)floor(x); }
    static inline long long csom_ceil(double x) { return (long long)ceil(x); }
    """
    long long floor "csom_floor" (double x) noexcept nogil
    long long ceil "csom_ceil" (double x) noexcept nogil
    double sqrt(double x) noexcept nogil
