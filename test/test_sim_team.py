"""Several robots in one world (sim_bridge.team, `csom simulate --robots N`): a team of one is
today's run to the byte; a team's bag has a namespace per robot with prefixed frames, its
own noise per robot, goals split so each is visited once; robots see and block each other;
each namespace replays into a map and the bag merges into one team map; bad input refused."""

from __future__ import annotations

import itertools
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from csom_mapper import cli
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.recorded import load_bag_run
from csom_mapper.pipeline.replay import ReplayConfig, ReplayError, replay
from csom_mapper.pipeline.simulate import (
    BAG_DIR,
    RUN_FILE,
    SimulateOptions,
    read_run_file,
    simulate,
)
from sim_bridge.errors import SimConfigError, WorldError
from sim_bridge.ground_truth import GroundTruth
from sim_bridge.robot import Pose2D, WheelCommand
from sim_bridge.sim import SimConfig, Simulation
from sim_bridge.team import (
    START_DELAY_S,
    TeamSimulation,
    best_split,
    check_robots,
    plan_team_tours,
    robot_streams,
    stirling2,
)
from sim_bridge.world import generate_world, tour_goals
from sim_bridge.world_spec import WorldSpec

STORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope='module')
def small() -> WorldSpec:
    """A 6 x 6 generated world with three victims (csom eval's 'small' of seed 0)."""
    return generate_world(0, size=(6, 6), n_victims=3, name='small_0')


@pytest.fixture(scope='module')
def team_run(small: WorldSpec, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two robots in the small world, seed 0, to the end of both tours."""
    out = tmp_path_factory.mktemp('team') / 'run'
    simulate(out, SimulateOptions(world='small', seed=0, duration=90.0, robots=2), world=small)
    return out


def _messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with AnyReader([bag], default_typestore=STORE) as reader:
        for connection, timestamp, raw in reader.messages():
            out[connection.topic].append((timestamp, bytes(raw)))
    return dict(out)


def _decoded(bag: Path, topic: str) -> list[object]:
    with AnyReader([bag], default_typestore=STORE) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]


def _facts(run: Path) -> dict[str, object]:
    doc = json.loads((run / RUN_FILE).read_text())
    return {k: v for k, v in doc.items() if k not in ('wall_seconds', 'real_time_factor')}


def test_a_team_of_one_is_the_default_run_to_the_byte(tmp_path: Path) -> None:
    """--robots 1 writes the very bag and run.json of a run without it (no team keys)."""
    simulate(tmp_path / 'default', SimulateOptions(duration=3.0, seed=4))
    simulate(tmp_path / 'one', SimulateOptions(duration=3.0, seed=4, robots=1))
    for name in ('bag.mcap', 'metadata.yaml'):
        assert (tmp_path / 'default' / BAG_DIR / name).read_bytes() == (
            tmp_path / 'one' / BAG_DIR / name).read_bytes(), name
    facts = _facts(tmp_path / 'one')
    assert facts == _facts(tmp_path / 'default')
    assert 'robots' not in facts and 'robots' not in facts['options']  # type: ignore[operator]


def test_a_team_of_one_steps_as_the_simulation() -> None:
    """sim_node steps a TeamSimulation: of one robot, its frames are Simulation's."""
    with Simulation(generate_world(3, size=(4, 4), n_victims=1), SimConfig(), 7) as solo, \
            TeamSimulation(solo.world, SimConfig(), 7, robots=1) as team:
        for _ in range(300):
            assert team.step() == [solo.step()]


def test_the_team_bag_has_a_namespace_per_robot_and_prefixed_frames(team_run: Path) -> None:
    """/robot_1/... and /robot_2/... with every sensor topic, /clock and the ground truth
    once; every header frame prefixed robot_K/; robot 2 enters START_DELAY_S later."""
    bag = team_run / BAG_DIR
    raw = _messages(bag)
    sensors = ('gps/fix', 'odom', 'imu/data', 'ir/front_0', 'ir/front_1', 'ir/front_2',
               'ir/front_3', 'camera/camera_info', 'victim/detections')
    assert set(raw) == {'/clock', '/sim/ground_truth',
                        *(f'/robot_{k}/{t}' for k in (1, 2) for t in sensors)}
    assert len(raw['/sim/ground_truth']) == 1
    clock = [t for t, _ in raw['/clock']]
    assert clock == sorted(set(clock))  # one clock, not one per robot
    assert raw['/robot_2/gps/fix'][0][0] == START_DELAY_S * 1e9
    for k in (1, 2):
        p = f'robot_{k}/'
        fix, odom, info, cloud, ir = (_decoded(bag, f'/robot_{k}/{t}')[0] for t in (
            'gps/fix', 'odom', 'camera/camera_info', 'victim/detections', 'ir/front_2'))
        assert fix.header.frame_id == p + 'gps_link'  # type: ignore[attr-defined]
        assert (odom.header.frame_id, odom.child_frame_id) == (  # type: ignore[attr-defined]
            p + 'odom', p + 'base_link')
        assert info.header.frame_id == p + 'camera_optical_frame'  # type: ignore[attr-defined]
        assert cloud.header.frame_id == p + 'base_link'  # type: ignore[attr-defined]
        assert ir.header.frame_id == p + 'ir_front_2_link'  # type: ignore[attr-defined]


def test_each_robot_has_its_own_noise_robot_1_the_runs(team_run: Path, small: WorldSpec,
                                                       tmp_path: Path) -> None:
    """Robot 1's GPS fixes before robot 2 enters are the solo run's, bit for bit (the frame
    id aside); robot 2's first fixes, taken where robot 1's were (the entrance), carry other
    noise."""
    solo = tmp_path / 'solo'
    simulate(solo, SimulateOptions(world='small', seed=0, duration=START_DELAY_S), world=small)

    def fixes(bag: Path, topic: str) -> list[tuple[object, ...]]:
        return [(f.header.stamp.sec, f.header.stamp.nanosec, f.latitude, f.longitude,
                 f.altitude, tuple(f.position_covariance))  # type: ignore[attr-defined]
                for f in _decoded(bag, topic)]
    alone = fixes(solo / BAG_DIR, '/gps/fix')
    assert fixes(team_run / BAG_DIR, '/robot_1/gps/fix')[:len(alone)] == alone
    first = [_decoded(team_run / BAG_DIR, f'/robot_{k}/gps/fix')[0] for k in (1, 2)]
    run = json.loads((team_run / RUN_FILE).read_text())
    starts = [r['trajectory'][0][1:3] for r in run['robots']]
    assert starts[0] == starts[1] == list(small.entrance)
    assert (first[0].latitude, first[0].longitude) != (  # type: ignore[attr-defined]
        first[1].latitude, first[1].longitude)  # type: ignore[attr-defined]
    draws = [np.random.Generator(np.random.PCG64(robot_streams(0, k).spawn(1)[0])).random(4)
             for k in (1, 2, 3)]
    assert not np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[1], draws[2])
    assert np.array_equal(draws[0], np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(0).spawn(1)[0])).random(4))


@pytest.mark.parametrize('robots', [2, 3])
def test_the_goals_are_shared_out_each_visited_by_exactly_one_robot(
        small: WorldSpec, robots: int) -> None:
    """Every goal in exactly one robot's share, every robot with one; each route starts at
    the entrance and passes through its share's goals; the longest is shorter than the
    tour of one robot; more robots than goals refused."""
    tours = plan_team_tours(small, robots)
    gt = GroundTruth(small, resolution=0.02)
    goals, names = tour_goals(gt, 0.45, 0.0, small.robot_radius + 0.06)
    shared = [g for t in tours for g in t.goals]
    assert sorted(shared) == sorted(names) and len(set(shared)) == len(names)
    for tour in tours:
        assert tour.goals and tour.route[0] == small.entrance and tour.length > 0.0
        for name in tour.goals:
            x, y = goals[names.index(name)][0]
            assert (round(x, 3), round(y, 3)) in tour.route
    solo = sum(math.dist(a, b) for a, b in itertools.pairwise(small.path))
    assert max(t.length for t in tours) < solo  # every goal reached sooner than by one
    with pytest.raises(WorldError, match='nothing to visit'):
        plan_team_tours(small, len(names) + 1)


def test_the_way_home_ends_each_tour_at_the_entrance(small: WorldSpec) -> None:
    """`return_home`: the same shares, each route the tour without it and then a way back
    that ends at the entrance and runs through no wall."""
    away = plan_team_tours(small, 2)
    home = plan_team_tours(small, 2, return_home=True)
    gt = GroundTruth(small, resolution=0.02)
    for a, h in zip(away, home, strict=True):
        assert h.goals == a.goals
        assert h.route[:len(a.route)] == a.route and h.route[-1] == small.entrance
        assert h.length > a.length
        for p, q in itertools.pairwise(h.route[len(a.route) - 1:]):
            assert not gt.through_wall(p, q)
    with pytest.raises(SimConfigError, match='return_home ends the tours of a team'):
        TeamSimulation(small, robots=1, return_home=True)


def test_each_robot_drives_its_tour_to_its_end(team_run: Path, small: WorldSpec) -> None:
    """Both tours end (the run ends at the last one), each robot's true path comes within
    the approach distance of every victim in its share, and of none of the other's."""
    run = json.loads((team_run / RUN_FILE).read_text())
    assert run['ended'] == 'controller done'
    assert run['sim_seconds'] == max(r['done_s'] for r in run['robots'])
    for member in run['robots']:
        path = np.asarray(member['trajectory'])[:, 1:3]
        assert member['done_s'] is not None
        for k, v in enumerate(small.victims):
            near = float(np.min(np.hypot(path[:, 0] - v.x, path[:, 1] - v.y)))
            mine = any(g.startswith(f'victim {k} ') for g in member['goals'])
            assert (near < 0.6) == mine, (member['name'], k, near)
    mine = read_run_file(team_run / RUN_FILE, robot='robot_2').trajectory
    assert list(mine[0]) == run['robots'][1]['trajectory'][0][1:3]


def test_robots_see_and_block_each_other(small: WorldSpec) -> None:
    """Robot 2's body 0.3 m ahead of robot 1: robot 1's front IR stop on it, its camera
    sees it (blue, no person), its drive refuses to touch it; parked, nothing of it shows."""
    with TeamSimulation(small, SimConfig(controller='idle'), 0, robots=2) as team:
        r1 = team.members[0]
        pose = Pose2D(2.0, 0.0, 0.0)  # a corridor along +x (the entrance row)
        r1.robot.pose = pose
        assert team.physics is not None
        team.physics.place_team_robot(0, pose.x, pose.y)
        rng = np.random.default_rng(0)
        free = [r.range_m for r in r1.ir.read(pose, rng)]
        team.entered_ns[1] = 0
        team.members[1].robot.pose = Pose2D(2.3, 0.0, 0.0)
        team.physics.place_team_robot(1, 2.3, 0.0)
        seen = [r.range_m for r in r1.ir.read(pose, rng)]
        # a ray at 15 deg meets the 0.1 m body 0.3 m ahead where the circle crosses it
        a = math.radians(15.0)
        hit = 0.3 * math.cos(a) - math.sqrt(0.1 ** 2 - (0.3 * math.sin(a)) ** 2) - 0.1
        assert free == [math.inf] * 4
        assert seen[1:3] == [pytest.approx(hit, abs=0.006)] * 2 and seen[0] == seen[3] == math.inf
        rgb, depth = r1.camera.render(pose)
        centre = rgb[rgb.shape[0] // 2 + 5, rgb.shape[1] // 2]
        assert centre[2] > centre[0] + 40  # blue: the other robot
        assert float(depth[depth.shape[0] // 2 + 5, depth.shape[1] // 2]) < 0.2
        assert r1.camera.detect(pose, rng) == []
        assert r1.robot.blocked_by is not None and r1.robot.blocked_by(2.1, 0.0)
        assert not r1.robot.blocked_by(1.9, 0.0)


def test_each_namespace_replays_into_a_map_and_the_bag_merges(team_run: Path,
                                                              tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    """`csom replay --namespace robot_K` maps robot K alone; `csom team merge --bag` replays
    both and merges them: every victim of the world in the team map, once."""
    for k in (1, 2):
        result = replay(team_run / BAG_DIR, tmp_path / f'r{k}', ReplayConfig(
            namespace=f'robot_{k}', figure=False))
        assert result.status == 0 and result.report['nodes'] > 5
        assert all(t.startswith(f'/robot_{k}/') for t in result.report['topics']
                   if result.report['topics'][t]['input'])
    with pytest.raises(ReplayError, match='choose one with --namespace'):
        replay(team_run / BAG_DIR, None, ReplayConfig())
    assert cli.main(['team', 'merge', '--bag', str(team_run), '--out',
                     str(tmp_path / 'team')]) == 0
    out = capsys.readouterr().out
    assert 'robot_1:' in out and 'robot_2:' in out and '3 victims reported' in out, out


def test_same_seed_same_team_bag(small: WorldSpec, tmp_path: Path) -> None:
    """A team run twice gives the same bag bytes; robot 2 has entered within it."""
    for name in ('a', 'b'):
        simulate(tmp_path / name, SimulateOptions(world='small', seed=5, duration=7.0,
                                                  robots=2), world=small)
    a, b = ((tmp_path / n / BAG_DIR / 'bag.mcap').read_bytes() for n in ('a', 'b'))
    assert a == b
    assert '/robot_2/gps/fix' in _messages(tmp_path / 'a' / BAG_DIR)


@pytest.mark.parametrize('robots', [0, -1, 9, 2.5, '2', True, None])
def test_a_bad_number_of_robots_is_refused(robots: object) -> None:
    """Not a whole number in 1..8: a SimConfigError saying so."""
    with pytest.raises(SimConfigError, match='robots must'):
        check_robots(robots)


def test_controllers_drive_a_team_one_each(small: WorldSpec) -> None:
    """One controller per robot of a team, none with a controller or tours; each robot's
    own drives it: robot 1's holds it at the entrance, so robot 2 waits outside (no calls
    to its controller) and the run has no tours."""
    idle = SimConfig(controller='idle')
    for robots, given, extra, match in (
            (2, 1, {}, 'one per robot'), (1, 1, {}, 'one per robot'),
            (2, 2, {'return_home': True}, 'no tours'),
            (2, 2, {'controller': _Still()}, 'drives one robot')):
        with pytest.raises(SimConfigError, match=match):
            TeamSimulation(small, idle, 0, robots=robots,
                           controllers=[_Still() for _ in range(given)], **extra)
    still = [_Still(), _Still()]
    with TeamSimulation(small, SimConfig(controller='frontier'), 0, robots=2,
                        controllers=still) as team:
        for _ in team.run(8.0):
            pass
        assert team.tours is None
        assert [s.calls for s in still] == [800, 0] and team.entered_ns[1] is None
        assert team.members[0].robot.pose.x == small.entrance[0]


class _Still:
    """A controller that holds the robot where it is, counting its calls."""

    done = False

    def __init__(self) -> None:
        self.calls = 0

    def command(self, pose: Pose2D, ir: object, t: float) -> WheelCommand:
        self.calls += 1
        return WheelCommand(0.0, 0.0)


@pytest.mark.parametrize(('value', 'message'), [
    ('0', 'from 1 to 8'), ('-2', 'from 1 to 8'), ('1.5', 'whole number'), ('many', 'whole number'),
    ('9', 'at most 8')])
def test_the_cli_refuses_a_bad_robots_in_one_line(value: str, message: str, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """--robots 0, negative, not a whole number, too many: exit 2, the reason, no traceback."""
    with pytest.raises(SystemExit) as exc:
        cli.main(['simulate', '--robots', value, '--out', str(tmp_path / 'x')])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


def test_more_robots_than_goals_is_one_line(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """The paper world has five victims: six robots would leave one with nothing to visit."""
    assert cli.main(['simulate', '--robots', '6', '--duration', '1', '--quiet',
                     '--out', str(tmp_path / 'x')]) == 1
    err = capsys.readouterr().err
    assert 'nothing to visit' in err and 'Traceback' not in err


def test_csom_eval_refuses_a_team_run(team_run: Path) -> None:
    """csom eval scores the run of one robot: a team's run folder is one clear refusal."""
    with pytest.raises(EvalError, match='a team run of 2 robots'):
        load_bag_run(team_run)


def test_a_split_of_any_shares_beats_the_greedy_runs_across_the_entrance() -> None:
    """Four persons on one corridor through the entrance, 1 m and 10 m east and west: the
    greedy order (1 E, 1 W, 10 E, 10 W) cut into two runs at best ends 14 m out; any split
    sends one robot east and one west, both 10 m, the second entering 1.5 m of route late:
    11.5 m. The count of splits is the Stirling number (what MAX_SPLITS bounds)."""
    where = [1.0, -1.0, 10.0, -10.0]
    start = [abs(p) for p in where]
    gap = [[abs(p - q) for q in where] for p in where]
    time, shares = best_split(start, gap, [0.0] * 4, 2, 1.5)
    assert time == 11.5
    assert sorted(sorted(s) for s in shares) == [[0, 2], [1, 3]]
    assert [len(s) for s in shares] == [2, 2] and shares[0][0] in (0, 1)  # the near one first
    time, shares = best_split(start, gap, [0.0] * 4, 4, 1.5)
    assert sorted(len(s) for s in shares) == [1, 1, 1, 1] and time == 10.0 + 1.5
    assert [stirling2(n, k) for n, k in ((4, 1), (4, 4), (5, 2), (5, 4), (8, 4), (15, 4))] == \
        [1, 1, 15, 10, 1701, 42355950]
