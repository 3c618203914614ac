"""Parameter helpers shared by the two nodes (rclpy adapters only; the cores never see them)."""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter


def accept_integers_for_floats(node: Node, name: str, default: Any) -> None:
    """Let `-p rate:=1` set a float parameter: an integer override becomes a double.

    rclpy refuses an integer for a parameter declared with a float default (and
    `ros2 launch` passes `1` as an integer), which would stop the node at start-up.
    """
    if not isinstance(default, float) or isinstance(default, bool):
        return
    override = node._parameter_overrides.get(name)
    if override is not None and override.type_ == Parameter.Type.INTEGER:
        node._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE,
                                                    float(override.value))


class StartupError(RuntimeError):
    """A node must not start: a bad parameter, a corrupt map file it would overwrite, ..."""
