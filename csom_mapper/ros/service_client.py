"""Calling the mapper's services from a short-lived rclpy node in this process (csom demo)."""

from __future__ import annotations

import json
import os
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

__all__ = ['query_mapper']


def _client_call(executor: Any, node: Any, srv_type: Any, name: str, timeout: float) -> Any:
    """Call a service of the mapper from the demo's own node; None if it does not answer."""
    client = node.create_client(srv_type, name)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        future = client.call_async(srv_type.Request())
        executor.spin_until_future_complete(future, timeout_sec=timeout)
        return future.result() if future.done() else None
    finally:
        node.destroy_client(client)


def query_mapper(env: dict[str, str]) -> tuple[dict[str, Any], str]:
    """get_graph and save_map from an rclpy node in this process (same domain as the nodes)."""
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('csom_demo', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        graph = _client_call(executor, node, Trigger, 'csom/get_graph', 20.0)
        saved = _client_call(executor, node, Trigger, 'csom/save_map', 20.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    if graph is None or not graph.success:
        raise RuntimeError('the mapper did not answer csom/get_graph')
    if saved is None or not saved.success:
        raise RuntimeError(f'csom/save_map failed: {saved.message if saved else "no answer"}')
    return json.loads(graph.message), saved.message
