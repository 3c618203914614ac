"""Offline evaluation: the paper's baselines (Kohonen SOM, GNG), the map metrics, and the
`csom eval` runner that scores every method on the same simulated runs (no rclpy)."""

from csom_mapper.evaluation.baselines import GngParams, GrowingNeuralGas, train_som_baseline
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.metrics import (
    VictimMatch,
    coverage,
    invalid_edges,
    match_victims,
    route_ratio,
    victim_metrics,
)
from csom_mapper.evaluation.runner import EvalOptions, SeedResult, evaluate, parse_seeds

__all__ = [
    'EvalError',
    'EvalOptions',
    'GngParams',
    'GrowingNeuralGas',
    'SeedResult',
    'VictimMatch',
    'coverage',
    'evaluate',
    'invalid_edges',
    'match_victims',
    'parse_seeds',
    'route_ratio',
    'train_som_baseline',
    'victim_metrics',
]
