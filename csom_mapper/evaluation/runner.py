"""`csom eval` without ROS: simulate a run, feed its messages to every method, score the maps.

One run (a seed) goes like this:

1. World: 'paper' is config/worlds/paper.yaml; 'small', 'medium', 'large' are
   `generate_world(seed, size)` with 6x6 / 10x10 / 14x14 cells of 1 m and 3 / 5 / 8
   victims (the world seed is the run seed); 'decoys' is the medium world with 5 decoys
   added (person-coloured debris, `generate_world(..., n_decoys=5)`), whose scripted path
   also views each decoy from two places. The robot follows the world's scripted path
   (pure pursuit, the paper's remotely guided robot) until it ends, capped at `duration` s.
2. Messages: every sim frame becomes its contract messages (`SimMessages.frame_messages`,
   rosbags' Jazzy types): exactly what a live run or a bag carries.
   Or a recorded run (`evaluate_bags`, `csom eval --bags`): a `csom simulate --out RUN_DIR`
   folder, whose bag/ is read (`open_bag`, mapper topics only) for the messages, world.yaml
   for the ground truth and run.json for the true trajectory (10 Hz), the seed and the datum.
   Both feed `evaluate_messages`, the one code path of methods and metrics; a bag of the same
   world, seed, sim options and duration scores exactly like the simulated run (timing aside).
3. Methods, all on the messages of that one run:
   - `csom-robot`: a `MappingSession` (the live node's code) with victim_position_mode
     'robot', the paper's mode; `csom-projected`: the same with 'projected'.
   - `som`: the paper's baseline (`train_som_baseline`: MiniSom 5x5, 100 epochs) on the
     VICTIM observations that csom-robot's assembler produced with confidence >= the
     CSOM's victim_confidence_threshold (the ones the CSOM learned from; x, y only); all 25
     neurons are victim nodes (the paper's Fig. 3a).
   - `gng`: Growing Neural Gas (Fritzke 1995, his standard parameters: eps_b 0.2, eps_n
     0.006, a_max 50, lambda 100, alpha 0.5, d 0.995) on the same samples, with the SOM's
     budget: at most 25 nodes, 100 epochs. All its nodes are victim nodes; its edges link
     victim nodes.
   A method with no sample to learn from has no victim node.
4. Map frame: the map's datum is the sim's geodetic datum of the entrance (`datum='known'`,
   default), so map and world frames coincide and the scores measure the mapping, not the
   noise of one fix; `datum='first-fix'` is the live node's default (first fix = entrance).

Metrics (in the ground plane, x and y; `None` where a metric does not apply to a method, or
is undefined for a run, e.g. no matched victim):

- victim_error_m: optimal one-to-one matching of the method's victim nodes to the true
  victims (scipy `linear_sum_assignment` on the distance matrix, minimising the summed
  distance); pairs farther apart than `match_radius` (default 1.0 m) are dropped; the mean
  distance (m) of the kept pairs. Undefined when nothing matched.
- recall: matched true victims / true victims.
- false_victims: victim nodes not matched to any true victim (a count).
- decoys_reported: the false victims that lie within `match_radius` of a decoy's floor
  footprint (`GroundTruth.decoy_distance`), a count: what the detector's decoys cost the map.
  0 in a world without decoys.
  For the CSOM these three count its *reported* victim nodes only
  (`ConstructiveSOM.shown_victims`: active or confirmed, csom_mapper.core.victims); the
  candidates, the inactive, the discarded and the merged are not reported.
- time_to_inactive_s (CSOM only): for each decoy whose victim node (within `match_radius`
  of its footprint) ended inactive, the time from that node's first detection to its last
  change into inactive (`time_to_inactive` in csom_mapper/evaluation/metrics.py); the mean
  over those decoys, None when no decoy's node became inactive.
- coverage (CSOM only): the robot's true path (its ground-truth poses, resampled every
  0.05 m of arc length) is covered where it lies within `coverage_radius` (default 0.5 m,
  the waypoint insertion distance) of a waypoint node; coverage is the covered share.
- invalid_edges: map edges whose straight segment crosses a wall or rubble footprint
  (`GroundTruth.segment_crosses_obstacle`, victims excluded since edges end at victims);
  for the CSOM every edge, trusted or not; for GNG its edges between victim nodes; None for
  the SOM (its grid links are not map edges).
- edges_through_walls: map edges whose straight segment runs more than THROUGH_WALL_M
  (0.05 m) inside the wall and rubble footprints: the segment's length inside their union
  (`GroundTruth.segment_inside_length`: a Liang-Barsky clip per oriented footprint, the
  intervals merged so overlapping footprints count once). A 0.1 m wall crossed square-on
  counts, a corner cut by a few centimetres (which invalid_edges counts) does not. For the
  CSOM its trusted edges (`ConstructiveSOM.trusted_edges`, evidence >= min_edge_evidence:
  the ones routes use); for GNG its edges; None for the SOM.
- nodes_in_obstacles: nodes whose position lies strictly inside a wall or rubble footprint
  (`GroundTruth.inside_obstacle`; victims' cylinders are not obstacles here, a victim node
  may sit on its victim). For the CSOM every node, waypoints and victims; for the SOM and
  GNG every neuron (all of them are victim nodes, so a neuron inside a wall is a victim
  placed in a wall).
- components (CSOM only): the number of connected components of the trusted graph (every
  node, waypoints and victims, over trusted edges; an isolated node is one); 1 means every
  node has a trusted route to every other.
- reachable (CSOM only): the share of true victims whose matched victim node has a route
  from the entrance over trusted edges (`ConstructiveSOM.reachable_victims`); an unmatched
  true victim counts as not reachable.
- route_ratio (CSOM only): for each true victim whose matched node is reachable, the length
  of the map's shortest route entrance -> that node (trusted edges, Euclidean lengths) over
  the true shortest path length entrance -> the true victim (`GroundTruth.shortest_path_
  length`, obstacles inflated by the robot radius); the mean of those ratios. Below 1 is
  possible (in robot mode the node is where the robot stood, short of the victim).
- driven_route_ratio (CSOM only; a fact of the run, the same for every CSOM method): the
  same ratio for the robot's own true path (`driven_route_lengths` in
  csom_mapper/evaluation/metrics.py): per true victim, the shortest way along the path
  (resampled every 0.05 m; samples within `robot_radius` linked, where passes cross or run
  side by side) to a pose within `match_radius` of the victim with a clear line to it, plus
  that line, over the true shortest path; the mean over the victims the path reaches. It
  says how much of a route_ratio is the tour's: a map reaches below it only by sight lines
  and cut corners, and no map of the run knows a corridor the robot never drove.
- train_s: the method's training time (s): for the CSOM the time spent in `observe` over the
  whole run (one pass, online); for SOM and GNG the time of their `epochs` passes.
- us_per_obs: train_s / the number of observations the method consumed, in microseconds.
  The CSOM consumes every waypoint and victim observation once; the SOM and GNG consume the
  victim samples, each presented `epochs` times (so theirs includes all 100 passes).

`summarise` gives per method and metric the mean and population std over the runs where the
metric is defined, and how many runs that was.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import BagReader, open_bag
from csom_mapper.core.checks import check_datum, is_int
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ENTRANCE, ConstructiveSOM, ObserveResult
from csom_mapper.evaluation.baselines import GngParams, GrowingNeuralGas, train_som_baseline
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.figures import save_seed_figure
from csom_mapper.evaluation.metrics import (
    THROUGH_WALL_M,
    components,
    coverage,
    decoys_reported,
    driven_route_lengths,
    edges_through_walls,
    invalid_edges,
    match_victims,
    nodes_in_obstacles,
    route_ratio,
    time_to_inactive,
    victim_metrics,
)
from csom_mapper.pipeline.channels import absolute_topic, topic_routes
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from csom_mapper.pipeline.simulate import (
    BAG_DIR,
    RUN_FILE,
    TRAJECTORY_DIGITS,
    WORLD_FILE,
    RunFileError,
    read_run_file,
    trajectory_stride,
)
from msg_defs.sim_messages import DEFAULT_DATUM, SimMessages
from msg_defs.types import RosbagsTypes, jazzy_typestore
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.odometry import OdometryConfig
from sim_bridge.sensors import GpsConfig, IrConfig
from sim_bridge.sim import NS_PER_S, SimConfig, Simulation, with_gps_faults
from sim_bridge.world import generate_world, load_world

if TYPE_CHECKING:  # the sim and the bag reader are imported where a run needs them
    from csom_mapper.bags.reader import BagReader
    from msg_defs.sim_messages import TopicMessage
    from sim_bridge.ground_truth import GroundTruth
    from sim_bridge.sensors import NoiseModel
    from sim_bridge.sim import SimConfig
    from sim_bridge.world import WorldSpec

__all__ = [
    'BAGS_SCENARIO',
    'GPS_FAULTS',
    'METHODS',
    'METRICS',
    'SCENARIOS',
    'BagRun',
    'EvalOptions',
    'SeedResult',
    'bag_run_labels',
    'evaluate',
    'evaluate_bag_run',
    'evaluate_bags',
    'evaluate_messages',
    'evaluate_seed',
    'load_bag_run',
    'markdown_table',
    'parse_seeds',
    'summarise',
    'summary_json',
]

# scenario -> (nx, ny, victims) of a generated world; None = the paper world file.
SCENARIOS: Final[dict[str, tuple[int, int, int] | None]] = {
    'paper': None,
    'small': (6, 6, 3),
    'medium': (10, 10, 5),
    'large': (14, 14, 8),
    'decoys': (10, 10, 5),
}
#: scenario -> decoys its generated worlds hold (the others have none).
SCENARIO_DECOYS: Final[dict[str, int]] = {'decoys': 5}
METHODS: Final = ('csom-projected', 'csom-no-negative', 'csom-robot', 'csom-raw', 'som', 'gng')
#: The CSOM methods: (name, victim position mode, pose source, parameter changes). csom-raw
#: is the GPS-only pipeline as it was before the fused pose and the obstacle evidence (each
#: fix as it comes, the `max_step` jump filter, no chord test, no IR hits), with projected
#: victims so that what tells it from csom-projected is the pose and the linking.
#: csom-no-negative is csom-projected without negative evidence (victim_negative_support 0),
#: so that the gain of the victim states' negative evidence shows.
RAW_CHANGES: Final[dict[str, float]] = {'chord_tolerance': 0.0, 'obstacle_cell': 0.0}
CSOM_METHODS: Final[tuple[tuple[str, str, str, dict[str, float]], ...]] = (
    ('csom-projected', 'projected', 'fused', {}),
    ('csom-no-negative', 'projected', 'fused', {'victim_negative_support': 0.0}),
    ('csom-robot', 'robot', 'fused', {}),
    ('csom-raw', 'projected', 'gps', RAW_CHANGES),
)
METRICS: Final = ('victim_error_m', 'recall', 'false_victims', 'decoys_reported',
                  'time_to_inactive_s', 'coverage',
                  'invalid_edges', 'edges_through_walls', 'nodes_in_obstacles', 'components',
                  'reachable', 'route_ratio', 'driven_route_ratio', 'us_per_obs', 'train_s')
TIMING: Final = ('us_per_obs', 'train_s')
GPS_MODELS: Final = ('uniform', 'gaussian')
# sim_bridge.gps_faults.GPS_FAULT_PRESETS's names (a test keeps the two the same).
GPS_FAULTS: Final = ('none', 'realistic')
DATUMS: Final = ('known', 'first-fix')
MAX_SEEDS: Final = 10_000
# EvalOptions.scenario of an evaluation of recorded runs (`evaluate_bags`), not a world.
BAGS_SCENARIO: Final = 'bags'

Trajectory = list[tuple[float, float]]

# topic (absolute, as a bag has it) -> (session channel, IR key): every input of the mapper
# node with the default settings, the IMU included (both CSOM modes read the same messages)
_ROUTES: Final = {absolute_topic(t): route
                  for t, route in topic_routes('fused', imu=True).items()}


@dataclass(frozen=True, slots=True)
class EvalOptions:
    """What to run and how to score it; None noise or slip = the simulator's default.

    `odometry` adds the sim's wheel odometry to the messages (the methods read only GPS, so
    it changes no score; it is there so a run's messages are a bag's); `gps_faults` is a
    preset of sim_bridge.gps_faults.
    """

    scenario: str = 'paper'
    duration: float = 1200.0         # s of sim time at most (the path usually ends first)
    gps_noise: float | None = None   # m: +-scale (uniform) or sigma (gaussian), both axes
    gps_model: NoiseModel = 'uniform'
    gps_faults: str = 'none'
    ir_noise: float | None = None    # m, uniform IR range noise amplitude
    odometry: bool = True
    odom_slip: float | None = None   # wheel slip, a fraction of each wheel's travel per step
    match_radius: float = 1.0        # m, victim matching
    coverage_radius: float = 0.5     # m, path coverage
    epochs: int = 100                # SOM and GNG passes over their samples
    datum: str = 'known'
    params: CsomParams = field(default_factory=CsomParams)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS and self.scenario != BAGS_SCENARIO:
            raise EvalError(f'unknown scenario {self.scenario!r} '
                            f'(choose from {", ".join(SCENARIOS)})')
        if self.gps_model not in GPS_MODELS:
            raise EvalError(f'unknown GPS model {self.gps_model!r} (choose from '
                            f'{", ".join(GPS_MODELS)})')
        if self.gps_faults not in GPS_FAULTS:
            raise EvalError(f'unknown GPS fault preset {self.gps_faults!r} (choose from '
                            f'{", ".join(GPS_FAULTS)})')
        if self.datum not in DATUMS:
            raise EvalError(f'unknown datum {self.datum!r} (choose from {", ".join(DATUMS)})')
        for name in ('duration', 'match_radius', 'coverage_radius'):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise EvalError(f'{name} must be a positive number, got {value!r}')
        for name in ('gps_noise', 'ir_noise', 'odom_slip'):
            value = getattr(self, name)
            if value is not None and not (value >= 0 and math.isfinite(value)):
                unit = '' if name == 'odom_slip' else ' m'
                raise EvalError(f'{name} must be >= 0{unit}, got {value!r}')
        if self.epochs < 1:
            raise EvalError(f'epochs must be >= 1, got {self.epochs}')


@dataclass(frozen=True, slots=True)
class SeedResult:
    """One run's scores: method -> metric -> value (None = not applicable), and its facts."""

    seed: int
    methods: dict[str, dict[str, float | None]]
    info: dict[str, Any]


def parse_seeds(text: str) -> list[int]:
    """'0-9' (inclusive), '0,2,5', '3', or a mix ('0-2,7'): distinct seeds >= 0, in order."""
    seeds: list[int] = []
    seen: set[int] = set()
    for part in str(text).split(','):
        part = part.strip()
        try:
            if '-' in part:
                first, last = part.split('-', 1)
                lo, hi = int(first), int(last)
                if hi < lo:
                    raise EvalError(f'seed range {part!r} runs backwards (write {hi}-{lo})')
                if hi - lo >= MAX_SEEDS:
                    raise EvalError(f'too many seeds in {text!r} (at most {MAX_SEEDS})')
                chunk = list(range(lo, hi + 1))
            else:
                chunk = [int(part)]
        except ValueError as exc:
            if isinstance(exc, EvalError):
                raise
            raise EvalError(f"bad seeds {text!r}: use '0-9', '0,2,5' or '3' "
                            '(non-negative integers)') from None
        for seed in chunk:
            if seed not in seen:
                seen.add(seed)
                seeds.append(seed)
        if len(seeds) > MAX_SEEDS:
            raise EvalError(f'too many seeds in {text!r} (at most {MAX_SEEDS})')
    return seeds


# --------------------------------------------------------------------------- one run

class _RecordingSOM(ConstructiveSOM):
    """The CSOM, timing observe() and keeping the victim samples it learned from."""

    def __init__(self, params: CsomParams) -> None:
        super().__init__(params)
        self.train_ns = 0
        self.consumed = 0
        self.victim_samples: list[tuple[float, float]] = []

    def observe(self, obs: Observation) -> ObserveResult:
        """ConstructiveSOM.observe, timed; victim samples above the threshold are recorded."""
        start = time.perf_counter_ns()
        result = super().observe(obs)
        self.train_ns += time.perf_counter_ns() - start
        self.consumed += 1
        if obs.kind is NodeClass.VICTIM \
                and obs.confidence >= self.params.victim_confidence_threshold:
            self.victim_samples.append((obs.position[0], obs.position[1]))
        return result


def make_world(scenario: str, seed: int) -> Any:
    """The world of a scenario and run seed (sim_bridge.world.WorldSpec)."""
    size = SCENARIOS[scenario]
    if size is None:
        return load_world(scenario)
    nx, ny, n_victims = size
    return generate_world(seed, size=(nx, ny), n_victims=n_victims, name=f'{scenario}_{seed}',
                          n_decoys=SCENARIO_DECOYS.get(scenario, 0))


def sim_config(options: EvalOptions) -> SimConfig:
    """The SimConfig of the options: path controller, noise, faults and odometry as asked,
    defaults elsewhere (SimConfigError, a ValueError, on a value the sim refuses)."""
    gps = GpsConfig(model=options.gps_model)
    if options.gps_noise is not None:
        gps = replace(gps, horizontal=options.gps_noise, vertical=options.gps_noise)
    ir = IrConfig() if options.ir_noise is None else IrConfig(noise=options.ir_noise)
    odom = OdometryConfig() if options.odom_slip is None else OdometryConfig(
        slip=options.odom_slip)
    config = SimConfig(controller='path', gps=gps, ir=ir, odom=odom)
    if not options.odometry:
        config = replace(config, odom_rate_hz=0.0)
    return with_gps_faults(config, options.gps_faults)


def simulate(world: WorldSpec, options: EvalOptions,
             seed: int) -> tuple[list[TopicMessage], Trajectory, dict[str, Any]]:
    """Run the sim: its contract messages (TopicMessage), the true trajectory, and facts."""
    config = sim_config(options)
    builder = SimMessages(RosbagsTypes(jazzy_typestore()), camera=config.camera)
    messages: list[TopicMessage] = []
    # the true path as run.json keeps it (`csom simulate`): TRAJECTORY_HZ, the last pose too,
    # rounded alike, so that a recorded run scores exactly as this one
    path: list[tuple[float, float]] = []
    every = trajectory_stride(config.dt_ns)
    last_s = None
    with Simulation(world, config, seed) as sim:
        for frame in sim.run(options.duration, stop_when_done=True):
            if frame.step % every == 0:
                path.append((round(frame.true_pose.x, TRAJECTORY_DIGITS),
                             round(frame.true_pose.y, TRAJECTORY_DIGITS)))
                last_s = frame.stamp_ns / NS_PER_S
            messages.extend(builder.frame_messages(frame))
        done = sim.done
        sim_s = sim.stamp_ns / NS_PER_S
        if last_s is None or last_s < sim_s:
            pose = sim.robot.pose
            path.append((round(pose.x, TRAJECTORY_DIGITS), round(pose.y, TRAJECTORY_DIGITS)))
    return messages, path, {'sim_s': sim_s, 'path_completed': bool(done),
                            'messages': len(messages)}


def map_messages(messages: Iterable[tuple[str, Any]], params: Sequence[CsomParams], *,
                 datum: tuple[float, float, float] | None,
                 pose_sources: Sequence[str] | None = None) -> list[_RecordingSOM]:
    """Feed (topic, message) pairs, in one pass, to one MappingSession (the live node's code)
    per CsomParams (with the pose source of the same place in `pose_sources`, default the
    session's); their CSOMs, in the order of `params`."""
    soms = [_RecordingSOM(p) for p in params]
    sources = list(pose_sources) if pose_sources is not None else [None] * len(soms)
    sessions = [MappingSession(options=SessionOptions(datum=datum) if src is None else
                               SessionOptions(datum=datum, pose_source=src), som=som)
                for som, src in zip(soms, sources, strict=True)]
    for topic, msg in messages:
        route = _ROUTES.get(absolute_topic(topic))
        if route is None:
            continue
        channel, key = route
        for session in sessions:
            session.handle(channel, msg, key)
    for session in sessions:
        session.flush()
    return soms


def _segments(points: np.ndarray, edges: Iterable[tuple[int, int]]) -> list[tuple[Any, Any]]:
    return [(points[a][:2], points[b][:2]) for a, b in edges]


def true_route_lengths(world: WorldSpec, gt: GroundTruth) -> list[float]:
    """The true shortest path length entrance -> each true victim (inf: no way), once per
    run: route_ratio and driven_route_ratio both divide by it, and a grid search is ~0.1 s."""
    return [gt.shortest_path_length(world.entrance, (v.x, v.y)) for v in world.victims]


def driven_route_ratio(world: WorldSpec, gt: GroundTruth, path: Sequence[tuple[float, float]],
                       options: EvalOptions, true_lengths: Sequence[float]) -> float | None:
    """The run's driven_route_ratio (module docstring), over `true_route_lengths`; None
    without a path or a victim the path reaches."""
    if not path or not world.victims:
        return None
    truth = [(v.x, v.y) for v in world.victims]
    driven = driven_route_lengths(
        path, truth, lambda a, b: not gt.segment_crosses_obstacle(a, b),
        link=world.robot_radius, sight_range=options.match_radius)
    return route_ratio([d if math.isfinite(t) else None for d, t in zip(driven, true_lengths,
                                                                         strict=True)],
                       [t if math.isfinite(t) else 0.0 for t in true_lengths])


def score_csom(som: _RecordingSOM, world: WorldSpec, gt: GroundTruth,
               path: Sequence[tuple[float, float]], options: EvalOptions, *,
               true_lengths: Sequence[float], driven: float | None) -> dict[str, float | None]:
    """Every metric of a CSOM map (see the module docstring); `true_lengths` and `driven` are
    the run's (`true_route_lengths`, `driven_route_ratio`: one per run)."""
    truth = np.array([(v.x, v.y) for v in world.victims], dtype=float).reshape(-1, 2)
    nodes = som.nodes
    victim_ids = som.shown_victims()  # active or confirmed: what the map reports
    positions = np.array([n.position for n in nodes], dtype=float)
    victims_xy = positions[victim_ids, :2] if victim_ids else np.zeros((0, 2))
    waypoints_xy = np.array([n.position[:2] for n in nodes if n.kind is NodeClass.WAYPOINT])
    scores = victim_metrics(victims_xy, truth, radius=options.match_radius)
    scores['decoys_reported'] = float(decoys_reported(victims_xy, truth, gt.decoy_distance,
                                                      radius=options.match_radius))
    scores['time_to_inactive_s'] = time_to_inactive(som, gt.decoy_distance,
                                                    radius=options.match_radius)
    scores['coverage'] = coverage(path, waypoints_xy, radius=options.coverage_radius)
    scores['invalid_edges'] = float(invalid_edges(
        _segments(positions, [(e.a, e.b) for e in som.edges]), gt.segment_crosses_obstacle))
    trusted = [(e.a, e.b) for e in som.trusted_edges()]
    scores['edges_through_walls'] = float(edges_through_walls(
        _segments(positions, trusted), gt.segment_inside_length, min_inside=THROUGH_WALL_M))
    scores['nodes_in_obstacles'] = float(nodes_in_obstacles(positions, gt.inside_obstacle))
    scores['components'] = float(components(len(nodes), trusted))
    reachable = set(som.reachable_victims())
    graph_lengths: list[float | None] = []
    matched_lengths: list[float] = []
    n_reached = 0
    for match in match_victims(victims_xy, truth, radius=options.match_radius):
        node_id = victim_ids[match.node]
        route = som.route(ENTRANCE, node_id) if node_id in reachable else None
        n_reached += route is not None
        true_length = true_lengths[match.truth]
        if route is None or not math.isfinite(true_length):
            graph_lengths.append(None)
            matched_lengths.append(0.0)
        else:
            graph_lengths.append(som.route_length(route))
            matched_lengths.append(true_length)
    scores['reachable'] = n_reached / len(truth) if len(truth) else None
    scores['route_ratio'] = route_ratio(graph_lengths, matched_lengths)
    scores['driven_route_ratio'] = driven
    scores['train_s'] = som.train_ns / 1e9
    scores['us_per_obs'] = som.train_ns / 1e3 / som.consumed if som.consumed else None
    return scores


def score_points(nodes: np.ndarray, edges: Sequence[tuple[int, int]] | None, world: WorldSpec,
                 gt: GroundTruth, train_s: float, consumed: int,
                 options: EvalOptions) -> dict[str, float | None]:
    """The metrics of a method whose every node is a victim node (SOM: edges=None; GNG)."""
    truth = np.array([(v.x, v.y) for v in world.victims], dtype=float).reshape(-1, 2)
    scores = victim_metrics(nodes, truth, radius=options.match_radius)
    scores['decoys_reported'] = float(decoys_reported(nodes, truth, gt.decoy_distance,
                                                      radius=options.match_radius))
    scores['time_to_inactive_s'] = None  # no victim states
    scores['coverage'] = None
    scores['invalid_edges'] = None if edges is None else float(
        invalid_edges(_segments(nodes, edges), gt.segment_crosses_obstacle))
    scores['edges_through_walls'] = None if edges is None else float(edges_through_walls(
        _segments(nodes, edges), gt.segment_inside_length, min_inside=THROUGH_WALL_M))
    scores['nodes_in_obstacles'] = float(nodes_in_obstacles(nodes, gt.inside_obstacle))
    scores['components'] = None
    scores['reachable'] = None
    scores['route_ratio'] = None
    scores['driven_route_ratio'] = None
    scores['train_s'] = train_s
    scores['us_per_obs'] = train_s * 1e6 / consumed if consumed else None
    return scores


def train_gng(samples: np.ndarray, *, epochs: int,
              seed: int) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """GNG with Fritzke's parameters and 25 nodes at most; fewer than 2 samples: the samples."""
    if len(samples) < 2:
        return samples.reshape(-1, 2), []
    gng = GrowingNeuralGas(2, GngParams(max_nodes=25), seed=seed).fit(samples, epochs=epochs)
    return gng.nodes, gng.edge_list


def evaluate_messages(messages: Iterable[tuple[str, Any]], world: WorldSpec,
                      path: Sequence[tuple[float, float]], options: EvalOptions, *,
                      seed: int, datum: tuple[float, float, float] | None,
                      label: int | None = None, figure: str | Path | None = None,
                      info: dict[str, Any] | None = None) -> SeedResult:
    """Map one run's (topic, message) pairs with every method and score each against `world`
    and the true `path` (x, y); optionally save its figure.

    The one code path of a simulated run (`evaluate_seed`) and a recorded one
    (`evaluate_bag_run`). `seed` seeds the SOM and GNG, `label` (default `seed`) names the
    run in the result; `datum` is the map's ENU origin (None: the first fix); `path` is the
    true trajectory at TRAJECTORY_HZ (csom_mapper/pipeline/simulate.py), as run.json keeps
    it; `info` (facts of the run) is extended with the mapping's facts and returned in the
    result.
    """
    gt = GroundTruth(world)
    methods: dict[str, dict[str, float | None]] = {}
    soms = map_messages(messages, [options.params.replace(victim_position_mode=mode, **changes)
                                   for _, mode, _, changes in CSOM_METHODS], datum=datum,
                        pose_sources=[source for _, _, source, _ in CSOM_METHODS])
    maps: dict[str, _RecordingSOM] = {}
    true_lengths = true_route_lengths(world, gt)
    driven = driven_route_ratio(world, gt, path, options, true_lengths)
    for (name, _, _, _), som in zip(CSOM_METHODS, soms, strict=True):
        maps[name] = som
        methods[name] = score_csom(som, world, gt, path, options, true_lengths=true_lengths,
                                   driven=driven)
    samples = np.array(maps['csom-robot'].victim_samples, dtype=float).reshape(-1, 2)
    start = time.perf_counter()
    neurons = (train_som_baseline(samples, epochs=options.epochs, seed=seed) if len(samples)
               else np.zeros((0, 2)))
    som_s = time.perf_counter() - start
    methods['som'] = score_points(neurons, None, world, gt, som_s, len(samples), options)
    start = time.perf_counter()
    gng_nodes, gng_edges = train_gng(samples, epochs=options.epochs, seed=seed)
    gng_s = time.perf_counter() - start
    methods['gng'] = score_points(gng_nodes, gng_edges, world, gt, gng_s, len(samples), options)
    robot = maps['csom-robot']
    info = {} if info is None else info
    info.update({
        'world': world.name,
        'true_victims': len(world.victims),
        'decoys': len(world.decoys),
        'victim_samples': len(samples),
        'csom_observations': robot.consumed,
        'som_neurons': len(neurons),
        'som_epochs': options.epochs,
        'gng_nodes': len(gng_nodes),
        'gng_edges': len(gng_edges),
        'victim_nodes': {name: maps[name].stats['victims'] for name in maps},
        'csom_nodes': {name: maps[name].stats['nodes'] for name in maps},
        'csom_edges': {name: maps[name].stats['edges'] for name in maps},
    })
    if figure is not None:
        save_seed_figure(figure, world=world, gt=gt, maps=maps, neurons=neurons.tolist(),
                         methods=methods, trajectory=list(path),
                         options=options, label=seed if label is None else label, info=info,
                         pose_sources={name: source for name, _, source, _ in CSOM_METHODS})
        info['figure'] = Path(figure).name
    return SeedResult(seed if label is None else label, methods, info)


def evaluate_seed(options: EvalOptions, seed: int,
                  figure: str | Path | None = None) -> SeedResult:
    """Simulate one run, map it with every method, score each; optionally save its figure."""
    if options.scenario == BAGS_SCENARIO:
        raise EvalError(f'scenario {BAGS_SCENARIO!r} is for recorded runs (evaluate_bags)')
    wall_start = time.perf_counter()
    world = make_world(options.scenario, seed)
    messages, path, info = simulate(world, options, seed)
    datum = DEFAULT_DATUM if options.datum == 'known' else None
    result = evaluate_messages(((m.topic, m.msg) for m in messages), world, path, options,
                               seed=seed, datum=datum, figure=figure, info=info)
    result.info['wall_s'] = time.perf_counter() - wall_start
    return result


# --------------------------------------------------------------------------- recorded runs

@dataclass(frozen=True, slots=True)
class BagRun:
    """A `csom simulate --out RUN_DIR` folder, checked: its bag, world file and run.json facts.

    `seed` is run.json's seed (None if it has none), `datum` the sim's geodetic datum of the
    entrance, `path` the true (x, y) trajectory of run.json (10 Hz), `run_info` the rest of
    run.json (seed, options, counts, ...) without the trajectory.
    """

    run_dir: str
    bag: str
    world_file: str
    seed: int | None
    datum: tuple[float, float, float] | None
    path: tuple[tuple[float, float], ...]
    run_info: dict[str, Any]


def load_bag_run(run_dir: str | Path) -> BagRun:
    """Check a run folder (world.yaml, run.json with its trajectory, bag/) and load its facts.

    Raises EvalError (missing or malformed files; the world file is loaded to check it) and
    BagError (the bag does not open). Nothing is mapped here.
    """
    folder = Path(run_dir)
    if not folder.is_dir():
        raise EvalError(f'{folder}: no such run folder (expected the --out of csom simulate)')
    run_file = folder / RUN_FILE
    if not run_file.is_file():
        raise EvalError(f'{folder}: no {RUN_FILE} (the true trajectory of csom simulate)')
    try:
        doc, path = read_run_file(run_file)
    except RunFileError as exc:
        raise EvalError(str(exc)) from None
    if not path:
        raise EvalError(f'{run_file}: the trajectory is empty')
    seed = doc.get('seed')
    if not is_int(seed) or seed < 0:
        seed = None
    try:
        datum = check_datum(doc.get('datum'))
    except ValueError as exc:
        raise EvalError(f'{run_file}: bad datum {doc.get("datum")!r} ({exc})') from None
    world_file = _in_run_folder(folder, run_file, doc, 'world_file', WORLD_FILE)
    if not world_file.is_file():
        raise EvalError(f'{folder}: no {world_file.name} (the world csom simulate ran)')
    try:
        load_world(world_file)
    except (OSError, ValueError) as exc:  # WorldError is a ValueError
        raise EvalError(f'{world_file}: {exc}') from None
    bag = _in_run_folder(folder, run_file, doc, 'bag', BAG_DIR)
    with open_bag(bag):  # BagError: missing, truncated, corrupt
        pass
    return BagRun(str(folder), str(bag), str(world_file), seed, datum, path, doc)


def _in_run_folder(folder: Path, run_file: Path, doc: dict[str, Any], key: str,
                   default: str) -> Path:
    """The file run.json names under `key`: inside the run folder, never a path elsewhere
    (a run folder is data: '../x' or '/x' in it must not make the evaluation read x)."""
    name = doc.get(key, default)
    inside = isinstance(name, str) and name not in ('', '.') and not Path(name).is_absolute() \
        and '..' not in Path(name).parts
    if not inside or not (folder / name).resolve().is_relative_to(folder.resolve()):
        raise EvalError(f'{run_file}: {key} {name!r} must name a file inside the run folder')
    return folder / name


def _bag_messages(bag: BagReader) -> Iterator[tuple[str, Any]]:
    """(topic, message) of the topics that feed the mapper, decoded, in log-time order."""
    topics = [t for t, spec in bag.topics.items() if not spec.skipped and t in _ROUTES]
    decode = bag.deserialize
    for message in bag.messages(topics):
        yield message.topic, decode(message)


def evaluate_bag_run(options: EvalOptions, run: BagRun, label: int,
                     figure: str | Path | None = None) -> SeedResult:
    """Read one recorded run's bag, map it with every method, score each against its world
    file and run.json trajectory; optionally save its figure.

    The datum is run.json's with `datum='known'` (the sim's entrance), else the first fix.
    SOM and GNG are seeded with run.json's seed (`label` when it has none). Raises BagError
    when the bag is damaged or yields fewer messages than it lists.
    """
    wall_start = time.perf_counter()
    world = load_world(run.world_file)
    datum = run.datum if options.datum == 'known' else None
    if options.datum == 'known' and datum is None:
        raise EvalError(f'{run.run_dir}: run.json has no datum (use datum first-fix)')
    info: dict[str, Any] = {'run_dir': run.run_dir, 'run_seed': run.seed,
                            'sim_s': run.run_info.get('sim_seconds'),
                            'path_completed': run.run_info.get('ended') == 'controller done',
                            'run_options': run.run_info.get('options')}
    with open_bag(run.bag) as bag:
        result = evaluate_messages(_bag_messages(bag), world, run.path, options,
                                   seed=label if run.seed is None else run.seed, label=label,
                                   datum=datum, figure=figure, info=info)
        shortfall = bag.shortfall([t for t in bag.topics if t in _ROUTES])
        if shortfall:
            raise BagError(shortfall)
        info['messages_read'] = bag.yielded_count  # of the mapper's topics
    result.info['wall_s'] = time.perf_counter() - wall_start
    return result


def bag_run_labels(runs: Sequence[BagRun]) -> list[int]:
    """The runs' names in results: their run.json seeds when all are distinct, else 0..n-1."""
    seeds = [r.seed for r in runs if r.seed is not None]
    if len(seeds) == len(runs) and len(set(seeds)) == len(seeds):
        return seeds
    return list(range(len(runs)))


# --------------------------------------------------------------------------- many runs

def _run_one(options: EvalOptions, seed: int, out_dir: str | None) -> SeedResult:
    figure = None if out_dir is None else Path(out_dir) / f'seed_{seed}.png'
    return evaluate_seed(options, seed, figure)


def _run_bag(options: EvalOptions, run: BagRun, label: int, out_dir: str | None) -> SeedResult:
    figure = None if out_dir is None else Path(out_dir) / f'seed_{label}.png'
    return evaluate_bag_run(options, run, label, figure)


def _run_all(jobs: Sequence[tuple[Any, ...]], job: Callable[..., SeedResult], labels: list[int],
             workers: int,
             progress: Callable[[int, int, SeedResult], None] | None) -> list[SeedResult]:
    """`job(*args)` for every args of `jobs`, in `workers` spawned processes; by label."""
    results: list[SeedResult] = []
    workers = max(1, min(int(workers), len(jobs)))
    if workers == 1:
        for args in jobs:
            results.append(job(*args))
            if progress is not None:
                progress(len(results), len(jobs), results[-1])
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context('spawn')) as pool:
            futures = [pool.submit(job, *args) for args in jobs]
            for future in as_completed(futures):
                results.append(future.result())
                if progress is not None:
                    progress(len(results), len(jobs), results[-1])
    return sorted(results, key=lambda r: labels.index(r.seed))


def evaluate(options: EvalOptions, seeds: Sequence[int], *, out_dir: str | Path | None = None,
             workers: int = 1,
             progress: Callable[[int, int, SeedResult], None] | None = None) -> list[SeedResult]:
    """Every seed, in `workers` processes (spawned: one PyBullet client each); by seed."""
    if not seeds:
        raise EvalError('no seeds to run')
    if options.scenario == BAGS_SCENARIO:
        raise EvalError(f'scenario {BAGS_SCENARIO!r} is for recorded runs (evaluate_bags)')
    out = None if out_dir is None else str(out_dir)
    return _run_all([(options, seed, out) for seed in seeds], _run_one, list(seeds), workers,
                    progress)


def evaluate_bags(options: EvalOptions, runs: Sequence[BagRun], *,
                  out_dir: str | Path | None = None, workers: int = 1,
                  progress: Callable[[int, int, SeedResult], None] | None = None,
                  ) -> list[SeedResult]:
    """Every recorded run (see `load_bag_run`), in `workers` processes; in the runs' order.

    Results are named by `bag_run_labels` (run.json seeds, or indices).
    """
    if not runs:
        raise EvalError('no runs to evaluate')
    out = None if out_dir is None else str(out_dir)
    labels = bag_run_labels(runs)
    return _run_all([(options, run, label, out) for run, label in zip(runs, labels, strict=True)],
                    _run_bag, labels, workers, progress)


# --------------------------------------------------------------------------- summaries

def summarise(results: Sequence[SeedResult]) -> dict[str, dict[str, dict[str, float | int | None]]]:
    """method -> metric -> {mean, std, n}: over the runs where the metric is defined."""
    out: dict[str, dict[str, dict[str, float | int | None]]] = {}
    for method in METHODS:
        out[method] = {}
        for metric in METRICS:
            values = [r.methods[method][metric] for r in results]
            defined = [float(v) for v in values if v is not None]
            out[method][metric] = {
                'mean': statistics.fmean(defined) if defined else None,
                'std': statistics.pstdev(defined) if defined else None,
                'n': len(defined),
            }
    return out


def summary_json(scenario: str, seeds: Sequence[int],
                 summary: dict[str, dict[str, dict[str, float | int | None]]]) -> dict[str, Any]:
    """The `--json` line: means over the seeds, None where not applicable."""
    return {'scenario': scenario, 'seeds': list(seeds),
            'methods': {m: {k: summary[m][k]['mean'] for k in METRICS} for m in METHODS}}


_DIGITS: Final = {'victim_error_m': 3, 'recall': 2, 'false_victims': 1, 'decoys_reported': 1,
                  'time_to_inactive_s': 1,
                  'coverage': 3,
                  'invalid_edges': 1, 'edges_through_walls': 1, 'nodes_in_obstacles': 1,
                  'components': 1, 'reachable': 2, 'route_ratio': 2, 'driven_route_ratio': 2,
                  'us_per_obs': 1,
                  'train_s': 3}


def _fmt(value: float | int | None, digits: int) -> str:
    return '—' if value is None else f'{value:.{digits}f}'


def markdown_table(summary: dict[str, dict[str, dict[str, float | int | None]]]) -> str:
    """One row per method, one column per metric: mean ± std over the seeds ('—' = n/a)."""
    lines = ['| method | ' + ' | '.join(METRICS) + ' |',
             '|---|' + '---:|' * len(METRICS)]
    for method in METHODS:
        cells = []
        for metric in METRICS:
            s = summary[method][metric]
            digits = _DIGITS[metric]
            if s['mean'] is None:
                cells.append('—')
            else:
                cell = f'{_fmt(s["mean"], digits)} ± {_fmt(s["std"], digits)}'
                n_runs = max(summary[method][k]['n'] or 0 for k in METRICS)
                if s['n'] != n_runs:
                    cell += f' (n={s["n"]})'
                cells.append(cell)
        lines.append(f'| {method} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def results_document(options: EvalOptions, seeds: Sequence[int],
                     results: Sequence[SeedResult]) -> dict[str, Any]:
    """results.json: options, the summary (mean, std, n) and every run's values."""
    opts = asdict(options)
    opts['params'] = asdict(options.params)
    return {
        'scenario': options.scenario,
        'seeds': list(seeds),
        'options': opts,
        'summary': summarise(results),
        'runs': [{'seed': r.seed, 'methods': r.methods, 'info': r.info} for r in results],
    }
