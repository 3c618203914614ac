"""The report for responders: who is listed, lat/lon from the datum, the three files, the CLI."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from test_msg_geodesy import DATUMS

from csom_mapper import ConstructiveSOM, CsomParams, NodeClass, Observation, save_som
from csom_mapper.cli import main
from csom_mapper.core.geodesy import WGS84_A, WGS84_E2
from csom_mapper.formats.report import REPORT_FILES, victim_report, write_report


def walk(datum: tuple[float, float, float] | None) -> ConstructiveSOM:
    """A 2 m walk east (waypoints 0-3), victims 4 (2, 1), 5 (0.5, -1.2), 6 (2, -1.4)."""
    som = ConstructiveSOM(CsomParams(), datum=datum)
    for k in range(21):
        som.observe(Observation(NodeClass.WAYPOINT, (0.1 * k, 0.0, 0.0), 0.9, stamp=0.1 * k))
    for j, xy in enumerate(((2.0, 1.0), (0.5, -1.2), (2.0, -1.4))):
        som.observe(Observation(NodeClass.VICTIM, (*xy, 0.3), 0.9, stamp=3.0 + j))
    return som


def _ecef(lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    """WGS-84 geodetic to ECEF, written out here apart from csom_mapper.core.geodesy."""
    p, q = math.radians(lat), math.radians(lon)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(p) ** 2)
    return ((n + alt) * math.cos(p) * math.cos(q), (n + alt) * math.cos(p) * math.sin(q),
            (n * (1.0 - WGS84_E2) + alt) * math.sin(p))


def _enu_to_ecef(datum: tuple[float, float, float],
                 enu: tuple[float, float, float]) -> tuple[float, float, float]:
    """The datum's ECEF plus the ENU offset turned by the datum's east, north, up axes."""
    p, q = math.radians(datum[0]), math.radians(datum[1])
    east = (-math.sin(q), math.cos(q), 0.0)
    north = (-math.sin(p) * math.cos(q), -math.sin(p) * math.sin(q), math.cos(p))
    up = (math.cos(p) * math.cos(q), math.cos(p) * math.sin(q), math.sin(p))
    origin = _ecef(*datum)
    e, n, u = enu
    x, y, z = (origin[k] + e * east[k] + n * north[k] + u * up[k] for k in range(3))
    return x, y, z


@pytest.mark.parametrize('datum', DATUMS)
def test_lat_lon_alt_are_the_map_position_on_the_ellipsoid(
        datum: tuple[float, float, float]) -> None:
    """Each victim's reported WGS-84 point is, in ECEF, the datum plus its map position in
    the datum's ENU axes (the geodesy tests' datums, from the equator to the poles)."""
    report = victim_report(walk(datum))
    assert report['datum'] == list(datum)
    for v in report['victims']:
        got = _ecef(v['lat'], v['lon'], v['alt'])
        want = _enu_to_ecef(datum, tuple(v['position']))
        assert math.dist(got, want) < 1e-6, (v, got, want)


def test_a_metre_north_is_a_metre_of_latitude() -> None:
    """First order at 46.5 N, 400 m up: 1 m north is 1 / (M + h) rad of latitude (M the
    meridian radius), 1 m east 1 / ((N + h) cos lat) rad of longitude (N the prime vertical)."""
    lat0, h = 46.5, 400.0
    s = math.sin(math.radians(lat0))
    meridian = WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s) ** 1.5
    prime = WGS84_A / math.sqrt(1 - WGS84_E2 * s * s)
    v = victim_report(walk((lat0, 6.5, h)))['victims'][0]
    assert v['id'] == 4 and v['position'] == pytest.approx([2.0, 1.0, 0.3])
    assert v['lat'] - lat0 == pytest.approx(math.degrees(1.0 / (meridian + h)), rel=1e-6)
    assert v['lon'] - 6.5 == pytest.approx(
        math.degrees(2.0 / ((prime + h) * math.cos(math.radians(lat0)))), rel=1e-6)
    assert v['alt'] == pytest.approx(400.3, abs=1e-6)


def test_only_active_and_confirmed_victims_with_their_routes() -> None:
    """A discarded victim is left out, a confirmed one stays; each has its route from the
    entrance over the map's trusted edges, and its stamps and support."""
    som = walk((46.5, 6.5, 400.0))
    assert som.victim_command(5, 'discard') and som.victim_command(6, 'confirm')
    report = victim_report(som)
    assert [(v['id'], v['state']) for v in report['victims']] == [(4, 'active'),
                                                                  (6, 'confirmed')]
    v4 = report['victims'][0]
    path = som.route_to_victim(4)
    assert path is not None and v4['route']['node_ids'] == path and path[0] == 0
    assert v4['route']['length_m'] == pytest.approx(som.route_length(path))
    assert v4['route']['path'][0] == [0.0, 0.0, 0.0]
    assert (v4['first_seen'], v4['last_seen'], v4['support']) == (3.0, 3.0, 0.9)
    assert report['victims'][1]['support'] == som.params.victim_support_max
    json.dumps(report, allow_nan=False)  # the service sends it as JSON


def test_the_three_files_say_the_same(tmp_path: Path) -> None:
    """CSV rows, GeoJSON points ([lon, lat, alt]) and routes, Markdown rows: one per victim."""
    report = victim_report(walk((46.5, 6.5, 400.0)))
    paths = write_report(report, tmp_path / 'out')
    assert [p.name for p in paths] == list(REPORT_FILES)
    with paths[0].open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r['id']) for r in rows] == [v['id'] for v in report['victims']]
    for row, v in zip(rows, report['victims'], strict=True):
        assert (float(row['lat']), float(row['lon'])) == (v['lat'], v['lon'])
        assert row['route_node_ids'] == ' '.join(str(n) for n in v['route']['node_ids'])
    geo = json.loads(paths[1].read_text())
    points = [f for f in geo['features'] if f['geometry']['type'] == 'Point']
    routes = [f for f in geo['features'] if f['geometry']['type'] == 'LineString']
    assert [f['geometry']['coordinates'] for f in points] == [
        [v['lon'], v['lat'], v['alt']] for v in report['victims']]
    assert [f['properties']['victim'] for f in routes] == [4, 5, 6]
    assert routes[0]['geometry']['coordinates'][0] == pytest.approx([6.5, 46.5, 400.0])
    assert routes[0]['geometry']['coordinates'][-1] == pytest.approx(
        points[0]['geometry']['coordinates'])
    md = paths[2].read_text().splitlines()
    assert sum(1 for line in md if line.startswith('| 4 | active | 2.00, 1.00, 0.30')) == 1
    assert len([line for line in md if line.startswith('| ')]) == 1 + 3  # header + victims


def test_a_map_without_a_datum_has_no_lat_lon(tmp_path: Path) -> None:
    """An odometry map: lat, lon, alt None, empty CSV cells, features without geometry."""
    report = victim_report(walk(None))
    assert report['datum'] is None
    assert all(v['lat'] is v['lon'] is v['alt'] is None for v in report['victims'])
    csv_path, geo_path, md_path = write_report(report, tmp_path)
    assert csv_path.read_text().splitlines()[1].startswith('4,active,2.0,1.0,0.3,,,,')
    assert all(f['geometry'] is None for f in json.loads(geo_path.read_text())['features'])
    assert 'no datum' in md_path.read_text()


def test_csom_report_writes_a_map_files_report(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """`csom report MAP --out DIR`: the three files, the JSON with --json; a bad file exit 1."""
    save_som(walk((46.5, 6.5, 400.0)), tmp_path / 'map.json')
    assert main(['report', str(tmp_path / 'map.json'), '--out', str(tmp_path / 'r'),
                 '--json']) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith('3 victim(s) to attend: ')
    assert [v['id'] for v in json.loads(out[-1])['victims']] == [4, 5, 6]
    assert sorted(p.name for p in (tmp_path / 'r').iterdir()) == sorted(REPORT_FILES)
    (tmp_path / 'bad.json').write_text('{"schema": "other"}')
    assert main(['report', str(tmp_path / 'bad.json'), '--out', str(tmp_path / 'x')]) == 1
    assert 'not a csom_mapper map file' in capsys.readouterr().err
