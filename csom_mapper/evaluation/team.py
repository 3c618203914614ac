"""`csom eval --robots N --comms C`: a team's run, each robot mapping on board, its map's
deltas over a radio with a link model to a base, scored at the base (docs/team.md).

One run, all in one process and deterministic (a seed gives the same team map to the bit):

- The world and N robots in it (sim_bridge.team.TeamSimulation, the scripted tours split
  among them); each robot's messages go to its own MappingSession (the live mapper's code,
  csom-projected's settings, the team datum the sim's entrance), as they are made.
- Every DELTA_PERIOD_S of sim time each robot that has entered sends what its map changed
  (csom_mapper/core/team_link.py DeltaSender, at most one link budget of bytes), through the
  relay (csom_mapper/core/team_radio.py) to the base's DeltaReceiver, which acknowledges
  every ACK_PERIOD_S back through the relay. After every BASE_TICK_S in which a packet was
  applied the base merges its mirrors into the team map (merge_maps) and notes the victims
  it reports.
- `--controller frontier` (TEAM_CONTROLLERS): no tours; each robot drives to its own
  map's frontier goals (csom_mapper/pipeline/exploring.py's MapGoals over its session, a
  FrontierExplorer). With every delta it claims its goal at the base, and with every ack
  the base's GoalBoard tells it the goals other robots keep, which its planner keeps
  CLAIM_RADIUS away from, and where they drove, which it keeps SEEN_RADIUS away from while
  it has another frontier (csom_mapper/core/team_goals.py). The info has each robot's path
  length and goal counts, and `shared_goal_s` / `shared_goal_longest_s`: the sim time in
  which two robots' goals lay within CLAIM_RADIUS (in all, the longest stretch).
  `TeamOptions.share_goals` False runs the same team without the claims (each robot on
  its own map's goals alone), what the sharing is measured against.
- Links (`COMMS`): `perfect` (every packet at once), `dropout` (`DROPOUT`: a 2.4 GHz mesh's
  range through walls, 2 % loss, 20 ms delay, 25,000 bytes/s per robot, with the walls
  between a robot and the base at the entrance counted from the world's footprints,
  sim_bridge.team.WALL_THICKNESS_M each) and `rendezvous` (no link until the last
  RENDEZVOUS_SHARE of the run's planned length, the latest robot's entry plus its tour at
  the controller's speed, as an operator plans a rendezvous; then the building link without
  range until the run ends).

Methods (`TEAM_METHODS`): `team`, the base's team map, scored as one robot's map is
(csom_mapper/evaluation/scoring.py; coverage over every robot's true path, no driven route
ratio: no one robot drove it); `team-no-merge`, the base's mirrors of the robots' maps side by
side, as a base without the merge would report them (what reached it over the same radio):
their victims together (so every person seen twice is a duplicate and a false victim), no
graph metrics (there is no one graph); `central-raw`, one map fed every robot's raw sensor
messages over a perfect link in time order (csom_mapper/pipeline/central.py: one graph,
victim set and evidence grid, each robot with its own pose filter and its own walk), the
quality ceiling of the team's design, from the same run's messages: its time_to_all_victims_s
is the stamp of the observation that completed its victims (nothing in flight), no report
latency (no robot reports on board), and its radio is the sensor messages themselves
(bytes_per_robot_min = raw_bytes_per_robot_min, raw_to_team_ratio 1).

Metrics beyond a map's (each defined in csom_mapper/evaluation/metrics.py or here):
duplicate_reports; time_to_all_victims_s at the base (after each base tick);
report_latency_p50_s / p95_s: per true victim, from the first time any robot's own map
reported it (a reported node within the match radius) to the first base tick at which the
team map did (the packets still in flight when the run ends land within a second, stamped
when they land); bytes_per_robot_min: every packet a robot handed the radio, resends included,
per robot per minute of the run; raw_bytes_per_robot_min: the robot's sensor messages
serialized as CDR (what a central mapper would need over the radio), and their ratio.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Final

import numpy as np

from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.state import MapState
from csom_mapper.core.team_goals import CLAIM_RADIUS, SEEN_RADIUS, GoalBoard, GoalClaimer
from csom_mapper.core.team_link import (
    BOARD_KIND,
    CLAIM_KIND,
    DeltaReceiver,
    DeltaSender,
    packet_kind,
)
from csom_mapper.core.team_radio import PRESETS, LinkModel, Relay
from csom_mapper.core.victims import SHOWN
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.metrics import (
    coverage,
    duplicate_reports,
    missed_persons,
    time_to_all_victims,
    victim_metrics,
)
from csom_mapper.evaluation.scoring import (
    ROUTES,
    RecordingSOM,
    score_csom,
    true_route_lengths,
)
from csom_mapper.evaluation.simulated import make_world, path_length, sim_config
from csom_mapper.evaluation.spec import METRICS, EvalOptions, SeedResult
from csom_mapper.pipeline.central import CentralSession
from csom_mapper.pipeline.channels import absolute_topic
from csom_mapper.pipeline.exploring import MapGoals
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from msg_defs.sim_messages import DEFAULT_DATUM, SimMessages
from msg_defs.types import RosbagsTypes, jazzy_typestore
from sim_bridge.controllers import FrontierExplorer
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.sim import NS_PER_S
from sim_bridge.team import (
    START_DELAY_S,
    TeamSimulation,
    check_robots,
    robot_name,
    wall_counter,
)

__all__ = ['COMMS', 'TEAM_CONTROLLERS', 'TEAM_METHODS', 'TEAM_METRICS', 'TeamOptions',
           'evaluate_team_seed', 'link_model']

COMMS: Final = ('perfect', 'dropout', 'rendezvous')
#: What drives a team: its shares of the scripted tour, or each robot its own map's frontier
#: goals, shared out at the base (csom_mapper/core/team_goals.py)
TEAM_CONTROLLERS: Final = ('path', 'frontier')
TEAM_METHODS: Final = ('team', 'team-no-merge', 'central-raw')
TEAM_EXTRA: Final = ('duplicate_reports', 'report_latency_p50_s', 'report_latency_p95_s',
                     'bytes_per_robot_min', 'raw_bytes_per_robot_min', 'raw_to_team_ratio')
TEAM_METRICS: Final = (*[m for m in METRICS if m not in ('us_per_obs', 'train_s')],
                       *TEAM_EXTRA)
#: s between two deltas of a robot, two acknowledgements of the base, two merges at it
DELTA_PERIOD_S: Final = 1.0
ACK_PERIOD_S: Final = 1.0
BASE_TICK_S: Final = 0.5
#: the share of `duration` at the end of a `rendezvous` run when the link is up
RENDEZVOUS_SHARE: Final = 0.1
#: bytes a robot may hand the radio per delta period (the building link's burst)
SEND_BUDGET: Final = 3000
#: `dropout`: the relay's building preset with walls of 3 dB (interior partitions of
#: plasterboard or thin block at 2.4 GHz; an assumption, as the preset's 10 dB of brick and
#: concrete leaves no link at all a few walls into the generated mazes, whose walls stand 1 m
#: apart): through w walls the 30 m range falls to 30 / 10 ** (w / 10) m, 9.5 m at five.
DROPOUT: Final = replace(PRESETS['building'], wall_db=3.0)
#: the relay's seed stream, apart from the sim's (a seed gives one link as one world)
_RELAY_SEED: Final = 7919


@dataclass(frozen=True, slots=True)
class TeamOptions:
    """How many robots, which link (`COMMS`), and whether each tour ends with the way back
    to the entrance (`return_home`: sim_bridge/team.py)."""

    robots: int = 2
    comms: str = 'perfect'
    return_home: bool = False
    # --controller frontier: the goals shared out at the base (False: each robot on its own
    # map's goals alone, the claims not sent; what the sharing is measured against)
    share_goals: bool = True

    def __post_init__(self) -> None:
        check_robots(self.robots)
        if self.return_home and self.robots == 1:
            raise EvalError('--return-home ends the tours of a team: give --robots 2 or more')
        if self.comms not in COMMS:
            raise EvalError(f'comms {self.comms!r}: use one of {", ".join(COMMS)}')


def link_model(comms: str, planned_s: float, robots: Sequence[str]) -> LinkModel:
    """The relay's model of `comms` (module docstring); `planned_s` is the run's planned
    length, whose last RENDEZVOUS_SHARE is the rendezvous."""
    if comms == 'perfect':
        return PRESETS['perfect']
    if comms == 'dropout':
        return DROPOUT
    if comms == 'rendezvous':
        opens = (1.0 - RENDEZVOUS_SHARE) * planned_s
        return replace(PRESETS['rendezvous'],
                       schedule={r: ((opens, opens + 3600.0),) for r in robots})
    raise EvalError(f'comms {comms!r}: use one of {", ".join(COMMS)}')


def _shown(state: MapState) -> list[tuple[float, float]]:
    """The positions of a map's reported victims (active or confirmed, not merged)."""
    shown = {r.id for r in state.victims if r.state in SHOWN and r.merged_into is None}
    return [(n.position[0], n.position[1]) for n in state.nodes if n.id in shown]


def _shown_of(state: MapState | None) -> list[tuple[float, float]]:
    """`_shown` of a mirror the base may not have yet (None: nothing)."""
    return [] if state is None else _shown(state)


def _first_reported(timeline: Sequence[tuple[float, Sequence[tuple[float, float]]]],
                    truth: np.ndarray, radius: float) -> list[float | None]:
    """Per true victim the first stamp of `timeline` with a reported node within `radius`."""
    first: list[float | None] = [None] * len(truth)
    for stamp, nodes in timeline:
        if not len(nodes):
            continue
        pts = np.asarray(nodes, dtype=float)[:, :2]
        for j, t in enumerate(truth):
            if first[j] is None and np.min(np.hypot(*(pts - t).T)) <= radius:
                first[j] = float(stamp)
        if all(f is not None for f in first):
            break
    return first


def _planned_length(sim: TeamSimulation, speed: float) -> float:
    """The run's planned length (s): the latest robot's entry plus its tour at the path
    controller's speed (a team of one: its path's length)."""
    if sim.tours is None:
        path = sim.world.path
        return sum(math.dist(a, b) for a, b in itertools.pairwise(path)) / speed
    return max(k * START_DELAY_S + tour.length / speed for k, tour in enumerate(sim.tours))


def _driven(receiver: DeltaReceiver, names: Sequence[str]) -> dict[str, list[tuple[float,
                                                                                  float]]]:
    """Each robot's waypoints (x, y) as the base's mirror of its map holds them."""
    out: dict[str, list[tuple[float, float]]] = {}
    for r in names:
        mirror = receiver.mirror(r)
        out[r] = [] if mirror is None else [(n.position[0], n.position[1]) for n in mirror.nodes
                                            if n.kind.value == 'waypoint']
    return out


def _team_state(receiver: DeltaReceiver, params: CsomParams) -> MapState:
    """The base's team map now: the merge of its mirrors, or an empty map in the team datum
    before any robot's map arrived."""
    merged = receiver.team_map(datum=DEFAULT_DATUM)
    if merged is None:
        return ConstructiveSOM(params, datum=DEFAULT_DATUM).state()
    return merged.state


def _percentile(values: Sequence[float], q: float) -> float | None:
    """The q-th percentile (linear, numpy's default) of `values`; None when empty."""
    return float(np.percentile(values, q)) if values else None


def evaluate_team_seed(options: EvalOptions, team: TeamOptions, seed: int) -> SeedResult:
    """One team run (module docstring): its methods' scores and its facts."""
    wall_start = time.perf_counter()
    world = make_world(options.scenario, seed)
    gt = GroundTruth(world)
    config = sim_config(options)
    names = [robot_name(k + 1) for k in range(team.robots)]
    store = jazzy_typestore()
    types = RosbagsTypes(store)
    builders = [SimMessages(types, camera=config.camera, frame_prefix=f'{r}/') for r in names]
    serialize = store.serialize_cdr
    params = options.params.replace(victim_position_mode='projected')
    session_options = SessionOptions(datum=DEFAULT_DATUM).with_settings(options.session)
    soms = [RecordingSOM(params) for _ in names]
    sessions = [MappingSession(options=session_options, som=som) for som in soms]
    senders = [DeltaSender(r, epoch=1) for r in names]
    # central-raw: one map fed every robot's messages as they are made (a perfect link)
    central_som = RecordingSOM(params)
    central = CentralSession(names, options=session_options, som=central_som)
    receiver = DeltaReceiver(names)
    entrance = (world.entrance[0], world.entrance[1], 0.0)
    poses: dict[str, tuple[float, float, float]] = dict.fromkeys(names, entrance)

    def where(robot: str, _t: float) -> tuple[float, float, float]:
        """The robot's true position now, for the range model."""
        return poses[robot]

    walls = wall_counter(gt)
    # --controller frontier: each robot drives to its own map's goals, claimed at the base
    exploring = options.controller == 'frontier'
    goals = [MapGoals(s) for s in sessions] if exploring else []
    for g in goals:
        g.avoid_radius, g.seen_radius = CLAIM_RADIUS, SEEN_RADIUS
    claimers = [GoalClaimer(r) for r in names] if exploring and team.share_goals else []
    board = GoalBoard(names) if exploring and team.share_goals else None
    # sim time in which two robots' goals lay within CLAIM_RADIUS: in all, the longest stretch
    shared_s = shared_run = shared_longest = 0.0
    step_s = config.dt_ns / NS_PER_S
    explorers = [FrontierExplorer(config.robot, g, speed=config.speed,
                                  time_limit=config.time_limit) for g in goals] or None

    raw_bytes = [0] * len(names)
    sent_bytes = [0] * len(names)
    paths: list[list[tuple[float, float]]] = [[] for _ in names]
    base_timeline: list[tuple[float, list[tuple[float, float]]]] = []
    # what a base without the merge reports: every mirror's victims side by side
    apart_timeline: list[tuple[float, list[tuple[float, float]]]] = []
    team_state: MapState | None = None
    next_send, next_ack, next_tick = DELTA_PERIOD_S, ACK_PERIOD_S, BASE_TICK_S
    fresh = False
    every = round(0.1 * NS_PER_S / config.dt_ns)  # the true paths at 10 Hz

    relay: Relay

    def deliver(now: float) -> float | None:
        """The packets arriving by `now` applied (uplink) or acknowledged (downlink); the
        arrival time of the last one the base applied (None: none)."""
        applied = None
        for d in relay.deliver(now):
            kind = packet_kind(d.data)
            if d.uplink and board is not None and kind == CLAIM_KIND:
                board.receive(d.data, d.time)
            elif d.uplink:
                if receiver.receive(d.data).outcome == 'applied':
                    applied = d.time
            elif claimers and kind == BOARD_KIND:
                claimers[names.index(d.robot)].take(d.data, d.time)
            else:
                senders[names.index(d.robot)].on_ack(d.data)
        return applied

    def note(now: float) -> None:
        """The base's team map now, and what it reports with and without the merge."""
        nonlocal team_state
        team_state = _team_state(receiver, params)
        base_timeline.append((now, _shown(team_state)))
        apart_timeline.append((now, [p for r in names for p in _shown_of(receiver.mirror(r))]))

    def send(now: float) -> None:
        """Each entered robot's delta of the last period, as much as its budget lets go."""
        for k, robot in enumerate(names):
            if not soms[k].consumed:
                continue  # not entered yet: no map to send
            senders[k].update(soms[k].state())
            for packet in senders[k].due(now, SEND_BUDGET):
                sent_bytes[k] += len(packet)
                relay.send(now, robot, packet)
            if claimers:  # the robot's goal, claimed
                goal = goals[k].planner.goal
                pose = goals[k].pose()
                packet = claimers[k].claim(None if goal is None else goal.point,
                                           0.0 if goal is None else goal.cost,
                                           (0.0, 0.0) if pose is None else pose[:2])
                sent_bytes[k] += len(packet)
                relay.send(now, robot, packet)

    # a team of one is one Simulation, driven by its controller
    one = explorers[0] if explorers is not None and team.robots == 1 else None
    with TeamSimulation(world, config, seed, robots=team.robots, start_delay=START_DELAY_S,
                        return_home=team.return_home, controller=one,
                        controllers=explorers if one is None else None) as sim:
        # explorers have no plan: their run is the duration
        planned = options.duration if exploring else min(_planned_length(sim, config.speed),
                                                         options.duration)
        relay = Relay(link_model(team.comms, planned, names), seed=seed * 1000 + _RELAY_SEED,
                      position=where, base=entrance, walls=walls)
        for frames in sim.run(options.duration, stop_when_done=True):
            now = 0.0
            for k, frame in enumerate(frames):
                if frame is None:
                    continue
                now = frame.stamp_ns / NS_PER_S
                poses[names[k]] = (frame.true_pose.x, frame.true_pose.y, 0.0)
                if frame.step % every == 0:
                    paths[k].append((frame.true_pose.x, frame.true_pose.y))
                for m in builders[k].frame_messages(frame):
                    route = ROUTES.get(absolute_topic(m.topic))
                    if route is None:
                        continue
                    raw_bytes[k] += len(serialize(m.msg, m.msg.__msgtype__))
                    sessions[k].handle(route[0], m.msg, route[1])
                    central.handle(names[k], route[0], m.msg, route[1])
            now = sim.stamp_ns / NS_PER_S
            if now >= next_send:
                send(now)
                next_send += DELTA_PERIOD_S
            fresh = deliver(now) is not None or fresh
            if now >= next_ack:
                for robot, ack in receiver.acks().items():
                    relay.send(now, robot, ack, uplink=False)
                if board is not None:  # with every ack: the others' goals and ways
                    for robot, packet in board.packets(now, _driven(receiver, names)).items():
                        relay.send(now, robot, packet, uplink=False)
                next_ack += ACK_PERIOD_S
            for k, claimer in enumerate(claimers):  # each robot's board, for its next ask
                goals[k].avoid, goals[k].seen = claimer.keep_away(now), claimer.seen(now)
            if exploring:
                held = [g.planner.goal.point for g in goals if g.planner.goal is not None]
                if any(math.dist(a, b) < CLAIM_RADIUS for a, b in itertools.combinations(held, 2)):
                    shared_s += step_s
                    shared_run += step_s
                    shared_longest = max(shared_longest, shared_run)
                else:
                    shared_run = 0.0
            if now >= next_tick:
                if fresh:
                    note(now)
                    fresh = False
                next_tick += BASE_TICK_S
        end = sim.stamp_ns / NS_PER_S
    for session in sessions:
        session.flush()
    central.flush()
    send(end)
    # what was in flight at the end lands (within a second), stamped when it landed
    landed = deliver(end + 1.0)
    if landed is not None or fresh or team_state is None:
        note(end if landed is None else max(end, landed))
    assert team_state is not None
    radius = options.match_radius
    truth = np.array([(v.x, v.y) for v in world.victims], dtype=float).reshape(-1, 2)
    minutes = end / 60.0 if end > 0 else math.nan

    # the base's team map, scored as a map
    base_map = RecordingSOM.from_state(team_state)
    assert isinstance(base_map, RecordingSOM)  # from_state builds its own class
    base_map.victim_timeline = base_timeline
    first_path = next((p for p in paths if p), [(world.entrance[0], world.entrance[1])])
    true_lengths = true_route_lengths(world, gt)
    scores = score_csom(base_map, world, gt, first_path, options,
                        true_lengths=true_lengths, driven=None)
    waypoints = np.array([n.position[:2] for n in team_state.nodes
                          if n.kind.value == 'waypoint'], dtype=float).reshape(-1, 2)
    covered = [coverage(p, waypoints, radius=options.coverage_radius) for p in paths if p]
    scores['coverage'] = statistics.fmean(covered) if covered else None
    shown = _shown(team_state)
    scores['duplicate_reports'] = duplicate_reports(shown, truth, radius=radius)
    robot_first = [min((t for t in ts if t is not None), default=None) for ts in zip(
        *[_first_reported(s.victim_timeline, truth, radius) for s in soms], strict=True)]
    base_first = _first_reported(base_timeline, truth, radius)
    latencies = [b - r for r, b in zip(robot_first, base_first, strict=True)
                 if r is not None and b is not None]
    scores['report_latency_p50_s'] = _percentile(latencies, 50)
    scores['report_latency_p95_s'] = _percentile(latencies, 95)
    per_robot = statistics.fmean(sent_bytes) / minutes
    raw = statistics.fmean(raw_bytes) / minutes
    scores['bytes_per_robot_min'] = per_robot
    scores['raw_bytes_per_robot_min'] = raw
    scores['raw_to_team_ratio'] = raw / per_robot if per_robot > 0 else None
    methods: dict[str, dict[str, float | None]] = {
        'team': {k: scores.get(k) for k in TEAM_METRICS}}

    # the base's mirrors side by side, unmerged: their victims together, no graph
    apart = apart_timeline[-1][1]
    side = dict.fromkeys(TEAM_METRICS)
    side.update(victim_metrics(apart, truth, radius=radius))
    side['duplicate_reports'] = duplicate_reports(apart, truth, radius=radius)
    side['time_to_all_victims_s'] = time_to_all_victims(apart_timeline, truth, radius=radius)
    side['missed_persons'] = float(missed_persons(apart, truth, radius=radius))
    side['bytes_per_robot_min'] = per_robot
    side['raw_bytes_per_robot_min'] = raw
    side['raw_to_team_ratio'] = scores['raw_to_team_ratio']
    methods['team-no-merge'] = side

    # one map of every robot's raw messages, scored as the team map is
    mid = score_csom(central_som, world, gt, first_path, options,
                     true_lengths=true_lengths, driven=None)
    central_waypoints = np.array([n.position[:2] for n in central_som.nodes
                                  if n.kind.value == 'waypoint'], dtype=float).reshape(-1, 2)
    covered = [coverage(p, central_waypoints, radius=options.coverage_radius)
               for p in paths if p]
    mid['coverage'] = statistics.fmean(covered) if covered else None
    mid['duplicate_reports'] = duplicate_reports(_shown(central_som.state()), truth,
                                                 radius=radius)
    mid['report_latency_p50_s'] = mid['report_latency_p95_s'] = None
    mid['bytes_per_robot_min'] = mid['raw_bytes_per_robot_min'] = raw
    mid['raw_to_team_ratio'] = 1.0
    methods['central-raw'] = {k: mid.get(k) for k in TEAM_METRICS}

    info: dict[str, Any] = {
        'world': world.name, 'true_victims': len(world.victims), 'robots': team.robots,
        'comms': team.comms, 'sim_s': end, 'planned_s': planned,
        'robot_nodes': [len(s.nodes) for s in soms],
        'robot_victims': [len(_shown(s.state())) for s in soms],
        'team_nodes': len(team_state.nodes),
        'central_nodes': len(central_som),
        'senders': [dict(sorted(s.counts.items())) for s in senders],
        'relay': dict(sorted(relay.counts.items())),
        'base': dict(sorted(receiver.counts.items())),
        'base_rejections': dict(sorted(receiver.rejected.items())),
        'wall_s': time.perf_counter() - wall_start,
    }
    if exploring:
        info.update(controller='frontier', share_goals=team.share_goals,
                    path_length_m=[path_length(p) for p in paths],
                    robot_goals=[g.facts() for g in goals], shared_goal_s=shared_s,
                    shared_goal_longest_s=shared_longest,
                    claims={} if board is None else dict(sorted(board.counts.items())),
                    boards=[dict(sorted(c.counts.items())) for c in claimers])
    return SeedResult(seed, methods, info)
