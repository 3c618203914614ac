"""`csom launch`: sim_node and mapper_node (and bag_record) together, where `ros2 launch` is absent.

On a pip install of ROS 2 there is no `launch` package; this starts the nodes' real console
scripts as child processes with the package's parameter files, prefixes their output,
forwards Ctrl-C, and stops them all when one ends or the duration is over. As `csom demo`,
the run ends when the robot reaches the end of the scripted path (the sim's
exit_at_path_end); `--continue` keeps the sim running after it. Every child must exit 0
(the nodes do when stopped by a signal); one that exits otherwise, or outlives its SIGINT
and has to be terminated, is named and the launch exits 1. A full ROS install can use
`ros2 launch csom_mapper csom_launch.py` instead.

Sim time is held until the mapper subscribes (wait_for_subscribers) and, with --record,
until bag_record subscribes to every sensor topic (wait_for_nodes), so the bag holds every
message the mapper gets and `csom replay` of it builds the live map. `--duration` counts
from then (the sim's line that its time starts), so a busy machine's slow start-up does not
shorten the run. At the end the map
the mapper saved is summarised and drawn: OUT/map.json, map.geojson, map.png. With --view,
`csom view` runs beside the nodes (its first line gives the page's URL) and stops with them.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Final

from csom_mapper.cli.map_summary import summary_text
from csom_mapper.cli.process_group import ChildSpec, ProcessGroup
from csom_mapper.cli.view_cmd import (
    DEFAULT_PORT,
    ViewError,
    bind,
    check_host,
    port_number,
    read_token,
)
from csom_mapper.core.team_radio import PRESETS
from csom_mapper.formats.errors import MapFileError
from csom_mapper.formats.mapfile import load_som
from csom_mapper.formats.plotting import save_map_figure
from csom_mapper.ros.ros_env import find_executable, isolated_ros_env
from msg_defs import contract
from sim_bridge import TIME_STARTS_LOG
from sim_bridge.errors import SimConfigError, SimError
from sim_bridge.team import check_robots, robot_name
from sim_bridge.world import load_world

RECORDER = 'bag_record'  # the recorder's node name, which the sim waits for
# the mapper's outputs the sim also waits for the recorder on (with --record)
MAPPER_OUTPUTS: Final = (contract.GRAPH_TOPIC, contract.MARKERS, contract.POSE_ESTIMATE,
                         contract.VICTIMS_UPDATE)
#: sim_node's controllers (sim_bridge.sim.CONTROLLERS, whose module imports PyBullet).
LAUNCH_CONTROLLERS: Final = ('path', 'explore', 'frontier', 'random', 'idle')
CONFIG_DIRS = (Path(__file__).resolve().parents[2] / 'config',
               Path(sys.prefix) / 'share' / 'csom_mapper' / 'config')


def config_file(name: str) -> Path:
    """A parameter file of the package (source tree or installed share folder)."""
    for folder in CONFIG_DIRS:
        if (folder / name).is_file():
            return folder / name
    raise SystemExit(f'csom: cannot find config/{name}')


def mapper_argv(*, params: Path, map_file: Path | None, extra: list[str]) -> list[str]:
    """The mapper_node command line: the params file, sim time, map -> odom on /tf (with the
    sim's odom -> base_link, the whole tree for RViz), and overrides."""
    argv = [find_executable('mapper_node'), '--ros-args', '--params-file', str(params),
            '-p', 'use_sim_time:=true', '-p', 'publish_tf:=true']
    if map_file is not None:
        argv += ['-p', f'map_file:={map_file}']
    for item in extra:
        argv += ['-p', item]
    return argv


def sim_argv(*, params: Path, world: str, seed: int, rtf: float, extra: list[str]) -> list[str]:
    """The sim_node command line: the params file, world, seed and speed."""
    argv = [find_executable('sim_node'), '--ros-args', '--params-file', str(params),
            '-p', f'world_file:={world}', '-p', f'seed:={seed}',
            '-p', f'real_time_factor:={float(rtf)}']
    for item in extra:
        argv += ['-p', item]
    return argv


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `csom launch`."""
    parser.add_argument('--world', default='paper', help='world file or name (default: paper)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='sim speed: 1 = real time, 0 = as fast as possible')
    parser.add_argument('--duration', type=float, default=None,
                        help="wall seconds to run once the sim's time starts (its subscribers "
                        'are there), not counting start-up (default: until Ctrl-C or a node '
                        'ends)')
    parser.add_argument('--controller', default='path', choices=LAUNCH_CONTROLLERS,
                        help="the sim's controller (default path: the scripted tour); "
                        "frontier: to the mapper's goals, its explore on, over DDS "
                        '(docs/exploration.md)')
    parser.add_argument('--continue', dest='keep_going', action='store_true',
                        help='keep the sim running after the end of the scripted path '
                        '(default: stop there, as csom demo does)')
    parser.add_argument('--respawn', action='store_true',
                        help='start a node that died (mapper, sim) again after a delay, as '
                        "launch_ros's respawn=True; the mapper resumes from its autosave")
    parser.add_argument('--respawn-delay', type=float, default=2.0,
                        help='seconds before a dead node is started again (default: 2)')
    parser.add_argument('--record', type=Path, default=None,
                        help='record every topic to this rosbag2 folder (the sim waits for '
                        'the recorder, so the bag replays to the live map)')
    parser.add_argument('--out', type=Path, default=Path('runs/launch'),
                        help='folder for map.json, map.geojson and map.png (default: '
                        'runs/launch)')
    parser.add_argument('--map-file', type=Path, default=None,
                        help="mapper_node's map_file, loaded when it exists (default: "
                        'OUT/map.json, started afresh)')
    parser.add_argument('--mapper-params', type=Path, default=None,
                        help='mapper parameter YAML (default: config/mapper.yaml)')
    parser.add_argument('--sim-params', type=Path, default=None,
                        help='sim parameter YAML (default: config/sim.yaml)')
    parser.add_argument('--view', action='store_true',
                        help='also serve the live map to a browser (csom view; the URL is '
                        'printed at the start)')
    parser.add_argument('--view-host', default='127.0.0.1',
                        help="csom view's --host (default 127.0.0.1: this machine only)")
    parser.add_argument('--view-port', type=port_number, default=DEFAULT_PORT,
                        help=f"csom view's --port (default {DEFAULT_PORT}; 0 = any free port)")
    parser.add_argument('--view-token-file', default=None, metavar='PATH',
                        help="csom view's --token-file (a view on a network address without "
                        'one makes its token and prints it once)')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help="a parameter override, e.g. 'mapper:learning_rate:=0.2'")
    team = parser.add_argument_group('a team (docs/team.md)')
    team.add_argument('--robots', type=int, default=1,
                      help='robots in the world (default 1); more: a mapper in team mode in '
                      'each robot_K namespace, team_relay and the base team_node (/base), the '
                      'team map in OUT/team.json')
    team.add_argument('--comms', default='perfect', choices=tuple(PRESETS),
                      help="with --robots: the relay's link model (default perfect)")
    team.add_argument('--link-schedule', default=None, metavar='PATH',
                      help='--comms rendezvous: the robots\' up intervals (YAML or JSON)')
    team.add_argument('--team-key-file', default=None, metavar='PATH',
                      help='with --robots: the team key every packet is signed with')


def _overrides(items: list[str], node: str) -> list[str]:
    out = []
    for item in items:
        prefix, sep, rest = item.partition(':')
        if not sep or prefix not in ('mapper', 'sim') or ':=' not in rest:
            raise SystemExit(f"csom launch: bad -p {item!r} (want 'mapper:NAME:=VALUE' or "
                             "'sim:NAME:=VALUE')")
        if prefix == node:
            out.append(rest)
    return out


def sim_args(args: argparse.Namespace, namespaces: tuple[str, ...] = ('',)) -> list[str]:
    """The sim's command line for `csom launch ARGS`: to the path's end unless --continue;
    time held until the mapper (and with --record bag_record) subscribes; `namespaces` are
    the mappers' (a team's robots')."""
    path_end = [] if args.keep_going else ['exit_at_path_end:=true']
    waits = ['wait_for_subscribers:=true']
    if args.record is not None:
        # the mappers' outputs too: a recorder that finds their publishers after the first
        # publications (discovery is slow on a loaded machine) joins a depth-1 history late
        # and DDS reports the samples it replaced as lost
        outputs = ','.join(f'{ns}/{t.name}' for ns in namespaces for t in MAPPER_OUTPUTS)
        waits += [f'wait_for_nodes:=[{RECORDER}]', f'wait_for_topics:=[{outputs}]']
    return sim_argv(params=args.sim_params or config_file('sim.yaml'), world=args.world,
                    seed=args.seed, rtf=args.real_time_factor,
                    extra=[f'controller:={args.controller}', *path_end, *waits,
                           *_overrides(args.param, 'sim')])


def explore_args(args: argparse.Namespace) -> list[str]:
    """The mapper's overrides the controller needs: explore on for 'frontier'."""
    return ['explore:=true'] if args.controller == 'frontier' else []


def check_view(args: argparse.Namespace) -> None:
    """Refuse a --view-host or --view-port the view could not listen on, before any node
    starts (the port is tried and let go again)."""
    try:
        host = check_host(args.view_host)
        if args.view_token_file is not None:
            read_token(args.view_token_file)
        if args.view_port != 0:
            bind(host, args.view_port).close()
    except ViewError as exc:
        raise SystemExit(f'csom launch: {exc}'.replace('--host', '--view-host')
                         .replace('--port', '--view-port')) from None


def view_argv(args: argparse.Namespace, namespace: str = '/') -> list[str]:
    """`csom view` as a child, with this Python (and so this package): the nodes' domain comes
    with the environment; `namespace` is the map's node's (the team's base: /base)."""
    token = [] if args.view_token_file is None else ['--token-file', args.view_token_file]
    return [sys.executable, '-m', 'csom_mapper.cli', 'view', '--host', args.view_host,
            '--port', str(args.view_port), '-n', namespace, *token]


def map_file_of(args: argparse.Namespace) -> Path:
    """The file the mapper saves: --map-file, a mapper:map_file override, or OUT/map.json."""
    for item in reversed(_overrides(args.param, 'mapper')):
        name, _, value = item.partition(':=')
        if name == 'map_file' and value:
            return Path(value)
    return args.map_file if args.map_file is not None else args.out / 'map.json'


def run(args: argparse.Namespace) -> int:
    """Start the nodes, forward their output, stop them together; summarise and draw the map."""
    if args.duration is not None and args.duration <= 0:
        raise SystemExit('csom launch: --duration must be > 0 seconds')
    if args.real_time_factor < 0:
        raise SystemExit('csom launch: --real-time-factor must be >= 0')
    if not args.respawn_delay >= 0:
        raise SystemExit('csom launch: --respawn-delay must be >= 0 seconds')
    if args.view:
        check_view(args)
    if args.robots != 1:
        if args.controller == 'frontier':
            raise SystemExit("csom launch: --controller frontier drives one robot here: a "
                             "team's frontiers are shared out in csom eval --robots N, not "
                             'over DDS yet (give --robots 1)')
        return run_team(args)
    map_file = map_file_of(args).resolve()
    if args.map_file is None and map_file == (args.out / 'map.json').resolve():
        for stale in (map_file, map_file.with_suffix('.geojson')):
            stale.unlink(missing_ok=True)  # the mapper would resume from the last launch's map
    env = isolated_ros_env()
    print(f'csom launch: ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, discovery on localhost only; '
          f'query the mapper with: ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} csom map summary',
          flush=True)
    group = ProcessGroup()
    respawn = {'respawn': args.respawn, 'respawn_delay_s': args.respawn_delay}
    group.start(ChildSpec('mapper', mapper_argv(
        params=args.mapper_params or config_file('mapper.yaml'), map_file=map_file,
        extra=[*explore_args(args), *_overrides(args.param, 'mapper')]), env=env, **respawn))
    if args.record is not None:
        group.start(ChildSpec('record', [find_executable('bag_record'), '--all', '-o',
                                         str(args.record)], env=env))
    if args.view:  # before the sim, so the page sees the map from its first node
        group.start(ChildSpec('view', view_argv(args), env=env))
    group.start(ChildSpec('sim', sim_args(args), env=env, ready_line=TIME_STARTS_LOG, **respawn))
    codes = group.wait(duration_s=args.duration)
    print(f'csom launch: stopped ({", ".join(f"{k} {v}" for k, v in codes.items())})',
          flush=True)
    report_map(map_file, args.out, world=args.world)
    return report_failures(codes, group.forced())


BASE_NS = '/base'  # the team's base station
#: After the sim's end, the team nodes run on this long (wall s): the robots' last deltas (one a
#: second), the base's merge (every 0.5 s) and its ack, before everything stops.
TEAM_LINGER_S = 3.0


def team_argv(args: argparse.Namespace, names: list[str], team_map: Path) -> dict[str, list[str]]:
    """The command lines of a team's nodes besides the sim: the base (team_node in /base), the
    relay and a mapper in team mode in each robot's namespace, by child name."""
    robots = f'robots:=[{",".join(names)}]'
    key = [] if args.team_key_file is None else [
        f'team_key_file:={Path(args.team_key_file).resolve()}']
    schedule = [] if args.link_schedule is None else [
        f'schedule_file:={Path(args.link_schedule).resolve()}']
    out = {'base': [sys.executable, '-m', 'csom_mapper.ros.team_node', '--ros-args',
                    '-r', f'__ns:={BASE_NS}', '-p', 'use_sim_time:=true', '-p', robots,
                    '-p', f'map_file:={team_map}', *(a for k in key for a in ('-p', k))],
           'relay': [sys.executable, '-m', 'sim_bridge.team_relay', '--ros-args',
                     '-p', 'use_sim_time:=true', '-p', robots, '-p', f'preset:={args.comms}',
                     '-p', f'seed:={args.seed}', '-p', f'world_file:={args.world}',
                     '-p', f'base_namespace:={BASE_NS}',
                     *(a for k in schedule for a in ('-p', k))]}
    for name in names:  # map -> odom on /tf is one robot's: off in a team (frames collide)
        out[name] = [*mapper_argv(
            params=args.mapper_params or config_file('mapper.yaml'),
            map_file=(args.out / name / 'map.json').resolve(),
            extra=['publish_tf:=false', 'team:=true', *key, *_overrides(args.param, 'mapper')]),
            '-r', f'__ns:=/{name}']
    return out


def run_team(args: argparse.Namespace) -> int:
    """`csom launch --robots N`: the sim with N robots, their mappers in team mode, the relay
    and the base; the team map summarised and drawn at the end (OUT/team.json, team.png)."""
    try:
        n = check_robots(args.robots)
    except SimConfigError as exc:
        raise SystemExit(f'csom launch: --robots: {exc}') from None
    if args.map_file is not None:
        raise SystemExit('csom launch: --map-file is one robot\'s; a team writes OUT/team.json '
                         'and OUT/robot_K/map.json')
    if args.comms == 'rendezvous' and args.link_schedule is None:
        raise SystemExit('csom launch: --comms rendezvous needs --link-schedule')
    names = [robot_name(k + 1) for k in range(n)]
    team_map = (args.out / 'team.json').resolve()
    stale = [team_map, team_map.with_suffix('.geojson'), team_map.with_suffix('.base.json')]
    stale += [(args.out / r / f'map.{ext}').resolve() for r in names for ext in ('json',
                                                                                 'geojson')]
    for path in stale:
        path.unlink(missing_ok=True)  # the nodes would resume from the last launch's maps
    env = isolated_ros_env()
    print(f'csom launch: ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, discovery on localhost only; '
          f'{n} robots, the team map with: ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} csom map '
          f'summary -n {BASE_NS}', flush=True)
    group = ProcessGroup()
    respawn = {'respawn': args.respawn, 'respawn_delay_s': args.respawn_delay}
    for name, argv in team_argv(args, names, team_map).items():
        group.start(ChildSpec(name, argv, env=env, **respawn))
    if args.record is not None:
        group.start(ChildSpec('record', [find_executable('bag_record'), '--all', '-o',
                                         str(args.record)], env=env))
    if args.view:
        group.start(ChildSpec('view', view_argv(args, BASE_NS), env=env))
    group.start(ChildSpec('sim', [*sim_args(args, tuple(f'/{r}' for r in names)), '-p',
                                  f'robots:={n}'], env=env, ready_line=TIME_STARTS_LOG,
                          **respawn))
    codes = group.wait(duration_s=args.duration, linger_s=TEAM_LINGER_S)
    print(f'csom launch: stopped ({", ".join(f"{k} {v}" for k, v in codes.items())})',
          flush=True)
    report_map(team_map, args.out, world=args.world, figure='team.png')
    return report_failures(codes, group.forced())


def report_map(map_file: Path, out: Path, *, world: str, figure: str = 'map.png') -> None:
    """The saved map's summary on stdout and its figure in OUT/`figure` (over the world)."""
    try:
        som = load_som(map_file)
    except (MapFileError, OSError) as exc:
        print(f'csom launch: no map to show ({exc})', file=sys.stderr)
        return
    print(summary_text(som), flush=True)
    try:
        spec = load_world(world)
    except SimError:
        spec = None  # a map still draws without its ground truth
    out.mkdir(parents=True, exist_ok=True)
    path = out / figure
    try:
        save_map_figure(path, som, world=spec, title=f'csom launch on {world!r}: '
                        f'{len(som.nodes)} nodes, {len(som.edges)} edges')
    except ImportError as exc:  # matplotlib is the optional 'plot' extra
        print(f'csom launch: no figure ({exc}; pip install csom_mapper[plot])', file=sys.stderr)
        return
    print(f'csom launch: wrote {map_file}, {map_file.with_suffix(".geojson")}, {path}',
          flush=True)


def report_failures(codes: dict[str, int], forced: dict[str, str]) -> int:
    """One line on stderr per child that did not end cleanly; 1 if any, else 0."""
    bad = 0
    for name, code in codes.items():
        if name in forced:
            print(f'csom launch: {name} did not stop on SIGINT and was ended with '
                  f'{forced[name]} (exit {code})', file=sys.stderr)
        elif code != 0:
            how = f'killed by {signal.Signals(-code).name}' if code < 0 else f'exit {code}'
            print(f'csom launch: {name} failed ({how}); its output is above', file=sys.stderr)
        else:
            continue
        bad += 1
    return 1 if bad else 0
