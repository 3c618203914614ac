"""Per topic, what DDS says a subscription missed, counted from rclpy's QoS event callbacks.

Two events are counted (rmw's MESSAGE_LOST and REQUESTED_QOS_INCOMPATIBLE):

- lost: samples the middleware knows never reached the subscription. Fast DDS (Jazzy)
  reports them to a reliable reader when the writer no longer holds samples it has not
  delivered (a KEEP_LAST writer overwrote them during a burst the reader did not keep up
  with), and to a best-effort reader when a later sample reveals a gap in the writer's
  sequence numbers (so a gap at the very end of a stream goes unreported).
- incompatible: publishers the subscription cannot match (a best-effort one against a
  reliable subscription, ...); none of their messages arrive.

Not counted, because DDS reports nothing: samples the subscription's own KEEP_LAST history
drops when its callbacks fall more than its depth behind. Each event adds its change, so a
topic keeps its counts when its subscription is replaced.
"""

from __future__ import annotations

from functools import partial

from rclpy.event_handler import (
    QoSMessageLostInfo,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
)
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.qos import qos_policy_name_from_kind

__all__ = ['DdsLosses']


class DdsLosses:
    """Lost samples and incompatible publishers per topic, as the subscriptions' events say."""

    def __init__(self, logger: RcutilsLogger) -> None:
        """Count nothing yet; warnings go to `logger`."""
        self.lost: dict[str, int] = {}
        self.incompatible: dict[str, int] = {}
        self.events = 0  # callbacks run so far: lets a drain loop see that events still come
        self._logger = logger

    def watch(self, topic: str) -> SubscriptionEventCallbacks:
        """The event callbacks for a subscription to `topic` (its counts start at 0)."""
        self.lost.setdefault(topic, 0)
        self.incompatible.setdefault(topic, 0)
        return SubscriptionEventCallbacks(message_lost=partial(self._on_lost, topic),
                                          incompatible_qos=partial(self._on_incompatible, topic))

    def clear(self) -> None:
        """Start counting again from 0 on every watched topic (a map reset)."""
        self.lost = dict.fromkeys(self.lost, 0)
        self.incompatible = dict.fromkeys(self.incompatible, 0)

    @property
    def total_lost(self) -> int:
        """Samples lost on every topic together."""
        return sum(self.lost.values())

    @property
    def total_incompatible(self) -> int:
        """Incompatible publishers on every topic together."""
        return sum(self.incompatible.values())

    def describe(self) -> str:
        """One phrase for a summary line: 'N sample(s) lost, K incompatible publisher(s)'."""
        return (f'{self.total_lost} sample(s) lost, '
                f'{self.total_incompatible} incompatible publisher(s)')

    def _on_lost(self, topic: str, info: QoSMessageLostInfo) -> None:
        self.events += 1
        self.lost[topic] += info.total_count_change
        self._logger.warning(f'{topic}: DDS reports {info.total_count_change} sample(s) lost '
                             f'({self.lost[topic]} on this topic so far)',
                             throttle_duration_sec=5.0)

    def _on_incompatible(self, topic: str, info: QoSRequestedIncompatibleQoSInfo) -> None:
        self.events += 1
        self.incompatible[topic] += info.total_count_change
        policy = qos_policy_name_from_kind(info.last_policy_kind)
        self._logger.warning(f'{topic}: a publisher offers incompatible QoS ({policy}); none of '
                             'its messages arrive')
