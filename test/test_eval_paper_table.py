"""The paper world's table over seeds 0-2 stays what it was measured to be (a regression pin)."""

from __future__ import annotations

import pytest

from csom_mapper.evaluation.runner import evaluate
from csom_mapper.evaluation.spec import METHODS, TIMING, EvalOptions
from csom_mapper.evaluation.table import summarise

pytestmark = pytest.mark.slow

SEEDS = [0, 1, 2]
# One edge or node more in one of the three runs moves a count's mean by 1/3.
ONE_IN_THREE = 0.34

# method -> metric -> (mean over SEEDS, tolerance); None: the metric does not apply.
# Measured with `evaluate(EvalOptions(scenario='paper'), [0, 1, 2])`: the whole scripted path
# (83.6 s of sim time), default noise (GPS 0.1 m uniform, odometry slip 0.02), about 15 s here.
# Each seed gives the same messages to the bit, so here the values repeat exactly; the
# tolerances only absorb float differences of another platform or library build, and stay
# well inside what a regression moves: a missed or extra victim changes recall by 1/15 (or
# false_victims by 1/3), robot-mode positions in projected mode put victim_error_m near
# 0.77, a broken link splits the map (components >= 4/3, reachable < 1), a detour on one
# route moves route_ratio by more than 0.02, and an edge dragged through a wall adds 1/3.
# Re-pinned for the rim rules (a Kohonen step may not drag an edge onto the swept band's
# rim, a hit on the rim blocks a swept way): csom-projected's route_ratio 1.223 -> 1.277
# (edges keep off the walls' ends, so some routes take the path's corners).
# Re-pinned for the IMU's turn as the heading's motion (imu_mode 'differential', the default):
# the sim's IMU with its faults off is a drift-free absolute heading, which 'differential' no
# longer fuses as one, so the heading is the fixes' and the gyro's and a little noisier:
# csom-projected's victim_error_m 0.0876 -> 0.0928 and route_ratio 1.277 -> 1.251; csom-robot
# victim_error_m 0.760 -> 0.748, route_ratio 1.214 -> 1.218; som 0.700 -> 0.682 m, one node
# more in an obstacle in three runs; gng 0.658 -> 0.657 m, one edge through a wall in three
# runs. imu_mode 'absolute' gives the old table.
# Re-pinned for the wall heading (wall_heading 'auto', the default: the IR's straight walls
# hold the heading to the building's axes, learnt from the first walls): the paper world's
# heading was not drifting (the IMU's faults are off), so the maps barely move:
# csom-projected's victim_error_m 0.0928 -> 0.0974, route_ratio 1.251 -> 1.253; csom-robot
# 0.748 -> 0.752 m; som 0.682 -> 0.675 m; gng 0.657 -> 0.656 m. 'off' gives the old table.
# The robot's own path (the same in every run and for every CSOM method): where the paper's
# scripted path stands within 1 m of each victim, the way along it is 1.33 times the shortest.
DRIVEN = 1.332
# time_to_all_victims_s: the scripted path shows the robot the last of the five at 81.4 s in
# every seed; csom-robot reports four of five, the SOM and GNG have no time.
# missed_persons counts the true persons with no reported node: 5 x (1 - recall) per run, so
# it moves with recall (csom-robot's one person in five of every run).
PAPER: dict[str, dict[str, tuple[float, float] | None]] = {
    'csom-projected': {
        'victim_error_m': (0.0974, 0.015), 'recall': (1.0, 0.0), 'false_victims': (0.0, 0.0),
        'decoys_reported': (0.0, 0.0), 'missed_persons': (0.0, 0.0), 'time_to_inactive_s': None,
        'time_to_all_victims_s': (81.4, 0.5),
        'coverage': (1.0, 0.01), 'invalid_edges': (0.0, ONE_IN_THREE),
        'edges_through_walls': (0.0, ONE_IN_THREE), 'nodes_in_obstacles': (0.0, ONE_IN_THREE),
        'components': (1.0, 0.0), 'reachable': (1.0, 0.0), 'route_ratio': (1.253, 0.02),
        'driven_route_ratio': (DRIVEN, 0.01),
    },
    # csom-projected without negative evidence: the same map here (no victim of the paper world
    # is ever in view and unseen; the victim states leave every map of it as it was)
    'csom-no-negative': {
        'victim_error_m': (0.0974, 0.015), 'recall': (1.0, 0.0), 'false_victims': (0.0, 0.0),
        'decoys_reported': (0.0, 0.0), 'missed_persons': (0.0, 0.0), 'time_to_inactive_s': None,
        'time_to_all_victims_s': (81.4, 0.5),
        'coverage': (1.0, 0.01), 'invalid_edges': (0.0, ONE_IN_THREE),
        'edges_through_walls': (0.0, ONE_IN_THREE), 'nodes_in_obstacles': (0.0, ONE_IN_THREE),
        'components': (1.0, 0.0), 'reachable': (1.0, 0.0), 'route_ratio': (1.253, 0.02),
        'driven_route_ratio': (DRIVEN, 0.01),
    },
    # the paper's mode: 4 of 5 victims within 1 m of where the robot stood (3 of 5 before a
    # node could no longer be dragged onto the swept band's rim: the robot-mode victims'
    # waypoints stay where the robot drove)
    'csom-robot': {
        'victim_error_m': (0.752, 0.03), 'recall': (0.8, 0.0), 'false_victims': (2.0, 0.0),
        'decoys_reported': (0.0, 0.0), 'missed_persons': (1.0, 0.0), 'time_to_inactive_s': None,
        'time_to_all_victims_s': None,
        'coverage': (1.0, 0.01), 'invalid_edges': (0.0, ONE_IN_THREE),
        'edges_through_walls': (0.0, ONE_IN_THREE), 'nodes_in_obstacles': (0.0, ONE_IN_THREE),
        'components': (1.0, 0.0), 'reachable': (0.8, 0.0), 'route_ratio': (1.218, 0.02),
        'driven_route_ratio': (DRIVEN, 0.01),
    },
    'csom-raw': {  # the GPS-only baseline: its edges cut corners and walls
        'victim_error_m': (0.0945, 0.015), 'recall': (1.0, 0.0), 'false_victims': (0.0, 0.0),
        'decoys_reported': (0.0, 0.0), 'missed_persons': (0.0, 0.0), 'time_to_inactive_s': None,
        'time_to_all_victims_s': (81.4, 0.5),
        'coverage': (1.0, 0.01), 'invalid_edges': (11.67, 2.0),
        'edges_through_walls': (10.67, 2.0), 'nodes_in_obstacles': (0.0, ONE_IN_THREE),
        'components': (1.0, ONE_IN_THREE), 'reachable': (1.0, 0.07), 'route_ratio': (1.226, 0.03),
        'driven_route_ratio': (DRIVEN, 0.01),
    },
    'som': {
        'victim_error_m': (0.675, 0.05), 'recall': (1.0, 0.0), 'false_victims': (20.0, 0.0),
        'decoys_reported': (0.0, 0.0), 'missed_persons': (0.0, 0.0), 'time_to_inactive_s': None,
        'time_to_all_victims_s': None,
        'coverage': None, 'invalid_edges': None, 'edges_through_walls': None,
        'nodes_in_obstacles': (1.33, 2 * ONE_IN_THREE), 'components': None, 'reachable': None,
        'route_ratio': None, 'driven_route_ratio': None,
    },
    'gng': {
        'victim_error_m': (0.656, 0.03), 'recall': (1.0, 0.0), 'false_victims': (20.0, 0.0),
        'decoys_reported': (0.0, 0.0), 'missed_persons': (0.0, 0.0), 'time_to_inactive_s': None,
        'time_to_all_victims_s': None,
        'coverage': None, 'invalid_edges': (0.33, ONE_IN_THREE),
        'edges_through_walls': (0.33, ONE_IN_THREE), 'nodes_in_obstacles': (0.0, ONE_IN_THREE),
        'components': None, 'reachable': None, 'route_ratio': None,
        'driven_route_ratio': None,
    },
}


@pytest.fixture(scope='module')
def table() -> dict[str, dict[str, float | None]]:
    """method -> metric -> mean over SEEDS of the paper world, as `csom eval` prints it."""
    summary = summarise(evaluate(EvalOptions(scenario='paper'), SEEDS))
    return {m: {k: v['mean'] for k, v in metrics.items() if k not in TIMING}
            for m, metrics in summary.items()}


@pytest.mark.parametrize('method', METHODS)
def test_the_paper_table_holds(table: dict[str, dict[str, float | None]], method: str) -> None:
    """Every metric of the method within its tolerance of the pinned mean (or n/a as before)."""
    got = table[method]
    assert set(got) == set(PAPER[method])
    off = {}
    for metric, pin in PAPER[method].items():
        value = got[metric]
        if pin is None or value is None:
            if pin is not value:
                off[metric] = (value, pin)
        elif abs(value - pin[0]) > pin[1] + 1e-9:
            off[metric] = (round(value, 4), pin)
    assert not off, f'{method}: (got, (pinned, tolerance)) {off}; whole table {table}'
