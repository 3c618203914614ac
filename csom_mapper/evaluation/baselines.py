"""The methods the CSOM is compared with, trained on the same victim observations.

- `train_som_baseline`: the paper's baseline, a classical Kohonen SOM (MiniSom), a 5x5 grid
  (the paper's 5x1x5: its simulator had no vertical displacement), trained 100 epochs;
  every neuron counts as a victim node, as in the paper's Fig. 3a.
- `GrowingNeuralGas`: Fritzke (1995), "A Growing Neural Gas Network Learns Topologies",
  with the paper's standard parameters, implemented here (no dependency offers it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def train_som_baseline(samples: FloatArray, *, rows: int = 5, cols: int = 5, epochs: int = 100,
                       sigma: float = 1.0, learning_rate: float = 0.5,
                       seed: int = 0) -> FloatArray:
    """Train MiniSom on `samples` (n x d) and return its rows*cols neuron positions (rows*cols x d).

    Weights start at randomly drawn samples (MiniSom's random_weights_init, seeded), the
    samples are visited in a seeded random order, and the learning rate and radius decay
    asymptotically per epoch (MiniSom's defaults with use_epochs=True).
    """
    from minisom import MiniSom  # optional dependency (extra 'eval'), imported only here

    data = np.asarray(samples, dtype=float)
    if data.ndim != 2 or len(data) == 0:
        raise ValueError(f'the SOM needs a non-empty n x d sample array, got shape {data.shape}')
    som = MiniSom(rows, cols, data.shape[1], sigma=sigma, learning_rate=learning_rate,
                  random_seed=seed)
    som.random_weights_init(data)
    som.train(data, epochs, random_order=True, use_epochs=True)
    return np.asarray(som.get_weights(), dtype=float).reshape(rows * cols, data.shape[1])


@dataclass(frozen=True, slots=True)
class GngParams:
    """Fritzke's standard parameters (1995, Fig. 2): eps_b, eps_n, a_max, lambda, alpha, d."""

    eps_b: float = 0.2          # winner step
    eps_n: float = 0.006        # neighbour step
    max_age: int = 50           # edges older than this are removed
    insert_every: int = 100     # lambda: a node is inserted every lambda input signals
    alpha: float = 0.5          # error decrease of the two nodes around an insertion
    decay: float = 0.995        # d: global error decay per signal
    max_nodes: int = 25         # the same neuron budget as the 5x5 SOM

    def __post_init__(self) -> None:
        for name, low, high in (('eps_b', 0.0, 1.0), ('eps_n', 0.0, 1.0), ('alpha', 0.0, 1.0),
                                ('decay', 0.0, 1.0)):
            value = getattr(self, name)
            if not (low < value <= high):
                raise ValueError(f'GngParams.{name} must be in ({low}, {high}], got {value}')
        for name in ('max_age', 'insert_every'):
            if getattr(self, name) < 1:
                raise ValueError(f'GngParams.{name} must be >= 1, got {getattr(self, name)}')
        if self.max_nodes < 2:
            raise ValueError(f'GngParams.max_nodes must be >= 2, got {self.max_nodes}')


class GrowingNeuralGas:
    """Growing Neural Gas: nodes with errors, aged edges, one insertion every lambda signals."""

    def __init__(self, dim: int, params: GngParams | None = None, *, seed: int = 0) -> None:
        self.params = params or GngParams()
        self._rng = np.random.default_rng(seed)
        self.dim = dim
        self.positions: list[FloatArray] = []
        self.errors: list[float] = []
        self.edges: dict[tuple[int, int], int] = {}  # (i, j), i < j -> age
        self._signals = 0

    def fit(self, samples: FloatArray, *, epochs: int = 100) -> GrowingNeuralGas:
        """Present the samples `epochs` times in seeded random order (the SOM's budget)."""
        data = np.asarray(samples, dtype=float)
        if data.ndim != 2 or data.shape[1] != self.dim or len(data) < 2:
            raise ValueError(f'GNG needs at least 2 samples of dimension {self.dim}, '
                             f'got shape {data.shape}')
        if not self.positions:
            first, second = self._rng.choice(len(data), size=2, replace=False)
            self.positions = [data[first].copy(), data[second].copy()]
            self.errors = [0.0, 0.0]
        for _ in range(epochs):
            for index in self._rng.permutation(len(data)):
                self.partial_fit(data[index])
        return self

    def partial_fit(self, x: FloatArray) -> None:
        """One input signal: steps 2-9 of Fritzke's algorithm."""
        p = self.params
        nodes = np.asarray(self.positions)
        dist2 = np.einsum('ij,ij->i', nodes - x, nodes - x)
        order = np.argsort(dist2, kind='stable')
        s1, s2 = int(order[0]), int(order[1])
        self.errors[s1] += float(dist2[s1])
        self.positions[s1] += p.eps_b * (x - self.positions[s1])
        for (i, j) in list(self.edges):
            if s1 in (i, j):
                other = j if i == s1 else i
                self.positions[other] += p.eps_n * (x - self.positions[other])
                self.edges[(i, j)] += 1
        self.edges[(min(s1, s2), max(s1, s2))] = 0
        self._remove_old_edges()
        self._signals += 1
        if self._signals % p.insert_every == 0 and len(self.positions) < p.max_nodes:
            self._insert()
        self.errors = [e * p.decay for e in self.errors]

    def _remove_old_edges(self) -> None:
        self.edges = {e: age for e, age in self.edges.items() if age <= self.params.max_age}
        linked = {i for e in self.edges for i in e}
        isolated = [i for i in range(len(self.positions)) if i not in linked]
        for index in sorted(isolated, reverse=True):
            self._delete_node(index)

    def _delete_node(self, index: int) -> None:
        del self.positions[index]
        del self.errors[index]

        def shift(i: int) -> int:
            return i - 1 if i > index else i

        self.edges = {(shift(i), shift(j)): age for (i, j), age in self.edges.items()}

    def _insert(self) -> None:
        p = self.params
        q = int(np.argmax(self.errors))
        neighbours = [j if i == q else i for (i, j) in self.edges if q in (i, j)]
        if not neighbours:
            return
        f = max(neighbours, key=lambda n: (self.errors[n], -n))
        r = len(self.positions)
        self.positions.append(0.5 * (self.positions[q] + self.positions[f]))
        del self.edges[(min(q, f), max(q, f))]
        self.edges[(min(q, r), max(q, r))] = 0
        self.edges[(min(f, r), max(f, r))] = 0
        self.errors[q] *= p.alpha
        self.errors[f] *= p.alpha
        self.errors.append(self.errors[q])

    @property
    def nodes(self) -> FloatArray:
        """Node positions (k x dim)."""
        return np.asarray(self.positions, dtype=float).reshape(-1, self.dim)

    @property
    def edge_list(self) -> list[tuple[int, int]]:
        """Edges as sorted index pairs."""
        return sorted(self.edges)
