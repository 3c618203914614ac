"""The latency echo of mapper_node (`echo_every`, for `csom bench live` and `csom bench soak`).

Every n-th input, once applied, is recorded as a pair (its header stamp, the wall time it
was applied, both in ns), and the pairs gathered are published together every PERIOD_S on
`csom/processed` as a std_msgs/Int64MultiArray (data = [stamp0, applied0, stamp1, ...]).
Batched, because a reliable publish to another process is slow inside a node that is
taking a flood: measured here at 10,000 inputs/s, 0.8-1.8 ms a publish on average and up to
8 ms (13 µs to a reader in the same process, with nothing else going on); one Header per
echo (echo_every 10) took 11-37 % of the node's time, its own instrument. A batch costs one
publish per period. The latency measured is unchanged: both times are taken when the input
is applied.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64MultiArray

__all__ = ['PERIOD_S', 'TOPIC', 'EchoPublisher']

TOPIC = 'csom/processed'
PERIOD_S = 0.1


class EchoPublisher:
    """Records every `every`-th applied input and publishes the pairs every PERIOD_S."""

    def __init__(self, node: Node, every: int) -> None:
        """A publisher on TOPIC and its timer on `node` (steady clock)."""
        self.every = every
        self._count = 0
        self._pairs: list[int] = []
        self._pub = node.create_publisher(Int64MultiArray, TOPIC, QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        node.create_timer(PERIOD_S, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def applied(self, stamp: Any) -> None:
        """An input with header stamp `stamp` (sec, nanosec) was applied just now."""
        self._count += 1
        if self._count % self.every == 0:
            self._pairs += (stamp.sec * 1_000_000_000 + stamp.nanosec, time.time_ns())

    def publish(self) -> None:
        """Publish the pairs gathered since the last call, if any."""
        if self._pairs:
            self._pub.publish(Int64MultiArray(data=self._pairs))
            self._pairs = []
