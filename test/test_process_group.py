"""ProcessGroup: prefixed output, the group ends when a required child ends, all stop cleanly."""

from __future__ import annotations

import io
import signal
import sys
import time
from pathlib import Path

from csom_mapper.cli.process_group import ChildSpec, ProcessGroup

SLEEPER = [sys.executable, '-c',
           'import signal, sys, time\n'
           'def bye(*a):\n    print("got sigint", flush=True)\n    sys.exit(3)\n'
           'signal.signal(signal.SIGINT, bye)\n'
           'print("ready", flush=True)\n'
           'time.sleep(60)\n']


def test_output_is_prefixed_and_a_finished_required_child_stops_the_rest() -> None:
    """When the short child ends, the long one gets SIGINT and exits by its handler."""
    out = io.StringIO()
    group = ProcessGroup(out=out, grace_s=5.0)
    group.start(ChildSpec('sleeper', SLEEPER))
    assert group.wait_for_line('sleeper', 'ready', timeout_s=10.0)
    group.start(ChildSpec('short', [sys.executable, '-c', 'print("hello")']))
    t0 = time.monotonic()
    codes = group.wait(duration_s=30.0)
    assert time.monotonic() - t0 < 20.0
    assert codes['short'] == 0
    assert codes['sleeper'] == 3
    assert group.forced() == {}
    text = out.getvalue()
    assert '[short] hello' in text
    assert 'got sigint' in text


def test_duration_ends_the_group() -> None:
    """With only long-running children, the duration is what stops them."""
    group = ProcessGroup(out=io.StringIO(), grace_s=5.0)
    group.start(ChildSpec('sleeper', SLEEPER))
    assert group.wait_for_line('sleeper', 'ready', timeout_s=10.0)
    t0 = time.monotonic()
    codes = group.wait(duration_s=1.0)
    assert 0.9 <= time.monotonic() - t0 < 15.0
    assert codes['sleeper'] == 3
    assert group.output('sleeper')[0] == 'ready'


LATE_CLOCK = [sys.executable, '-c',
              'import time\nprint("starting", flush=True)\ntime.sleep(1.5)\n'
              'print("the clock runs", flush=True)\ntime.sleep(60)\n']


def test_the_duration_counts_from_the_ready_line() -> None:
    """A child with a ready_line: its 1.5 s start-up is not taken from a 1 s duration."""
    out = io.StringIO()
    group = ProcessGroup(out=out, grace_s=5.0)
    t0 = time.monotonic()
    group.start(ChildSpec('sim', LATE_CLOCK, ready_line='the clock runs'))
    codes = group.wait(duration_s=1.0)
    assert time.monotonic() - t0 >= 2.5  # 1.5 s to the line, then the whole second
    assert codes['sim'] == -2  # SIGINT, no handler
    assert '[launch] sim ready after ' in out.getvalue()


def test_a_launcher_that_ignores_sigint_still_stops_its_children_with_it() -> None:
    """Started with SIGINT ignored (in the background by a shell without job control, as a
    CI script may), the group's children still take its SIGINT: the default action, not
    SIGTERM after the grace period."""
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        group = ProcessGroup(out=io.StringIO(), grace_s=5.0)
        group.start(ChildSpec('sim', LATE_CLOCK, ready_line='the clock runs'))
        codes = group.wait(duration_s=0.5)
    finally:
        signal.signal(signal.SIGINT, old)
    assert codes['sim'] == -2 and group.forced() == {}


def test_a_child_never_ready_gets_its_duration_after_ready_within() -> None:
    """No ready line ever: the duration counts from ready_within_s on, and a line says so."""
    out = io.StringIO()
    group = ProcessGroup(out=out, grace_s=5.0)
    t0 = time.monotonic()
    group.start(ChildSpec('sim', LATE_CLOCK, ready_line='never printed'))
    group.wait(duration_s=0.5, ready_within_s=1.0)
    assert 1.5 <= time.monotonic() - t0 < 30.0
    assert '[launch] sim not ready after 1 s; stopping in 0.5 s' in out.getvalue()


def test_a_child_that_ignores_sigint_is_terminated() -> None:
    """A stuck child does not hang the group: SIGTERM follows after the grace period."""
    stubborn = [sys.executable, '-c',
                'import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                'print("ready", flush=True)\ntime.sleep(60)\n']
    group = ProcessGroup(out=io.StringIO(), grace_s=0.5)
    group.start(ChildSpec('stubborn', stubborn))
    assert group.wait_for_line('stubborn', 'ready', timeout_s=10.0)
    codes = group.wait(duration_s=0.5)
    assert codes['stubborn'] == -15
    assert group.forced() == {'stubborn': 'SIGTERM'}


def test_a_respawning_child_that_dies_is_started_again_and_one_that_ends_is_not(
        tmp_path: Path) -> None:
    """respawn: a child exiting 3 is started again after its delay, and its death does not
    end the group; the third run exits 0, a chosen end, which ends the group."""
    runs = tmp_path / 'runs'
    crasher = [sys.executable, '-c',
               'import pathlib, sys\n'
               f'p = pathlib.Path({str(runs)!r})\n'
               'n = len(p.read_text()) if p.exists() else 0\n'
               'p.write_text("x" * (n + 1))\n'
               'print("run", n + 1, flush=True)\n'
               'sys.exit(0 if n + 1 == 3 else 3)\n']
    out = io.StringIO()
    group = ProcessGroup(out=out, grace_s=5.0)
    group.start(ChildSpec('crasher', crasher, respawn=True, respawn_delay_s=0.2))
    group.start(ChildSpec('sleeper', SLEEPER))
    t0 = time.monotonic()
    codes = group.wait(duration_s=30.0)
    assert time.monotonic() - t0 < 20.0
    assert runs.read_text() == 'xxx'
    assert group.respawns() == {'crasher': 2, 'sleeper': 0}
    assert codes == {'crasher': 0, 'sleeper': 3}
    text = out.getvalue()
    assert text.count('[launch] crasher died (exit 3); respawning in 0.2 s') == 2
    assert '[launch] crasher respawned (2)' in text
