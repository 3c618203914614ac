"""The baselines: the paper's 5x5 Kohonen SOM (MiniSom, 100 epochs) and Fritzke's GNG."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from csom_mapper.evaluation import GngParams, GrowingNeuralGas, train_som_baseline


def _two_clusters(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.normal((0.0, 0.0), 0.1, size=(100, 2))
    b = rng.normal((5.0, 0.0), 0.1, size=(100, 2))
    return np.vstack([a, b])


def test_som_baseline_is_the_papers_setting() -> None:
    """25 neurons (5x5, the paper's 5x1x5) trained 100 epochs by default."""
    defaults = inspect.signature(train_som_baseline).parameters
    assert (defaults['rows'].default, defaults['cols'].default) == (5, 5)
    assert defaults['epochs'].default == 100
    weights = train_som_baseline(_two_clusters())
    assert weights.shape == (25, 2)


def test_som_baseline_is_deterministic_and_lands_on_the_data() -> None:
    """Same seed, same neurons; every neuron stays within the data's bounding box."""
    data = _two_clusters()
    a, b = train_som_baseline(data, seed=3), train_som_baseline(data, seed=3)
    assert np.array_equal(a, b)
    assert np.all(a >= data.min(axis=0) - 1e-9) and np.all(a <= data.max(axis=0) + 1e-9)


def test_som_baseline_refuses_no_samples() -> None:
    """No victim observation above the threshold: a clear error, not a MiniSom trace."""
    with pytest.raises(ValueError, match='non-empty'):
        train_som_baseline(np.zeros((0, 2)))


def test_gng_grows_onto_both_clusters_within_its_budget() -> None:
    """GNG covers two separated clusters, never exceeds max_nodes, and links no node across."""
    data = _two_clusters()
    gng = GrowingNeuralGas(2, GngParams(max_nodes=10), seed=1).fit(data, epochs=20)
    nodes = gng.nodes
    assert 2 < len(nodes) <= 10
    near_a = np.linalg.norm(nodes - (0.0, 0.0), axis=1) < 1.0
    near_b = np.linalg.norm(nodes - (5.0, 0.0), axis=1) < 1.0
    assert near_a.any() and near_b.any()
    for i, j in gng.edge_list:
        assert not (near_a[i] and near_b[j]) and not (near_b[i] and near_a[j]), \
            'an edge links the two clusters'


def test_gng_is_deterministic() -> None:
    """The same seed gives the same nodes, bit for bit."""
    data = _two_clusters()
    a = GrowingNeuralGas(2, seed=5).fit(data, epochs=5).nodes
    b = GrowingNeuralGas(2, seed=5).fit(data, epochs=5).nodes
    assert np.array_equal(a, b)


@pytest.mark.parametrize(('field', 'value'), [('eps_b', 0.0), ('max_age', 0), ('max_nodes', 1)])
def test_gng_params_are_validated(field: str, value: float) -> None:
    """A bad parameter names itself."""
    with pytest.raises(ValueError, match=field):
        GngParams(**{field: value})
