"""Benchmarks mark a figure that misses its target with MISSED; one that meets it, not."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from csom_mapper.formats.targets import (
    CORE_GROWTH,
    CORE_OBS_PER_S,
    LIVE_LOST,
    LIVE_P99_MS,
    Target,
)


@pytest.mark.parametrize(('target', 'value', 'met'), [
    (CORE_OBS_PER_S, 50_000, True), (CORE_OBS_PER_S, 49_999, False),
    (CORE_GROWTH, 1.5, True), (CORE_GROWTH, 1.51, False),
    (LIVE_P99_MS, 19.9, True), (LIVE_P99_MS, 20.0, False), (LIVE_P99_MS, 27.8, False),
    (LIVE_LOST, 0, True), (LIVE_LOST, 3, False),
    (LIVE_P99_MS, None, False),
])
def test_a_target_is_met_on_its_side_of_the_limit(target: Target, value: float | None,
                                                  met: bool) -> None:
    """'>=' and '<=' include the limit, '<' does not; no figure meets nothing."""
    assert target.met(value) is met
    assert (target.mark(value) == '') is met


def test_the_mark_names_the_target() -> None:
    """What the line says when the figure misses (issue: p99 27.8 ms against 20 ms)."""
    assert LIVE_P99_MS.mark(27.8) == '  MISSED (target < 20 ms)'
    assert CORE_OBS_PER_S.mark(5_800) == '  MISSED (target >= 50,000 obs/s)'


def test_bench_core_marks_the_rows_that_miss() -> None:
    """The default rules run near 6,000 obs/s here, far under 50,000: every row of theirs
    says MISSED; the JSON line stays plain figures."""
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
    assert any('MISSED' in row for row in rows)
    assert 'MISSED' not in lines[-1]
