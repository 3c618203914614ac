"""`csom replay BAG --out DIR`: the command line of `csom_mapper.pipeline.replay` (a rosbag2
bag straight into the CSOM, no DDS; what it writes and checks is said there).

    csom replay runs/paper0/bag --out runs/paper0/replay
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from csom_mapper.bags.errors import BagError
from csom_mapper.pipeline.replay import (
    FIGURE_FILE,
    REPORT_FILE,
    ReplayConfig,
    ReplayError,
    ReplayResult,
    load_params_file,
    replay,
)
from msg_defs import contract


def _float_in(low: float, high: float) -> Callable[[str], float]:
    def parse(text: str) -> float:
        value = float(text)
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f'must be in [{low:g}, {high:g}], got {text!r}')
        return value
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `csom replay`; defaults are the mapper node's parameters."""
    parser.add_argument('bag', help='rosbag2 folder, .db3/.mcap file, or a csom simulate run')
    parser.add_argument('--out', required=True, help='output folder (map.json, map.geojson, '
                        'map.png, replay.json)')
    parser.add_argument('--params', metavar='FILE',
                        help='ROS 2 parameter YAML of mapper_node (e.g. config/mapper.yaml)')
    parser.add_argument('--pose-source', choices=('gps', 'odometry', 'pose'),
                        help="position from NavSatFix (default 'gps'), Odometry or PoseStamped")
    parser.add_argument('--gps-topic', help=f'NavSatFix topic (default /{contract.GPS_FIX.name};'
                        ' auto-detected when absent and the bag has exactly one)')
    parser.add_argument('--odom-topic', help=f'Odometry topic (default /{contract.ODOMETRY.name})')
    parser.add_argument('--pose-topic', help=f'PoseStamped topic (default /{contract.POSE.name})')
    parser.add_argument('--imu-topic', help=f'Imu topic (default /{contract.IMU.name})')
    parser.add_argument('--ir-topics', nargs='+', metavar='TOPIC',
                        help='IR Range topics whose mean reading is gamma (default '
                        '/ir/front_0 .. /ir/front_3)')
    parser.add_argument('--detections-topic',
                        help=f'PointCloud2 detections (default /{contract.DETECTIONS.name})')
    parser.add_argument('--victim-mode', choices=('robot', 'projected'),
                        help="victims at the robot's position (default 'robot', the paper) or "
                        'projected by bearing and range')
    parser.add_argument('--free-space-from', choices=('ir', 'pose'),
                        help="free space from the IR readings or from every pose (default: "
                        "'ir' when the bag has the IR topics, else 'pose')")
    parser.add_argument('--default-free-confidence', type=_float_in(0.0, 1.0),
                        help='free-space confidence with --free-space-from pose (default 1.0)')
    parser.add_argument('--clamp-ranges', action=argparse.BooleanOptionalAction, default=None,
                        help='take finite ranges outside [min, max] as +/-inf (sensors that do '
                        'not follow REP 117, such as the Webots e-puck)')
    parser.add_argument('--datum', type=float, nargs=3, metavar=('LAT', 'LON', 'ALT'),
                        help='ENU origin (default: the first valid fix)')
    parser.add_argument('--reorder-window', type=_float_in(0.0, 3600.0),
                        help='seconds of header time held to apply in stamp order (default 0.5)')
    parser.add_argument('--allow-partial', action='store_true',
                        help='map what was read even when the bag yields fewer messages than '
                        'it lists (exit 0)')
    parser.add_argument('--no-figure', dest='figure', action='store_false',
                        help=f'do not draw {FIGURE_FILE}')


def config_from_args(args: argparse.Namespace) -> ReplayConfig:
    """ReplayConfig: defaults, then --params, then the options given (ReplayError if bad)."""
    config = ReplayConfig(allow_partial=args.allow_partial, figure=args.figure)
    if args.params:
        load_params_file(args.params, config)
    if args.victim_mode is not None:
        config.params['victim_position_mode'] = args.victim_mode
    for name in ('pose_source', 'free_space_from', 'default_free_confidence', 'clamp_ranges',
                 'reorder_window'):
        value = getattr(args, name)
        if value is not None:
            setattr(config, name, value)
            config.sources[name] = 'option'
    if args.datum is not None:
        lat, lon, alt = (float(v) for v in args.datum)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
            raise ReplayError(f'--datum {lat} {lon} {alt} is not a valid position')
        config.datum = (lat, lon, alt)
    if args.ir_topics:
        config.ir_topics = tuple(args.ir_topics)
        config.ir_topics_given = True
    for channel, name in (('gps', 'gps_topic'), ('odometry', 'odom_topic'),
                          ('pose', 'pose_topic'), ('imu', 'imu_topic'),
                          ('detections', 'detections_topic')):
        value = getattr(args, name)
        if value:
            config.topics[channel] = value
    if len(set(config.ir_topics)) != len(config.ir_topics):
        raise ReplayError(f'IR topics must be distinct: {list(config.ir_topics)}')
    return config


def _print_result(result: ReplayResult, out: Path) -> None:
    r = result.report
    print(f'{r["bag"]}: {r["storage"]}, ROS 2 {r["ros_distro"]} ({r["distro_source"]}), '
          f'{r["duration_s"]:.1f} s, read {r["read"]} of {r["listed"]} listed messages')
    inputs = '; '.join(f'{ch} {", ".join(ts)}' for ch, ts in r['inputs'].items()) or 'none'
    print(f'  inputs: {inputs}')
    print(f'  free space from {r["free_space_from"]} ({r["free_space_from_reason"]})')
    print(f'  used: {r["used"] or "nothing"}; rejected: {r["rejected"] or "none"}'
          + (f'; {r["clamped_ranges"]} ranges clamped' if r['clamped_ranges'] else ''))
    print(f'  map: {r["nodes"]} nodes ({r["waypoints"]} waypoints, {r["victims"]} victims, '
          f'{r["reachable_victims"]} reachable), {r["edges"]} edges ({r["trusted_edges"]} '
          'trusted)')
    speed = (f', {r["msgs_per_s"]:,.0f} msgs/s, {r["x_real_time"]:,.0f}x real time'
             if r['msgs_per_s'] else '')
    files = ', '.join(str(out / f) for f in [*r['outputs'], REPORT_FILE])
    print(f'  {r["wall_seconds"]:.2f} s wall{speed}; wrote {files}')


def run(args: argparse.Namespace) -> int:
    """Run `csom replay`: 0 done, 1 the bag is unreadable or incomplete, 2 bad options."""
    try:
        config = config_from_args(args)
    except ReplayError as exc:
        print(f'csom replay: error: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out)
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
