"""The report for responders: every reported victim, where it is, how to get there.

`victim_report(som)` is a JSON-ready dict: the map's frame and datum and, for each active or
confirmed victim (csom_mapper.core.victims: the ones a team should go to), by id: its state,
position in the map frame (m), WGS-84 latitude, longitude (degrees) and altitude (m) from the
datum (csom_mapper.core.geodesy: the map frame is local ENU around the datum; all three
None on a map without a datum, such as one made from odometry alone), mean confidence,
support, hits, first and last seen (header stamps, s), and the route from the entrance over
trusted edges (node ids, positions, length in m; None when there is none). `csom report`
writes it from a map file and the mapper's `csom/get_report` service answers it, so both
give the same report of the same map.

`write_report(report, out)` writes it three ways, atomically: `victims.csv` (one row a
victim, the route as node ids), `victims.geojson` (RFC 7946, WGS-84 lon/lat: a Point per
victim and a LineString per route, so it opens in any GIS; without a datum the features
have no geometry, as RFC 7946 allows) and `victims.md` (a table for people).
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.io import write_text_atomic

__all__ = ['REPORT_FILES', 'REPORT_SCHEMA', 'victim_report', 'write_report']

REPORT_SCHEMA: Final = 'csom_mapper/victim_report'
REPORT_VERSION: Final = 1
#: The files `write_report` writes, in order.
REPORT_FILES: Final = ('victims.csv', 'victims.geojson', 'victims.md')
_CSV_FIELDS: Final = ('id', 'state', 'x', 'y', 'z', 'lat', 'lon', 'alt', 'confidence',
                      'support', 'hits', 'first_seen', 'last_seen', 'route_length_m',
                      'route_node_ids')


def victim_report(som: ConstructiveSOM) -> dict[str, Any]:
    """The report of a map (see the module docstring)."""
    datum = som.datum
    frame = None if datum is None else EnuFrame(*datum)
    victims = []
    for i in som.shown_victims():
        node, record = som.node(i), som.victim(i)
        x, y, z = node.position
        lat, lon, alt = (None, None, None) if frame is None else frame.to_geodetic(x, y, z)
        path = som.route_to_victim(i)
        route = None if path is None else {
            'node_ids': path, 'path': [list(som.node(n).position) for n in path],
            'length_m': som.route_length(path)}
        victims.append({'id': i, 'state': record.state.value, 'position': [x, y, z],
                        'lat': lat, 'lon': lon, 'alt': alt, 'confidence': node.confidence,
                        'support': record.support, 'hits': node.hits,
                        'first_seen': record.first_seen, 'last_seen': record.last_seen,
                        'route': route})
    return {'schema': REPORT_SCHEMA, 'version': REPORT_VERSION, 'frame': som.frame,
            'datum': None if datum is None else list(datum), 'entrance': 0,
            'victims': victims}


def write_report(report: Mapping[str, Any], out: str | os.PathLike[str]) -> list[Path]:
    """victims.csv, victims.geojson and victims.md of a report in folder `out` (made if
    missing); their paths."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    texts = (report_csv(report), json.dumps(report_geojson(report), indent=1,
                                             allow_nan=False) + '\n', report_markdown(report))
    return [write_text_atomic(folder / name, text)
            for name, text in zip(REPORT_FILES, texts, strict=True)]


def report_csv(report: Mapping[str, Any]) -> str:
    """The report as CSV: a header row, then a row a victim (empty cells for None)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator='\n')
    writer.writerow(_CSV_FIELDS)
    for v in report['victims']:
        route = v['route']
        writer.writerow([
            v['id'], v['state'], *v['position'], *(_cell(v[k]) for k in ('lat', 'lon', 'alt')),
            v['confidence'], v['support'], v['hits'], _cell(v['first_seen']),
            _cell(v['last_seen']), '' if route is None else route['length_m'],
            '' if route is None else ' '.join(str(n) for n in route['node_ids'])])
    return buf.getvalue()


def _cell(value: object) -> object:
    return '' if value is None else value


def report_geojson(report: Mapping[str, Any]) -> dict[str, Any]:
    """The report as an RFC 7946 FeatureCollection (WGS-84 [lon, lat, alt])."""
    datum = report['datum']
    frame = None if datum is None else EnuFrame(*datum)
    features: list[dict[str, Any]] = []
    for v in report['victims']:
        point = None if v['lat'] is None else {'type': 'Point',
                                               'coordinates': [v['lon'], v['lat'], v['alt']]}
        properties = {k: v[k] for k in ('id', 'state', 'confidence', 'support', 'hits',
                                        'first_seen', 'last_seen')}
        x, y, z = v['position']
        route = v['route']
        properties.update(kind='victim', x=x, y=y, z=z,
                          route_length_m=None if route is None else route['length_m'])
        features.append({'type': 'Feature', 'id': v['id'], 'geometry': point,
                         'properties': properties})
        if route is None:
            continue
        line = None if frame is None else {'type': 'LineString', 'coordinates': [
            _lon_lat(frame.to_geodetic(*p)) for p in route['path']]}
        features.append({'type': 'Feature', 'geometry': line, 'properties': {
            'kind': 'route', 'victim': v['id'], 'length_m': route['length_m'],
            'node_ids': route['node_ids']}})
    return {'type': 'FeatureCollection', 'frame': report['frame'], 'datum': datum,
            'features': features}


def _lon_lat(lla: tuple[float, float, float]) -> list[float]:
    return [lla[1], lla[0], lla[2]]


def report_markdown(report: Mapping[str, Any]) -> str:
    """The report as Markdown: the datum, then a table with a row a victim."""
    datum = report['datum']
    where = ('no datum (the map has no GPS fix): positions in the map frame only'
             if datum is None else
             f'datum {datum[0]:.7f}, {datum[1]:.7f}, {datum[2]:.2f} m (WGS-84)')
    lines = ['# Victims', '',
             f'{len(report["victims"])} victim(s) to attend (active or confirmed); map frame '
             f'`{report["frame"]}`, {where}; routes from the entrance (node '
             f'{report["entrance"]}).', '',
             '| id | state | x, y, z (m) | lat, lon (deg) | alt (m) | confidence | support | '
             'first seen (s) | last seen (s) | route (m) | route nodes |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for v in report['victims']:
        x, y, z = v['position']
        route = v['route']
        lines.append(
            f'| {v["id"]} | {v["state"]} | {x:.2f}, {y:.2f}, {z:.2f} | '
            f'{_degrees(v["lat"])}, {_degrees(v["lon"])} | {_number(v["alt"], 2)} | '
            f'{v["confidence"]:.2f} | {v["support"]:.1f} | {_number(v["first_seen"], 2)} | '
            f'{_number(v["last_seen"], 2)} | '
            f'{"no route" if route is None else format(route["length_m"], ".2f")} | '
            f'{"" if route is None else " ".join(str(n) for n in route["node_ids"])} |')
    return '\n'.join(lines) + '\n'


def _degrees(value: float | None) -> str:
    return '-' if value is None else f'{value:.7f}'


def _number(value: float | None, digits: int) -> str:
    return '-' if value is None else f'{value:.{digits}f}'
