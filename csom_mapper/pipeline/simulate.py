"""`csom simulate`: run a debris world headless, as fast as the machine goes, into a rosbag2 bag.

    csom simulate --world paper --seed 0 --duration 120 --out runs/paper0

writes, in the folder `--out`:

- `bag/`: a rosbag2 recording (MCAP by default, `--storage sqlite3` on request, ROS 2 Jazzy
  metadata) with every contract topic the sim node publishes: /clock, /gps/fix, /odom (wheel
  odometry, unless --no-odometry), /imu/data, /ir/front_0..3, /camera/camera_info and
  /victim/detections (one each per camera frame; a PointCloud2, or with `--detections
  detection3d` a vision_msgs/Detection3DArray of the same values), and /sim/ground_truth
  once at sim time 0. The messages are built by msg_defs.sim_messages, the same builder the
  live sim node uses, and each topic records the publisher QoS the sim node offers
  (msg_defs.contract: sensors reliable / volatile, ground truth reliable / transient local,
  /clock reliable), so `ros2 bag play` republishes it as the node would. Log time = header
  stamp = sim time.
- `world.yaml`: a copy of the world file, for plots and evaluation (or the world given to
  `simulate`, e.g. a generated scenario's, saved as a world file).
- `run.json`: the seed, the options, per-topic message counts, and the *true* trajectory
  sampled at 10 Hz (`[t_s, x, y, yaw]`): ground truth for evaluation and figures, never
  read by the mapper.

With `controller` 'frontier' the robot drives to the goals of the map it builds as it runs
(csom_mapper.pipeline.exploring: a MappingSession with the mapper node's defaults, fed each
frame's messages as they are written), and run.json's `exploration` says how many goals it
asked for, chose and dropped, and when the map had no frontier left (the run then ends).

With `robots` N > 1 (`--robots N`) N robots share the world (sim_bridge.team) and the ONE
bag holds them all: robot K's topics under /robot_K/ ('/robot_2/gps/fix', '/robot_2/odom',
...), its header frames prefixed 'robot_K/' ('robot_2/base_link'), /clock and
/sim/ground_truth once; one GPS datum for the team. run.json then also holds `robots`: per
robot its namespace, when it entered and finished its tour, its tour's length and goals, and
its true trajectory (the top-level `trajectory` is robot_1's). A run of one robot writes
what it always did, byte for byte, and its run.json has no team keys.

The options mirror the sim node's parameters (config/sim.yaml). Same world, options and
seed give the same messages, to the bit (all randomness comes from the seed; no wall clock
reaches a message). Progress (sim time, x real time) goes to stderr, updated in place on a
terminal, one final line otherwise.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final, NamedTuple, TextIO

from rosbags.interfaces import Qos

from csom_mapper.bags.writer import BagWriter, make_qos
from csom_mapper.core.errors import CsomError
from csom_mapper.formats.io import read_json, write_text_atomic
from csom_mapper.pipeline.channels import absolute_topic
from csom_mapper.pipeline.exploring import exploring_simulation
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from msg_defs import contract
from msg_defs.sim_messages import DEFAULT_DATUM, SimMessages
from msg_defs.types import RosbagsTypes, jazzy_typestore
from sim_bridge.errors import SimConfigError
from sim_bridge.sim import NS_PER_S, SimConfig, Simulation
from sim_bridge.team import START_DELAY_S, TeamSimulation, check_robots, robot_name
from sim_bridge.world import load_world, resolve_world, save_world
from sim_bridge.world_spec import WorldSpec

__all__ = ['BAG_DIR', 'RECORDED', 'RUN_FILE', 'WORLD_FILE', 'RunFile', 'RunFileError',
           'SimulateOptions', 'read_run_file', 'recorded', 'simulate', 'trajectory_stride']
BAG_DIR = 'bag'
WORLD_FILE = 'world.yaml'
RUN_FILE = 'run.json'
TRAJECTORY_HZ = 10.0
#: Digits of the trajectory's values in run.json (1 µm, 1 µrad).
TRAJECTORY_DIGITS = 6


def trajectory_stride(dt_ns: int) -> int:
    """Every how many sim steps of `dt_ns` the true trajectory takes a sample
    (TRAJECTORY_HZ): run.json's and `csom eval`'s, so a bag scores as its simulated run."""
    return max(1, round(NS_PER_S / (TRAJECTORY_HZ * dt_ns)))


# What the sim node publishes (csom/markers is the mapper's output, not the sim's).
# /odom only when odometry is on (see `recorded`).
RECORDED: tuple[contract.TopicSpec, ...] = (
    contract.CLOCK, contract.GPS_FIX, contract.ODOMETRY, contract.IMU, *contract.IR_TOPICS,
    contract.CAMERA_INFO, contract.DETECTIONS, contract.GROUND_TRUTH)


#: The magnetometer heading's rate when it is on (Hz): a 9-axis IMU's fused yaw, taken at
#: half the IMU's rate.
HEADING_RATE_HZ: Final = 10.0


@dataclass(frozen=True, slots=True)
class SimulateOptions:
    """Everything a run depends on, besides the output folder."""

    world: str = 'paper'
    seed: int = 0
    duration: float = 120.0
    controller: str = 'path'
    gps_model: str = 'uniform'
    gps_noise: float = 0.1
    gps_faults: str = 'none'
    odom_faults: str = 'none'  # a preset of sim_bridge.odom_faults
    imu_faults: str = 'none'  # a preset of sim_bridge.imu_faults
    magnetometer: bool = False  # a 9-axis IMU's heading on imu/heading (sim_bridge.magnetometer)
    ir_noise: float = 0.005
    detection_range: float = 8.0
    odometry: bool = True
    odom_rate: float = 20.0
    odom_slip: float = 0.02
    gps_rate: float = 5.0
    imu_rate: float = 20.0
    ir_rate: float = 10.0
    camera_rate: float = 10.0
    storage: str = 'mcap'
    datum: tuple[float, float, float] = DEFAULT_DATUM
    stop_at_path_end: bool | None = None  # None: on for the path controller, off otherwise
    clock_every: int = 1
    detections: str = 'pointcloud'  # the form of victim/detections (contract.DETECTION_FORMS)
    robots: int = 1  # robots in the world (sim_bridge.team); each under robot_K/ when > 1
    start_delay: float = START_DELAY_S  # s between two robots' earliest entries
    return_home: bool = False  # a team's tours end back at the entrance (sim_bridge.team)
    extra: dict[str, Any] = field(default_factory=dict)  # more SimConfig.from_mapping values

    def sim_config(self) -> SimConfig:
        """The SimConfig, built the way the sim node builds it from its parameters."""
        values: dict[str, Any] = {
            'controller': self.controller,
            'gps_rate_hz': self.gps_rate, 'imu_rate_hz': self.imu_rate,
            'ir_rate_hz': self.ir_rate, 'camera_rate_hz': self.camera_rate,
            'odom_rate_hz': self.odom_rate if self.odometry else 0.0,
            'heading_rate_hz': HEADING_RATE_HZ if self.magnetometer else 0.0,
            'gps': {'model': self.gps_model, 'horizontal': self.gps_noise,
                    'vertical': self.gps_noise, 'faults': self.gps_faults},
            'ir': {'noise': self.ir_noise},
            'odom': {'slip': self.odom_slip, 'faults': self.odom_faults},
            'imu': {'faults': self.imu_faults},
            'camera': {'detection_range': self.detection_range},
        }
        if self.controller in ('explore', 'frontier'):
            values['time_limit'] = self.duration
        values.update(self.extra)
        return SimConfig.from_mapping(values)

    @property
    def stops_at_path_end(self) -> bool:
        """Whether the run ends when the controller is done (default: the path controller, and
        the frontier explorer once the map has no frontier left)."""
        if self.stop_at_path_end is None:
            return self.controller in ('path', 'frontier')
        return self.stop_at_path_end


class Progress:
    """'sim 12.0/120.0 s, 85x real time' on a stream: in place on a terminal, else once at end."""

    def __init__(self, stream: TextIO | None, total_s: float, *, every_s: float = 0.25) -> None:
        self.stream = stream
        self.total_s = total_s
        self.every_s = every_s
        self.live = bool(stream is not None and stream.isatty())
        self.start = time.perf_counter()
        self._last = -math.inf

    def _line(self, sim_s: float) -> str:
        wall = time.perf_counter() - self.start
        rtf = sim_s / wall if wall > 0 else math.inf
        return f'sim {sim_s:6.1f}/{self.total_s:.1f} s, {rtf:6.1f}x real time'

    def update(self, sim_s: float) -> None:
        """Redraw, at most every `every_s` wall seconds, on a terminal only."""
        if not self.live:
            return
        now = time.perf_counter()
        if now - self._last >= self.every_s:
            self._last = now
            assert self.stream is not None
            self.stream.write('\r' + self._line(sim_s))
            self.stream.flush()

    def done(self, sim_s: float, note: str = '') -> None:
        """The final line (ends the in-place line)."""
        if self.stream is None:
            return
        self.stream.write(('\r' if self.live else '') + self._line(sim_s) + note + '\n')
        self.stream.flush()


def recorded(config: SimConfig,
             detections: str = 'pointcloud') -> tuple[contract.TopicSpec, ...]:
    """The topics a run with this config writes: RECORDED, /odom only if odometry is on,
    /victim/detections in the form `detections` (contract.DETECTION_FORMS), and the
    magnetometer's /imu/heading if it is on."""
    form = contract.DETECTION_FORMS[detections]
    topics = tuple(form if spec is contract.DETECTIONS else spec for spec in RECORDED
                   if config.odom_rate_hz > 0 or spec is not contract.ODOMETRY)
    return (*topics, contract.HEADING) if config.heading_rate_hz > 0 else topics


def _qos(spec: contract.QosSpec) -> Qos:
    return make_qos(reliability=spec.reliability.value, durability=spec.durability.value,
                    history=spec.history.value, depth=spec.depth)


def _jsonable(value: Any) -> Any:
    """Options and configs as strict JSON: tuples as lists, inf as a string."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def simulate(out: str | Path, options: SimulateOptions, *,
             progress: TextIO | None = None, overwrite: bool = False,
             world: WorldSpec | None = None) -> dict[str, Any]:
    """Run the simulation into `out` (bag/, world.yaml, run.json); returns run.json's content.

    `world` runs that world (saved as world.yaml) instead of `options.world`'s file.

    Raises SimError (world, config), BagError (bag) or FileExistsError (`out` holds a run
    and not `overwrite`).
    """
    out = Path(out)
    world_path: Path | None = None
    if world is None:
        world_path = resolve_world(options.world)
        world = load_world(world_path)
    config = options.sim_config()
    check_robots(options.robots)
    if options.return_home and options.robots == 1:
        raise SimConfigError('return_home ends the tours of a team: give robots > 1 (one '
                             "robot's tour is the world's own path)")
    if options.robots != 1 and options.controller == 'frontier':
        raise SimConfigError("controller 'frontier' drives one robot (a team's allocation of "
                             'frontiers is not built); use --robots 1')
    store = jazzy_typestore()
    messages = SimMessages(RosbagsTypes(store), datum=options.datum,
                           clock_every=options.clock_every, camera=config.camera,
                           detections=options.detections)
    bag_path = out / BAG_DIR
    if bag_path.exists() or (out / RUN_FILE).exists():
        if not overwrite:
            raise FileExistsError(f'{out} already holds a run ({BAG_DIR}/ or {RUN_FILE}); '
                                  'choose another --out or pass --overwrite')
        shutil.rmtree(bag_path, ignore_errors=True)
        (out / RUN_FILE).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    if world_path is None:
        save_world(world, out / WORLD_FILE)
    else:
        shutil.copyfile(world_path, out / WORLD_FILE)

    if options.robots != 1:
        return _simulate_team(out, options, world, config, store, messages, progress)
    goals = None
    if options.controller == 'frontier':
        # the robot's own mapper, the live node's defaults, fed as the sim runs
        session = MappingSession(options=SessionOptions(datum=options.datum))
        sim, goals = exploring_simulation(world, config, options.seed, session)
    else:
        sim = Simulation(world, config, options.seed)
    sample_every = trajectory_stride(config.dt_ns)
    trajectory: list[list[float]] = []
    bar = Progress(progress, options.duration)
    wall0 = time.perf_counter()
    steps = 0
    with BagWriter(bag_path, storage=options.storage, typestore=store) as bag, sim:
        serialize = store.serialize_cdr
        names: dict[str, tuple[str, str]] = {}
        for spec in recorded(config, options.detections):
            name = absolute_topic(spec.name)
            bag.add_topic(name, spec.msg_type, qos=_qos(spec.pub_qos))
            names[spec.name] = (name, spec.msg_type)
        gt = messages.ground_truth(world)
        name, msgtype = names[gt.topic]
        bag.write(name, gt.stamp_ns, serialize(gt.msg, msgtype))
        write = bag.write
        for frame in sim.run(options.duration, stop_when_done=options.stops_at_path_end):
            made = list(messages.frame_messages(frame))
            for m in made:
                name, msgtype = names[m.topic]
                write(name, m.stamp_ns, serialize(m.msg, msgtype))
            if goals is not None:
                goals.feed(made)
            if frame.step % sample_every == 0:
                p = frame.true_pose
                trajectory.append([frame.stamp_ns / NS_PER_S, p.x, p.y, p.yaw])
            steps = frame.step + 1
            if steps % 100 == 0:
                bar.update(sim.stamp_ns / NS_PER_S)
        sim_s = sim.stamp_ns / NS_PER_S
        ended = 'controller done' if sim.done and options.stops_at_path_end and \
            sim_s < options.duration - 1e-9 else 'duration reached'
        p = sim.robot.pose
        if not trajectory or trajectory[-1][0] < sim_s:
            trajectory.append([sim_s, p.x, p.y, p.yaw])
        counts = dict(bag.counts)
    wall = time.perf_counter() - wall0
    bar.done(sim_s, f'; {sum(counts.values())} messages, {ended}')
    info = _run_info(options, world, config, steps=steps, sim_s=sim_s, ended=ended,
                     counts=counts, wall=wall)
    if goals is not None:
        info['exploration'] = goals.facts()
    info.update({
        'trajectory_note': 'ground truth for evaluation and figures; never used by the mapper',
        'trajectory_hz': TRAJECTORY_HZ,
        'trajectory': [[round(v, TRAJECTORY_DIGITS) for v in row] for row in trajectory],
    })
    _write_run_file(out / RUN_FILE, info)
    return info


def _run_info(options: SimulateOptions, world: WorldSpec, config: SimConfig, *, steps: int,
              sim_s: float, ended: str, counts: dict[str, int], wall: float) -> dict[str, Any]:
    """run.json's facts of a run, in their order, before its trajectories."""
    return {
        'tool': 'csom simulate',
        'world': world.name,
        'world_file': WORLD_FILE,
        'bag': BAG_DIR,
        'storage': options.storage,
        'seed': options.seed,
        'options': _options_json(options),
        'sim_config': _jsonable(asdict(config)),
        'datum': list(options.datum),
        'steps': steps,
        'sim_seconds': sim_s,
        'ended': ended,
        'counts': counts,
        'wall_seconds': round(wall, 3),
        'real_time_factor': round(sim_s / wall, 2) if wall > 0 else None,
    }


def _options_json(options: SimulateOptions) -> dict[str, Any]:
    """run.json's options: all but `extra`, and the team's only for a team (so a run of one
    robot's run.json is what it was before teams)."""
    team = () if options.robots != 1 else ('robots', 'start_delay', 'return_home')
    return _jsonable({k: v for k, v in asdict(options).items()
                      if k != 'extra' and k not in team})


def team_topic(robot: str, spec: contract.TopicSpec) -> str:
    """A team bag's name of a contract topic: global ones (/clock, sim/ground_truth) as they
    are, the others under the robot's namespace ('/robot_2/gps/fix')."""
    if spec.name.startswith('/') or spec is contract.GROUND_TRUTH:
        return absolute_topic(spec.name)
    return f'/{robot}/{spec.name}'


def _simulate_team(out: Path, options: SimulateOptions, world: WorldSpec, config: SimConfig,
                   store: Any, messages: SimMessages, progress: TextIO | None) -> dict[str, Any]:
    """`simulate` of several robots (sim_bridge.team) into one bag: each robot's topics under
    robot_K/, its frames prefixed robot_K/, /clock and /sim/ground_truth once."""
    bag_path = out / BAG_DIR
    sample_every = trajectory_stride(config.dt_ns)
    n = options.robots
    robots = [robot_name(k + 1) for k in range(n)]
    per_robot = [SimMessages(RosbagsTypes(store), datum=options.datum,
                             clock_every=options.clock_every, camera=config.camera,
                             detections=options.detections, frame_prefix=f'{r}/')
                 for r in robots]
    trajectories: list[list[list[float]]] = [[] for _ in range(n)]
    bar = Progress(progress, options.duration)
    wall0 = time.perf_counter()
    specs = recorded(config, options.detections)
    with TeamSimulation(world, config, options.seed, robots=n,
                        start_delay=options.start_delay,
                        return_home=options.return_home) as team, \
            BagWriter(bag_path, storage=options.storage, typestore=store) as bag:
        serialize = store.serialize_cdr
        names: list[dict[str, tuple[str, str]]] = [{} for _ in range(n)]
        shared = [spec for spec in specs if team_topic('', spec) == absolute_topic(spec.name)]
        order: list[tuple[int | None, contract.TopicSpec]] = [
            (None, spec) for spec in shared if spec is not contract.GROUND_TRUTH]
        order += [(k, spec) for k in range(n) for spec in specs if spec not in shared]
        order += [(None, spec) for spec in shared if spec is contract.GROUND_TRUTH]
        for k_or_none, spec in order:
            name = team_topic('' if k_or_none is None else robots[k_or_none], spec)
            bag.add_topic(name, spec.msg_type, qos=_qos(spec.pub_qos))
            for k in range(n) if k_or_none is None else (k_or_none,):
                names[k][spec.name] = (name, spec.msg_type)
        gt = messages.ground_truth(world)
        name, msgtype = names[0][gt.topic]
        bag.write(name, gt.stamp_ns, serialize(gt.msg, msgtype))
        write = bag.write
        for frames in team.run(options.duration, stop_when_done=options.stops_at_path_end):
            for k, frame in enumerate(frames):
                if frame is None:
                    continue
                for m in per_robot[k].frame_messages(frame):
                    if k > 0 and m.topic == contract.CLOCK.name:
                        continue  # one clock: robot 1's, which runs from step 0
                    name, msgtype = names[k][m.topic]
                    write(name, m.stamp_ns, serialize(m.msg, msgtype))
                if frame.step % sample_every == 0:
                    p = frame.true_pose
                    trajectories[k].append([frame.stamp_ns / NS_PER_S, p.x, p.y, p.yaw])
            if team.step_count % 100 == 0:
                bar.update(team.stamp_ns / NS_PER_S)
        sim_s = team.stamp_ns / NS_PER_S
        ended = 'controller done' if team.done and options.stops_at_path_end and \
            sim_s < options.duration - 1e-9 else 'duration reached'
        for k, member in enumerate(team.members):
            p = member.robot.pose
            if team.entered_ns[k] is not None and (not trajectories[k]
                                                   or trajectories[k][-1][0] < sim_s):
                trajectories[k].append([sim_s, p.x, p.y, p.yaw])
        counts = dict(bag.counts)
    wall = time.perf_counter() - wall0
    bar.done(sim_s, f'; {n} robots, {sum(counts.values())} messages, {ended}')

    def seconds(ns: int | None) -> float | None:
        return None if ns is None else ns / NS_PER_S

    members = []
    for k in range(n):
        tour = None if team.tours is None else team.tours[k]
        members.append({
            'name': robots[k], 'namespace': f'/{robots[k]}', 'frame_prefix': f'{robots[k]}/',
            'entered_s': seconds(team.entered_ns[k]), 'done_s': seconds(team.done_ns[k]),
            'tour_length_m': None if tour is None else round(tour.length, 3),
            'goals': None if tour is None else list(tour.goals),
            'trajectory': [[round(v, TRAJECTORY_DIGITS) for v in row]
                           for row in trajectories[k]],
        })
    info = _run_info(options, world, config, steps=team.step_count, sim_s=sim_s, ended=ended,
                     counts=counts, wall=wall)
    info.update({
        'trajectory_note': 'ground truth for evaluation and figures; never used by the mapper; '
                           "'trajectory' is robot_1's, each robot's is under 'robots'",
        'trajectory_hz': TRAJECTORY_HZ,
        'robots': members,
        'trajectory': members[0]['trajectory'],
    })
    _write_run_file(out / RUN_FILE, info)
    return info


def _write_run_file(path: Path, info: dict[str, Any]) -> None:
    """run.json, atomically: indented, one trajectory sample per line (a team's robots each
    with their trajectory likewise, under 'robots')."""
    head = {k: v for k, v in info.items() if k not in ('trajectory', 'robots')}
    text = json.dumps(head, indent=1, allow_nan=False)[:-2]
    if 'robots' in info:
        parts = []
        for member in info['robots']:
            facts = {k: v for k, v in member.items() if k != 'trajectory'}
            inner = json.dumps(facts, indent=1, allow_nan=False)[:-2].replace('\n', '\n  ')
            rows = ',\n'.join('    ' + json.dumps(row, allow_nan=False)
                              for row in member['trajectory'])
            parts.append(f'  {inner},\n   "trajectory": [\n{rows}\n   ]\n  }}')
        text += ',\n "robots": [\n' + ',\n'.join(parts) + '\n ]'
    rows = ',\n'.join('  ' + json.dumps(row, allow_nan=False) for row in info['trajectory'])
    text += f',\n "trajectory": [\n{rows}\n ]\n}}\n'
    write_text_atomic(path, text)


class RunFileError(CsomError, ValueError):
    """A run.json that cannot be read, or not one `simulate` wrote."""


class RunFile(NamedTuple):
    """run.json as `simulate` wrote it: its facts and the true trajectory."""

    info: dict[str, Any]  # seed, options, counts, datum, ...: all but the trajectory
    trajectory: tuple[tuple[float, float], ...]  # the true (x, y), TRAJECTORY_HZ


def read_run_file(path: str | Path, *, robot: str | None = None) -> RunFile:
    """Read a run.json (`_write_run_file`'s); RunFileError says what is wrong. `robot` (a
    team run's 'robot_2') takes that robot's trajectory; a run of one robot has only
    robot_1's, the top-level one."""
    doc = read_json(path, what='run file', error=RunFileError)
    try:
        rows = doc['trajectory']
        if robot is not None:
            members = {m['name']: m for m in doc.get('robots', ())}
            if robot in members:
                rows = members[robot]['trajectory']
            elif members or robot != 'robot_1':
                raise RunFileError(f'{path}: no robot {robot!r} in this run (its robots: '
                                   f'{", ".join(members) or "robot_1"})')
        trajectory = tuple((float(r[1]), float(r[2])) for r in rows)
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        if isinstance(exc, RunFileError):
            raise
        raise RunFileError(f'{path}: not a csom simulate run file '
                           f'({type(exc).__name__}: {exc})') from None
    return RunFile({k: v for k, v in doc.items() if k not in ('trajectory', 'robots')},
                   trajectory)
