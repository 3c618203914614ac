"""Offline evaluation: the paper's baselines (Kohonen SOM, GNG), the map metrics, and the
`csom eval` runner that scores every method on the same simulated runs (no rclpy)."""

from csom_mapper.evaluation.baselines import GngParams, GrowingNeuralGas, train_som_baseline
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.metrics import (
    THROUGH_WALL_M,
    VictimMatch,
    components,
    coverage,
    decoys_reported,
    driven_route_lengths,
    duplicate_reports,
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
from csom_mapper.evaluation.runner import evaluate
from csom_mapper.evaluation.spec import EvalOptions, SeedResult, parse_seeds

__all__ = [
    'THROUGH_WALL_M',
    'EvalError',
    'EvalOptions',
    'GngParams',
    'GrowingNeuralGas',
    'SeedResult',
    'VictimMatch',
    'components',
    'coverage',
    'decoys_reported',
    'driven_route_lengths',
    'duplicate_reports',
    'edges_through_walls',
    'evaluate',
    'invalid_edges',
    'match_victims',
    'missed_persons',
    'nodes_in_obstacles',
    'parse_seeds',
    'route_ratio',
    'time_to_all_victims',
    'time_to_inactive',
    'train_som_baseline',
    'victim_metrics',
]
