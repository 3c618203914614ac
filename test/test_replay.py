"""`csom replay`: simulate -> replay round trip, determinism, the real bags, damaged bags."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from collections import deque
from pathlib import Path
from typing import Any

import pytest

from csom_mapper import cli
from csom_mapper.core.geodesy import EnuFrame
from csom_mapper.pipeline.replay import (
    ReplayConfig,
    load_params_file,
    replay,
)
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'


@pytest.fixture(scope='module')
def realbags(shared_data: Path) -> Path:
    """The folder of real rosbag2 recordings (read only)."""
    return shared_data / 'realbags'


@pytest.fixture(scope='module')
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20 s paper-world run from `csom simulate` (bag/, world.yaml, run.json)."""
    out = tmp_path_factory.mktemp('paper20')
    simulate(out, SimulateOptions(duration=20.0, seed=0))
    return out


def _csom(*argv: str) -> subprocess.CompletedProcess[str]:
    """`csom ARGV...` as a subprocess (its real entry point, as a user runs it)."""
    return subprocess.run([sys.executable, '-m', 'csom_mapper.cli', *argv], capture_output=True,
                          text=True, timeout=120, env={**os.environ, 'PYTHONUNBUFFERED': '1'},
                          check=False)


def _map(out: Path) -> dict[str, Any]:
    return json.loads((out / 'map.json').read_text())


def _connected_share(m: dict[str, Any]) -> float:
    """Share of the map's nodes reachable from the entrance (node 0) over its edges."""
    links: dict[int, set[int]] = {n['id']: set() for n in m['nodes']}
    for e in m['edges']:
        links[e['a']].add(e['b'])
        links[e['b']].add(e['a'])
    seen, todo = {0}, deque([0])
    while todo:
        for k in links[todo.popleft()] - seen:
            seen.add(k)
            todo.append(k)
    return len(seen) / len(links)


def test_simulate_replay_round_trip(paper_run: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The run folder replays: every sensor message used, none rejected, a connected graph."""
    assert cli.main(['replay', str(paper_run), '--out', str(tmp_path)]) == 0
    assert 'free space from ir (default: the bag has every IR topic)' in capsys.readouterr().out
    report = json.loads((tmp_path / 'replay.json').read_text())
    assert report['complete'] and report['read'] == report['listed']
    # The fused pose (the default) reads the fixes, the odometry and the IMU.
    assert report['used'] == {'camera_info': 200, 'detections': 200, 'gps': 100, 'imu': 400,
                              'odometry': 400, 'range': 800}
    assert report['topics']['/imu/data']['input'] == 'imu'
    assert report['topics']['/odom']['input'] == 'odometry'
    assert report['rejected'] == {}
    assert report['topics']['/clock']['input'] is None
    assert report['nodes'] >= 8 and report['edges'] >= report['nodes'] - 1
    assert report['x_real_time'] > 0 and report['msgs_per_s'] > 0
    m = _map(tmp_path)
    assert _connected_share(m) == 1.0
    assert {p.name for p in tmp_path.iterdir()} == {'map.json', 'map.geojson', 'map.png',
                                                    'replay.json'}


def test_replay_twice_same_map_bytes(paper_run: Path, tmp_path: Path) -> None:
    """The same bag gives byte-identical map.json and map.geojson."""
    config = ReplayConfig(figure=False)
    replay(paper_run / BAG_DIR, tmp_path / 'a', config)
    replay(paper_run / BAG_DIR, tmp_path / 'b', ReplayConfig(figure=False))
    for name in ('map.json', 'map.geojson'):
        assert (tmp_path / 'a' / name).read_bytes() == (tmp_path / 'b' / name).read_bytes()


def test_mapper_yaml_is_the_default(paper_run: Path, tmp_path: Path) -> None:
    """config/mapper.yaml (the node's parameters) holds replay's defaults: the same map."""
    config = load_params_file(CONFIG / 'mapper.yaml', ReplayConfig(figure=False))
    default = ReplayConfig()
    assert config.session == default.session
    assert tuple(f'{t}' for t in config.ir_topics) == default.ir_topics
    a = replay(paper_run / BAG_DIR, tmp_path / 'a', config)
    b = replay(paper_run / BAG_DIR, tmp_path / 'b', ReplayConfig(figure=False))
    assert a.report['params'] == b.report['params']
    assert (tmp_path / 'a' / 'map.json').read_bytes() == (tmp_path / 'b' / 'map.json').read_bytes()


def test_bad_topic_option(paper_run: Path, tmp_path: Path,
                          capsys: pytest.CaptureFixture[str]) -> None:
    """A topic given on the command line must exist with the input's type (exit 2)."""
    assert cli.main(['replay', str(paper_run), '--out', str(tmp_path), '--gps-topic',
                     '/nope']) == 2
    assert 'topic /nope (gps) is not in the bag' in capsys.readouterr().err
    assert cli.main(['replay', str(paper_run), '--out', str(tmp_path), '--gps-topic',
                     '/imu/data']) == 2
    assert 'the gps input needs sensor_msgs/msg/NavSatFix' in capsys.readouterr().err


# -- the real bags ---------------------------------------------------------------------------


@pytest.fixture(scope='module')
def gps_maps(realbags: Path, tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    """Both GPS runs replayed with config/gps_route.yaml; their replay.json reports."""
    out = tmp_path_factory.mktemp('gps')
    reports = []
    for name in ('gps_nav_ws_bag_navsatfix', 'gps_nav_ws_bag2_navsatfix'):
        config = load_params_file(CONFIG / 'gps_route.yaml', ReplayConfig(figure=False))
        result = replay(realbags / name, out / name, config)
        assert result.status == 0
        reports.append({**result.report, 'map': _map(out / name)})
    return reports


def test_gps_bags_build_a_route_graph(gps_maps: list[dict[str, Any]]) -> None:
    """NavSatFix on /gps (auto-detected), humble store, Ackermann skipped: a connected graph."""
    for report, fixes in zip(gps_maps, (107, 124), strict=True):
        assert report['ros_distro'] == 'humble' and report['complete']
        assert report['inputs'] == {'gps': ['/gps']}
        assert any('auto-detected' in w for w in report['warnings'])
        assert 'ackermann_msgs/msg/AckermannDriveStamped' in report['skipped_types']
        assert report['used'] == {'gps': fixes} and report['rejected'] == {}
        assert report['free_space_from'] == 'pose'
        assert report['nodes'] >= 25 and report['victims'] == 0
        assert report['trusted_edges'] >= report['nodes'] - 3
        assert _connected_share(report['map']) >= 0.9


def test_two_gps_runs_give_consistent_graphs(gps_maps: list[dict[str, Any]]) -> None:
    """In one ENU frame (via each map's datum) the runs' waypoints lie on one route.

    Run 2 starts with a detour east that run 1 does not drive (about a third of its fixes
    are over 5 m from run 1's route), then follows run 1's route: so run 1's waypoints all
    lie near run 2's, and half of run 2's lie within a couple of metres of run 1's.
    """
    frame = None
    points = []
    for report in gps_maps:
        d = report['map']['datum']
        own = EnuFrame(d['latitude'], d['longitude'], d['altitude'])
        geo = [own.to_geodetic(*n['position']) for n in report['map']['nodes']
               if n['kind'] == 'waypoint']
        frame = frame or EnuFrame(*geo[0])
        points.append([frame.to_enu(*g)[:2] for g in geo])
    run1, run2 = points

    def nearest(p: tuple[float, ...], others: list[tuple[float, ...]]) -> float:
        return min(math.dist(p, q) for q in others)

    near1 = sorted(nearest(p, run2) for p in run1)
    near2 = sorted(nearest(p, run1) for p in run2)
    assert sum(d < 5.0 for d in near1) >= 0.9 * len(near1)
    assert near2[len(near2) // 2] < 3.0
    assert sum(d < 5.0 for d in near2) >= 0.55 * len(near2)


def test_epuck_bag_waypoints_from_ir(realbags: Path, tmp_path: Path) -> None:
    """Humble Range (no variance), /odom as pose, front IR clamped: waypoints along its path."""
    config = load_params_file(CONFIG / 'epuck.yaml', ReplayConfig(figure=False))
    result = replay(realbags / 'webots_epuck_range', tmp_path / 'a', config)
    r = result.report
    assert result.status == 0 and r['ros_distro'] == 'humble' and r['complete']
    assert r['inputs'] == {'odometry': ['/odom'], 'range': ['/ps0', '/ps1', '/ps6', '/ps7']}
    assert r['used']['odometry'] == 780 and r['used']['range'] > 3000
    assert r['rejected'] == {} and r['clamped_ranges'] > 3000
    assert r['observations']['waypoint'] > 700
    assert r['waypoints'] >= 5 and r['edges'] >= r['waypoints'] - 1
    # Without clamping, its finite above-max readings break REP 117 and are refused.
    config.apply_settings({'clamp_ranges': False})
    strict = replay(realbags / 'webots_epuck_range', tmp_path / 'b', config).report
    assert strict['rejected']['range_outside_limits'] > 3000 and strict['waypoints'] == 1


def test_mcap_test_bag_nothing_to_map(realbags: Path, tmp_path: Path) -> None:
    """rosbag2's MCAP test bag opens and reads fully; no input topic: entrance only, exit 0."""
    result = replay(realbags / 'rosbag2_cdr_test_mcap', tmp_path, ReplayConfig(figure=False))
    r = result.report
    assert result.status == 0 and r['complete'] and r['read'] == r['listed'] == 7
    assert r['storage'] == 'mcap' and r['inputs'] == {} and r['nodes'] == 1
    assert any('feeds the mapper' in w for w in r['warnings'])
    assert (tmp_path / 'map.json').is_file()


def test_talker_bag_shortfall_reported(realbags: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """0 of 20 listed messages: said loudly, exit 1 and no map; --allow-partial maps it."""
    bag = str(realbags / 'rosbag2_talker_sqlite3')
    assert cli.main(['replay', bag, '--out', str(tmp_path / 'a')]) == 1
    err = capsys.readouterr().err
    assert 'INCOMPLETE: read 0 of 20 messages' in err
    assert not (tmp_path / 'a' / 'map.json').exists()
    report = json.loads((tmp_path / 'a' / 'replay.json').read_text())
    assert report['complete'] is False and report['listed'] == 20 and report['read'] == 0
    assert cli.main(['replay', bag, '--out', str(tmp_path / 'b'), '--allow-partial',
                     '--no-figure']) == 0
    assert (tmp_path / 'b' / 'map.json').is_file()


# -- damaged bags: a clear error, never a traceback ------------------------------------------


def test_garbage_file_clear_error(tmp_path: Path) -> None:
    """Random bytes named .mcap, and a folder with a garbage metadata.yaml."""
    (tmp_path / 'junk.mcap').write_bytes(os.urandom(4096))
    bad = tmp_path / 'bagdir'
    bad.mkdir()
    (bad / 'metadata.yaml').write_text('{{{ not yaml')
    for target in (tmp_path / 'junk.mcap', bad):
        proc = _csom('replay', str(target), '--out', str(tmp_path / 'out'))
        assert proc.returncode == 1, proc.stderr
        assert 'csom replay: error: cannot open bag' in proc.stderr
        assert 'Traceback' not in proc.stderr + proc.stdout


def test_truncated_bags_clear_error(paper_run: Path, realbags: Path, tmp_path: Path) -> None:
    """A simulated MCAP cut in half and a real sqlite3 bag cut in half: non-zero, no traceback."""
    mcap_bag = tmp_path / 'mcap'
    shutil.copytree(paper_run / BAG_DIR, mcap_bag)
    sqlite_bag = tmp_path / 'sqlite'
    shutil.copytree(realbags / 'gps_nav_ws_bag_navsatfix', sqlite_bag)
    for folder, pattern in ((mcap_bag, '*.mcap'), (sqlite_bag, '*.db3')):
        for f in folder.iterdir():
            f.chmod(0o644)
        (storage,) = folder.glob(pattern)
        data = storage.read_bytes()
        storage.write_bytes(data[:len(data) // 2])
        proc = _csom('replay', str(folder), '--out', str(tmp_path / 'out'), '--no-figure')
        assert proc.returncode == 1, (proc.stdout, proc.stderr)
        assert 'Traceback' not in proc.stderr + proc.stdout
        assert 'csom replay: error' in proc.stderr or 'INCOMPLETE' in proc.stderr


def test_projected_mode_reads_the_imu(paper_run: Path, tmp_path: Path) -> None:
    """The projected victim mode places victims with the IMU's yaw: then the IMU is used."""
    params = tmp_path / 'projected.yaml'
    params.write_text("/**:\n  ros__parameters:\n    victim_position_mode: 'projected'\n")
    assert cli.main(['replay', str(paper_run), '--out', str(tmp_path / 'out'),
                     '--params', str(params)]) == 0
    report = json.loads((tmp_path / 'out' / 'replay.json').read_text())
    assert report['used']['imu'] == 400
