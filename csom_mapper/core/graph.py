"""Shortest paths over the map's accessibility graph, with scipy.sparse.csgraph.

Pure functions over directed, weighted edge lists; the map decides which edges exist (trusted
ones only, victims as dead ends).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TypeAlias

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

__all__ = ['MIN_EDGE_LENGTH', 'Distances', 'Predecessors', 'extract_path', 'shortest_from']

Distances: TypeAlias = 'npt.NDArray[np.float64]'
Predecessors: TypeAlias = 'npt.NDArray[np.int32]'

# csgraph drops zero weights from a sparse matrix (no edge); two nodes at the same point are
# still linked, at this length.
MIN_EDGE_LENGTH = 1e-9


def shortest_from(n_nodes: int, rows: Sequence[int], cols: Sequence[int],
                  weights: Sequence[float], source: int) -> tuple[Distances, Predecessors]:
    """Dijkstra from `source` over directed edges rows[k] -> cols[k] of weights[k].

    Returns (distances, predecessors) as numpy arrays of length n_nodes: inf / -9999 where a
    node is unreachable. Parallel edges keep their shortest weight.
    """
    w = np.maximum(np.asarray(weights, dtype=float), MIN_EDGE_LENGTH)
    r = np.asarray(rows, dtype=np.int64)
    c = np.asarray(cols, dtype=np.int64)
    if len(w):
        # coo -> csr sums duplicates; keep the minimum instead.
        order = np.lexsort((w, c, r))
        r, c, w = r[order], c[order], w[order]
        first = np.ones(len(w), dtype=bool)
        first[1:] = (r[1:] != r[:-1]) | (c[1:] != c[:-1])
        r, c, w = r[first], c[first], w[first]
    matrix = coo_matrix((w, (r, c)), shape=(n_nodes, n_nodes)).tocsr()
    dist, pred = dijkstra(matrix, directed=True, indices=source, return_predecessors=True)
    return dist, pred


def extract_path(distances: Distances, predecessors: Predecessors, source: int,
                 target: int) -> list[int] | None:
    """The node ids from source to target, or None when target is unreachable."""
    if not math.isfinite(float(distances[target])):
        return None
    path = [target]
    node = target
    while node != source:
        node = int(predecessors[node])
        if node < 0:
            return None
        path.append(node)
    path.reverse()
    return path
