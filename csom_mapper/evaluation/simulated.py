"""`csom eval`'s simulated runs: a scenario's world, the sim as the options ask, its
messages and true path, scored by every method (csom_mapper.evaluation.scoring)."""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.explored import ExploredArea, explored_series
from csom_mapper.evaluation.scoring import evaluate_messages
from csom_mapper.evaluation.spec import (
    BAGS_SCENARIO,
    CLUTTERED_DECOYS,
    EXPLORATION_BASELINES,
    SCENARIO_DECOYS,
    SCENARIOS,
    EvalOptions,
    SeedResult,
)
from csom_mapper.pipeline.exploring import exploring_simulation
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from csom_mapper.pipeline.simulate import HEADING_RATE_HZ, TRAJECTORY_DIGITS, trajectory_stride
from msg_defs.sim_messages import DEFAULT_DATUM, SimMessages
from msg_defs.types import RosbagsTypes, jazzy_typestore
from sim_bridge.cluttered import generate_cluttered_world
from sim_bridge.odometry import OdometryConfig
from sim_bridge.sensors import GpsConfig, IrConfig
from sim_bridge.sim import (
    NS_PER_S,
    SimConfig,
    Simulation,
    with_gps_faults,
    with_imu_faults,
    with_odom_faults,
)
from sim_bridge.world import generate_world, load_world

if TYPE_CHECKING:  # annotations only
    from msg_defs.sim_messages import TopicMessage
    from sim_bridge.world import WorldSpec

__all__ = ['Trajectory', 'evaluate_seed', 'explored_reach', 'make_world', 'path_length',
           'robot_session', 'sim_config', 'simulate', 'simulate_timed']

Trajectory = list[tuple[float, float]]


def make_world(scenario: str, seed: int) -> Any:
    """The world of a scenario and run seed (sim_bridge.world.WorldSpec)."""
    size = SCENARIOS[scenario]
    if size is None:
        return load_world(scenario)
    nx, ny, n_victims = size
    if scenario in CLUTTERED_DECOYS:
        return generate_cluttered_world(seed, (nx, ny), n_victims=n_victims,
                                        n_decoys=CLUTTERED_DECOYS[scenario],
                                        name=f'{scenario}_{seed}')
    return generate_world(seed, size=(nx, ny), n_victims=n_victims, name=f'{scenario}_{seed}',
                          n_decoys=SCENARIO_DECOYS.get(scenario, 0))


def sim_config(options: EvalOptions) -> SimConfig:
    """The SimConfig of the options: their controller (the explorers until the duration),
    noise, faults and odometry as asked, defaults elsewhere (SimConfigError, a ValueError, on
    a value the sim refuses)."""
    gps = GpsConfig(model=options.gps_model)
    if options.gps_noise is not None:
        gps = replace(gps, horizontal=options.gps_noise, vertical=options.gps_noise)
    ir = IrConfig() if options.ir_noise is None else IrConfig(noise=options.ir_noise)
    odom = OdometryConfig() if options.odom_slip is None else OdometryConfig(
        slip=options.odom_slip)
    # the grid-frontier baseline drives the frontier controller, to another goal source
    controller = 'frontier' if options.controller == 'grid-frontier' else options.controller
    config = SimConfig(controller=controller,  # type: ignore[arg-type]  # checked
                       gps=gps, ir=ir, odom=odom,
                       time_limit=math.inf if options.controller == 'path' else options.duration)
    if not options.odometry:
        config = replace(config, odom_rate_hz=0.0)
    config = with_odom_faults(with_gps_faults(config, options.gps_faults), options.odom_faults)
    if options.magnetometer == 'on':
        config = replace(config, heading_rate_hz=HEADING_RATE_HZ)
    return with_imu_faults(config, options.imu_faults)


def simulate(world: WorldSpec, options: EvalOptions,
             seed: int) -> tuple[list[TopicMessage], Trajectory, dict[str, Any]]:
    """Run the sim: its contract messages (TopicMessage), the true trajectory, and facts."""
    messages, path, _, info = simulate_timed(world, options, seed)
    return messages, path, info


def simulate_timed(world: WorldSpec, options: EvalOptions, seed: int
                   ) -> tuple[list[TopicMessage], Trajectory, list[float], dict[str, Any]]:
    """`simulate`, and the sim time (s) of each point of the true trajectory."""
    config = sim_config(options)
    builder = SimMessages(RosbagsTypes(jazzy_typestore()), camera=config.camera)
    messages: list[TopicMessage] = []
    # the true path as run.json keeps it (`csom simulate`): TRAJECTORY_HZ, the last pose too,
    # rounded alike, so that a recorded run scores exactly as this one
    path: list[tuple[float, float]] = []
    times: list[float] = []
    every = trajectory_stride(config.dt_ns)
    last_s = None
    goals = None
    if options.controller in ('frontier', 'grid-frontier'):
        sim, goals = exploring_simulation(world, config, seed, robot_session(options),
                                          grid=options.controller == 'grid-frontier')
    else:
        sim = Simulation(world, config, seed)
    with sim:
        for frame in sim.run(options.duration, stop_when_done=True):
            if frame.step % every == 0:
                path.append((round(frame.true_pose.x, TRAJECTORY_DIGITS),
                             round(frame.true_pose.y, TRAJECTORY_DIGITS)))
                last_s = frame.stamp_ns / NS_PER_S
                times.append(last_s)
            made = builder.frame_messages(frame)
            messages.extend(made)
            if goals is not None:
                goals.feed(made)
        done = sim.done
        sim_s = sim.stamp_ns / NS_PER_S
        if last_s is None or last_s < sim_s:
            pose = sim.robot.pose
            path.append((round(pose.x, TRAJECTORY_DIGITS), round(pose.y, TRAJECTORY_DIGITS)))
            times.append(sim_s)
    info: dict[str, Any] = {'sim_s': sim_s, 'path_completed': bool(done),
                            'messages': len(messages), 'controller': options.controller,
                            'path_length_m': path_length(path)}
    if goals is not None:
        info.update(goals.facts())
    return messages, path, times, info


def path_length(path: Trajectory) -> float:
    """The length (m) of the true trajectory as sampled (TRAJECTORY_HZ): path_length_m."""
    return float(sum(math.dist(a, b) for a, b in itertools.pairwise(path)))


def robot_session(options: EvalOptions) -> MappingSession:
    """The robot's own mapper in a frontier run: csom-projected's session (its parameters,
    fused pose and the options' session settings), which the sim feeds as it runs."""
    datum = DEFAULT_DATUM if options.datum == 'known' else None
    base = SessionOptions(datum=datum).with_settings(options.session)
    som = ConstructiveSOM(options.params.replace(victim_position_mode='projected'))
    return MappingSession(options=replace(base, pose_source='fused'), som=som)


def explored_reach(options: EvalOptions) -> float:
    """explored_fraction's reach (m from the robot's centre): the body's radius and the IR's
    maximum range of the options' sim (csom_mapper/evaluation/explored.py)."""
    config = sim_config(options)
    return float(config.robot.radius + config.ir.max_range)


def _run_and_score(world: WorldSpec, options: EvalOptions, seed: int,
                   figure: str | Path | None) -> tuple[SeedResult, Trajectory, list[float]]:
    """One run of `options`' controller, mapped and scored by its methods; its true path and
    the path's sim times."""
    messages, path, times, info = simulate_timed(world, options, seed)
    datum = DEFAULT_DATUM if options.datum == 'known' else None
    result = evaluate_messages(((m.topic, m.msg) for m in messages), world, path, options,
                               seed=seed, datum=datum, figure=figure, info=info)
    return result, path, times


def _exploration_scores(area: ExploredArea, path: Trajectory, times: list[float],
                        info: dict[str, Any], until: float) -> tuple[dict[str, float], list[float],
                                                                     list[float]]:
    """EXPLORATION_METRICS of one run, and its explored_fraction series (times, values)."""
    seen = area.first_seen(path, times)
    series_t, series = explored_series(seen, until)
    final = float(np.isfinite(seen).mean()) if len(seen) else 0.0
    return ({'path_length_m': float(info['path_length_m']), 'explored_fraction': final},
            series_t, series)


def evaluate_seed(options: EvalOptions, seed: int,
                  figure: str | Path | None = None) -> SeedResult:
    """Simulate one run, map it with every method, score each; optionally save its figure.

    A run that explores (`EvalOptions.exploring`) adds EXPLORATION_METRICS to every method
    and info['explored_fraction'] (`t_s` and one series per method); with
    `exploration_baselines` each baseline (EXPLORATION_BASELINES) is a run of its own,
    mapped by csom-projected, scored as a method of the same name, its run's facts in
    info['baseline_runs'].
    """
    if options.scenario == BAGS_SCENARIO:
        raise EvalError(f'scenario {BAGS_SCENARIO!r} is for recorded runs (evaluate_bags)')
    wall_start = time.perf_counter()
    world = make_world(options.scenario, seed)
    result, path, times = _run_and_score(world, options, seed, figure)
    if options.exploring:
        area = ExploredArea(world, reach=explored_reach(options))
        extra, series_t, series = _exploration_scores(area, path, times, result.info,
                                                      options.duration)
        curves: dict[str, list[float]] = {}
        for name, scores in result.methods.items():
            scores.update(extra)
            curves[name] = series
        runs: dict[str, dict[str, Any]] = {}
        for name, controller in (EXPLORATION_BASELINES.items()
                                 if options.exploration_baselines else ()):
            own = replace(options, controller=controller, methods=('csom-projected',),
                          exploration_baselines=False)
            base, base_path, base_times = _run_and_score(world, own, seed, None)
            extra, _, curves[name] = _exploration_scores(area, base_path, base_times,
                                                         base.info, options.duration)
            result.methods[name] = {**base.methods['csom-projected'], **extra}
            runs[name] = base.info
        result.info['explored_fraction'] = {'t_s': series_t, **curves}
        if runs:
            result.info['baseline_runs'] = runs
    result.info['wall_s'] = time.perf_counter() - wall_start
    return result
