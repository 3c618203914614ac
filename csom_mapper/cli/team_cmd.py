"""`csom team merge`: robots' map files merged into one team map (csom_mapper.core.team_merge).

    csom team merge runs/r1/map.json runs/r2/map.json --out runs/team
    csom team merge alpha=a.json bravo=b.json --datum 47.37,8.54,408 --out runs/team
    csom team merge --bag runs/team2 --out runs/team2_merged   # a team bag, robot by robot

Each MAP is a map file (`csom replay BAG` makes one of a bag), named ROBOT=MAP or by its
position (robot_1, robot_2, ...). Writes OUT/map.json (the team map: a map file like any
other, for `csom report`, `csom map plot`, a mapper's `map_file`) and OUT/team.json (each
robot's datum offset in the team frame, where its nodes went, who saw each victim, the robots
refused and why), and prints a summary. The team datum is --datum, else the first robot's.

`--bag BAG` takes a team's bag instead of map files (`csom simulate --robots N`): each robot
namespace in it (robot_1, robot_2, ...) is replayed as `csom replay BAG --namespace NS` does,
with the replay's defaults, into OUT/robots/NS/ (its map.json, replay.json, ...), and those
maps are merged, named by their namespaces.

Exit 0 merged; 1 a map file that cannot be read or an output that cannot be written; 2 bad
arguments or nothing to merge.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import open_bag
from csom_mapper.core.team_merge import RobotMap, TeamMergeError, merge_maps, shown_victims
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.io import write_atomic, write_text_atomic
from csom_mapper.formats.mapfile import encode_map, map_to_dict, read_map
from csom_mapper.pipeline.channels import bag_namespaces
from csom_mapper.pipeline.replay import ReplayConfig, ReplayError, replay, resolve_bag

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """`merge MAP [MAP ...] --out DIR [--datum LAT,LON,ALT]`."""
    parser.add_argument('action', choices=('merge',), help='merge: map files into a team map')
    parser.add_argument('maps', nargs='*', metavar='[ROBOT=]MAP',
                        help='map files (map.json), optionally named ROBOT=PATH')
    parser.add_argument('--bag', default=None, metavar='BAG',
                        help="instead of map files, a team's bag (or its csom simulate run "
                        'folder): every robot namespace in it replayed, then merged')
    parser.add_argument('--out', type=Path, required=True,
                        help='folder for map.json and team.json (made if missing)')
    parser.add_argument('--datum', default=None, metavar='LAT,LON,ALT',
                        help="the team datum (degrees, degrees, m); default the first robot's")


def _datum(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(','))
    except ValueError:
        raise TeamMergeError(f'--datum {text!r}: write LAT,LON,ALT (degrees, degrees, '
                             'metres)') from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)) or not -90.0 <= lat <= 90.0:
        raise TeamMergeError(f'--datum {text!r}: latitude in [-90, 90], all finite')
    return lat, lon, alt


def _replay_team_bag(bag: str, out: Path) -> list[str]:
    """Replay each robot namespace of a team bag into out/robots/NS; ROBOT=MAP items of the
    maps written. TeamMergeError when it holds no team, BagError / ReplayError as replay's."""
    path = resolve_bag(Path(bag))
    with open_bag(path) as reader:
        robots = bag_namespaces(sorted(reader.topics))
    if not robots:
        raise TeamMergeError(f'{bag}: no robot namespace in this bag (a team bag holds '
                             '/robot_1/gps/fix, /robot_2/gps/fix, ...: csom simulate --robots N)')
    items = []
    for ns in robots:
        where = out / 'robots' / ns
        result = replay(path, where, ReplayConfig(namespace=ns, figure=False))
        if result.status != 0:
            raise TeamMergeError(f'{bag}: the replay of {ns} is incomplete '
                                 f'({where / "replay.json"})')
        r = result.report
        print(f'{ns}: {r["nodes"]} nodes ({r["victims"]} victims), {r["edges"]} edges '
              f'from {r["read"]} messages')
        items.append(f'{ns}={where / "map.json"}')
    return items


def run(args: argparse.Namespace) -> int:
    """Merge, write, print; the exit codes are the module docstring's."""
    robots: list[RobotMap] = []
    try:
        datum = None if args.datum is None else _datum(args.datum)
        maps = list(args.maps)
        if args.bag is not None:
            if maps:
                raise TeamMergeError('give map files or --bag, not both')
            try:
                maps = _replay_team_bag(args.bag, args.out)
            except ReplayError as exc:
                raise TeamMergeError(f'--bag: {exc}') from None
            except (BagError, OSError) as exc:
                print(f'csom team: {exc}', file=sys.stderr)
                return 1
        elif not maps:
            raise TeamMergeError('nothing to merge: give map files or --bag')
        for k, item in enumerate(maps):
            name, sep, path = item.partition('=')
            if not sep:
                name, path = f'robot_{k + 1}', item
            if not name:
                raise TeamMergeError(f'{item!r}: an empty robot name')
            try:
                robots.append(RobotMap(name, read_map(path)))
            except (MapFileError, OSError) as exc:
                print(f'csom team: {exc}', file=sys.stderr)
                return 1
        team = merge_maps(robots, datum=datum)
    except TeamMergeError as exc:
        print(f'csom team: {exc}', file=sys.stderr)
        return 2
    doc: dict[str, Any] = {
        'datum': list(team.state.datum or ()),
        'robots': [{'robot': r.robot, 'offset': list(team.offsets[r.robot]),
                    'nodes': {str(a): b for a, b in sorted(team.node_map[r.robot].items())}}
                   for r in robots if r.robot in team.offsets],
        'refused': [{'robot': name, 'reason': why} for name, why in team.refused],
        'victims': {str(i): [s._asdict() for s in seen] for i, seen in team.sightings.items()},
    }
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        write_atomic(args.out / 'map.json', encode_map(map_to_dict(team.state)))
        write_text_atomic(args.out / 'team.json', json.dumps(doc, indent=1) + '\n')
    except OSError as exc:
        print(f'csom team: cannot write {args.out}: {exc}', file=sys.stderr)
        return 1
    for name, why in team.refused:
        print(f'csom team: robot {name} refused: {why}', file=sys.stderr)
    shown = shown_victims(team)
    print(f'team map: {len(team.offsets)} robots, {len(team.state.nodes)} nodes, '
          f'{len(team.state.edges)} edges, {len(shown)} victims reported '
          f'(seen by {", ".join(str(len(team.sightings[i])) for i in shown) or "-"} robots)')
    print(f'wrote {args.out / "map.json"} and {args.out / "team.json"}')
    return 0
