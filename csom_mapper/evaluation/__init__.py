"""Offline evaluation: the paper's baselines (Kohonen SOM, GNG) and the map metrics (no rclpy)."""

from csom_mapper.evaluation.baselines import GngParams, GrowingNeuralGas, train_som_baseline
from csom_mapper.evaluation.metrics import (
    VictimMatch,
    coverage,
    invalid_edges,
    match_victims,
    route_ratio,
    victim_metrics,
)

__all__ = [
    'GngParams',
    'GrowingNeuralGas',
    'VictimMatch',
    'coverage',
    'invalid_edges',
    'match_victims',
    'route_ratio',
    'train_som_baseline',
    'victim_metrics',
]
