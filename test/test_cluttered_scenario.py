"""`csom eval --scenario cluttered`: worlds whose persons stand against walls, in corners, half
behind rubble and in narrowed corridors; their placement rules, determinism, the tour's views,
and the other scenarios' worlds left as they were."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from csom_mapper.cli import simulate as simulate_cli
from csom_mapper.evaluation.simulated import make_world, sim_config
from csom_mapper.evaluation.spec import CLUTTERED_DECOYS, SCENARIO_DECOYS, SCENARIOS, EvalOptions
from sim_bridge.cluttered import PERSON_GAP, SETTINGS, generate_cluttered_world, person_settings
from sim_bridge.errors import WorldError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.sim import Simulation, with_rates
from sim_bridge.world import (
    DECOY_GAP,
    _box_distance,
    load_world,
    validate_world,
    world_to_dict,
)
from sim_bridge.world_spec import Victim, WorldSpec

#: A person stands "against" an obstacle when its surface is this close (m) to it.
AGAINST = 0.1
#: The tour's first sight of a person is at least FARTHER (m) beyond its closest, which is at
#: most CLOSE, for all persons but one, and some person is first seen from FAR or more. On
#: cluttered seed 0 (first, closest): 1.03/0.79, 2.90/0.65, 2.47/0.52, 1.67/0.46, 1.57/0.68 m:
#: its first person, by a wall, is the exception.
FAR, FARTHER, CLOSE = 1.5, 0.3, 0.75


@pytest.fixture(scope='module')
def small() -> WorldSpec:
    """A 6 x 6 cluttered world with a person in each setting and a decoy (a few seconds)."""
    return generate_cluttered_world(0, (6, 6), n_victims=4, n_decoys=1)


def _against(gt: GroundTruth, v: Victim, dx: float, dy: float) -> bool:
    """True when a wall or rubble lies within AGAINST of the person's surface along (dx, dy)."""
    reach = v.radius + AGAINST
    return gt.inside_obstacle((v.x + dx * reach, v.y + dy * reach))


def check_placement(world: WorldSpec) -> None:
    """Every rule of a cluttered world's persons (see sim_bridge.cluttered)."""
    validate_world(world)  # nothing overlaps, no person buried or unreachable, the path clear
    assert world.path, 'the tour faces every person'
    gt = GroundTruth(world)
    settings = person_settings(world)
    assert settings == [SETTINGS[k % len(SETTINGS)] for k in range(len(world.victims))]
    for k, (v, setting) in enumerate(zip(world.victims, settings, strict=True)):
        _, dist = gt.nearest_obstacle(v.x, v.y, victims=False)
        assert v.radius <= dist <= v.radius + AGAINST, (k, setting, dist)
        sides = [(dx, dy) for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
                 if _against(gt, v, dx, dy)]
        assert sides, (k, setting)
        if setting == 'corner':
            assert {dx != 0 for dx, _ in sides} == {True, False}, (k, sides)
        near = [b for b in world.rubble if _box_distance(b, v.x, v.y) <= v.radius + 0.8]
        if setting == 'rubble':  # low rubble beside the person, lower than the person
            beside = [b for b in near if _box_distance(b, v.x, v.y) <= v.radius + 0.06]
            assert beside and all(b.center[2] + b.half_extents[2] < v.height for b in beside)
        if setting == 'narrow':  # rubble across the corridor leaves less than 0.65 m
            across = [b for b in near if _box_distance(b, v.x, v.y) >= v.radius + 0.15
                      and min(b.footprint_half_extents()) >= 0.14]
            assert across, (k, [b.center for b in near])
    for a, b in ((a, b) for n, a in enumerate(world.victims) for b in world.victims[n + 1:]):
        assert math.hypot(a.x - b.x, a.y - b.y) >= PERSON_GAP
    for d in world.decoys:
        assert min(math.hypot(d.center[0] - v.x, d.center[1] - v.y)
                   for v in world.victims) >= DECOY_GAP


def test_a_small_cluttered_world_keeps_its_rules(small: WorldSpec) -> None:
    """Each person by a wall or obstacle, in its setting; none buried; the world validates."""
    assert (len(small.victims), len(small.decoys)) == (4, 1)
    check_placement(small)


def test_the_same_seed_gives_the_same_world(small: WorldSpec) -> None:
    """Bit for bit (its world file too); another seed gives another world."""
    again = generate_cluttered_world(0, (6, 6), n_victims=4, n_decoys=1)
    assert again == small
    assert yaml.safe_dump(world_to_dict(again)) == yaml.safe_dump(world_to_dict(small))
    other = generate_cluttered_world(1, (6, 6), n_victims=4, n_decoys=1)
    assert other.victims != small.victims


def test_a_world_too_small_for_the_settings_is_refused() -> None:
    """A 3 x 3 maze has no room for four persons 1.5 m apart in long corridors."""
    with pytest.raises(WorldError, match='setting'):
        generate_cluttered_world(0, (3, 3), n_victims=4, n_decoys=0)
    with pytest.raises(WorldError, match='3 x 3'):
        generate_cluttered_world(0, (2, 5), n_victims=1, n_decoys=0)


def test_the_scenarios() -> None:
    """cluttered: 10 x 10 cells like decoys, cluttered-large: 14 x 14 like large; each with
    decoys of its own, and SCENARIO_DECOYS still the decoys scenario's alone."""
    assert SCENARIOS['cluttered'] == SCENARIOS['decoys'] == (10, 10, 5)
    assert SCENARIOS['cluttered-large'] == SCENARIOS['large'] == (14, 14, 8)
    assert CLUTTERED_DECOYS == {'cluttered': 5, 'cluttered-large': 8}
    assert set(SCENARIO_DECOYS) == {'decoys'}


@pytest.mark.slow
@pytest.mark.parametrize(('scenario', 'seed'), [('cluttered', 0), ('cluttered', 3),
                                                ('cluttered-large', 1)])
def test_the_scenario_worlds_keep_the_rules(scenario: str, seed: int) -> None:
    """The worlds `csom eval` runs: named by scenario and seed, every rule kept."""
    world = make_world(scenario, seed)
    n_victims = SCENARIOS[scenario]
    assert n_victims is not None
    assert (len(world.victims), len(world.decoys)) == (n_victims[2], CLUTTERED_DECOYS[scenario])
    assert world.name == f'{scenario}_{seed}'
    check_placement(world)


def _digest(world: WorldSpec) -> str:
    return hashlib.sha256(yaml.safe_dump(world_to_dict(world), sort_keys=False)
                          .encode()).hexdigest()


@pytest.mark.slow
def test_the_other_scenarios_worlds_are_as_they_were() -> None:
    """The decoys scenario's seed 0 is still config/worlds/decoys.yaml (but for its name),
    and medium's seed 0 still has its digest taken before the cluttered worlds existed."""
    shipped = load_world('decoys')
    assert replace(make_world('decoys', 0), name=shipped.name) == shipped
    assert _digest(make_world('medium', 0)) == MEDIUM_0


#: sha256 of medium seed 0's world file (yaml.safe_dump of world_to_dict, unsorted keys).
MEDIUM_0 = '6fb628101892a3da0e17e6da2f14e64f03ed7239e0437c8f494dbed482da2c0e'


@pytest.mark.slow
def test_the_tour_sees_each_person_far_first_and_close_later() -> None:
    """The eval's own run of cluttered seed 0 (path controller, camera and detector as they
    are): the persons are detected first from farther off than later, close by."""
    world = make_world('cluttered', 0)
    config = with_rates(sim_config(EvalOptions(scenario='cluttered')), gps=0, imu=0, odom=0)
    ranges: dict[int, list[float]] = {}
    with Simulation(world, config, 0) as sim:
        for frame in sim.run(1200.0, stop_when_done=True):
            pose = frame.true_pose
            c, s = math.cos(pose.yaw), math.sin(pose.yaw)
            for d in frame.detections or ():
                x, y = pose.x + c * d.x - s * d.y, pose.y + s * d.x + c * d.y
                for k, v in enumerate(world.victims):
                    if math.hypot(x - v.x, y - v.y) < v.radius + 0.25:
                        ranges.setdefault(k, []).append(math.hypot(pose.x - v.x,
                                                                   pose.y - v.y))
        assert sim.done, 'the scripted path ends'
    assert set(ranges) == set(range(len(world.victims)))
    views = {k: (round(seen[0], 2), round(min(seen), 2)) for k, seen in sorted(ranges.items())}
    far_first = [k for k, (first, closest) in views.items()
                 if first >= closest + FARTHER and closest <= CLOSE]
    assert len(far_first) >= len(world.victims) - 1, views
    assert max(first for first, _ in views.values()) >= FAR, views



def test_csom_simulate_takes_a_scenario_or_a_world(capsys: pytest.CaptureFixture[str]) -> None:
    """--scenario and --world together are a usage error (exit 2), and a world name alone is
    no scenario."""
    assert simulate_cli.main(['--scenario', 'cluttered', '--world', 'paper']) == 2
    assert '--world and --scenario' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        simulate_cli.main(['--scenario', 'paper'])


@pytest.mark.slow
def test_csom_simulate_runs_the_scenario_world_of_its_seed(tmp_path: Path) -> None:
    """`csom simulate --scenario cluttered --seed 2` runs the world `csom eval` runs for seed 2
    and saves it as world.yaml; its default folder is named after the scenario."""
    out = tmp_path / 'run'
    assert simulate_cli.main(['--scenario', 'cluttered', '--seed', '2', '--duration', '0.5',
                              '--out', str(out), '--quiet']) == 0
    assert load_world(out / 'world.yaml') == make_world('cluttered', 2)
    run = json.loads((out / 'run.json').read_text())
    assert (run['world'], run['seed'], run['options']['world']) == ('cluttered_2', 2, 'cluttered')
    assert simulate_cli.default_out('cluttered', 2) == Path('runs') / 'cluttered_seed2'
