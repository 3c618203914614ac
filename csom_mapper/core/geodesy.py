"""Exact WGS-84 conversions: geodetic (lat, lon, alt) <-> ECEF <-> local ENU around a datum.

Degrees and metres everywhere. Geodetic -> ECEF is the textbook closed form; ECEF ->
geodetic is Heikkinen's exact closed form (1982, as given by Zhu 1993) followed by two
fixed-point steps on the latitude, which brings it to well under a micrometre for any point from
the centre of the Earth to GEO altitudes. ENU is the usual rotation of ECEF differences
about the datum (east, north, up). Pure `math`, no numpy: one call costs a few microseconds,
which is what the per-fix path of the mapper needs.
"""

from __future__ import annotations

import math
from typing import Final, NamedTuple

__all__ = [
    'WGS84_A',
    'WGS84_B',
    'WGS84_E2',
    'WGS84_F',
    'Datum',
    'EnuFrame',
    'ecef_to_enu',
    'ecef_to_geodetic',
    'enu_to_ecef',
    'enu_to_geodetic',
    'geodetic_to_ecef',
    'geodetic_to_enu',
]

WGS84_A: Final = 6378137.0
"""Semi-major axis (m)."""
WGS84_F: Final = 1.0 / 298.257223563
"""Flattening."""
WGS84_B: Final = WGS84_A * (1.0 - WGS84_F)
"""Semi-minor axis (m)."""
WGS84_E2: Final = WGS84_F * (2.0 - WGS84_F)
"""First eccentricity squared."""
_SECOND_ECCENTRICITY_SQUARED: Final = WGS84_E2 / (1.0 - WGS84_E2)
_A_SQUARED: Final = WGS84_A * WGS84_A
_B_SQUARED: Final = WGS84_B * WGS84_B


class Datum(NamedTuple):
    """The origin of a local ENU frame: geodetic latitude, longitude (degrees), altitude (m)."""

    lat: float
    lon: float
    alt: float


def geodetic_to_ecef(lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    """WGS-84 geodetic (degrees, degrees, metres above the ellipsoid) to ECEF (x, y, z) metres."""
    phi = math.radians(lat)
    lam = math.radians(lon)
    sin_phi = math.sin(phi)
    cos_phi = math.cos(phi)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sin_phi * sin_phi)
    r = (n + alt) * cos_phi
    return (r * math.cos(lam), r * math.sin(lam), (n * (1.0 - WGS84_E2) + alt) * sin_phi)


def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """ECEF (x, y, z) metres to WGS-84 geodetic (lat, lon degrees, alt metres); exact.

    Heikkinen's closed form, then two fixed-point steps on the latitude. At the poles (x = y = 0)
    the longitude is 0 by convention.
    """
    p2 = x * x + y * y
    p = math.sqrt(p2)
    lon = math.atan2(y, x)
    if p < 1e-9:
        # On the polar axis: latitude is +/-90, altitude is |z| - b.
        lat = math.copysign(math.pi / 2.0, z) if z != 0.0 else math.pi / 2.0
        return (math.degrees(lat), math.degrees(lon), abs(z) - WGS84_B)
    z2 = z * z
    f = 54.0 * _B_SQUARED * z2
    g = p2 + (1.0 - WGS84_E2) * z2 - WGS84_E2 * (_A_SQUARED - _B_SQUARED)
    c = WGS84_E2 * WGS84_E2 * f * p2 / (g * g * g)
    s = (1.0 + c + math.sqrt(c * c + 2.0 * c)) ** (1.0 / 3.0)
    k = s + 1.0 + 1.0 / s
    pp = f / (3.0 * k * k * g * g)
    q = math.sqrt(1.0 + 2.0 * WGS84_E2 * WGS84_E2 * pp)
    r0 = -(pp * WGS84_E2 * p) / (1.0 + q) + math.sqrt(
        max(
            0.0,
            0.5 * _A_SQUARED * (1.0 + 1.0 / q)
            - pp * (1.0 - WGS84_E2) * z2 / (q * (1.0 + q))
            - 0.5 * pp * p2,
        )
    )
    t = p - WGS84_E2 * r0
    v = math.sqrt(t * t + (1.0 - WGS84_E2) * z2)
    z0 = _B_SQUARED * z / (WGS84_A * v)
    phi = math.atan2(z + _SECOND_ECCENTRICITY_SQUARED * z0, p)
    # Two fixed-point steps on phi polish the last bits of the closed form (near poles, far out).
    for _ in range(2):
        sin_phi = math.sin(phi)
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sin_phi * sin_phi)
        phi = math.atan2(z + n * WGS84_E2 * sin_phi, p)
    sin_phi = math.sin(phi)
    cos_phi = math.cos(phi)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sin_phi * sin_phi)
    # Altitude: the projection onto the ellipsoid normal, well conditioned at any latitude
    # (Heikkinen's own u * (1 - b^2 / (a v)) is less exact near the poles).
    alt = p * cos_phi + z * sin_phi - n * (1.0 - WGS84_E2 * sin_phi * sin_phi)
    return (math.degrees(phi), math.degrees(lon), alt)


class EnuFrame:
    """A local East-North-Up frame around a datum, with its rotation computed once.

    `to_enu` / `to_geodetic` are the per-fix calls of the mapper; the module functions
    `geodetic_to_enu` / `enu_to_geodetic` build one of these per call.
    """

    __slots__ = ('_cos_lat', '_cos_lon', '_origin_x', '_origin_y', '_origin_z', '_sin_lat',
                 '_sin_lon', 'datum')

    def __init__(self, lat0: float, lon0: float, alt0: float = 0.0) -> None:
        for name, value in (('lat0', lat0), ('lon0', lon0), ('alt0', alt0)):
            if not math.isfinite(value):
                raise ValueError(f'datum {name} must be finite, got {value}')
        if not -90.0 <= lat0 <= 90.0:
            raise ValueError(f'datum latitude must be in [-90, 90] degrees, got {lat0}')
        self.datum = Datum(float(lat0), float(lon0), float(alt0))
        phi = math.radians(lat0)
        lam = math.radians(lon0)
        self._sin_lat = math.sin(phi)
        self._cos_lat = math.cos(phi)
        self._sin_lon = math.sin(lam)
        self._cos_lon = math.cos(lam)
        self._origin_x, self._origin_y, self._origin_z = geodetic_to_ecef(lat0, lon0, alt0)

    def __repr__(self) -> str:
        d = self.datum
        return f'EnuFrame(lat0={d.lat!r}, lon0={d.lon!r}, alt0={d.alt!r})'

    def ecef_to_enu(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """ECEF metres to (east, north, up) metres in this frame."""
        dx = x - self._origin_x
        dy = y - self._origin_y
        dz = z - self._origin_z
        sp, cp, sl, cl = self._sin_lat, self._cos_lat, self._sin_lon, self._cos_lon
        e = -sl * dx + cl * dy
        n = -sp * cl * dx - sp * sl * dy + cp * dz
        u = cp * cl * dx + cp * sl * dy + sp * dz
        return (e, n, u)

    def enu_to_ecef(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        """(east, north, up) metres in this frame to ECEF metres."""
        sp, cp, sl, cl = self._sin_lat, self._cos_lat, self._sin_lon, self._cos_lon
        x = -sl * e - sp * cl * n + cp * cl * u + self._origin_x
        y = cl * e - sp * sl * n + cp * sl * u + self._origin_y
        z = cp * n + sp * u + self._origin_z
        return (x, y, z)

    def to_enu(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """Geodetic (degrees, degrees, metres) to (east, north, up) metres in this frame."""
        return self.ecef_to_enu(*geodetic_to_ecef(lat, lon, alt))

    def to_geodetic(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        """(east, north, up) metres in this frame to geodetic (lat, lon degrees, alt metres)."""
        return ecef_to_geodetic(*self.enu_to_ecef(e, n, u))


def ecef_to_enu(
    x: float, y: float, z: float, lat0: float, lon0: float, alt0: float
) -> tuple[float, float, float]:
    """ECEF metres to local (east, north, up) metres around the datum (lat0, lon0, alt0)."""
    return EnuFrame(lat0, lon0, alt0).ecef_to_enu(x, y, z)


def enu_to_ecef(
    e: float, n: float, u: float, lat0: float, lon0: float, alt0: float
) -> tuple[float, float, float]:
    """Local (east, north, up) metres around the datum (lat0, lon0, alt0) to ECEF metres."""
    return EnuFrame(lat0, lon0, alt0).enu_to_ecef(e, n, u)


def geodetic_to_enu(
    lat: float, lon: float, alt: float, lat0: float, lon0: float, alt0: float
) -> tuple[float, float, float]:
    """Geodetic (degrees, degrees, metres) to local (east, north, up) metres around a datum."""
    return EnuFrame(lat0, lon0, alt0).to_enu(lat, lon, alt)


def enu_to_geodetic(
    e: float, n: float, u: float, lat0: float, lon0: float, alt0: float
) -> tuple[float, float, float]:
    """Local (east, north, up) metres around a datum to geodetic (lat, lon degrees, alt m)."""
    return EnuFrame(lat0, lon0, alt0).to_geodetic(e, n, u)
