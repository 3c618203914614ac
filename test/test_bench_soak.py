"""`csom bench soak` end to end: its counts are what the mapper's map and the bag really hold."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from csom_mapper.bags.reader import open_bag
from csom_mapper.formats.mapfile import read_map
from csom_mapper.ros.flood import ECHO_EVERY, POSE_TOPIC

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ISSUE_FIELDS = {'minutes', 'rate', 'lost', 'p99_latency_ms', 'rss_start_mb', 'rss_end_mb'}


def test_a_short_soak_counts_lost_from_the_map_and_the_bag(tmp_path: Path) -> None:
    """Six seconds at 200 poses/s: nothing lost, and `mapped` / `recorded` are the
    observations in the map file the mapper saved and the messages read back from the bag
    here, so a pose the mapper or the recorder missed shows as lost."""
    proc = subprocess.run(
        [sys.executable, '-m', 'csom_mapper.cli', 'bench', 'soak', '--minutes', '0.1',
         '--rate', '200', '--json', '--out', str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    figures = json.loads(proc.stdout.splitlines()[-1])
    assert set(figures) >= ISSUE_FIELDS
    assert (figures['minutes'], figures['rate'], figures['count']) == (0.1, 200, 1200)

    with open_bag(tmp_path / 'bag') as bag:
        recorded = sum(1 for _ in bag.messages([POSE_TOPIC]))
    saved = read_map(tmp_path / 'map.json')  # the mapper's last save, on its stop
    assert figures['recorded'] == recorded
    assert figures['mapped'] == saved.counters['observations']
    assert figures['lost_bag'] == figures['count'] - recorded
    assert figures['lost_mapper'] == figures['count'] - saved.counters['observations']
    assert figures['lost'] == figures['lost_mapper'] + figures['lost_bag'] == 0
    assert (figures['dds_lost_mapper'], figures['dds_lost_bag']) == (0, 0)

    assert figures['echoes'] == figures['count'] // ECHO_EVERY
    assert figures['p99_latency_ms'] > 0 and len(figures['p99_windows_ms']) == 10
    assert figures['p99_start_ms'] == figures['p99_windows_ms'][0]
    assert figures['p99_end_ms'] == figures['p99_windows_ms'][-1]
    assert figures['rss_start_mb'] > 0 and figures['rss_end_mb'] > 0
    assert figures['bag_rss_start_mb'] > 0 and len(figures['rss_mb']) == 10
    assert 'MISSED' not in proc.stdout.splitlines()[0]  # the lost line: nothing lost
