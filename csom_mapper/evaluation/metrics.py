"""Map quality against ground truth; each metric is defined in its docstring (docs/evaluation.md).

All positions are compared in the ground plane (x, y, metres, map frame): the victims lie on
the floor and the sims have no vertical displacement.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.core.victims import VictimState

# An edge runs through a wall when more than THROUGH_WALL_M (m) of it lies inside obstacle
# footprints; defined with the ground truth so the figures of replay flag by the same rule.
from sim_bridge.ground_truth import THROUGH_WALL_M

Point = tuple[float, float]


class VictimMatch(NamedTuple):
    """One victim node matched to one true victim, and their distance (m)."""

    node: int
    truth: int
    distance: float


def _xy(points: ArrayLike) -> np.ndarray:
    array = np.asarray(points, dtype=float)
    if array.size == 0:
        return np.zeros((0, 2))
    if array.ndim != 2 or array.shape[1] < 2:
        raise ValueError(f'expected an n x 2 (or n x 3) array of positions, got {array.shape}')
    return array[:, :2]


def match_victims(nodes: ArrayLike, truth: ArrayLike, *, radius: float) -> list[VictimMatch]:
    """Optimal one-to-one matching of victim nodes to true victims, within `radius` metres.

    The assignment minimises the summed distance over all pairs (scipy's
    linear_sum_assignment on the full distance matrix); assigned pairs farther apart
    than `radius` are then dropped (they are a miss and a false node, not a match).
    """
    a, b = _xy(nodes), _xy(truth)
    if len(a) == 0 or len(b) == 0:
        return []
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    return [VictimMatch(int(i), int(j), float(cost[i, j]))
            for i, j in zip(rows, cols, strict=True) if cost[i, j] <= radius]


def victim_metrics(nodes: ArrayLike, truth: ArrayLike, *, radius: float) -> dict[str, float | None]:
    """victim_error_m, recall and false_victims of a set of victim nodes.

    - victim_error_m: mean distance of the matched pairs (None when nothing matched);
    - recall: matched true victims / true victims;
    - false_victims: victim nodes not matched to any true victim.
    """
    matches = match_victims(nodes, truth, radius=radius)
    n_nodes, n_truth = len(_xy(nodes)), len(_xy(truth))
    return {
        'victim_error_m': float(np.mean([m.distance for m in matches])) if matches else None,
        'recall': len(matches) / n_truth if n_truth else None,
        'false_victims': float(n_nodes - len(matches)),
    }


def time_to_all_victims(timeline: Iterable[tuple[float, ArrayLike]], truth: ArrayLike, *,
                        radius: float) -> float | None:
    """time_to_all_victims_s: the first sim time (s) at which the map's reported victim nodes
    (active or confirmed) match every true victim, one to one within `radius` (recall 1 by
    `match_victims`). `timeline` is (stamp, reported victim positions) in stamp order, taken
    whenever a victim observation may have changed them; None if it never holds, or there is
    no true victim."""
    n_truth = len(_xy(truth))
    if n_truth == 0:
        return None
    for stamp, nodes in timeline:
        if len(_xy(nodes)) >= n_truth and \
                len(match_victims(nodes, truth, radius=radius)) == n_truth:
            return float(stamp)
    return None


def duplicate_reports(nodes: ArrayLike, truth: ArrayLike, *, radius: float) -> float | None:
    """duplicate_reports: reported victim nodes per true victim found (SubT's duplicate
    count; 1.0 is one report per person). Each node is attributed to the nearest true victim
    within `radius` (none: a false victim, counted by false_victims); the figure is the
    attributed nodes over the true victims with at least one. None when none was found."""
    a, b = _xy(nodes), _xy(truth)
    if len(a) == 0 or len(b) == 0:
        return None
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    nearest = np.argmin(cost, axis=1)
    near = cost[np.arange(len(a)), nearest] <= radius
    found = len(set(nearest[near].tolist()))
    return float(np.count_nonzero(near)) / found if found else None


def decoys_reported(nodes: ArrayLike, truth: ArrayLike,
                    decoy_distance: Callable[[float, float], float], *, radius: float) -> int:
    """Victim nodes matched to no true victim that lie within `radius` m of a decoy.

    The matching is `match_victims`'s with the same radius, so these nodes are among the
    false_victims: the false victims that person-coloured debris explains. `decoy_distance`
    is the ground truth's distance from a point to the nearest decoy's floor footprint
    (`GroundTruth.decoy_distance`: 0 on or inside it, inf in a world without decoys). Nodes
    are counted, not decoys: two nodes on one decoy count two.
    """
    points = _xy(nodes)
    matched = {m.node for m in match_victims(points, truth, radius=radius)}
    return sum(1 for k, (x, y) in enumerate(points)
               if k not in matched and decoy_distance(float(x), float(y)) <= radius)


def missed_persons(nodes: ArrayLike, truth: ArrayLike, *, radius: float) -> int:
    """True persons matched to no victim node: what the map would send no one to.

    The matching is `match_victims`'s with the same radius, so this is true victims x
    (1 - recall) as a count. Give it the reported nodes only (for the CSOM, active or
    confirmed): a person under an inactive node is missed, as the operator sees no one there.
    """
    return len(_xy(truth)) - len(match_victims(nodes, truth, radius=radius))


def time_to_inactive(som: ConstructiveSOM, decoy_distance: Callable[[float, float], float], *,
                     radius: float) -> float | None:
    """Mean seconds from a decoy's first detection to its node becoming inactive.

    A decoy's node: a victim node (not merged into another) within `radius` m of the decoy's
    floor footprint that ended inactive; its time is (the stamp of its last change into
    inactive) - first_seen. None when no such node exists (no decoys, or none inactive).
    """
    times = []
    for record in som.victims:
        if record.state is not VictimState.INACTIVE or record.merged_into is not None \
                or record.first_seen is None:
            continue
        x, y, _ = som.node(record.id).position
        if decoy_distance(float(x), float(y)) > radius:
            continue
        entered = [s for s, state, _ in record.history if state == 'inactive' and s is not None]
        if entered:
            times.append(entered[-1] - record.first_seen)
    return float(np.mean(times)) if times else None


def coverage(path: ArrayLike, waypoints: ArrayLike, *, radius: float,
             spacing: float = 0.05) -> float:
    """Share of the true path that lies within `radius` metres of some waypoint node.

    The path (a polyline) is resampled every `spacing` metres of arc length, so a long
    straight stretch counts as much as its length, however many poses were logged on it.
    """
    poly = _xy(path)
    if len(poly) == 0:
        raise ValueError('coverage needs a non-empty true path')
    samples = _resample(poly, spacing)
    wps = _xy(waypoints)
    if len(wps) == 0:
        return 0.0
    dist, _ = cKDTree(wps).query(samples)
    return float(np.mean(dist <= radius))


def driven_route_lengths(path: ArrayLike, targets: ArrayLike,
                         sees: Callable[[Point, Point], bool], *, link: float,
                         sight_range: float, spacing: float = 0.05) -> list[float | None]:
    """Per target, the length of the shortest way along the driven `path` and then by sight.

    The path (a polyline from its first point) is resampled every `spacing` m of arc length;
    a sample is linked to the next and to every sample within `link` m (where passes cross
    or run side by side). The way ends at a sample within `sight_range` m of the target
    from which `sees(sample, target)` holds, and goes straight from there to it: the way
    the robot itself took there, its passes joined where they meet. None: no sample within
    range sees the target.
    """
    if link <= 0.0 or sight_range <= 0.0 or spacing <= 0.0:
        raise ValueError('driven_route_lengths needs link, sight_range and spacing > 0')
    poly = _xy(path)
    if len(poly) == 0:
        raise ValueError('driven_route_lengths needs a non-empty path')
    samples = _resample(poly, spacing)
    n = len(samples)
    near = cKDTree(samples).query_pairs(link, output_type='ndarray').reshape(-1, 2)
    steps = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    # each pair once (query_pairs gives i < j): a sparse matrix sums duplicate entries
    pairs = np.unique(np.concatenate([steps, near]).astype(np.int64), axis=0)
    rows, cols = pairs[:, 0], pairs[:, 1]
    # a zero weight would be no edge in a sparse matrix: coincident samples get a tiny one
    weights = np.maximum(np.linalg.norm(samples[rows] - samples[cols], axis=1), 1e-12)
    graph = coo_matrix((weights, (rows, cols)), shape=(n, n)).tocsr()
    along = dijkstra(graph, directed=False, indices=0)
    lengths: list[float | None] = []
    for target in _xy(targets):
        sight = np.linalg.norm(samples - target, axis=1)
        within = np.nonzero((sight <= sight_range) & np.isfinite(along))[0]
        found = None
        for k in within[np.argsort(along[within] + sight[within], kind='stable')]:
            if sees((float(samples[k, 0]), float(samples[k, 1])),
                    (float(target[0]), float(target[1]))):
                found = float(along[k] + sight[k])
                break
        lengths.append(found)
    return lengths


def _resample(poly: np.ndarray, spacing: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] == 0.0:
        return poly[:1]
    s = np.linspace(0.0, arc[-1], max(2, int(np.ceil(arc[-1] / spacing)) + 1))
    return np.column_stack([np.interp(s, arc, poly[:, 0]), np.interp(s, arc, poly[:, 1])])


def invalid_edges(segments: Sequence[tuple[Sequence[float], Sequence[float]]],
                  crosses_obstacle: Callable[[Point, Point], bool]) -> int:
    """Number of map edges whose straight segment crosses an obstacle (ground-truth test).

    Every edge counts, trusted or not: an edge through a wall is wrong whatever its evidence.
    """
    return sum(1 for a, b in segments
               if crosses_obstacle((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))


def edges_through_walls(segments: Sequence[tuple[Sequence[float], Sequence[float]]],
                        inside_length: Callable[[Point, Point], float], *,
                        min_inside: float = THROUGH_WALL_M) -> int:
    """Number of edges whose straight segment runs more than `min_inside` m inside obstacles.

    `inside_length` is the ground truth's length of a segment inside the union of the wall
    and rubble footprints (`GroundTruth.segment_inside_length`). Unlike invalid_edges, a
    corner cut by a few centimetres does not count; crossing a wall's body does.
    """
    return sum(1 for a, b in segments
               if inside_length((float(a[0]), float(a[1])),
                                (float(b[0]), float(b[1]))) > min_inside)


def nodes_in_obstacles(points: ArrayLike, inside: Callable[[Point], bool]) -> int:
    """Number of nodes whose position (x, y) lies inside an obstacle (ground-truth test)."""
    return sum(1 for x, y in _xy(points) if inside((float(x), float(y))))


def components(n_nodes: int, edges: Sequence[tuple[int, int]]) -> int:
    """Number of connected components of the graph of nodes 0..n_nodes-1 over `edges`.

    An isolated node is a component of its own; a map with no node has none.
    """
    if n_nodes == 0:
        return 0
    pairs = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(n_nodes, n_nodes))
    count, _ = connected_components(graph, directed=False)
    return int(count)


def route_ratio(graph_lengths: Sequence[float | None],
                true_lengths: Sequence[float]) -> float | None:
    """Mean of (route length over the map's graph) / (true shortest path length), per victim.

    Taken over the true victims that were matched to a victim node reachable from the
    entrance (others have a None graph length and are left out: `reachable` counts them);
    1.0 means the map's routes are as short as the best possible path. None when no victim
    was reachable.
    """
    if len(graph_lengths) != len(true_lengths):
        raise ValueError('route_ratio needs one graph length per true length')
    ratios = [g / t for g, t in zip(graph_lengths, true_lengths, strict=True)
              if g is not None and t > 0.0]
    return float(np.mean(ratios)) if ratios else None
