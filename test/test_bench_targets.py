"""Benchmarks mark a figure that misses its target with MISSED; one that meets it, not."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from csom_mapper.benchmarks.targets import (
    CORE_GROWTH,
    CORE_OBS_PER_S,
    LIVE_LOST,
    LIVE_P99_MS,
    SOAK_LOST,
    SOAK_P99_DRIFT,
    SOAK_RSS_GROWTH,
    Target,
)
from csom_mapper.core import speedups


@pytest.mark.parametrize(('target', 'value', 'met'), [
    (CORE_OBS_PER_S, 50_000, True), (CORE_OBS_PER_S, 49_999, False),
    (CORE_GROWTH, 1.5, True), (CORE_GROWTH, 1.51, False),
    (LIVE_P99_MS, 9.9, True), (LIVE_P99_MS, 10.0, False), (LIVE_P99_MS, 27.8, False),
    (LIVE_LOST, 0, True), (LIVE_LOST, 3, False),
    (LIVE_P99_MS, None, False),
    (SOAK_LOST, 0, True), (SOAK_LOST, 1, False),
    (SOAK_RSS_GROWTH, 10.0, True), (SOAK_RSS_GROWTH, 10.1, False),
    (SOAK_P99_DRIFT, 1.0, True), (SOAK_P99_DRIFT, 1.01, False),
])
def test_a_target_is_met_on_its_side_of_the_limit(target: Target, value: float | None,
                                                  met: bool) -> None:
    """'>=' and '<=' include the limit, '<' does not; no figure meets nothing."""
    assert target.met(value) is met
    assert (target.mark(value) == '') is met


def test_the_mark_names_the_target() -> None:
    """What the line says when the figure misses (a p99 of 27.8 ms against the 10 ms target)."""
    assert LIVE_P99_MS.mark(27.8) == '  MISSED (target < 10 ms)'
    assert CORE_OBS_PER_S.mark(5_800) == '  MISSED (target >= 50,000 obs/s)'


def test_bench_core_marks_the_rows_that_miss() -> None:
    """A default-rules row says MISSED exactly when its figure is under 50,000 obs/s (which
    rows do depends on the machine's load, so the test asks no more); the first line names
    the code timed; the JSON line stays plain figures."""
    proc = subprocess.run([sys.executable, '-m', 'csom_mapper.cli', 'bench', 'core', '--json',
                           '--sizes', '1000,1100', '--observations', '3000', '--repeats', '1'],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    rows = [x for x in lines if x.startswith('default rules:') and ' nodes: ' in x]
    assert len(rows) == 2
    figures = json.loads(lines[-1])
    for row, obs_per_s in zip(rows, figures['obs_per_s'], strict=True):
        assert row.endswith('MISSED (target >= 50,000 obs/s)') is (obs_per_s < 50_000), row
    assert 'MISSED' not in lines[-1]
    assert lines[0].startswith(f'hot paths: {speedups.BACKEND} ')
    assert figures['hot_paths'] == speedups.BACKEND


def test_bench_live_names_the_highest_rate_kept_up_with() -> None:
    """Lossless is not enough, p99 must be under 10 ms; every row is reported (the rows below
    are measured ones: 5,000/s at p99 7 ms, 7,500/s at 55 ms, 10,000/s at 80 ms)."""
    from csom_mapper.benchmarks.live import summary  # rclpy: the live benchmark's flood

    def row(asked: int, sent: int, lost: int, p99: float | None) -> dict[str, object]:
        return {'asked': asked, 'sent': sent, 'count': 3 * asked, 'lost': lost,
                'p50_ms': None if p99 is None else p99 / 2, 'p99_ms': p99, 'echoes': 10}

    rows = [row(2000, 2000, 0, 3.0), row(5000, 4990, 0, 7.0), row(7500, 7400, 0, 55.0),
            row(10000, 9900, 0, 80.0), row(15000, 12000, 0, 5.0)]
    result = summary(rows)
    assert result['max_msgs_per_s'] == 5000  # 7,500 and 10,000 lossless but too slow
    assert (result['lost'], result['p99_latency_ms']) == (0, 7.0)
    assert result['rates'] == rows  # 15,000 asked, 12,000 sent: not kept up with either
    assert set(rows[0]) >= {'asked', 'sent', 'lost', 'p50_ms', 'p99_ms'}
    assert summary([row(1000, 1000, 2, 1.0), row(2000, 2000, 0, None)])['max_msgs_per_s'] == 0
