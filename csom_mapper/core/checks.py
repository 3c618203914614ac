"""Small checks of plain values, shared by every layer that validates input."""

from __future__ import annotations

import math
from typing import Any, TypeGuard

__all__ = ['check_datum', 'is_finite_number', 'is_int']


def is_int(v: object) -> TypeGuard[int]:
    """An int that is not a bool (JSON and YAML give bools where ints are expected)."""
    return isinstance(v, int) and not isinstance(v, bool)


def is_finite_number(v: object) -> TypeGuard[float]:
    """An int or float (not a bool) that is finite (typed float: an int is one to mypy)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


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
