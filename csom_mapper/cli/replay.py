"""`csom replay BAG [--out DIR]`: the command line of `csom_mapper.pipeline.replay` (a rosbag2
bag straight into the CSOM, no DDS; what it writes and checks is said there).

    csom replay runs/paper0/bag --out runs/paper0/replay
    csom replay runs/paper0         # into runs/replay/paper0
    csom replay runs/rec1 --datum-from runs/launch/map.json   # the live map's datum
    csom replay runs/team2 --namespace robot_2     # one robot of a team's bag

Without --out the outputs go to runs/replay/NAME, NAME the bag folder's name (for a csom
simulate run, or its bag/ subfolder, the run's name): never into the bag, which may be
read-only shared data.

`--datum-from MAP` takes the datum a map file was built with (the live mapper's first fix),
for a bag that does not start with the fix the live mapper started from.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from csom_mapper.bags.errors import BagError
from csom_mapper.core.param_spec import ParamSpec
from csom_mapper.core.params import CsomParams
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.mapfile import read_map
from csom_mapper.pipeline.channels import check_namespace
from csom_mapper.pipeline.replay import (
    FIGURE_FILE,
    REPORT_FILE,
    ReplayConfig,
    ReplayError,
    ReplayResult,
    read_params_file,
    replay,
)
from csom_mapper.pipeline.settings import check_settings, settings_of
from msg_defs import contract

# How a session setting that is a list is given on the command line.
_LISTS: dict[str, tuple[int | str, str | tuple[str, ...]]] = {
    'ir_topics': ('+', 'TOPIC'), 'datum': (3, ('LAT', 'LON', 'ALT')), 'ir_angles': ('+', 'RAD')}
# The bag folder of a `csom simulate` run (pipeline.simulate.BAG_DIR, not imported here:
# that module loads the simulator).
_RUN_BAG = 'bag'
# Where replay's default is not the node's default value (csom_mapper.pipeline.replay).
_DEFAULT_TEXT = {'free_space_from': "'ir' when the bag has every IR topic, else 'pose'",
                 'datum': 'the first valid fix'}


def _checked(spec: ParamSpec) -> Any:
    """An argparse type: the text as the setting's type, checked by its spec."""
    def parse(text: str) -> Any:
        try:
            return spec.check(spec.type(text))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return parse


def _add_setting(parser: argparse.ArgumentParser, spec: ParamSpec) -> None:
    """--NAME for a session setting: its type, choices and help from the spec."""
    flag = '--' + spec.name.replace('_', '-')
    default = _DEFAULT_TEXT.get(spec.name, _text(spec.default))
    text = f'{spec.description} (default: {default})'
    if spec.type is bool:
        parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=None,
                            help=text)
    elif spec.type is list:
        nargs, metavar = _LISTS[spec.name]
        parser.add_argument(flag, nargs=nargs, type=spec.item or str, metavar=metavar,
                            help=text)
    elif spec.choices:
        parser.add_argument(flag, choices=spec.choices, help=text)
    else:
        parser.add_argument(flag, type=_checked(spec), metavar=spec.type.__name__.upper(),
                            help=text)


def _text(value: Any) -> str:
    """A default as the command line writes it."""
    if isinstance(value, bool):
        return 'on' if value else 'off'
    if isinstance(value, tuple):
        return ' '.join(str(v) for v in value)
    return repr(value) if isinstance(value, str) else str(value)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `csom replay`; the settings' defaults are the mapper node's parameters."""
    parser.add_argument('bag', help='rosbag2 folder, .db3/.mcap file, or a csom simulate run')
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (map.json, map.geojson, map.png, replay.json); '
                        "default runs/replay/NAME, NAME the bag's folder (a csom simulate "
                        "run's own name for its bag/)")
    parser.add_argument('--params', metavar='FILE',
                        help='ROS 2 parameter YAML of mapper_node (e.g. config/mapper.yaml)')
    for spec in settings_of('session'):
        _add_setting(parser, spec)
    mode = CsomParams.spec('victim_position_mode')
    parser.add_argument('--victim-mode', choices=mode.choices,
                        help=f'{mode.description} (default: {mode.default!r})')
    parser.add_argument('--namespace', default=None, metavar='NS',
                        help="a team bag's robot (csom simulate --robots N): read its topics "
                        "under /NS/ (e.g. robot_2: /robot_2/gps/fix, /robot_2/ir/front_0, "
                        '...); the --*-topic options are taken as they are')
    parser.add_argument('--gps-topic', help=f'NavSatFix topic (default /{contract.GPS_FIX.name};'
                        ' auto-detected when absent and the bag has exactly one)')
    parser.add_argument('--odom-topic', help=f'Odometry topic (default /{contract.ODOMETRY.name})')
    parser.add_argument('--pose-topic', help=f'PoseStamped topic (default /{contract.POSE.name})')
    parser.add_argument('--imu-topic', help=f'Imu topic (default /{contract.IMU.name})')
    parser.add_argument('--detections-topic',
                        help='PointCloud2 or Detection3DArray detections (default '
                        f'/{contract.DETECTIONS.name})')
    parser.add_argument('--camera-info-topic',
                        help=f'CameraInfo of the detections camera, for negative evidence '
                        f'(default /{contract.CAMERA_INFO.name})')
    parser.add_argument('--datum-from', metavar='MAP', type=Path, default=None,
                        help="the datum of this map file (e.g. the live mapper's map.json) "
                        'instead of --datum or the first fix')
    parser.add_argument('--allow-partial', action='store_true',
                        help='map what was read even when the bag yields fewer messages than '
                        'it lists (exit 0)')
    parser.add_argument('--no-figure', dest='figure', action='store_false',
                        help=f'do not draw {FIGURE_FILE}')


def config_from_args(args: argparse.Namespace) -> ReplayConfig:
    """ReplayConfig: defaults, then --params, then the options given (ReplayError if bad)."""
    config = ReplayConfig(allow_partial=args.allow_partial, figure=args.figure)
    settings = read_params_file(args.params, config) if args.params else {}
    if args.victim_mode is not None:
        config.params['victim_position_mode'] = args.victim_mode
    given = {s.name: getattr(args, s.name) for s in settings_of('session')
             if getattr(args, s.name) is not None}
    try:
        given = check_settings(given)
    except ValueError as exc:
        raise ReplayError(str(exc)) from None
    config.sources.update(dict.fromkeys(given, 'option'))
    if 'ir_topics' in given:
        config.ir_topics_given = True
    if args.datum_from is not None:
        if 'datum' in given:
            raise ReplayError('give --datum or --datum-from, not both')
        try:
            given.update(check_settings({'datum': datum_of_map(args.datum_from)}))
        except ValueError as exc:
            raise ReplayError(str(exc)) from None
        config.sources['datum'] = f'map file {args.datum_from}'
    config.apply_settings({**settings, **given})  # the file's, the options over them
    for channel, name in (('gps', 'gps_topic'), ('odometry', 'odom_topic'),
                          ('pose', 'pose_topic'), ('imu', 'imu_topic'),
                          ('detections', 'detections_topic'),
                          ('camera_info', 'camera_info_topic')):
        value = getattr(args, name)
        if value:
            config.topics[channel] = value
    if args.namespace is not None:
        try:
            config.namespace = check_namespace(args.namespace)
        except ValueError as exc:
            raise ReplayError(f'--namespace: {exc}') from None
    if len(set(config.ir_topics)) != len(config.ir_topics):
        raise ReplayError(f'IR topics must be distinct: {list(config.ir_topics)}')
    return config


def datum_of_map(path: Path) -> tuple[float, float, float]:
    """The datum a map file was built with; ReplayError when it is unreadable or has none."""
    try:
        datum = read_map(path).datum
    except (MapFileError, OSError) as exc:
        raise ReplayError(f'--datum-from: {exc}') from None
    if datum is None:
        raise ReplayError(f'--datum-from: {path} has no datum (its mapper saw no fix)')
    return datum


def _print_result(result: ReplayResult, out: Path) -> None:
    r = result.report
    print(f'{r["bag"]}: {r["storage"]}, ROS 2 {r["ros_distro"]} ({r["distro_source"]}), '
          f'{r["duration_s"]:.1f} s, read {r["read"]} of {r["listed"]} listed messages')
    inputs = '; '.join(f'{ch} {", ".join(ts)}' for ch, ts in r['inputs'].items()) or 'none'
    print(f'  inputs: {inputs}')
    print(f'  free space from {r["free_space_from"]} ({r["free_space_from_reason"]})')
    print(f'  used: {r["used"] or "nothing"}; rejected: {r["rejected"] or "none"}'
          + (f'; {r["clamped_ranges"]} ranges clamped' if r['clamped_ranges'] else ''))
    for text in [*r['odometry_choices'], *r.get('imu_choices', [])]:
        print(f'  {text}')
    if r['odometry']:
        counts = {k: v for k, v in r['odometry'].items()
                  if k not in ('setting', 'fields', 'decided')}
        print(f'  odometry: fields {r["odometry"]["fields"]} ({r["odometry"]["setting"]}), '
              f'messages {counts}')
    if r.get('heading'):
        print(f'  magnetometer headings: {r["heading"]["accepted"]} fused, '
              f'{r["heading"]["rejected"]} gated out')
    if r.get('walls'):
        w = r['walls']
        axis = 'not learnt' if w['axis_deg'] is None else f"axes at {w['axis_deg']} deg"
        print(f"  wall headings: {w['walls']} walls seen, {w['accepted']} fused, "
              f"{w['rejected']} gated out ({axis})")
    print(f'  map: {r["nodes"]} nodes ({r["waypoints"]} waypoints, {r["victims"]} victims, '
          f'{r["reachable_victims"]} reachable), {r["edges"]} edges ({r["trusted_edges"]} '
          'trusted)')
    speed = (f', {r["msgs_per_s"]:,.0f} msgs/s, {r["x_real_time"]:,.0f}x real time'
             if r['msgs_per_s'] else '')
    files = ', '.join(str(out / f) for f in [*r['outputs'], REPORT_FILE])
    print(f'  {r["wall_seconds"]:.2f} s wall{speed}; wrote {files}')


def default_out(bag: str | Path, namespace: str | None = None) -> Path:
    """--out when it is not given: runs/replay/NAME (module docstring); never in the bag."""
    path = Path(bag)
    if path.suffix in ('.mcap', '.db3'):
        path = path.parent
    if path.name == _RUN_BAG and path.parent.name:
        path = path.parent
    name = path.resolve().name or 'bag'
    return Path('runs') / 'replay' / (f'{name}_{namespace.strip("/").replace("/", "_")}'
                                      if namespace else name)


def run(args: argparse.Namespace) -> int:
    """Run `csom replay`: 0 done, 1 the bag is unreadable or incomplete, 2 bad options."""
    try:
        config = config_from_args(args)
    except ReplayError as exc:
        print(f'csom replay: error: {exc}', file=sys.stderr)
        return 2
    out = args.out if args.out is not None else default_out(args.bag, args.namespace)
    # The reader's warnings are printed here (and kept in replay.json): not twice.
    logging.getLogger('csom_mapper.bags.reader').addHandler(logging.NullHandler())
    try:
        result = replay(args.bag, out, config, log=sys.stderr)
    except ReplayError as exc:
        print(f'csom replay: error: {exc}', file=sys.stderr)
        return 2
    except (BagError, OSError) as exc:
        print(f'csom replay: error: {exc}', file=sys.stderr)
        return 1
    _print_result(result, out)
    return result.status


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m csom_mapper.cli.replay ...`, the same as `csom replay ...`."""
    parser = argparse.ArgumentParser(prog='csom replay', description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
