"""Stopping a node on SIGINT or SIGTERM without racing rclpy's own shutdown.

The race (rclpy 7.1, Jazzy; ros2/rclpy#1166). `rclpy.init()` installs C handlers for
SIGINT and SIGTERM. On a signal the handler first chains to the handler that was there
before (SIGINT: Python's, which leaves a KeyboardInterrupt pending in the main thread;
SIGTERM: none), then wakes a C++ thread of rclpy's that calls `rcl_shutdown` on every
context (`shutdown_contexts` in signal_handler.cpp). That thread holds no lock the main
thread takes: the main thread goes on with whatever it is doing, on a context that is
being shut down under it. Whatever touches the context next raises, out of the executor
or a callback: `RCLError: failed to initialize wait set` (the executor builds a wait set
on the context for every wait), `Failed to publish: publisher's context is invalid`, or
the timeout timer of `spin_once`. Under SIGTERM nothing else stops the main thread, so a
busy node hits it about one stop in two (measured here: 9 of 18 sim_node and mapper_node
stops under load). Under SIGINT the KeyboardInterrupt usually comes first (none of about 200 busy
stops failed here), but only if it is raised where it propagates: Python checks for pending
signals at almost any call, and one raised inside a `__del__` (rclpy's `Future.__del__`
runs for every finished callback) is printed as "Exception ignored" and dropped; the node
then runs on into the shut-down context in the same way. That is the likely path of the
rare SIGINT failures seen in `csom launch` at 8x.

The remedy here: rclpy is initialised without its handlers (`init`), and while
`StopSignals` is active SIGINT and SIGTERM only set a flag. `spin_until_stopped` reads the
flag between callbacks (a callback is never cut short), returns, and the main thread then
cleans up and shuts the context down itself, so nothing uses the context after it is shut
down. A second signal raises KeyboardInterrupt, to get out of a cleanup that hangs.

Jazzy's EventsExecutor (rclpy.experimental; not used, see csom_mapper.ros.mapper_node) hangs
on SIGINT under rclpy's own handlers, idle or busy (reproduced here, 2 of 2): rclpy's C
handler shuts the context down from a thread of its own, and nothing wakes the executor's
event loop (it has no SIGINT guard condition, and the Python `on_shutdown` callback that
would wake it is not run on that path), so `spin()` never returns to Python and the pending
KeyboardInterrupt never surfaces. With the flag here it stops: its `spin_once(timeout_sec)`
returns after one event or the timeout (7 of 7 stops under a 10,000 msgs/s flood, in
0.3-0.6 s).

After the spin, `drain` takes what DDS already delivered (bag_record before it closes the
bag, mapper_node before its last save), so a node stopped just after its publisher ended
still has every message that publisher sent.

The teardown can hang (Fast DDS 2.14.5, the wheels' and Jazzy's; seen here in 2 of 6 runs of
test/test_shutdown.py, 20 mappers and 4 sims stopped 0.1 s apart with both cores busy, and
once in CI). Destroying the last node destroys the DDS participant, and rmw_fastrtps first
calls `DomainParticipant::set_listener(nullptr)` with its default timeout,
`std::chrono::seconds::max()`. That waits on a condition variable until no discovery callback
is running, with a deadline at `system_clock`'s maximum; libstdc++ turns such a deadline into
one on its steady clock by adding the difference, which overflows into the past, so the wait
returns at once and the predicate loop spins, taking and dropping the participant's mutex
(gdb: the main thread in `system_clock::now()` under `set_listener`, from `rcl_node_fini`).
A discovery callback that arrived at that moment (another node leaving: `onWriterDiscovery`
from `removeWriterProxyData`) needs that mutex to finish, and on a busy machine it rarely wins
it: the node hangs, holding the GIL, so neither a Python thread nor a second signal gets it
out; only SIGKILL did. `release` therefore ends the node in two halves: first what must not
be cut (the caller's `close`: the last map save, the bag's index), then the DDS teardown under
a watchdog thread in C (csom_mapper/ros/_exit_watchdog.c, which needs no GIL). If the teardown
has not finished after `TEARDOWN_LIMIT_S`, the watchdog says so on stderr and exits with the
node's own exit code: what the node owed is already on disk, and only the participant's
goodbye is lost (its peers drop it when its lease runs out, as after a crash).
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from types import FrameType, TracebackType
from typing import Any, TypeVar

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

try:
    from csom_mapper.ros import _exit_watchdog
except ImportError:  # built without a compiler (setup.py: optional)
    _exit_watchdog = None  # type: ignore[assignment]

__all__ = ['STOP_SIGNALS', 'TEARDOWN_LIMIT_S', 'StopSignals', 'drain', 'init', 'release',
           'spin_until_stopped']

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
POLL_S = 0.1  # the longest a stop request waits for an idle executor to look at it
# A healthy teardown takes well under a second here, even with both cores busy; the limit
# only ends one that has livelocked (module docstring).
TEARDOWN_LIMIT_S = 10.0


def init(args: Sequence[str] | None = None) -> None:
    """`rclpy.init` without rclpy's signal handlers (see the module docstring for why)."""
    rclpy.init(args=None if args is None else list(args),
               signal_handler_options=SignalHandlerOptions.NO)


class StopSignals:
    """While entered: SIGINT and SIGTERM ask to stop (a flag); a second one interrupts."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._previous: dict[int, Any] = {}
        self.received: int | None = None

    @property
    def requested(self) -> bool:
        """Whether a stop signal came."""
        return self._event.is_set()

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if self._event.is_set():
            raise KeyboardInterrupt
        self.received = signum
        self._event.set()

    def __enter__(self) -> StopSignals:
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._on_signal)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


def spin_until_stopped(executor: Executor, stop: StopSignals, *,
                       done: Callable[[], bool] = lambda: False,
                       poll_s: float = POLL_S) -> None:
    """Run the executor's callbacks until a stop signal, `done()` or the context's end.

    The stop flag is read between callbacks, and at least every `poll_s` seconds when the
    executor is idle (a Python signal handler runs only once the wait returns).
    """
    while not stop.requested and not done() and executor.context.ok():
        executor.spin_once(timeout_sec=poll_s)


def drain(executor: Executor, progress: Callable[[], object], *, cap_s: float = 3.0,
          idle_spins: int = 5, spin_s: float = 0.05) -> None:
    """Spin until `progress()` stays the same for `idle_spins` spins in a row, or `cap_s`.

    `progress` is what the node has taken so far (a message count): what DDS already
    delivered is taken, and a publisher that keeps sending cannot hold the stop past the cap.
    Several idle spins, not one: a spin may run a due timer instead of a subscription.
    """
    deadline = time.monotonic() + cap_s
    idle = 0
    while idle < idle_spins and time.monotonic() < deadline and executor.context.ok():
        before = progress()
        executor.spin_once(timeout_sec=spin_s)
        idle = idle + 1 if progress() == before else 0


def release(name: str, executor: Executor, nodes: Iterable[Node | None], *, code: int = 0,
            close: Callable[[], object] | None = None,
            limit_s: float = TEARDOWN_LIMIT_S) -> None:
    """Stop the executor, run `close` (what must not be cut short), then destroy the nodes and
    shut rclpy down under the exit watchdog: if that has not returned within `limit_s`, the
    process exits with `code` (module docstring: the Fast DDS teardown livelock)."""
    executor.shutdown()
    if close is not None:
        close()
    sys.stdout.flush()
    sys.stderr.flush()
    message = (f'{name}: DDS teardown still running after {limit_s:g} s (the Fast DDS 2.14 '
               f'participant-listener livelock, csom_mapper/ros/shutdown.py); exiting with '
               f'{code}: everything was saved before it\n')
    if _exit_watchdog is not None:
        _exit_watchdog.arm(limit_s, code, message.encode())
    else:  # no C thread: faulthandler's own (exit 1, with the threads' stacks)
        faulthandler.dump_traceback_later(limit_s, exit=True)
    try:
        for node in nodes:
            if node is not None:
                node.destroy_node()
        rclpy.try_shutdown()
    finally:
        if _exit_watchdog is not None:
            _exit_watchdog.disarm()
        else:
            faulthandler.cancel_dump_traceback_later()


NodeT = TypeVar('NodeT', bound=Node)


def run_node(name: str, ros_args: Sequence[str], make: Callable[[], NodeT], *,
             errors: tuple[type[Exception], ...], close: Callable[[NodeT], Callable[[], object]],
             started: Callable[[NodeT], object] = lambda node: None,
             done: Callable[[NodeT], bool] = lambda node: False,
             stopping: Callable[[Executor, NodeT], object] = lambda executor, node: None) -> int:
    """A node's console script from start to a clean stop; its exit code. rclpy without its
    signal handlers (`init`), the node made (one of `errors`: printed as one line, exit 2),
    unknown overrides warned, `started(node)`, spun until a stop signal or `done(node)`,
    `stopping(executor, node)`, then `close(node)()` and the DDS teardown (`release`). The
    executor is rclpy's SingleThreadedExecutor (not the EventsExecutor: mapper_node says why)."""
    from csom_mapper.ros.node_params import warn_unknown_overrides  # rclpy's parameter layer

    code = 0
    with StopSignals() as stop:
        init(ros_args)
        node: NodeT | None = None
        executor = SingleThreadedExecutor()
        try:
            made = node = make()
            warn_unknown_overrides(made)
            executor.add_node(made)
            started(made)
            spin_until_stopped(executor, stop, done=lambda: done(made))
            stopping(executor, made)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except errors as exc:
            print(f'{name}: {exc}', flush=True)
            code = 2
        finally:  # the node's last saves first, then DDS teardown under its watchdog
            release(name, executor, [node], code=code,
                    close=None if node is None else close(node))
    return code
