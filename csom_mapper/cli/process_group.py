"""Run several child processes as one unit: prefixed output, Ctrl-C forwarded, all stop together.

`csom launch` uses it where `ros2 launch` does not exist (a pip install of ROS 2): the
nodes run as their real console scripts, each line of their output prefixed with the
node name, and when one of them ends (or the duration is over, or the user presses
Ctrl-C) every other one is asked to stop with SIGINT, then SIGTERM, then SIGKILL.

A duration counts from when the children are ready, not from their start: a child with a
`ready_line` is ready when it first prints a line holding it (the sim, once its clock
runs), so the seconds a busy machine spends importing and discovering are not taken from
the run. A child that never prints it cannot hold the group forever: after
READY_WITHIN_S the duration counts from then on, and a line says so.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final, TextIO

#: Wall seconds a group waits for its children's ready lines before its duration counts anyway.
READY_WITHIN_S: Final = 60.0


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the parent dies, even by SIGKILL (Linux prctl), and
    SIGINT's default action back.

    The children run in sessions of their own (so a terminal's Ctrl-C reaches the group
    first); without this, a killed `csom launch` would leave its nodes running. A launcher
    started in the background by a shell without job control (`nohup csom launch &` in a
    script) has SIGINT ignored, and an ignored signal stays ignored across exec: its
    children would ignore the group's SIGINT and be stopped only by SIGTERM after the grace
    period. So the child's SIGINT is set back to the default before exec (libc's signal,
    as the child's Python state does not matter past exec).
    """
    try:
        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        libc.signal(signal.SIGINT, _SIG_DFL)
    except OSError:  # not Linux: the group's own shutdown still stops them
        pass


_PR_SET_PDEATHSIG = 1
_SIG_DFL = 0


@dataclass
class ChildSpec:
    """One child: a name for the prefix, the command line, whether its end ends the group."""

    name: str
    argv: Sequence[str]
    required: bool = True  # when a required child exits, the whole group shuts down
    env: Mapping[str, str] | None = None
    # launch_ros's respawn: a child that dies (any exit but 0, a signal included) is started
    # again after respawn_delay_s, and its end does not end the group; exit 0 is a chosen end
    respawn: bool = False
    respawn_delay_s: float = 2.0
    # a duration counts from the first line holding this text (module docstring); None: ready
    # when started
    ready_line: str | None = None


@dataclass
class _Child:
    spec: ChildSpec
    proc: subprocess.Popen[str]
    reader: threading.Thread
    returncode: int | None = None
    lines: list[str] = field(default_factory=list)
    forced: str | None = None  # the signal that had to follow SIGINT, if any
    died_at: float | None = None  # monotonic time it died, awaiting its respawn
    respawns: int = 0
    ready_at: float | None = None  # monotonic time it first printed its ready_line


class ProcessGroup:
    """Start children, forward their output with a prefix, and stop them all cleanly."""

    def __init__(self, *, out: TextIO | None = None, grace_s: float = 10.0,
                 keep_lines: int = 200) -> None:
        self._out = out or sys.stdout
        self._grace_s = grace_s
        self._keep = keep_lines
        self._children: list[_Child] = []
        self._lock = threading.Lock()
        self._stopping = False
        self._first_start: float | None = None  # monotonic time the first child started

    def start(self, spec: ChildSpec) -> subprocess.Popen[str]:
        """Start one child in its own process group, so a terminal's Ctrl-C reaches us first."""
        if self._first_start is None:
            self._first_start = time.monotonic()
        child = _Child(spec, self._spawn(spec), threading.Thread(target=lambda: None))
        self._read(child)
        self._children.append(child)
        return child.proc

    @staticmethod
    def _spawn(spec: ChildSpec) -> subprocess.Popen[str]:
        return subprocess.Popen(
            list(spec.argv), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            bufsize=1, env=None if spec.env is None else dict(spec.env), start_new_session=True,
            preexec_fn=_die_with_parent,
        )

    def _read(self, child: _Child) -> None:
        child.reader = threading.Thread(target=self._pump, args=(child, child.proc),
                                        daemon=True)
        child.reader.start()

    def _say(self, text: str) -> None:
        with self._lock:
            self._out.write(f'[launch] {text}\n')
            self._out.flush()

    def _respawn_dead(self) -> None:
        """Start again, after their delay, the respawning children that died."""
        now = time.monotonic()
        for child in self._children:
            spec = child.spec
            code = child.proc.poll()
            if not spec.respawn or code is None or code == 0:
                continue
            if child.died_at is None:
                child.died_at = now
                self._say(f'{spec.name} died (exit {code}); respawning in '
                          f'{spec.respawn_delay_s:g} s')
            elif now - child.died_at >= spec.respawn_delay_s:
                child.reader.join(timeout=2.0)
                child.proc = self._spawn(spec)
                child.died_at = None
                child.respawns += 1
                self._read(child)
                self._say(f'{spec.name} respawned ({child.respawns})')

    def respawns(self) -> dict[str, int]:
        """How many times each child was started again."""
        return {c.spec.name: c.respawns for c in self._children}

    def _pump(self, child: _Child, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        ready = child.spec.ready_line
        for line in proc.stdout:
            text = line.rstrip('\n')
            if ready is not None and child.ready_at is None and ready in text:
                child.ready_at = time.monotonic()
            child.lines.append(text)
            del child.lines[:-self._keep]
            with self._lock:
                self._out.write(f'[{child.spec.name}] {text}\n')
                self._out.flush()

    def wait_for_line(self, name: str, text: str, *, timeout_s: float) -> bool:
        """Wait until child `name` printed a line containing `text` (True) or the time is up."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(text in line for line in self.output(name)):
                return True
            time.sleep(0.02)
        return False

    def output(self, name: str) -> list[str]:
        """The last lines a child printed (for error messages and tests)."""
        return next((list(c.lines) for c in self._children if c.spec.name == name), [])

    def forced(self) -> dict[str, str]:
        """Children that outlived SIGINT's grace period, and the signal that ended them."""
        return {c.spec.name: c.forced for c in self._children if c.forced}

    def wait(self, *, duration_s: float | None = None, poll_s: float = 0.1,
             linger_s: float = 0.0, ready_within_s: float = READY_WITHIN_S) -> dict[str, int]:
        """Run until a required child ends, the duration is over or SIGINT/SIGTERM; then stop all
        (`linger_s` after a required child ended, unless a signal comes: a team's last deltas
        reach the base after the sim's end). The duration counts from when every child is
        ready, or from `ready_within_s` on if one is not by then (module docstring).

        Returns each child's exit code by name.
        """
        started = time.monotonic()
        deadline = None
        stop = threading.Event()
        old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old[sig] = signal.signal(sig, lambda *_: stop.set())
        try:
            while not stop.is_set():
                self._respawn_dead()
                if any(c.spec.required and c.proc.poll() is not None
                       and not (c.spec.respawn and c.proc.returncode != 0)
                       for c in self._children):
                    stop.wait(linger_s)
                    break
                if duration_s is not None and deadline is None:
                    deadline = self._deadline(duration_s, started, ready_within_s)
                if deadline is not None and time.monotonic() >= deadline:
                    break
                stop.wait(poll_s)
        finally:
            self.stop_all()
            for sig, handler in old.items():
                signal.signal(sig, handler)
        return {c.spec.name: c.returncode if c.returncode is not None else -1
                for c in self._children}

    def _deadline(self, duration_s: float, started: float, ready_within_s: float) -> float | None:
        """When the duration ends: `duration_s` after the last child became ready; None while
        one is not yet, until `ready_within_s` after `started` (then from now, said once)."""
        waited = [c for c in self._children if c.spec.ready_line is not None]
        late = [c.spec.name for c in waited if c.ready_at is None]
        now = time.monotonic()
        if not late:
            ready = max((c.ready_at for c in waited if c.ready_at is not None), default=started)
            if waited:
                first = started if self._first_start is None else self._first_start
                self._say(f'{", ".join(c.spec.name for c in waited)} ready after '
                          f'{ready - first:.1f} s; stopping in '
                          f'{max(0.0, ready + duration_s - now):.1f} s')
            return ready + duration_s
        if now - started < ready_within_s:
            return None
        self._say(f'{", ".join(late)} not ready after {ready_within_s:g} s; stopping in '
                  f'{duration_s:g} s')
        return now + duration_s

    def stop_all(self) -> None:
        """SIGINT every live child (a ROS node's clean shutdown), then SIGTERM, then SIGKILL."""
        if self._stopping:
            return
        self._stopping = True
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            live = [c for c in self._children if c.proc.poll() is None]
            if not live:
                break
            for child in live:
                if sig != signal.SIGINT:
                    child.forced = signal.Signals(sig).name
                with contextlib.suppress(ProcessLookupError):
                    os.kill(child.proc.pid, sig)
            end = time.monotonic() + (self._grace_s if sig != signal.SIGKILL else 5.0)
            while time.monotonic() < end and any(c.proc.poll() is None for c in live):
                time.sleep(0.05)
        for child in self._children:
            child.returncode = child.proc.wait()
            child.reader.join(timeout=2.0)
