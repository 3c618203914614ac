"""Parameter helpers shared by the two nodes (rclpy adapters only; the cores never see them).

A node's parameters are `ParamSpec`s (csom_mapper.core.param_spec): `declare` turns one into a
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
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter

from csom_mapper.core.param_spec import ParamSpec
from csom_mapper.pipeline.settings import nearest_name
from csom_mapper.ros.rclpy_compat import override_names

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
    value: Any = spec.default
    if value is None:
        value = Parameter.Type(descriptor(spec).type)
    return declare_parameter(node, spec.name, value, descriptor(spec)).value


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


def warn_unknown_overrides(node: Node) -> list[str]:
    """One warning per override the node does not declare, with the nearest declared name.

    rclpy ignores such an override without a word, so a misspelt `-p learnig_rate:=0.2` (or
    a params file's key) would leave the default in force unseen. Call it once the node has
    declared every parameter; returns the unknown names.
    """
    declared = node.list_parameters([], 0).names
    unknown = [name for name in override_names(node) if not node.has_parameter(name)]
    for name in unknown:
        near = nearest_name(name, declared)
        hint = f'did you mean {near!r}?' if near else f'{node.get_name()} --help lists them'
        node.get_logger().warning(f'parameter {name!r} is not a parameter of '
                                  f'{node.get_name()} ({hint}); ignored')
    return unknown


class StartupError(RuntimeError):
    """A node must not start: a bad parameter, a corrupt map file it would overwrite, ..."""
