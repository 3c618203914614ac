"""Parameter helpers shared by the two nodes (rclpy adapters only; the cores never see them)."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter


def declare_parameter(node: Node, name: str, value: Any,
                      descriptor: ParameterDescriptor) -> Parameter:
    """`node.declare_parameter`, except that an integer override of a float parameter is taken.

    rclpy refuses an integer for a parameter declared with a float default or as
    `Parameter.Type.DOUBLE` (and `ros2 launch` passes `1` as an integer), which would stop
    the node at start-up. Only public rclpy is used: when the static declaration fails on
    the type, a dynamically typed declaration reads the override, is undeclared, and the
    parameter is declared again with the override as a float (`ignore_override`). A start
    without such an override declares once, exactly as `node.declare_parameter` does.
    """
    try:
        return node.declare_parameter(name, value, descriptor)
    except InvalidParameterTypeException:
        if not _is_float(value):
            raise
        override = node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True))
        node.undeclare_parameter(name)
        if override.type_ != Parameter.Type.INTEGER:
            raise
    return node.declare_parameter(name, float(override.value), descriptor, ignore_override=True)


def _is_float(value: Any) -> bool:
    """Whether a declaration with `value` makes a double parameter."""
    return value is Parameter.Type.DOUBLE or isinstance(value, float)


class StartupError(RuntimeError):
    """A node must not start: a bad parameter, a corrupt map file it would overwrite, ..."""
