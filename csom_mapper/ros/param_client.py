"""Any node's parameters over the standard rcl_interfaces services (for `csom param`).

The same services `ros2 param` calls (NODE/list_parameters, get_parameters, set_parameters,
describe_parameters), through rclpy's own `AsyncParameterClient`, so a pip install without
the `ros2` command can list, read, describe and change a live node's parameters. A value
is given as text and read as YAML, as `ros2 param set` reads it ('0.2', 'true', '[1.0, 2.0]');
a whole number for a floating-point parameter is sent as a float (`ros2 param set` would
have it refused for its type).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, ParameterValue
from rclpy.parameter import get_parameter_value, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.task import Future

from csom_mapper.pipeline.settings import nearest_name
from csom_mapper.ros.service_client import GraphClient, NoAnswer

__all__ = ['ParamClient', 'UnknownParameter', 'nodes_seen', 'parse_value', 'serving_nodes',
           'type_name']

_TYPE_NAMES = {getattr(ParameterType, n): n.removeprefix('PARAMETER_').lower()
               for n in dir(ParameterType) if n.startswith('PARAMETER_')}


class UnknownParameter(KeyError):
    """A name the node does not declare; the message names the nearest one it does."""

    def __str__(self) -> str:
        return str(self.args[0])


def type_name(kind: int) -> str:
    """'double', 'string_array', ... for a ParameterType value."""
    return _TYPE_NAMES.get(kind, f'type {kind}')


def serving_nodes(service_names: list[str]) -> list[str]:
    """The nodes whose NODE/get_parameters service is among these names, sorted."""
    suffix = '/get_parameters'
    return sorted({name[:-len(suffix)] for name in service_names
                   if name.endswith(suffix) and len(name) > len(suffix)})


def nodes_seen(client: GraphClient) -> list[str]:
    """The other nodes of the graph: those its node list names and those serving parameters.

    A node's parameter services are known once its endpoints are discovered; its name in
    the node list comes later, with its graph message (ros_discovery_info), which a busy
    machine delivered after the 3 s `csom param` waited (Fast DDS resends a lost sample
    after its 3 s heartbeat period), so a node that was there went unnamed.
    """
    served = serving_nodes(client.service_names('rcl_interfaces/srv/GetParameters'))
    return sorted(set(client.node_names()) | set(served))


def parse_value(text: str, kind: int) -> ParameterValue:
    """The text as `ros2 param set` reads it (YAML), an integer widened for a double parameter."""
    value = get_parameter_value(text)
    if kind == ParameterType.PARAMETER_DOUBLE and value.type == ParameterType.PARAMETER_INTEGER:
        return ParameterValue(type=kind, double_value=float(value.integer_value))
    if (kind == ParameterType.PARAMETER_DOUBLE_ARRAY
            and value.type == ParameterType.PARAMETER_INTEGER_ARRAY):
        return ParameterValue(type=kind,
                              double_array_value=[float(v) for v in value.integer_array_value])
    return value


class ParamClient:
    """One remote node's parameters: names, values, descriptions, and live changes."""

    def __init__(self, client: GraphClient, node_name: str, *, timeout: float = 5.0) -> None:
        self.client = client
        self.node_name = node_name if node_name.startswith('/') else f'/{node_name}'
        self.timeout = timeout
        self._remote = AsyncParameterClient(client.node, self.node_name)
        self._names: list[str] | None = None

    def wait(self) -> None:
        """Wait for the node's parameter services; NoAnswer when they do not appear in time."""
        if not self.client.spin_until(self._remote.services_are_ready, self.timeout):
            raise NoAnswer(f'no node {self.node_name} answers its parameter services within '
                           f'{self.timeout:g} s')

    def _result(self, send: Callable[[], Future], what: str) -> Any:
        """The answer to the request `send()` makes, sent again while unanswered
        (`GraphClient.answer`)."""
        return self.client.answer(send, self.timeout, f'{self.node_name}/{what}')

    def names(self) -> list[str]:
        """Every parameter the node declares, sorted (asked once per client)."""
        if self._names is None:
            self.wait()
            res = self._result(self._remote.list_parameters, 'list_parameters')
            self._names = sorted(res.result.names)
        return list(self._names)

    def describe(self, name: str) -> ParameterDescriptor:
        """The node's descriptor of one parameter; UnknownParameter when it has none."""
        known = self.names()
        if name not in known:
            near = nearest_name(name, known)
            hint = f" (did you mean '{near}'?)" if near else ''
            raise UnknownParameter(f'{self.node_name} has no parameter {name!r}{hint}')
        res = self._result(lambda: self._remote.describe_parameters([name]),
                           'describe_parameters')
        return res.descriptors[0]

    def get(self, name: str) -> Any:
        """The parameter's value as Python (None when declared without a value)."""
        self.describe(name)  # an unknown name is an error, not a silent None
        res = self._result(lambda: self._remote.get_parameters([name]), 'get_parameters')
        return parameter_value_to_python(res.values[0])

    def set(self, name: str, text: str) -> tuple[bool, str]:
        """Set one parameter from its text; (accepted, the node's reason when refused)."""
        desc = self.describe(name)
        value = parse_value(text, desc.type)
        res = self._result(
            lambda: self._remote.set_parameters([ParameterMsg(name=name, value=value)]),
            'set_parameters')
        outcome = res.results[0]
        return bool(outcome.successful), str(outcome.reason)

