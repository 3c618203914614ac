"""`csom simulate`: the command line of `csom_mapper.pipeline.simulate` (a world headless
into a rosbag2 bag).

    csom simulate --world paper --seed 0 --duration 120 --out runs/paper0
    csom simulate --seed 3          # into runs/paper_seed3
    csom simulate --scenario cluttered --seed 2     # csom eval's world of seed 2
    csom simulate --scenario medium --robots 2      # two robots in one world, one bag
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from csom_mapper.bags.errors import BagError
from csom_mapper.core.checks import check_datum
from csom_mapper.evaluation.spec import SCENARIOS
from csom_mapper.pipeline.simulate import (
    BAG_DIR,
    RUN_FILE,
    WORLD_FILE,
    SimulateOptions,
    simulate,
)
from msg_defs import contract
from sim_bridge.errors import SimError
from sim_bridge.gps_faults import GPS_FAULT_PRESETS
from sim_bridge.imu_faults import IMU_FAULT_PRESETS
from sim_bridge.odom_faults import ODOM_FAULT_PRESETS
from sim_bridge.team import MAX_ROBOTS


def _robots(text: str) -> int:
    """An argparse type: the number of robots, a whole number in 1..MAX_ROBOTS."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'the number of robots must be a whole number from 1 '
                                         f'to {MAX_ROBOTS}, got {text!r}') from None
    if not 1 <= value <= MAX_ROBOTS:
        raise argparse.ArgumentTypeError(f'the number of robots must be from 1 to {MAX_ROBOTS} '
                                         f'(one world takes at most {MAX_ROBOTS}), got {text!r}')
    return value


def _number(name: str, what: str, *, positive: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite float >= 0 (> 0 if `positive`), else '`what` must be ...'.

    `name` is what argparse calls it when the text is no number ('invalid _rate value').
    """
    bound = '> 0' if positive else '>= 0'

    def parse(text: str) -> float:
        value = float(text)
        if not (math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
            raise argparse.ArgumentTypeError(f'{what.format(bound)}, got {text!r}')
        return value

    parse.__name__ = name
    return parse


_rate = _number('_rate', 'a rate must be a number {} (Hz)')
_noise = _number('_noise', 'noise must be a number {} (m)')
_fraction = _number('_fraction', 'a fraction must be a number {}')
_duration = _number('_duration', 'duration must be a number {} (s)', positive=True)
#: The scenarios of `csom eval` whose worlds are generated from the seed (--scenario).
GENERATED = tuple(name for name, size in SCENARIOS.items() if size is not None)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `csom simulate` (defaults are the sim node's, config/sim.yaml)."""
    d = SimulateOptions()
    parser.add_argument('--world', default=None,
                        help="world file, or a name in config/worlds (default 'paper')")
    parser.add_argument('--scenario', choices=GENERATED, default=None,
                        help="instead of --world, the world `csom eval --scenario` generates "
                        "for this run's --seed (the world seed is the run seed): "
                        f'{", ".join(GENERATED)}')
    parser.add_argument('--seed', type=int, default=d.seed, help='seed of all noise and the '
                        'controller (default 0)')
    parser.add_argument('--duration', type=_duration, default=d.duration,
                        help='sim seconds to run at most (default 120)')
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (bag/, world.yaml, run.json); default '
                        'runs/WORLD_seedSEED, e.g. runs/paper_seed0')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace a run already in --out')
    parser.add_argument('--controller', choices=('path', 'explore', 'frontier', 'random'),
                        default='path',
                        help="'path': the world's scripted path (the paper's guided run); "
                        "'explore': IR-only reactive; 'frontier': to the goals of the map "
                        "the robot builds as it drives (one robot); 'random'")
    parser.add_argument('--stop-at-path-end', action=argparse.BooleanOptionalAction,
                        default=None, help='end when the controller is done (default: on '
                        'for the path controller, and for frontier once no frontier is left)')
    parser.add_argument('--gps-model', choices=('uniform', 'gaussian'), default=d.gps_model,
                        help="GPS noise model (default 'uniform', the paper)")
    parser.add_argument('--gps-noise', type=_noise, default=d.gps_noise,
                        help='GPS noise: uniform half-width or Gaussian sigma, m (default 0.1)')
    parser.add_argument('--gps-faults', choices=tuple(GPS_FAULT_PRESETS), default=d.gps_faults,
                        help="GPS errors beyond white noise: 'none' (default) or 'realistic' "
                        '(wandering bias, outlier jumps, NO_FIX dropouts; '
                        'sim_bridge/gps_faults.py)')
    parser.add_argument('--odom-faults', choices=tuple(ODOM_FAULT_PRESETS),
                        default=d.odom_faults,
                        help="wheel errors beyond white slip: 'none' (default) or 'realistic' "
                        '(unequal wheel radii, slip bursts; sim_bridge/odom_faults.py)')
    parser.add_argument('--imu-faults', choices=tuple(IMU_FAULT_PRESETS), default=d.imu_faults,
                        help="IMU errors: 'none' (default: true yaw plus white noise) or "
                        "'realistic' (an integrated MEMS gyro's drifting yaw; "
                        'sim_bridge/imu_faults.py)')
    parser.add_argument('--magnetometer', action=argparse.BooleanOptionalAction,
                        default=d.magnetometer,
                        help="record a 9-axis IMU's magnetometer heading on /imu/heading, "
                        'disturbed near walls and debris (default: off; '
                        'sim_bridge/magnetometer.py)')
    parser.add_argument('--ir-noise', type=_noise, default=d.ir_noise,
                        help='IR range noise amplitude, m (default 0.005)')
    parser.add_argument('--detection-range', type=float, default=d.detection_range,
                        help='victim detector range limit, m along the optical axis '
                        f'(default {d.detection_range:g}, the far clip plane)')
    parser.add_argument('--odometry', action=argparse.BooleanOptionalAction, default=d.odometry,
                        help='record wheel odometry on /odom (default: on)')
    parser.add_argument('--odom-slip', type=_fraction, default=d.odom_slip,
                        help='wheel slip: std of each wheel\'s travel per step as a fraction '
                        f'of it (default {d.odom_slip:g})')
    for name, default in (('gps', d.gps_rate), ('imu', d.imu_rate), ('ir', d.ir_rate),
                          ('camera', d.camera_rate), ('odom', d.odom_rate)):
        parser.add_argument(f'--{name}-rate', type=_rate, default=default,
                            help=f'{name} rate, Hz, 0 = off (default {default:g}); a whole '
                            'number of 10 ms steps')
    parser.add_argument('--clock-every', type=int, default=d.clock_every,
                        help='/clock every this many 10 ms steps (default 1)')
    parser.add_argument('--detections', choices=tuple(contract.DETECTION_FORMS),
                        default=d.detections, help="the message of /victim/detections: "
                        "'pointcloud' (sensor_msgs/PointCloud2, default) or 'detection3d' "
                        '(vision_msgs/Detection3DArray of the same values, the same map)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default=d.storage,
                        help="bag storage (default 'mcap')")
    parser.add_argument('--datum', type=float, nargs=3, metavar=('LAT', 'LON', 'ALT'),
                        default=list(d.datum), help='geodetic position of the entrance '
                        f'(default {" ".join(f"{v:g}" for v in d.datum)})')
    parser.add_argument('--robots', type=_robots, default=d.robots, metavar='N',
                        help='robots in the one world (default 1): each under its namespace '
                        'robot_K/ with its frames prefixed robot_K/, its own noise seeds, '
                        f'its share of the goals (sim_bridge/team.py); at most {MAX_ROBOTS}')
    parser.add_argument('--start-delay', type=_number('_delay', 'the start delay must be a '
                                                      'number {} (s)'), default=d.start_delay,
                        help='seconds between two robots\' earliest entries at the entrance '
                        f'(default {d.start_delay:g}); a robot also waits for the entrance '
                        'to be clear')
    parser.add_argument('--return-home', action='store_true',
                        help='with --robots N > 1: each tour ends with the way back to the '
                        'entrance (sim_bridge/team.py)')
    parser.add_argument('--quiet', action='store_true', help='no progress line')


def options_from_args(args: argparse.Namespace) -> SimulateOptions:
    """SimulateOptions from parsed arguments (ValueError on a bad combination)."""
    try:
        datum = check_datum(args.datum)
    except ValueError as exc:
        raise ValueError(f'--datum: {exc}') from None
    assert datum is not None  # nargs=3: always three values
    if args.clock_every < 1:
        raise ValueError(f'--clock-every must be >= 1, got {args.clock_every}')
    scenario = getattr(args, 'scenario', None)
    if scenario is not None and args.world is not None:
        raise ValueError('--world and --scenario: give one of them')
    return SimulateOptions(
        world=scenario or args.world or SimulateOptions().world, seed=args.seed,
        duration=args.duration, controller=args.controller,
        gps_model=args.gps_model, gps_noise=args.gps_noise, gps_faults=args.gps_faults,
        odom_faults=args.odom_faults, imu_faults=args.imu_faults,
        magnetometer=args.magnetometer, ir_noise=args.ir_noise,
        detection_range=args.detection_range, odometry=args.odometry,
        odom_rate=args.odom_rate,
        odom_slip=args.odom_slip, gps_rate=args.gps_rate, imu_rate=args.imu_rate,
        ir_rate=args.ir_rate, camera_rate=args.camera_rate, storage=args.storage,
        datum=datum,
        stop_at_path_end=args.stop_at_path_end, clock_every=args.clock_every,
        detections=getattr(args, 'detections', SimulateOptions().detections),
        robots=getattr(args, 'robots', 1),
        start_delay=getattr(args, 'start_delay', SimulateOptions().start_delay),
        return_home=getattr(args, 'return_home', False))


def default_out(world: str, seed: int) -> Path:
    """--out when it is not given: runs/WORLD_seedSEED (a world file by its stem)."""
    return Path('runs') / f'{Path(world).stem}_seed{seed}'


def run(args: argparse.Namespace) -> int:
    """Run `csom simulate`; an expected failure is one line on stderr and exit status 2 or 1."""
    try:
        options = options_from_args(args)
        options.sim_config()  # refuse bad rates and noise before anything is written
    except (ValueError, SimError) as exc:
        print(f'csom simulate: error: {exc}', file=sys.stderr)
        return 2
    out = args.out if args.out is not None else default_out(options.world, args.seed)
    try:
        world = None
        if getattr(args, 'scenario', None) is not None:
            from csom_mapper.evaluation.simulated import make_world  # the sim's heavy imports
            world = make_world(args.scenario, args.seed)
        info = simulate(out, options, progress=None if args.quiet else sys.stderr,
                        overwrite=args.overwrite, world=world)
    except (SimError, BagError, FileExistsError, OSError) as exc:
        print(f'csom simulate: error: {exc}', file=sys.stderr)
        return 1
    counts = ', '.join(f'{k} {v}' for k, v in info['counts'].items())
    print(f'{out / BAG_DIR}: {info["storage"]}, {info["sim_seconds"]:.2f} s of world '
          f'{info["world"]!r} (seed {info["seed"]}, {info["ended"]}), '
          f'{info["real_time_factor"]}x real time')
    if 'robots' in info:
        for r in info['robots']:
            done = 'not done' if r['done_s'] is None else f'done at {r["done_s"]:.2f} s'
            tour = '' if r['tour_length_m'] is None else (
                f', tour {r["tour_length_m"]:.2f} m to {len(r["goals"])} goal(s)')
            entered = ('never entered' if r['entered_s'] is None
                       else f'entered at {r["entered_s"]:.2f} s')
            print(f'  {r["namespace"]}: {entered}, {done}{tour}')
        counts = f'{sum(info["counts"].values())} in {len(info["counts"])} topics'
    print(f'  messages: {counts}')
    print(f'  also: {out / WORLD_FILE}, {out / RUN_FILE}')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m csom_mapper.cli.simulate ...`, the same as `csom simulate ...`."""
    parser = argparse.ArgumentParser(prog='csom simulate', description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
