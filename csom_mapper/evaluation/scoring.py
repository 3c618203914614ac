"""One run's messages mapped by every method of `csom eval`, and each map scored.

`evaluate_messages` is the one code path of a simulated run (csom_mapper.evaluation.simulated)
and a recorded one (csom_mapper.evaluation.recorded): the CSOM methods are MappingSessions
(the live node's code) fed in one pass, the SOM and GNG learn from the victim samples
csom-robot learned from. The metrics are defined in docs/evaluation.md.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ENTRANCE, ConstructiveSOM, ObserveResult
from csom_mapper.evaluation.baselines import GngParams, GrowingNeuralGas, train_som_baseline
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
    missed_persons,
    nodes_in_obstacles,
    route_ratio,
    time_to_all_victims,
    time_to_inactive,
    victim_metrics,
)
from csom_mapper.evaluation.spec import (
    BASELINES,
    CSOM_METHODS,
    FIGURE_METHODS,
    EvalOptions,
    SeedResult,
)
from csom_mapper.pipeline.channels import absolute_topic, topic_routes
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from sim_bridge.ground_truth import GroundTruth

if TYPE_CHECKING:  # annotations only
    from sim_bridge.world import WorldSpec

__all__ = [
    'ROUTES',
    'RecordingSOM',
    'driven_route_ratio',
    'evaluate_messages',
    'map_messages',
    'score_csom',
    'score_points',
    'train_gng',
    'true_route_lengths',
]

# topic (absolute, as a bag has it) -> (session channel, IR key): every input of the mapper
# node with the default settings, the IMU included (both CSOM modes read the same messages)
ROUTES: Final = {absolute_topic(t): route
                  for t, route in topic_routes('fused', imu=True).items()}


class RecordingSOM(ConstructiveSOM):
    """The CSOM, timing observe() and keeping the victim samples it learned from."""

    def __init__(self, params: CsomParams, **where: Any) -> None:
        super().__init__(params, **where)  # frame, datum (from_state gives them)
        self.train_ns = 0
        self.consumed = 0
        self.victim_samples: list[tuple[float, float]] = []
        #: (stamp, the reported victims' positions) after each victim observation: what
        #: time_to_all_victims_s reads (only a victim observation makes a node active)
        self.victim_timeline: list[tuple[float, list[tuple[float, float]]]] = []

    def observe(self, obs: Observation) -> ObserveResult:
        """ConstructiveSOM.observe, timed; victim samples above the threshold are recorded,
        and after each victim observation the reported victims' positions."""
        start = time.perf_counter_ns()
        result = super().observe(obs)
        self.train_ns += time.perf_counter_ns() - start
        self.consumed += 1
        if obs.kind is NodeClass.VICTIM:
            if obs.confidence >= self.params.victim_confidence_threshold:
                self.victim_samples.append((obs.position[0], obs.position[1]))
            self.victim_timeline.append(
                (obs.stamp, [self.node(i).position[:2] for i in self.shown_victims()]))
        return result


def map_messages(messages: Iterable[tuple[str, Any]], params: Sequence[CsomParams], *,
                 datum: tuple[float, float, float] | None,
                 pose_sources: Sequence[str] | None = None,
                 settings: Mapping[str, Any] | None = None) -> list[RecordingSOM]:
    """Feed (topic, message) pairs, in one pass, to one MappingSession (the live node's code)
    per CsomParams (with the pose source of the same place in `pose_sources`, default the
    session's; `settings`: session settings by name for every session); their CSOMs, in the
    order of `params`."""
    soms = [RecordingSOM(p) for p in params]
    sources = list(pose_sources) if pose_sources is not None else [None] * len(soms)
    base = SessionOptions(datum=datum).with_settings(settings or {})
    sessions = [MappingSession(options=base if src is None else
                               dataclasses.replace(base, pose_source=src), som=som)
                for som, src in zip(soms, sources, strict=True)]
    for topic, msg in messages:
        route = ROUTES.get(absolute_topic(topic))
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
    """The run's driven_route_ratio (docs/evaluation.md), over `true_route_lengths`; None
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


def score_csom(som: RecordingSOM, world: WorldSpec, gt: GroundTruth,
               path: Sequence[tuple[float, float]], options: EvalOptions, *,
               true_lengths: Sequence[float], driven: float | None) -> dict[str, float | None]:
    """Every metric of a CSOM map (docs/evaluation.md); `true_lengths` and `driven` are
    the run's (`true_route_lengths`, `driven_route_ratio`: one per run). A route_ratio below
    1 is possible: in robot mode a victim node is where the robot stood, short of the victim."""
    truth = np.array([(v.x, v.y) for v in world.victims], dtype=float).reshape(-1, 2)
    nodes = som.nodes
    victim_ids = som.shown_victims()  # active or confirmed: what the map reports
    positions = np.array([n.position for n in nodes], dtype=float)
    victims_xy = positions[victim_ids, :2] if victim_ids else np.zeros((0, 2))
    waypoints_xy = np.array([n.position[:2] for n in nodes if n.kind is NodeClass.WAYPOINT])
    scores = victim_metrics(victims_xy, truth, radius=options.match_radius)
    scores['decoys_reported'] = float(decoys_reported(victims_xy, truth, gt.decoy_distance,
                                                      radius=options.match_radius))
    scores['missed_persons'] = float(missed_persons(victims_xy, truth,
                                                    radius=options.match_radius))
    scores['time_to_inactive_s'] = time_to_inactive(som, gt.decoy_distance,
                                                    radius=options.match_radius)
    scores['time_to_all_victims_s'] = time_to_all_victims(som.victim_timeline, truth,
                                                          radius=options.match_radius)
    scores['coverage'] = coverage(path, waypoints_xy, radius=options.coverage_radius)
    scores['invalid_edges'] = float(invalid_edges(
        _segments(positions, [(e.a, e.b) for e in som.edges]), gt.segment_crosses_obstacle))
    trusted = [(e.a, e.b) for e in som.trusted_edges()]
    scores['edges_through_walls'] = float(edges_through_walls(
        _segments(positions, trusted), gt.segment_inside_length, min_inside=THROUGH_WALL_M))
    scores['nodes_in_obstacles'] = float(nodes_in_obstacles(positions, gt.inside_obstacle))
    # a victim merged into another is a record of the merge, out of every query: not a node
    # of the graph (its edges went to the node kept), so not a component of its own
    merged = {r.id for r in som.victims if r.merged_into is not None}
    graph_ids = {n.id: k for k, n in enumerate(n for n in nodes if n.id not in merged)}
    scores['components'] = float(components(
        len(graph_ids), [(graph_ids[a], graph_ids[b]) for a, b in trusted
                         if a in graph_ids and b in graph_ids]))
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
    scores['missed_persons'] = float(missed_persons(nodes, truth, radius=options.match_radius))
    scores['time_to_inactive_s'] = None  # no victim states
    scores['time_to_all_victims_s'] = None  # no time: the nodes are the end of training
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
    chosen = options.methods
    baselines = any(m in chosen for m in BASELINES)
    csom = [m for m in CSOM_METHODS
            if m[0] in chosen or (baselines and m[0] == 'csom-robot')]
    soms = map_messages(messages, [options.params.replace(victim_position_mode=mode, **changes)
                                   for _, mode, _, changes in csom], datum=datum,
                        pose_sources=[source for _, _, source, _ in csom],
                        settings=options.session)
    maps: dict[str, RecordingSOM] = {}
    methods: dict[str, dict[str, float | None]] = {}
    true_lengths = true_route_lengths(world, gt)
    driven = driven_route_ratio(world, gt, path, options, true_lengths)
    for (name, _, _, _), som in zip(csom, soms, strict=True):
        maps[name] = som
        if name in chosen:
            methods[name] = score_csom(som, world, gt, path, options,
                                       true_lengths=true_lengths, driven=driven)
    robot = maps.get('csom-robot')
    samples = np.array([] if robot is None else robot.victim_samples,
                       dtype=float).reshape(-1, 2)
    neurons = np.zeros((0, 2))
    gng_nodes: Any = []
    gng_edges: Any = []
    if 'som' in chosen:
        start = time.perf_counter()
        if len(samples):
            neurons = train_som_baseline(samples, epochs=options.epochs, seed=seed)
        methods['som'] = score_points(neurons, None, world, gt, time.perf_counter() - start,
                                      len(samples), options)
    if 'gng' in chosen:
        start = time.perf_counter()
        gng_nodes, gng_edges = train_gng(samples, epochs=options.epochs, seed=seed)
        methods['gng'] = score_points(gng_nodes, gng_edges, world, gt,
                                      time.perf_counter() - start, len(samples), options)
    methods = {m: methods[m] for m in chosen}  # METHODS order
    first = next(iter(maps.values()), None)
    info = {} if info is None else info
    info.update({
        'world': world.name,
        'true_victims': len(world.victims),
        'decoys': len(world.decoys),
        'victim_samples': len(samples),
        'csom_observations': 0 if first is None else first.consumed,
        'som_neurons': len(neurons),
        'som_epochs': options.epochs,
        'gng_nodes': len(gng_nodes),
        'gng_edges': len(gng_edges),
        'victim_nodes': {name: maps[name].stats['victims'] for name in maps},
        'csom_nodes': {name: maps[name].stats['nodes'] for name in maps},
        'csom_edges': {name: maps[name].stats['edges'] for name in maps},
    })
    if figure is not None and all(m in chosen for m in FIGURE_METHODS):
        save_seed_figure(figure, world=world, gt=gt, maps=maps, neurons=neurons.tolist(),
                         methods=methods, trajectory=list(path),
                         options=options, label=seed if label is None else label, info=info,
                         pose_sources={name: source for name, _, source, _ in CSOM_METHODS})
        info['figure'] = Path(figure).name
    return SeedResult(seed if label is None else label, methods, info)
