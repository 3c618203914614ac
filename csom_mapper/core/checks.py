"""Small checks of plain values, shared by every layer that validates input."""

from __future__ import annotations

import math
from typing import Any, Final, TypeGuard

__all__ = ['MAX_COORDINATE', 'check_datum', 'check_frame', 'check_position', 'is_coordinate',
           'is_finite_number', 'is_int']

#: The largest |coordinate| (m) of a map position: 10,000 km, beyond any map around one
#: entrance (a fix on the far side of the Earth from the datum is no map either). It keeps
#: the grid arithmetic of the core finite: a cell index of 1e308 m is inf, and floor(inf)
#: raises.
MAX_COORDINATE: Final = 1e7


def is_int(v: object) -> TypeGuard[int]:
    """An int that is not a bool (JSON and YAML give bools where ints are expected)."""
    return isinstance(v, int) and not isinstance(v, bool)


def is_finite_number(v: object) -> TypeGuard[float]:
    """An int or float (not a bool) that is finite (typed float: an int is one to mypy).

    An int too large for a float (JSON allows 10**400) is not: it has no float value."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def is_coordinate(v: object) -> TypeGuard[float]:
    """A finite number within MAX_COORDINATE of 0: a usable map coordinate (m)."""
    return is_finite_number(v) and abs(v) <= MAX_COORDINATE


def check_datum(datum: Any) -> tuple[float, float, float] | None:
    """None, or (latitude deg, longitude deg, altitude m) as finite floats in range;
    ValueError saying what is wrong otherwise."""
    if datum is None:
        return None
    try:
        lat, lon, alt = (float(v) for v in datum)
    except (TypeError, ValueError):
        raise ValueError(f'datum must be None or (latitude, longitude, altitude), '
                         f'got {datum!r}') from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise ValueError(f'datum must be finite, got {datum!r}')
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f'datum latitude must be in [-90, 90] and longitude in [-180, 180], '
                         f'got {lat}, {lon}')
    return (lat, lon, alt)


def check_frame(frame: object) -> str:
    """A ROS frame id: a non-empty string; ValueError otherwise."""
    if not isinstance(frame, str) or not frame:
        raise ValueError(f'frame must be a non-empty string, got {frame!r}')
    return frame


def check_position(position: Any, what: str = 'position') -> tuple[float, float, float]:
    """Three finite floats within MAX_COORDINATE of the origin; ValueError naming `what`."""
    try:
        p = tuple(float(v) for v in position)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f'{what} must be 3 numbers, got {position!r}') from None
    if len(p) != 3 or not all(math.isfinite(v) and abs(v) <= MAX_COORDINATE for v in p):
        raise ValueError(f'{what} must be 3 finite numbers within {MAX_COORDINATE:g} m of the '
                         f'origin, got {position!r}')
    return (p[0], p[1], p[2])
