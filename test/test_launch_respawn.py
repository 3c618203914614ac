"""`csom launch --respawn` over loopback DDS: a node SIGKILLed mid-run comes back.

Apart from test/test_nodes_together.py (the other launches and the demo) so that, in
`make test`'s two processes, these two long runs go beside those rather than after them.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_harness import ros_env

from csom_mapper import ConstructiveSOM
from csom_mapper.formats.mapfile import load_som

pytestmark = pytest.mark.ros

CSOM = str(Path(sys.executable).with_name('csom'))


def _pids_of(script: str, needle: str) -> list[int]:
    """Processes running `script` whose command line holds `needle` (from /proc)."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        text = b' '.join(argv).decode(errors='replace')
        if script in text and needle in text:
            pids.append(int(entry.name))
    return pids


def _respawning_launch(out: Path, *extra: str) -> subprocess.Popen[str]:
    """`csom launch --respawn` at 4x with a 0.5 s autosave, its output in one pipe."""
    return subprocess.Popen([CSOM, 'launch', '--respawn', '--respawn-delay', '0.5',
                             '--real-time-factor', '4', '--out', str(out), *extra,
                             '-p', 'mapper:autosave_period:=0.5'], env=ros_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _autosave_with(proc: subprocess.Popen[str], map_file: Path, nodes: int) -> ConstructiveSOM:
    """The first autosaved map with at least `nodes` nodes, while the launch runs."""
    end = time.monotonic() + 120.0
    while time.monotonic() < end and proc.poll() is None:
        if map_file.exists():
            with contextlib.suppress(Exception):  # a file being replaced: try again
                som = load_som(map_file)
                if len(som) >= nodes:
                    return som
        time.sleep(0.2)
    raise AssertionError(f'no autosave with {nodes} nodes')


def test_launch_respawns_a_killed_mapper_that_resumes_its_autosave(tmp_path: Path) -> None:
    """`csom launch --respawn`: the mapper SIGKILLed mid-run comes back, loads its autosave
    and maps on; the final map holds every node the autosave held (ids are stable)."""
    out = tmp_path / 'launch'
    map_file = out / 'map.json'
    proc = _respawning_launch(out)
    try:
        saved = _autosave_with(proc, map_file, 8)
        pids = _pids_of('mapper_node', str(map_file))
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        text, _ = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, text[-4000:]
    assert 'mapper died (exit -9); respawning in 0.5 s' in text, text[-4000:]
    assert 'mapper respawned (1)' in text
    # it loaded the autosave: at least what was read before the kill (one more autosave may
    # have come between the read and the kill)
    loaded = re.search(r'map: \S+ with (\d+) nodes', text.split('mapper respawned (1)')[1])
    assert loaded is not None and int(loaded.group(1)) >= len(saved), text[-4000:]
    final = load_som(map_file)
    assert len(final) > len(saved)
    for node in saved.nodes:
        assert final.node(node.id).kind is node.kind


def test_a_restarted_sim_is_a_new_stream_the_mapper_maps_on(tmp_path: Path) -> None:
    """The sim SIGKILLed mid-run and respawned (`csom launch --respawn`): its time starts
    again; the mapper says so once, restarts its stream and maps on to the path's end."""
    out = tmp_path / 'launch'
    map_file = out / 'map.json'
    proc = _respawning_launch(out, '--seed', '4242')
    try:
        _autosave_with(proc, map_file, 8)  # mapping under way before the sim dies
        pids = _pids_of('sim_node', 'seed:=4242')  # this test's sim, no other
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        text, _ = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, text[-4000:]
    assert 'sim died (exit -9); respawning in 0.5 s' in text, text[-4000:]
    assert text.count('header time went back') == 1, text[-4000:]
    assert 'Traceback' not in text
    final = load_som(map_file)
    assert len(final.reachable_victims()) >= 4, final.summary()
