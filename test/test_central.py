"""One map fed several robots' raw messages (csom_mapper/pipeline/central.py, `central-raw`
of `csom eval --robots N`): one robot through it is the single-robot map to the bit, each
robot keeps its own pose filter and its own walk, and two walks interleaved in time order
link each robot's own way, never across robots."""

from __future__ import annotations

import functools
import json
import random
from collections.abc import Sequence
from typing import Any

import pytest

from csom_mapper.core.geodesy import enu_to_geodetic
from csom_mapper.core.observation import NodeClass, Observation
from csom_mapper.core.params import CsomParams
from csom_mapper.core.som import ConstructiveSOM, Walk
from csom_mapper.evaluation.scoring import ROUTES
from csom_mapper.evaluation.simulated import make_world, sim_config
from csom_mapper.evaluation.spec import EvalOptions
from csom_mapper.formats.mapfile import som_to_dict
from csom_mapper.pipeline.central import CentralSession
from csom_mapper.pipeline.channels import absolute_topic
from csom_mapper.pipeline.session import MappingSession, SessionOptions
from msg_defs import builders
from msg_defs.sim_messages import DEFAULT_DATUM, SimMessages
from msg_defs.types import RosbagsTypes, jazzy_typestore
from sim_bridge.team import TeamSimulation, robot_name

T = RosbagsTypes(jazzy_typestore())
#: csom eval's settings: the projected victims, the sim's entrance as the datum
PARAMS = CsomParams().replace(victim_position_mode='projected')
OPTIONS = SessionOptions(datum=DEFAULT_DATUM)
Message = tuple[str, Any, str | None]


@functools.lru_cache(maxsize=2)
def sim_messages(robots: int, duration: float) -> tuple[tuple[tuple[int, Message], ...], ...]:
    """Every robot's mapper inputs of a team run in the small world (seed 0, 0.3 m GPS, the
    odometry and IMU), as the sim makes them: per sim step, (robot index, message) pairs."""
    options = EvalOptions(scenario='small', gps_noise=0.3)
    world = make_world('small', 0)
    config = sim_config(options)
    builds = [SimMessages(T, camera=config.camera, frame_prefix=f'{robot_name(k + 1)}/')
              for k in range(robots)]
    steps: list[tuple[tuple[int, Message], ...]] = []
    with TeamSimulation(world, config, 0, robots=robots) as sim:
        for frames in sim.run(duration, stop_when_done=True):
            step: list[tuple[int, Message]] = []
            for k, frame in enumerate(frames):
                if frame is None:
                    continue
                for m in builds[k].frame_messages(frame):
                    route = ROUTES.get(absolute_topic(m.topic))
                    if route is not None:
                        step.append((k, (route[0], m.msg, route[1])))
            steps.append(tuple(step))
    return tuple(steps)


def map_json(som: ConstructiveSOM) -> str:
    """The whole map as its file holds it (nodes, edges, evidence, victims, trail)."""
    return json.dumps(som_to_dict(som), sort_keys=True)


@pytest.mark.parametrize('jump', ['none', 'keep', 'reset'])
def test_one_robot_through_the_central_session_is_the_single_robot_map(jump: str) -> None:
    """A real run's messages into a MappingSession and into a CentralSession of one robot:
    the same map to the bit, the same counts; also when the stream is played twice (a time
    jump) under on_time_jump keep and reset."""
    messages = [m for step in sim_messages(1, 30.0) for _, m in step]
    if jump != 'none':
        messages = messages + messages
    options = OPTIONS.with_settings({'on_time_jump': 'keep' if jump == 'none' else jump})
    single = MappingSession(PARAMS, options)
    central = CentralSession(['robot_1'], PARAMS, options)
    for channel, msg, key in messages:
        single.handle(channel, msg, key)
        central.handle('robot_1', channel, msg, key)
    single.flush()
    central.flush()
    assert len(single.som) > 10
    assert map_json(central.som) == map_json(single.som)
    assert central.session('robot_1').summary() == single.summary()
    assert len(single.time_jumps) == (0 if jump == 'none' else 1)


def test_each_robot_keeps_its_own_pose_filter_on_the_one_map() -> None:
    """Two robots of a real run: each robot's pose estimate in the central session is the
    one a session of its messages alone reaches (its filter hears no other robot), and the
    one map holds both robots' ways: more waypoints than either robot's map alone."""
    steps = sim_messages(2, 40.0)
    central = CentralSession(['robot_1', 'robot_2'], PARAMS, OPTIONS)
    alone = [MappingSession(PARAMS, OPTIONS) for _ in range(2)]
    for step in steps:
        for k, (channel, msg, key) in step:
            central.handle(robot_name(k + 1), channel, msg, key)
            alone[k].handle(channel, msg, key)
    central.flush()
    for session in alone:
        session.flush()
    for k, session in enumerate(alone):
        own = central.session(robot_name(k + 1))
        assert own.pose_estimate() is not None
        assert own.pose_estimate() == session.pose_estimate()
        assert own.used == session.used and own.rejections == session.rejections
    waypoints = central.som.stats['waypoints']
    assert waypoints > max(s.som.stats['waypoints'] for s in alone)


# ---------------------------------------------------------------- hand-made walks

def walk(y: float, n: int = 40) -> list[Observation]:
    """A robot's waypoint observations eastward along y, 0.1 m apart, from x = 0.3 (a
    tracked estimate: no max_step)."""
    return [Observation(NodeClass.WAYPOINT, (0.3 + 0.1 * i, y, 0.0), 0.9, stamp=0.1 * i,
                        tracked=True) for i in range(n)]


def across(som: ConstructiveSOM, split: float) -> int:
    """Edges joining a node below y = split to one above it."""
    ys = {n.id: n.position[1] for n in som.nodes}
    return sum(1 for e in som.edges if (ys[e.a] < split) != (ys[e.b] < split))


def test_two_walks_interleaved_link_only_along_each_walk() -> None:
    """Two robots 0.9 m apart (farther than a waypoint's reach, within link_radius) walk
    side by side, their observations interleaved: followed as one walk the map links every
    step across to the other robot; with each robot's walk swapped in (`swap_walk`) no edge
    crosses and each walk is one chain, as that robot's own map would have it."""
    a, b = walk(0.0), walk(0.9)
    naive = ConstructiveSOM(PARAMS)
    for oa, ob in zip(a, b, strict=True):
        naive.observe(oa)
        naive.observe(ob)
    assert across(naive, 0.45) > 10

    som = ConstructiveSOM(PARAMS)
    other = Walk()
    for oa, ob in zip(a, b, strict=True):
        som.observe(oa)
        other = som.swap_walk(other)
        som.observe(ob)
        other = som.swap_walk(other)
    assert across(som, 0.45) == 0
    alone_b = ConstructiveSOM(PARAMS)
    for ob in b:
        alone_b.observe(ob)
    # robot b's chain: its own map's edges between its own nodes (the entrance aside)
    chain = [e for e in som.edges if som.node(e.a).position[1] > 0.45]
    assert len(chain) == len([e for e in alone_b.edges if e.a != 0]) > 3
    assert som.last_waypoint is not None and som.node(som.last_waypoint).position[1] < 0.45


def test_a_walk_at_a_node_the_map_lacks_is_refused() -> None:
    """swap_walk of a walk of another map (its waypoint id past this map's nodes)."""
    with pytest.raises(ValueError, match='the map has 1 nodes'):
        ConstructiveSOM(PARAMS).swap_walk(Walk(last_waypoint=5))


def fixes(y: float, n: int = 40) -> list[Any]:
    """A robot's GPS fixes (0.05 m sigma) eastward along y at 10 Hz, 0.1 m apart."""
    out = []
    for i in range(n):
        lat, lon, alt = enu_to_geodetic(0.3 + 0.1 * i, y, 0.0, *DEFAULT_DATUM)
        out.append(builders.build_navsatfix(T, (i + 1) * 100_000_000, 'gps_link', lat, lon,
                                            alt, (0.0025, 0.0025, 0.0025)))
    return out


def central_map(order: Sequence[int], streams: Sequence[list[Any]]) -> str:
    """Two robots' fixes into one CentralSession, robot `k` delivering its next fix at each
    entry k of `order` (each robot's stream stays in order); the map's file."""
    central = CentralSession(['alpha', 'bravo'], PARAMS, OPTIONS.with_settings(
        {'pose_source': 'fused', 'free_space_from': 'pose'}))
    queues = [list(s) for s in streams]
    for k in order:
        central.handle(('alpha', 'bravo')[k], 'gps', queues[k].pop(0))
    central.flush()
    return map_json(central.som)


def test_robots_streams_in_any_interleaving_give_one_map_of_two_ways() -> None:
    """Two robots' fixes 0.9 m apart (a waypoint at each fused fix, no IR): in stamp order,
    or one robot's backlog drained after the other's, or shuffled, the same map (one
    buffer releases them in time order); no edge joins the two robots' ways."""
    streams = [fixes(0.0), fixes(0.9)]
    in_order = [k for _ in range(40) for k in (0, 1)]
    reference = central_map(in_order, streams)
    assert central_map([0] * 40 + [1] * 40, streams) == reference
    rnd = random.Random(4)
    for _ in range(3):
        order = list(in_order)
        rnd.shuffle(order)
        assert central_map(order, streams) == reference
    data = json.loads(reference)
    ys = {n['id']: n['position'][1] for n in data['nodes']}
    assert min(ys.values()) < 0.2 and max(ys.values()) > 0.7
    sides = [ys[e['a']] < 0.45 for e in data['edges']]
    assert sides.count(True) >= 4 and sides.count(False) >= 4  # a chain along each way
    assert all((ys[e['a']] < 0.45) == (ys[e['b']] < 0.45) for e in data['edges'])


def test_bad_robots_and_a_team_without_a_datum_are_refused() -> None:
    """No robot, a name twice, an unknown robot, two robots without one datum or on
    odometry alone: a ValueError saying why."""
    with pytest.raises(ValueError, match='distinct non-empty'):
        CentralSession([])
    with pytest.raises(ValueError, match='distinct non-empty'):
        CentralSession(['a', 'a'])
    with pytest.raises(ValueError, match='needs one datum'):
        CentralSession(['a', 'b'])
    with pytest.raises(ValueError, match='its own frame'):
        CentralSession(['a', 'b'], options=OPTIONS.with_settings({'pose_source': 'odometry'}))
    central = CentralSession(['a', 'b'], options=OPTIONS)
    with pytest.raises(ValueError, match="unknown robot 'c'"):
        central.handle('c', 'gps', fixes(0.0, 1)[0])
    with pytest.raises(ValueError, match='unknown channel'):
        central.handle('a', 'sonar', fixes(0.0, 1)[0])
    assert central.handle('a', 'gps', object()) == 0  # no header: its session counts it
    assert central.session('a').received['gps'] == 1
