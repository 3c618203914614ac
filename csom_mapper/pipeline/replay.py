"""`csom replay BAG --out DIR`: feed a rosbag2 bag straight into the CSOM, no DDS.

    csom replay runs/paper0/bag --out runs/paper0/replay

Every message is read in bag (log-time) order and handed to `MappingSession.handle`, the
very code the live mapper node runs, with the same settings and defaults as the node's
parameters (one spec: csom_mapper.pipeline.settings; config/mapper.yaml); `--params FILE`
reads such a ROS parameter file (`/**: ros__parameters:` or `mapper_node: ros__parameters:`):
the CSOM and session parameters apply, the node-only ones (map_file, input_qos, ...) are
accepted and do not apply offline, and a name mapper_node does not declare is warned about
and ignored. So the same messages give the same map live and offline. Writes into DIR:

- `map.json`: the map file (`save_som`), `map.geojson`: its Nav2 route graph;
- `map.png`: the graph, over the world, the true trajectory and with its edges through walls
  in red when the bag comes from `csom simulate` (`world.yaml` / `run.json` next to the bag
  folder), else over the bag's raw trajectory; titled by the bag and the mode
  (`csom_mapper.pipeline.figures`); skip with `--no-figure`;
- `replay.json`: messages listed and read per topic, which topic fed which input, messages
  used per input, rejected per reason, skipped types, nodes, edges, victims, wall time and
  speed (messages per second, bag duration over wall time; wall and CPU time from opening
  the bag to the flushed map).

Inputs (topic -> session channel). Defaults are the contract's names ('/gps/fix',
'/imu/data', '/ir/front_0'..'/ir/front_3', '/victim/detections', '/odom', '/pose'); the
`--*-topic` options change them. Auto-detection: when the pose source's default topic is
not in the bag and the bag has exactly one topic of that source's type, that topic is used
and the output says so (the real GPS bags publish NavSatFix on '/gps'). A topic given on
the command line must exist and have the channel's type (else exit 2). The detections are
either form the bag holds (sensor_msgs/PointCloud2 or vision_msgs/Detection3DArray).

Free space: `--free-space-from ir` (one waypoint observation per set of IR readings) or
`pose` (every pose is a waypoint observation with `default_free_confidence`). Default:
'ir' when the bag has every IR topic, else 'pose', announced in the output and replay.json.
Bags without IR (the GPS-only bags) thus map the driven route as free space with
confidence `default_free_confidence` = 1.0 (the node's default; the robot drove there, so
the place was passable). A parameter file or the option overrides the choice.

Completeness: the number of messages read is compared with the number the metadata lists
(types no store knows are skipped with a warning and do not count). A shortfall, a message
that does not decode, or storage damaged part way is said loudly on stderr, and the exit
status is 1 with no map written, unless `--allow-partial` (the map of what was read is then
written; replay.json always is). A bag that cannot be opened (truncated, corrupt, not a
bag) is one line on stderr and exit status 1. A bag none of whose topics feeds the mapper
(such as rosbag2's MCAP test bag) is read completely, warned about, and gives the map of
the entrance alone with exit status 0: the bag is fine, it just holds nothing to map.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import yaml

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import BagReader, open_bag
from csom_mapper.core.errors import CsomError
from csom_mapper.core.params import CsomParams
from csom_mapper.core.state import MapState
from csom_mapper.formats.io import write_text_atomic
from csom_mapper.formats.mapfile import save_som
from csom_mapper.formats.route_graph import export_route_graph
from csom_mapper.pipeline.channels import (
    CHANNEL_TYPES,
    DEFAULT_TOPICS,
    FUSED_CHANNELS,
    IR_TOPICS,
    absolute_topic,
    bag_namespaces,
    namespaced,
)
from csom_mapper.pipeline.figures import save_replay_figure
from csom_mapper.pipeline.session import MappingSession, SessionOptions, ir_keys_from
from csom_mapper.pipeline.settings import (
    ROS_BUILTIN_PARAMETERS,
    check_settings,
    nearest_name,
    setting,
    settings_of,
)
from msg_defs import contract

__all__ = [
    'CHANNEL_TYPES',
    'ReplayConfig',
    'ReplayError',
    'ReplayResult',
    'load_params_file',
    'map_snapshots',
    'read_params_file',
    'replay',
]
MAP_FILE = 'map.json'
GEOJSON_FILE = 'map.geojson'
FIGURE_FILE = 'map.png'
REPORT_FILE = 'replay.json'


class ReplayError(CsomError):
    """A replay that cannot run as asked (bad option, parameter file or topic): exit 2."""


@dataclass(slots=True)
class ReplayConfig:
    """What a replay does besides reading the bag: the node's parameters, as values.

    `params`: CSOM parameters given (CsomParams names). `session`: how messages become
    observations, the live node's SessionOptions; its free_space_from is the bag's choice
    (module docstring) unless `free_space_given`. `ir_topics`: the IR Range topics read
    (session.ir_keys are their last names: `apply_settings` sets both). Topics not in
    `topics` are the contract's names, under `namespace` when one is given (a team bag's
    robot, 'robot_2': '/robot_2/gps/fix'); the given ones are taken as they are.
    """

    params: dict[str, Any] = field(default_factory=dict)
    session: SessionOptions = field(default_factory=SessionOptions)
    ir_topics: tuple[str, ...] = setting('ir_topics').default
    free_space_given: bool = False
    topics: dict[str, str] = field(default_factory=dict)  # channel -> topic, given explicitly
    ir_topics_given: bool = False
    allow_partial: bool = False
    figure: bool = True
    sources: dict[str, str] = field(default_factory=dict)  # option -> where its value came from
    namespace: str = ''  # a team bag's robot (its topics' namespace), '' = the bare names
    notes: list[str] = field(default_factory=list)  # warnings found while configuring
    # read an MCAP bag whole and decode the mapper's types flat (csom_mapper/bags/batch.py,
    # fast_cdr.py): the same messages in the same order, the same map; False: rosbags alone
    fast_read: bool = True

    def apply_settings(self, values: Mapping[str, Any]) -> None:
        """Session settings by name (a parameter file's, options) into `session`, the IR
        topics and `free_space_given`; ValueError names a bad one."""
        self.session = self.session.with_settings(values)
        if 'ir_topics' in values:
            self.ir_topics = setting('ir_topics').check(values['ir_topics'])
        if 'free_space_from' in values:
            self.free_space_given = True


@dataclass(slots=True)
class ReplayResult:
    """A finished replay: the session, the report (replay.json) and the exit status."""

    session: MappingSession
    report: dict[str, Any]
    status: int


def load_params_file(path: str | Path, config: ReplayConfig) -> ReplayConfig:
    """Apply a ROS 2 parameter YAML (the mapper node's, like config/mapper.yaml) to `config`.

    Sections `/**` (first) and `mapper_node` / `/mapper_node` / `/**/mapper_node` are read;
    node-only parameters (and rclpy's own, use_sim_time) are accepted and not used; an
    unknown name is ignored with a note in `config.notes` naming the nearest known one (as
    the node warns about a parameter it does not declare); a bad value is a ReplayError.
    """
    config.apply_settings(read_params_file(path, config))
    return config


def read_params_file(path: str | Path, config: ReplayConfig) -> dict[str, Any]:
    """`load_params_file` but for the session settings, which are returned (checked) instead
    of applied: the command line applies them with its options in one step (a person setting
    given over a file that turned the gate off keeps the file's other person settings)."""
    where = str(path)
    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError) as exc:
        raise ReplayError(f'cannot read parameter file {where}: {exc}') from None
    except yaml.YAMLError as exc:
        raise ReplayError(f'parameter file {where} is not valid YAML: {exc}') from None
    if not isinstance(data, Mapping):
        raise ReplayError(f'parameter file {where} must be a mapping of node names')
    values: dict[str, Any] = {}
    found = False
    for key in ('/**', 'mapper_node', '/mapper_node', '/**/mapper_node'):
        section = data.get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or not isinstance(
                section.get('ros__parameters', {}), Mapping):
            raise ReplayError(f'parameter file {where}: {key} must hold ros__parameters: {{...}}')
        values.update(section.get('ros__parameters') or {})
        found = True
    if not found:
        raise ReplayError(f"parameter file {where} has no '/**' or 'mapper_node' section with "
                          f'ros__parameters (it has {sorted(map(str, data))})')
    csom_names = {s.name for s in CsomParams.specs()}
    session_names = {s.name for s in settings_of('session')}
    offline_unused = {*(s.name for s in settings_of('node')), *ROS_BUILTIN_PARAMETERS}
    session: dict[str, Any] = {}
    for name, value in values.items():
        if name in csom_names:
            config.params[name] = value
        elif name in session_names:
            session[name] = value
        elif name not in offline_unused:  # the node warns about it too
            near = nearest_name(name, [*csom_names, *session_names, *offline_unused])
            hint = f'did you mean {near!r}?' if near else 'a typo?'
            config.notes.append(f'parameter file {where}: {name!r} is not a mapper_node '
                                f'parameter ({hint}); ignored')
            continue
        config.sources[name] = 'params file'
    try:
        CsomParams().replace(**config.params)
        return check_settings(session)
    except ValueError as exc:
        raise ReplayError(f'parameter file {where}: {exc}') from None


def resolve_bag(path: Path) -> Path:
    """A `csom simulate` run folder stands for its bag/ subfolder."""
    if path.is_dir() and not (path / 'metadata.yaml').exists() and \
            (path / 'bag' / 'metadata.yaml').is_file():
        return path / 'bag'
    return path


def _pick_topics(bag: BagReader, config: ReplayConfig, notes: list[str], *,
                 use_imu: bool) -> tuple[dict[str, tuple[str, str | None]], str, str]:
    """topic -> (channel, IR key); and the free-space source and why.

    The IMU feeds the fused pose and the projected victim mode (its yaw); otherwise it is
    not read, as mapper_node does not subscribe to it then.
    """
    types = {name: t.msgtype for name, t in bag.topics.items()}
    ns = config.namespace
    teams = bag_namespaces(sorted(types))
    if ns and ns not in teams:
        raise ReplayError(f'namespace {ns!r}: the bag has no robot under it (its robots: '
                          f'{", ".join(teams) or "none, the bare contract names"})')
    if not ns and len(teams) > 1 and absolute_topic(DEFAULT_TOPICS['gps']) not in types and \
            absolute_topic(IR_TOPICS[0]) not in types and not config.topics:
        raise ReplayError(f'a team bag (robots {", ".join(teams)}): choose one with '
                          f'--namespace, e.g. --namespace {teams[0]}')

    def accepted(channel: str) -> tuple[str, ...]:
        """The message types a channel reads (detections: either form, by the bag's type)."""
        if channel == 'detections':
            return tuple(spec.msg_type for spec in contract.DETECTION_FORMS.values())
        return (CHANNEL_TYPES[channel],)

    def check(channel: str, topic: str) -> None:
        want = ' or '.join(accepted(channel))
        if topic not in types:
            have = sorted(n for n, t in types.items() if t in accepted(channel))
            raise ReplayError(f'topic {topic} ({channel}) is not in the bag; its {want} '
                              f'topics: {have or "none"}')
        if types[topic] not in accepted(channel):
            raise ReplayError(f'topic {topic} is {types[topic]}; the {channel} input needs {want}')
        if bag.topics[topic].skipped:
            raise ReplayError(f'topic {topic} cannot be decoded: {bag.topics[topic].skipped}')

    mapping: dict[str, tuple[str, str | None]] = {}
    pose = config.session.pose_source
    fused = pose == 'fused'
    required = 'gps' if fused else pose  # 'fused' without odometry is GPS alone
    inputs = (*(FUSED_CHANNELS if fused else (pose,)),
              *(('imu',) if use_imu or fused else ()), *(('heading',) if fused else ()),
              'detections', 'camera_info')
    for channel in inputs:
        if channel in config.topics:
            topic = absolute_topic(config.topics[channel])
            check(channel, topic)
        else:
            topic = namespaced(ns, DEFAULT_TOPICS[channel])
            if types.get(topic) not in accepted(channel) or bag.topics[topic].skipped:
                if channel == 'heading':
                    continue  # optional: no magnetometer (never another Imu topic guessed)
                if channel != required:
                    if fused and channel == 'odometry':
                        notes.append(f'no odometry: {topic} is not in the bag; the fused '
                                     'pose is GPS alone')
                    continue
                same = [n for n, t in types.items()
                        if t in accepted(channel) and not bag.topics[n].skipped]
                want = ' or '.join(accepted(channel))
                if len(same) != 1:
                    notes.append(f'no {channel} topic: {topic} is not in the bag'
                                 + (f' and it has several {want} topics '
                                    f'{sorted(same)} (choose one with --{_OPTION[channel]})'
                                    if same else ''))
                    continue
                notes.append(f'{channel}: {topic} is not in the bag; using {same[0]}, its only '
                             f'{want} topic (auto-detected)')
                topic = same[0]
        mapping[topic] = (channel, None)
    ir_topics = [absolute_topic(t) if config.ir_topics_given else namespaced(ns, t)
                 for t in config.ir_topics]
    keys = ir_keys_from(ir_topics)
    present = [t for t in ir_topics if types.get(t) == CHANNEL_TYPES['range']
               and not bag.topics[t].skipped]
    if config.ir_topics_given:
        for t in ir_topics:
            check('range', t)
    if config.free_space_given:
        free = config.session.free_space_from
        why = config.sources.get('free_space_from', 'option')
    elif len(present) == len(ir_topics):
        free, why = 'ir', 'default: the bag has every IR topic'
    else:
        free, why = 'pose', (f'default: the bag lacks IR topic(s) '
                             f'{sorted(set(ir_topics) - set(present))}; every pose is free '
                             f'space with confidence '
                             f'{config.session.default_free_confidence:g}')
    if free == 'ir':
        if len(present) < len(ir_topics):
            notes.append(f'free space from IR, but the bag lacks '
                         f'{sorted(set(ir_topics) - set(present))}: no waypoint will come '
                         'from IR (a set needs every sensor)')
        for topic, key in zip(ir_topics, keys, strict=True):
            if topic in present:
                mapping[topic] = ('range', key)
    return mapping, free, why


_OPTION = {'gps': 'gps-topic', 'odometry': 'odom-topic', 'pose': 'pose-topic',
           'imu': 'imu-topic', 'heading': 'heading-topic', 'detections': 'detections-topic',
           'camera_info': 'camera-info-topic'}


def replay(bag_path: str | Path, out: str | Path | None, config: ReplayConfig, *,
           log: TextIO | None = None,
           on_message: Callable[[int, MappingSession], None] | None = None) -> ReplayResult:
    """Replay one bag into a MappingSession; write the outputs into `out` (None: nothing).
    `on_message(log time ns, session)` after each message fed to the mapper (e.g. to take the map's
    snapshots as the bag plays: the radio's deltas, docs/team.md).

    Raises BagError (cannot open), ReplayError (options); a shortfall or damage part way
    is reported in the result (status 1 unless config.allow_partial).
    """
    warnings: list[str] = []

    def warn(text: str) -> None:
        warnings.append(text)
        if log is not None:
            print(f'csom replay: warning: {text}', file=log, flush=True)

    path = resolve_bag(Path(bag_path))
    try:
        params = CsomParams().replace(**config.params)  # before the bag is opened
    except ValueError as exc:
        raise ReplayError(str(exc)) from None
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    with open_bag(path) as bag:
        for text in [*config.notes, *bag.warnings]:
            warn(text)
        notes: list[str] = []
        mapping, free, free_why = _pick_topics(
            bag, config, notes, use_imu=params.victim_position_mode == 'projected')
        for text in notes:
            warn(text)
        try:
            options = dataclasses.replace(config.session, free_space_from=free)
            session = MappingSession(params, options)
        except ValueError as exc:
            raise ReplayError(str(exc)) from None
        if not mapping:
            warn(f'no topic of bag {path.name} feeds the mapper (topics: '
                 f'{", ".join(sorted(bag.topics)) or "none"}); the map is the entrance alone')
        read: Counter[str] = Counter()
        undecodable: Counter[str] = Counter()
        first_error: dict[str, str] = {}
        damage: str | None = None
        handle = session.handle
        batch = bag.read_batch(mapping) if config.fast_read else None
        try:
            if batch is not None:
                read.update({topic: n for topic, n in batch.counts.items() if n})
                decoders = {topic: bag.decoder(topic) for topic in mapping}
                for stamp_ns, topic, raw in batch.messages:
                    try:
                        msg = decoders[topic](raw)
                    except BagError as exc:
                        first_error.setdefault(topic, str(exc))
                        undecodable[topic] += 1
                        continue
                    channel, key = mapping[topic]
                    handle(channel, msg, key)
                    if on_message is not None:
                        on_message(stamp_ns, session)
            else:
                plain = bag.deserialize
                fast = {topic: bag.decoder(topic) for topic in mapping} if config.fast_read \
                    else {}
                for message in bag.messages():
                    topic = message.topic
                    read[topic] += 1
                    route = mapping.get(topic)
                    if route is None:
                        continue
                    decode = fast.get(topic)
                    try:
                        msg = plain(message) if decode is None else decode(message.rawdata)
                    except BagError as exc:
                        first_error.setdefault(topic, str(exc))
                        undecodable[topic] += 1
                        continue
                    handle(route[0], msg, route[1])
                    if on_message is not None:
                        on_message(message.timestamp_ns, session)
        except BagError as exc:
            damage = str(exc)
        session.flush()
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
        shortfall = bag.shortfall()
        problems = [p for p in (damage, shortfall) if p]
        for topic, n in sorted(undecodable.items()):
            problems.append(f'{n} message(s) of {topic} do not decode: {first_error[topic]}')
        duration_s = bag.duration_ns / 1e9
        n_read = sum(read.values())
        summary = session.summary()
        if summary['waypoints'] >= 10 and summary['edges'] < summary['waypoints'] // 4:
            p = session.som.params
            warn(f'only {summary["edges"]} edges for {summary["waypoints"]} waypoints: '
                 f'consecutive positions more than max_step ({p.max_step:g} m) apart count as '
                 'jumps and link nothing; for a vehicle whose fixes are metres apart use a '
                 'parameter file scaled to it (config/gps_route.yaml)')
        report: dict[str, Any] = {
            'tool': 'csom replay',
            'bag': str(path),
            **({'namespace': config.namespace} if config.namespace else {}),
            'storage': bag.storage,
            'ros_distro': bag.distro,
            'distro_source': bag.distro_source,
            'duration_s': round(duration_s, 6),
            'listed': bag.listed_count,
            'read': n_read,
            'complete': not problems,
            'problems': problems,
            'topics': {
                name: {'type': t.msgtype, 'listed': t.listed, 'read': read.get(name, 0),
                       'input': mapping[name][0] if name in mapping else None,
                       **({'skipped': t.skipped} if t.skipped else {}),
                       **({'undecodable': undecodable[name]} if name in undecodable else {})}
                for name, t in sorted(bag.topics.items())},
            'inputs': {ch: sorted(t for t, (c, _) in mapping.items() if c == ch)
                       for ch in dict.fromkeys(c for c, _ in mapping.values())},
            'free_space_from': free,
            'free_space_from_reason': free_why,
            'options': {k: v for k, v in asdict(options).items()},
            'params': params.to_dict(),
            'skipped_types': dict(bag.skipped_types),
            **{k: summary[k] for k in ('received', 'used', 'rejected', 'observations')},
            'clamped_ranges': session.assembler.clamped_ranges,
            'odometry': summary['odometry'],
            'imu': summary['imu'],
            'heading': summary['heading'],
            'walls': summary['walls'],
            'final_pose': _final_pose(session),
            'odometry_choices': session.odometry_choices(),
            'imu_choices': list(session.assembler.notes),
            'datum': list(session.som.datum) if session.som.datum else None,
            **{k: summary[k] for k in ('nodes', 'waypoints', 'victims', 'edges',
                                       'trusted_edges')},
            'reachable_victims': len(session.som.reachable_victims()),
            'wall_seconds': round(wall, 4),
            'cpu_seconds': round(cpu, 4),
            'msgs_per_s': round(n_read / wall, 1) if wall > 0 else None,
            'x_real_time': round(duration_s / wall, 2) if wall > 0 else None,
            'warnings': warnings,
            'outputs': [],
        }
    for text in problems:
        if log is not None:
            print(f'csom replay: INCOMPLETE: {text}', file=log, flush=True)
    status = 1 if problems and not config.allow_partial else 0
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if status == 0:
            inputs = {topic: channel for topic, (channel, _) in mapping.items()}
            figure = {'inputs': inputs, 'pose_source': config.session.pose_source,
                      'free_space_from': free} if config.figure else None
            report['outputs'] = _write_outputs(session, out, path, figure, warn)
        elif log is not None:
            print('csom replay: no map written (pass --allow-partial to map what was read)',
                  file=log, flush=True)
        write_text_atomic(out / REPORT_FILE, json.dumps(report, indent=1, allow_nan=False) + '\n')
    return ReplayResult(session, report, status)


def _final_pose(session: MappingSession) -> dict[str, float] | None:
    """The fused pose at the bag's end (x, y m; yaw rad; their sigmas), None without one."""
    est = session.pose_estimate()
    if est is None or est.stamp is None:
        return None
    c = est.cov
    return {'stamp': est.stamp, 'x': est.x, 'y': est.y, 'yaw': est.yaw,
            'position_sigma': math.sqrt(max(c[0][0] + c[1][1], 0.0) / 2.0),
            'yaw_sigma': math.sqrt(max(c[2][2], 0.0))}


def _write_outputs(session: MappingSession, out: Path, bag_path: Path,
                   figure: dict[str, Any] | None, warn: Any) -> list[str]:
    """map.json, map.geojson and, unless `figure` is None, map.png (its keyword arguments)."""
    som = session.som
    save_som(som, out / MAP_FILE)
    written = [MAP_FILE]
    export_route_graph(som, out / GEOJSON_FILE)
    written.append(GEOJSON_FILE)
    if figure is not None:
        try:
            save_replay_figure(out / FIGURE_FILE, som, bag_path, **figure)
            written.append(FIGURE_FILE)
        except ImportError as exc:
            warn(f'no {FIGURE_FILE}: matplotlib is missing ({exc}); install the plot extra')
    return written


def map_snapshots(bag_path: str | Path, every_s: float, config: ReplayConfig | None = None,
                  ) -> tuple[list[MapState], ReplayResult]:
    """The map as a bag replays into it: a snapshot (`MapState`) at the first message, then
    every `every_s` s of bag time, and one at the end; with the replay's result. What the
    team radio's tests, `tools/team_traffic.py` and `csom bench team` send as deltas."""
    if not every_s > 0.0:
        raise ReplayError(f'snapshots every {every_s!r} s: the period must be positive')
    snaps: list[MapState] = []
    due: list[int] = []
    step = round(every_s * 1e9)

    def take(t_ns: int, session: MappingSession) -> None:
        """Take the map when its next snapshot is due."""
        if not due:
            due.append(t_ns)
        if t_ns >= due[0]:
            snaps.append(session.som.state())
            due[0] += step

    result = replay(bag_path, None, config or ReplayConfig(figure=False), on_message=take)
    snaps.append(result.session.som.state())
    return snaps, result
