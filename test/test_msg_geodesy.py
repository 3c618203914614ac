"""WGS-84 geodetic <-> ECEF <-> ENU: known values and round trips below a millimetre."""

from __future__ import annotations

import math
import random

import pytest

from csom_mapper.core.geodesy import (
    WGS84_A,
    WGS84_B,
    EnuFrame,
    ecef_to_geodetic,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
)

DATUMS = [
    (0.0, 0.0, 0.0),
    (29.646891, -82.346746, 12.0),  # the real GPS bags' campus
    (48.137, 11.575, 520.0),
    (-33.8688, 151.2093, 58.0),
    (69.6492, 18.9553, 10.0),  # Tromso
    (78.2232, 15.6267, 0.0),  # Longyearbyen
    (89.9, 45.0, 2800.0),  # next to the pole
    (-89.5, -120.0, 2835.0),
]


@pytest.mark.parametrize(
    ('lla', 'xyz'),
    [
        ((0.0, 0.0, 0.0), (WGS84_A, 0.0, 0.0)),
        ((0.0, 90.0, 0.0), (0.0, WGS84_A, 0.0)),
        ((0.0, 180.0, 100.0), (-(WGS84_A + 100.0), 0.0, 0.0)),
        ((90.0, 0.0, 0.0), (0.0, 0.0, WGS84_B)),
        ((-90.0, 0.0, -10.0), (0.0, 0.0, -(WGS84_B - 10.0))),
        # At 45 N 45 E: x = y = N / 2, z = N (1 - e^2) sin 45, with N = a / sqrt(1 - e^2 / 2).
        ((45.0, 45.0, 0.0), (3194419.145061, 3194419.145061, 4487348.408866)),
    ],
)
def test_known_ecef_values(lla: tuple[float, float, float], xyz: tuple[float, float, float]):
    """geodetic_to_ecef matches known ECEF coordinates, and ecef_to_geodetic inverts them."""
    got = geodetic_to_ecef(*lla)
    assert math.dist(got, xyz) < 1e-5
    lat, lon, alt = ecef_to_geodetic(*xyz)
    assert lat == pytest.approx(lla[0], abs=1e-11)
    assert alt == pytest.approx(lla[2], abs=1e-6)
    if abs(lla[0]) < 90.0:
        assert math.remainder(lon - lla[1], 360.0) == pytest.approx(0.0, abs=1e-11)


def test_ecef_round_trip_everywhere():
    """ECEF -> geodetic -> ECEF is exact to far below a millimetre over the whole globe."""
    rng = random.Random(3)
    for _ in range(3000):
        lla = (rng.uniform(-90, 90), rng.uniform(-180, 180), rng.uniform(-500.0, 20000.0))
        xyz = geodetic_to_ecef(*lla)
        back = geodetic_to_ecef(*ecef_to_geodetic(*xyz))
        assert math.dist(xyz, back) < 1e-6


@pytest.mark.parametrize('datum', DATUMS)
def test_enu_round_trip_within_1km(datum: tuple[float, float, float]):
    """ENU -> geodetic -> ENU returns within 1 mm for points up to 1 km from the datum."""
    rng = random.Random(hash(datum) & 0xFFFF)
    frame = EnuFrame(*datum)
    worst = 0.0
    for _ in range(300):
        enu = (rng.uniform(-1000, 1000), rng.uniform(-1000, 1000), rng.uniform(-50, 50))
        lla = enu_to_geodetic(*enu, *datum)
        back = geodetic_to_enu(*lla, *datum)
        worst = max(worst, math.dist(enu, back))
        assert frame.to_enu(*lla) == pytest.approx(back, abs=1e-9)
    assert worst < 1e-3
    assert worst < 1e-6  # in fact far better


@pytest.mark.parametrize('datum', DATUMS[:6])
def test_enu_axes_point_east_north_up(datum: tuple[float, float, float]):
    """A small step north raises n, east raises e, up raises u; the datum maps to 0."""
    lat0, lon0, alt0 = datum
    assert geodetic_to_enu(lat0, lon0, alt0, *datum) == pytest.approx((0, 0, 0), abs=1e-9)
    e, n, u = geodetic_to_enu(lat0 + 1e-5, lon0, alt0, *datum)
    assert n == pytest.approx(1.1, rel=0.02) and abs(e) < 1e-6
    e, n, u = geodetic_to_enu(lat0, lon0 + 1e-5, alt0, *datum)
    assert e > 0 and abs(n) < 1e-3
    e, n, u = geodetic_to_enu(lat0, lon0, alt0 + 7.0, *datum)
    assert (e, n, u) == pytest.approx((0, 0, 7.0), abs=1e-6)


def test_datum_is_validated():
    """A datum outside the globe or NaN is refused."""
    with pytest.raises(ValueError, match='latitude'):
        EnuFrame(91.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='finite'):
        EnuFrame(float('nan'), 0.0, 0.0)
