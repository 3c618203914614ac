# The math functions the compiled core takes from C (cimported as `math` by the core's .pxd
# files, so `math.floor(x)` in the Python source is C there): each gives what CPython's does.
# floor and ceil are exact, as integers: the truncation of x, one less (more) below (above) a
# non-integer x, for |x| < 2**63 (the modules' range checks guarantee it), without a libm
# call; sqrt is IEEE's, correctly rounded, as math.sqrt is. hypot is not here: libm's rounds
# differently from CPython's, so math.hypot stays the interpreter's.

cdef extern from *:
    """
    #include <math.h>
    static inline long long csom_floor(double x) {
        long long t = (long long)x;
        return t - (x < (double)t);
    }
    static inline long long csom_ceil(double x) {
        long long t = (long long)x;
        return t + (x > (double)t);
    }
    """
    long long floor "csom_floor" (double x) noexcept nogil
    long long ceil "csom_ceil" (double x) noexcept nogil
    double sqrt(double x) noexcept nogil
