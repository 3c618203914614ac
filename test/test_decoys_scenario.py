"""`csom eval --scenario decoys`: its worlds, and a scripted path whose camera sees every decoy
twice from different places."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest

from csom_mapper.evaluation.simulated import make_world, sim_config
from csom_mapper.evaluation.spec import SCENARIO_DECOYS, SCENARIOS, EvalOptions
from sim_bridge.decoys import VIEW_SEPARATION, decoy_views
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.sim import Simulation, with_rates
from sim_bridge.world_spec import Vec2, WorldSpec

pytestmark = pytest.mark.slow

SEED = 1
#: A detection is of a decoy when it lands this close (m) to the decoy's footprint.
ON_DECOY = 0.25
#: A sighting is from a planned view when the robot stood this close (m) to the view's leg.
AT_VIEW = 0.25


@pytest.fixture(scope='module')
def world() -> WorldSpec:
    """The decoys scenario's world of seed SEED."""
    return make_world('decoys', SEED)


def test_decoys_scenario_is_a_medium_world_with_decoys(world: WorldSpec) -> None:
    """decoys: 10 x 10 cells with 5 persons, like medium, and 5 decoys; the others none."""
    assert SCENARIOS['decoys'] == SCENARIOS['medium'] == (10, 10, 5)
    assert (len(world.victims), len(world.decoys)) == (5, 5) == (5, SCENARIO_DECOYS['decoys'])
    assert set(SCENARIO_DECOYS) == {'decoys'}
    assert world.name == f'decoys_{SEED}' and 'n_decoys=5' in world.description


def _to_segment(p: Vec2, a: Vec2, b: Vec2) -> float:
    """Distance from point p to segment ab."""
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    ll = (bx - ax) ** 2 + (by - ay) ** 2
    t = min(1.0, max(0.0, ((p[0] - ax) * (bx - ax) + (p[1] - ay) * (by - ay)) / ll))
    return math.dist(p, (ax + t * (bx - ax), ay + t * (by - ay)))


def test_scripted_path_views_each_decoy_twice_from_different_places(world: WorldSpec) -> None:
    """The eval's own run (path controller; camera and detector unchanged): each decoy is
    detected, placed in the world by the true pose, from both of its planned views, whose
    starts lie VIEW_SEPARATION apart, and from places at least VIEW_SEPARATION - 0.1 m
    apart; every person is seen too."""
    gt = GroundTruth(world)
    config = with_rates(sim_config(EvalOptions(scenario='decoys')), gps=0, imu=0, odom=0)
    seen: dict[int, list[Vec2]] = defaultdict(list)
    persons: set[int] = set()
    with Simulation(world, config, SEED) as sim:
        for frame in sim.run(1200.0, stop_when_done=True):
            pose = frame.true_pose
            c, s = math.cos(pose.yaw), math.sin(pose.yaw)
            for d in frame.detections or ():
                x, y = pose.x + c * d.x - s * d.y, pose.y + s * d.x + c * d.y
                for k in np.nonzero(gt.decoy_distances(x, y) <= ON_DECOY)[0]:
                    seen[int(k)].append((pose.x, pose.y))
                persons |= {k for k, v in enumerate(world.victims)
                            if math.hypot(x - v.x, y - v.y) < v.radius + ON_DECOY}
        assert sim.done, 'the scripted path ends'
    inflate = world.robot_radius + 0.06  # plan_tour's clearance
    for k, decoy in enumerate(world.decoys):
        places = seen[k]
        spread = max((math.dist(a, b) for a in places for b in places), default=0.0)
        assert spread >= VIEW_SEPARATION - 0.1, (k, len(places), spread)
        views = decoy_views(gt, decoy, inflate)
        assert len(views) == 2 and math.dist(views[0][0], views[1][0]) >= VIEW_SEPARATION
        for start, end in views:
            assert any(_to_segment(p, start, end) <= AT_VIEW for p in places), (k, start)
    assert persons == set(range(len(world.victims)))
