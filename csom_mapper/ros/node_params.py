"""Parameter helpers shared by the two nodes (rclpy adapters only; the cores never see them).

A node's parameters are `ParamSpec`s (csom_mapper.core.params): `declare` turns one into a
declared ROS parameter whose `descriptor` carries its type, range or choices, help text and
read-only flag.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from csom_mapper.core.params import ParamSpec

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_ARRAY_TYPES = {float: ParameterType.PARAMETER_DOUBLE_ARRAY,
                str: ParameterType.PARAMETER_STRING_ARRAY}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """A ROS parameter descriptor: type, description, read-only, and the range or choices.

    A range needs both ends; a number bounded on one side only (`> 0`) has none here and is
    checked by the spec after declaring.
    """
    d = ParameterDescriptor(name=spec.name, description=spec.description,
                            read_only=spec.read_only)
    d.type = _ARRAY_TYPES[spec.item or str] if spec.type is list else _TYPES[spec.type]
    low, high = spec.low, spec.high
    if spec.type is float and low is not None and high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high),
                                                     step=0.0)]
    elif spec.type is int and low is not None and high is not None:
        d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    if spec.choices or (spec.type in (int, float) and spec.low is not None):
        d.additional_constraints = spec.allowed()
    return d


def declare(node: Node, spec: ParamSpec) -> Any:
    """Declare the parameter with its default and descriptor; its value (an override's).

    A spec whose default is None declares a typed parameter without one: None unless given.
    """
    if spec.default is None:
        kind = Parameter.Type(descriptor(spec).type)
        accept_integers_for_floats(node, spec.name, 0.0 if spec.type is float else None)
        return node.declare_parameter(spec.name, kind, descriptor(spec)).value
    accept_integers_for_floats(node, spec.name, spec.default)
    return node.declare_parameter(spec.name, spec.default, descriptor(spec)).value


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
