"""The two things the ROS layer takes from rclpy outside its public API.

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

Checked against rclpy 7.1.6 (Jazzy); rclpy 8.0.0 (rolling, December 2024) has no public take
and no public getter either. test/test_library_compat.py fails when these change underneath.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from rclpy.node import Node
from rclpy.subscription import Subscription

__all__ = ['override_names', 'take_queued']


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


def override_names(node: Node) -> list[str]:
    """The names of the parameter overrides given to `node`, declared or not."""
    return sorted(node._parameter_overrides)  # private: see the module docstring
