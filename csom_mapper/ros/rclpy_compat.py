"""The three things the ROS layer takes from rclpy outside its public API.

Taking the messages already queued on a subscription from inside its callback. Jazzy's
Python executor tops out near 2,000-3,000 callbacks a second (one wait-set round trip per
message); a callback that also takes the backlog keeps up far beyond (`csom bench live`).
rclpy's `Subscription` has no public take: the executor itself calls
`sub.handle.take_message(sub.msg_type, sub.raw)`, where `handle` is the `_rclpy`
(pybind11) subscription object, and that is what is done here.

The parameter overrides a node was given (`-p`, `--params-file`, its constructor's), so
that one it never declares can be reported instead of ignored unseen. rclpy keeps them in
`Node._parameter_overrides` (name -> Parameter, what `declare_parameter` reads) and has no
public getter.

The EventsExecutor (`rclpy.experimental`, `make_executor('events')`), mapper_node's
executor. Jazzy's SingleThreadedExecutor builds a wait set in Python for every wait, over
every subscription, QoS event, timer, service and client of the node: measured at 5,000
poses/s below saturation (`csom bench live`'s set-up), mapper_node spent 150-200 µs of CPU
per message with it and 80-100 µs with the EventsExecutor, whose loop is C++ (at
saturation the take batch amortises the waits and both spend about 60 µs). It is
experimental in Jazzy, and it hangs on SIGINT with rclpy's own signal handling, idle or busy
(reproduced here, 2 of 2): rclpy's C handler shuts the context down from a thread of its
own, which never wakes the executor's event loop (it has no SIGINT guard condition, and
the Python `on_shutdown` callback that would wake it is not run on that path), so `spin()`
never returns to Python and the pending KeyboardInterrupt never surfaces. The nodes here
do not use rclpy's handlers (csom_mapper.ros.shutdown): SIGINT and SIGTERM set a flag that
the loop reads between `spin_once(timeout_sec=...)` calls, which return at least every
timeout; with it the EventsExecutor stopped cleanly under a 10,000 msgs/s flood every time
(7 of 7, in 0.3-0.6 s). `single_threaded` remains one parameter away.

Checked against rclpy 7.1.6 (Jazzy); rclpy 8.0.0 (rolling, December 2024) has no public take
and no public getter either. test/test_library_compat.py fails when these change underneath.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.subscription import Subscription

__all__ = ['make_executor', 'override_names', 'take_queued']


def take_queued(sub: Subscription, limit: int) -> Iterator[Any]:
    """Up to `limit` messages queued on `sub`, taken one by one as the executor takes them.

    Never waits: the iteration ends at the first empty take. The messages are of
    `sub.msg_type`, or `bytes` for a raw subscription. Each is taken when the loop asks for
    it (a recorder stamps it at that moment), with the subscription's handle held, as rclpy
    holds it.
    """
    handle = sub.handle
    with handle:
        for _ in range(limit):
            msg_info = handle.take_message(sub.msg_type, sub.raw)
            if msg_info is None:
                return
            yield msg_info[0]


def make_executor(kind: str, context: Context | None = None) -> Executor:
    """'events' (rclpy.experimental.EventsExecutor) or 'single_threaded', on `context` (None:
    the default one); ValueError for another kind."""
    if kind == 'events':
        return EventsExecutor(context=context)
    if kind == 'single_threaded':
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be 'events' or 'single_threaded', got {kind!r}")


def override_names(node: Node) -> list[str]:
    """The names of the parameter overrides given to `node`, declared or not."""
    return sorted(node._parameter_overrides)  # private: see the module docstring
