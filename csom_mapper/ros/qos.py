"""The contract's QoS specs (msg_defs.contract) as rclpy profiles: the one place they meet."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from msg_defs.contract import Durability, History, QosSpec, Reliability

__all__ = ['to_rclpy_qos']


def to_rclpy_qos(spec: QosSpec) -> QoSProfile:
    """The rclpy QoSProfile of a contract QoS spec."""
    reliability = {
        Reliability.RELIABLE: ReliabilityPolicy.RELIABLE,
        Reliability.BEST_EFFORT: ReliabilityPolicy.BEST_EFFORT,
    }[spec.reliability]
    durability = {
        Durability.VOLATILE: DurabilityPolicy.VOLATILE,
        Durability.TRANSIENT_LOCAL: DurabilityPolicy.TRANSIENT_LOCAL,
    }[spec.durability]
    history = {
        History.KEEP_LAST: HistoryPolicy.KEEP_LAST,
        History.KEEP_ALL: HistoryPolicy.KEEP_ALL,
    }[spec.history]
    return QoSProfile(
        reliability=reliability, durability=durability, history=history, depth=spec.depth
    )
