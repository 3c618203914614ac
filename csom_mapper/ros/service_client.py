"""Calling services of running nodes from a short-lived rclpy node in this process.

`GraphClient` joins the ROS graph in a private Context (the process's environment gives the
domain and the discovery range), waits a bounded time for a service and its answer, and
leaves again: `csom demo` asks the mapper for its map with it, `csom map` and `csom param`
talk to any node. A service that does not appear or answer in time is `NoAnswer`.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

__all__ = ['GraphClient', 'NoAnswer', 'query_mapper']


class NoAnswer(RuntimeError):
    """A service that did not appear, or did not answer, within the time allowed."""


class GraphClient:
    """An rclpy node of our own in a private Context, for calls with a bounded wait."""

    def __init__(self, name: str = 'csom_client') -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self) -> GraphClient:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Leave the graph: the node, the executor and the context go."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Run our callbacks until `condition()` holds (True) or `timeout` s pass (False)."""
        end = time.monotonic() + timeout
        while not condition():
            left = end - time.monotonic()
            if left <= 0.0:
                return False
            self.executor.spin_once(timeout_sec=min(0.05, left))
        return True

    def call(self, srv_type: Any, name: str, request: Any, *, timeout: float) -> Any:
        """The response of service `name`; NoAnswer when it is absent or silent for `timeout` s."""
        end = time.monotonic() + timeout
        client = self.node.create_client(srv_type, name)
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                raise NoAnswer(f'no service {name} within {timeout:g} s')
            future = client.call_async(request)
            if not self.spin_until(future.done, max(0.0, end - time.monotonic())):
                client.remove_pending_request(future)
                raise NoAnswer(f'{name} did not answer within {timeout:g} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def service_names(self, srv_type: str) -> list[str]:
        """Every service of the graph with this type ('std_srvs/srv/Trigger'), sorted."""
        return sorted(name for name, types in self.node.get_service_names_and_types()
                      if srv_type in types)

    def node_names(self) -> list[str]:
        """The fully qualified names of the other nodes in the graph, sorted."""
        own = self.node.get_fully_qualified_name()
        names = {f'{ns.rstrip("/")}/{name}'
                 for name, ns in self.node.get_node_names_and_namespaces()}
        return sorted(names - {own})


def query_mapper(env: dict[str, str]) -> tuple[dict[str, Any], str]:
    """get_graph and save_map from an rclpy node in this process (same domain as the nodes)."""
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    with GraphClient('csom_demo') as client:
        try:
            graph = client.call(Trigger, 'csom/get_graph', Trigger.Request(), timeout=20.0)
            saved = client.call(Trigger, 'csom/save_map', Trigger.Request(), timeout=20.0)
        except NoAnswer as exc:
            raise RuntimeError(f'the mapper did not answer: {exc}') from None
    if not graph.success:
        raise RuntimeError('the mapper did not answer csom/get_graph')
    if not saved.success:
        raise RuntimeError(f'csom/save_map failed: {saved.message}')
    return json.loads(graph.message), saved.message
