"""`csom simulate`: a headless run into a rosbag2 bag; determinism, contents, counts, errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.typesys import Stores, get_typestore

from csom_mapper import cli
from csom_mapper.cli import replay as replay_cli
from csom_mapper.cli import simulate as simulate_cli
from csom_mapper.pipeline.simulate import BAG_DIR, RUN_FILE, WORLD_FILE, SimulateOptions, simulate
from sim_bridge.world import load_world

DURATION = 10.0


def _raw_messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Per topic: (log time, raw CDR bytes) of every message, in order."""
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, timestamp, raw in reader.messages():
            out[connection.topic].append((timestamp, bytes(raw)))
    return dict(out)


@pytest.fixture(scope='module')
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two 10 s paper runs with seed 0, in separate folders."""
    base = tmp_path_factory.mktemp('simulate')
    options = SimulateOptions(duration=DURATION, seed=0)
    simulate(base / 'a', options)
    simulate(base / 'b', options)
    return base / 'a', base / 'b'


def test_same_seed_same_messages_to_the_bit(runs: tuple[Path, Path], tmp_path: Path) -> None:
    """Two runs of one seed give identical raw messages; another seed gives other GPS fixes."""
    a, b = (_raw_messages(r / BAG_DIR) for r in runs)
    assert a.keys() == b.keys()
    for topic in a:
        assert a[topic] == b[topic], topic
    simulate(tmp_path / 'c', SimulateOptions(duration=1.0, seed=1))
    c = _raw_messages(tmp_path / 'c' / BAG_DIR)
    assert c['/gps/fix'] != a['/gps/fix'][:len(c['/gps/fix'])]


def test_bag_decodes_with_jazzy_store_and_counts_match_rates(runs: tuple[Path, Path]) -> None:
    """AnyReader + Jazzy store: every message decodes; counts = rate x duration; QoS recorded;
    a camera_info with each detection cloud, at its stamp."""
    counts: dict[str, int] = defaultdict(int)
    stamps: dict[str, list[int]] = defaultdict(list)
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([runs[0] / BAG_DIR], default_typestore=store) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        for connection, timestamp, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] += 1
            stamps[connection.topic].append(timestamp)
    steps = round(DURATION * 100)
    assert counts == {'/clock': steps, '/gps/fix': 5 * DURATION, '/imu/data': 20 * DURATION,
                      '/odom': 20 * DURATION,
                      **{f'/ir/front_{i}': 10 * DURATION for i in range(4)},
                      '/victim/detections': 10 * DURATION, '/camera/camera_info': 10 * DURATION,
                      '/sim/ground_truth': 1}
    assert stamps['/camera/camera_info'] == stamps['/victim/detections']
    assert qos['/camera/camera_info'].reliability == QosReliability.RELIABLE
    assert qos['/sim/ground_truth'].durability == QosDurability.TRANSIENT_LOCAL
    assert qos['/gps/fix'].reliability == QosReliability.RELIABLE
    assert qos['/gps/fix'].durability == QosDurability.VOLATILE
    assert qos['/clock'].reliability == QosReliability.RELIABLE
    meta = (runs[0] / BAG_DIR / 'metadata.yaml').read_text()
    assert 'ros_distro: jazzy' in meta and 'storage_identifier: mcap' in meta


def test_world_copy_and_run_file(runs: tuple[Path, Path]) -> None:
    """world.yaml is the paper world; run.json has seed, counts and a 10 Hz true trajectory."""
    assert load_world(runs[0] / WORLD_FILE) == load_world('paper')
    info = json.loads((runs[0] / RUN_FILE).read_text())
    assert info['seed'] == 0 and info['sim_seconds'] == DURATION
    assert info['counts']['/gps/fix'] == 50
    traj = info['trajectory']
    assert len(traj) == 101 and traj[0][:3] == [0.0, 0.0, 0.0]
    assert traj[10][0] == pytest.approx(1.0)


def test_sqlite3_storage(tmp_path: Path) -> None:
    """--storage sqlite3 gives a bag AnyReader reads, with the same topics."""
    assert cli.main(['simulate', '--duration', '0.5', '--storage', 'sqlite3', '--quiet',
                     '--out', str(tmp_path / 'run')]) == 0
    assert list((tmp_path / 'run' / BAG_DIR).glob('*.db3'))
    msgs = _raw_messages(tmp_path / 'run' / BAG_DIR)
    assert len(msgs['/clock']) == 50 and len(msgs['/ir/front_3']) == 5


def test_existing_run_is_not_overwritten(runs: tuple[Path, Path],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A folder with a run in it is refused unless --overwrite."""
    assert cli.main(['simulate', '--duration', '0.1', '--out', str(runs[1])]) == 1
    assert 'already holds a run' in capsys.readouterr().err


@pytest.mark.parametrize(('argv', 'message'), [
    (['--gps-rate', '3'], 'gps_rate_hz = 3.0 Hz is not a whole number'),
    (['--world', 'no_such_world'], "world 'no_such_world' not found"),
    (['--datum', '95', '0', '0'], 'latitude must be in'),
])
def test_bad_options_clear_message(argv: list[str], message: str, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Bad values end in one line naming the problem and a non-zero exit."""
    status = cli.main(['simulate', '--out', str(tmp_path / 'x'), '--duration', '1', *argv])
    assert status != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'x' / BAG_DIR).exists()


def test_argparse_errors_without_traceback(tmp_path: Path) -> None:
    """A negative duration or unknown controller: argparse's usage error, exit 2, no traceback."""
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    for bad in (['--duration', '-1'], ['--controller', 'teleport']):
        proc = subprocess.run(
            [sys.executable, '-m', 'csom_mapper.cli', 'simulate', '--out', str(tmp_path), *bad],
            capture_output=True, text=True, timeout=60, env=env, check=False)
        assert proc.returncode == 2
        assert 'Traceback' not in proc.stderr and 'error:' in proc.stderr


def test_without_out_simulate_and_replay_write_under_runs(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """simulate: runs/WORLD_seedSEED; replay of that run: runs/replay/<run name>."""
    monkeypatch.chdir(tmp_path)
    assert cli.main(['simulate', '--duration', '0.5', '--seed', '4', '--quiet']) == 0
    run = tmp_path / 'runs' / 'paper_seed4'
    assert (run / BAG_DIR / 'metadata.yaml').is_file() and (run / RUN_FILE).is_file()
    assert cli.main(['replay', 'runs/paper_seed4', '--no-figure']) == 0
    assert (tmp_path / 'runs' / 'replay' / 'paper_seed4' / 'map.json').is_file()


@pytest.mark.parametrize(('bag', 'out'), [
    ('runs/paper0', 'runs/replay/paper0'),
    ('runs/paper0/bag', 'runs/replay/paper0'),
    ('runs/paper0/bag/bag_0.mcap', 'runs/replay/paper0'),
    ('../shared/data/realbags/webots_epuck_range', 'runs/replay/webots_epuck_range'),
    ('talker.db3', f'runs/replay/{Path.cwd().name}'),
])
def test_replays_default_out_is_named_after_the_bag(bag: str, out: str) -> None:
    """Never inside the bag folder: the run's or the bag folder's name under runs/replay."""
    assert replay_cli.default_out(bag) == Path(out)


def test_simulates_default_out_names_world_and_seed() -> None:
    """A world file by its stem."""
    assert simulate_cli.default_out('config/worlds/medium.yaml', 7) == Path('runs/medium_seed7')
