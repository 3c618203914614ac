"""The frontier loop in one process (csom_mapper/pipeline/exploring.py): a short run of a
small world driven to its own map's goals is the same run twice, its map is the one the
evaluation builds from the run's messages, and the controller refuses to run without a map."""

from __future__ import annotations

import math

import pytest

from csom_mapper.evaluation.scoring import map_messages
from csom_mapper.evaluation.simulated import (
    make_world,
    path_length,
    robot_session,
    sim_config,
    simulate,
)
from csom_mapper.evaluation.spec import EvalOptions
from csom_mapper.formats.mapfile import som_to_dict
from csom_mapper.pipeline.exploring import exploring_simulation
from csom_mapper.pipeline.simulate import SimulateOptions
from csom_mapper.pipeline.simulate import simulate as simulate_to_bag
from msg_defs.sim_messages import SimMessages
from msg_defs.types import RosbagsTypes, jazzy_typestore
from sim_bridge.errors import SimConfigError
from sim_bridge.sim import SimConfig, Simulation

pytestmark = pytest.mark.slow  # simulated worlds: about 3 s of wall time per 20 s run

OPTIONS = EvalOptions(scenario='small', controller='frontier', duration=20.0, gps_noise=0.3)


@pytest.fixture(scope='module')
def run() -> tuple[list, list, dict]:
    """20 s of small seed 0 driven by the frontier explorer."""
    return simulate(make_world('small', 0), OPTIONS, 0)


def test_the_robot_explores_from_its_map(run: tuple[list, list, dict]) -> None:
    """It moves (on the map's goals: it asked for some, chose several), and has not finished
    a world it has barely entered."""
    _, path, info = run
    assert info['controller'] == 'frontier'
    assert info['goal_requests'] >= 10 and info['goals'] >= 2
    assert info['finished_s'] is None
    assert info['path_length_m'] == path_length(path) > 1.0
    assert math.dist(path[0], path[-1]) > 0.5


def test_same_seed_same_run(run: tuple[list, list, dict]) -> None:
    """The loop is deterministic: the same seed drives the same way, to the bit."""
    messages, path, info = simulate(make_world('small', 0), OPTIONS, 0)
    assert path == run[1] and info == run[2] and len(messages) == len(run[0])


def test_the_robots_map_is_the_evaluations() -> None:
    """The map the robot explored from, fed frame by frame between the controller's asks, is
    the map csom-projected builds from the same messages afterwards (the session is the live
    node's and the replay's code; asking for goals changes nothing in it)."""
    config = sim_config(OPTIONS)
    builder = SimMessages(RosbagsTypes(jazzy_typestore()), camera=config.camera)
    sim, goals = exploring_simulation(make_world('small', 0), config, 0, robot_session(OPTIONS))
    messages = []
    with sim:
        for frame in sim.run(OPTIONS.duration, stop_when_done=True):
            made = builder.frame_messages(frame)
            messages.extend(made)
            goals.feed(made)
    goals.session.flush()
    assert goals.requests >= 10
    again = map_messages(((m.topic, m.msg) for m in messages),
                         [OPTIONS.params.replace(victim_position_mode='projected')],
                         datum=goals.session.options.datum, pose_sources=['fused'],
                         settings=OPTIONS.session)[0]
    assert som_to_dict(goals.session.som) == som_to_dict(again)
    assert len(again) > 3


def test_frontier_needs_its_map() -> None:
    """SimConfig takes 'frontier', but a Simulation cannot make it on its own (it needs the
    map: exploring_simulation), and a team of frontier robots is refused before any file."""
    config = sim_config(OPTIONS)
    assert config.controller == 'frontier'
    with pytest.raises(SimConfigError, match='exploring_simulation'):
        Simulation(make_world('small', 0), SimConfig(controller='frontier'), 0)
    with pytest.raises(SimConfigError, match='one robot'):
        simulate_to_bag('/nonexistent/never/made', SimulateOptions(
            world='paper', controller='frontier', robots=2))


def test_the_grid_frontier_baseline_drives_the_same_controller_deterministically() -> None:
    """`grid-frontier` (explore_lite's rule on an occupancy grid of the same IR) drives the
    frontier controller: a short run chooses goals and is the same run twice."""
    options = EvalOptions(scenario='small', controller='grid-frontier', duration=12.0,
                          gps_noise=0.3)
    first = simulate(make_world('small', 0), options, 0)
    again = simulate(make_world('small', 0), options, 0)
    assert first[1] == again[1] and first[2] == again[2]
    info = first[2]
    assert info['controller'] == 'grid-frontier' and info['goals'] >= 1
    assert info['path_length_m'] > 0.3
