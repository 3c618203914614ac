"""Faults a live mapper meets: a disk that fails at autosave, time going back."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from ros_harness import NodeProcess, TestClient
from test_mapper_node import Robot, get_graph, start_mapper, wait_observed

from csom_mapper.formats.mapfile import load_som

pytestmark = pytest.mark.ros


def test_a_full_disk_leaves_the_old_map_file_as_it_was(tmp_path: Path) -> None:
    """write_atomic on a file system that refuses the write (a real EFBIG: the process's
    file-size limit, a full disk as the process sees it): OSError, the old file unchanged,
    no temporary file left."""
    target = tmp_path / 'map.json'
    target.write_text('{"old": true}')
    script = textwrap.dedent(f'''
        import resource, sys
        from csom_mapper.formats.io import write_atomic
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        try:
            write_atomic({str(target)!r}, b"x" * 100_000)
        except OSError as exc:
            print("refused", exc.errno)
            sys.exit(0)
        sys.exit(3)
    ''')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith('refused'), proc
    assert target.read_text() == '{"old": true}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['map.json']


def _count(proc: NodeProcess, text: str) -> int:
    return proc.output().count(text)


def test_autosave_failure_is_one_error_per_episode_and_mapping_goes_on(tmp_path: Path) -> None:
    """The map folder turns into a file (the disk path broken) for several autosave periods:
    one error, the node keeps answering and mapping; restored: it says it saves again and
    the file holds the map made meanwhile."""
    folder = tmp_path / 'maps'
    folder.mkdir()
    ns = '/faults_disk/'
    proc = NodeProcess('mapper_node', [
        '--ros-args', '--params-file', str(Path(__file__).parents[1] / 'config' / 'mapper.yaml'),
        '-p', f'map_file:={folder / "map.json"}', '-p', 'autosave_period:=0.2',
        '-r', f'__ns:={ns.rstrip("/")}'], tmp_path / 'mapper.log')
    client = TestClient()
    try:
        robot = Robot(client, ns)
        robot.wait_for_mapper()
        assert client.spin_until(lambda: (folder / 'map.json').exists(), 20.0)
        shutil.move(folder, tmp_path / 'maps_away')
        folder.write_text('not a folder')
        assert client.spin_until(lambda: _count(proc, 'autosave failed') >= 1, 20.0), \
            proc.output()
        before = get_graph(client, ns)['state']['observations']
        sent = sum(robot.step(0.1 * k, None) for k in range(1, 11))
        assert wait_observed(client, proc, before + sent, ns)
        # ten autosave periods more: still one error for the episode
        end = time.monotonic() + 2.0
        client.spin_until(lambda: time.monotonic() > end, 5.0)
        assert _count(proc, 'autosave failed') == 1, proc.output()
        folder.unlink()
        shutil.move(tmp_path / 'maps_away', folder)
        assert client.spin_until(lambda: _count(proc, 'autosave works again') == 1, 20.0), \
            proc.output()
        saved = load_som(folder / 'map.json')
        assert saved.stats['nodes'] == len(get_graph(client, ns)['nodes']) > 1
        assert proc.proc.poll() is None
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()


def test_time_going_back_is_logged_once_and_the_new_stream_maps(tmp_path: Path) -> None:
    """The robot's stamps start again (a restarted sim): one warning, no fix refused, every
    observation of the new stream made."""
    proc = start_mapper(tmp_path, 'mapper', ns='/faults_time/')
    ns = '/faults_time/'
    client = TestClient()
    try:
        robot = Robot(client, ns)
        baseline = robot.wait_for_mapper()
        expected = baseline + robot.walk(passes=1)
        assert wait_observed(client, proc, expected, ns)
        first = get_graph(client, ns)
        robot.stamp = 0  # the sim restarted: header time from the start again
        expected += robot.walk(passes=1)
        assert wait_observed(client, proc, expected, ns)
        assert _count(proc, 'header time went back') == 1, proc.output()
        # the same walk again, placed where it was: a pose stuck at the old stream's last
        # (every new fix refused as time going backwards) would put the victim elsewhere
        second = get_graph(client, ns)

        def victims(graph: dict) -> int:
            return sum(n['kind'] == 'victim' for n in graph['nodes'])
        assert victims(first) == victims(second) == 1, second
        assert len(second['nodes']) <= len(first['nodes']) + 2
        assert proc.proc.poll() is None
    finally:
        client.close()
        assert proc.stop() == 0, proc.output()

