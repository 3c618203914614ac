"""Calling services of running nodes from a short-lived rclpy node in this process.

`GraphClient` joins the ROS graph in a private Context (the process's environment gives the
domain and the discovery range), waits a bounded time for a service and its answer, and
leaves again: `csom demo` asks the mapper for its map with it, `csom map` and `csom param`
talk to any node. A service that does not appear or answer in time is `NoAnswer`.

A request unanswered for RESEND_S is sent again, then after twice as long each time, every
request kept open (`Resender`, used by `GraphClient.answer` and `csom view`): the first
answer wins. Fast DDS drops a
service's response when the service has not yet matched the client's response reader,
though the client already sees the service (rmw_fastrtps waits 100 ms for that match, then
logs "failed to send response (timeout): client will not receive response";
ros2/rmw_fastrtps#842): the first request right after discovery can go unanswered for good,
and on a busy machine it did (`csom map summary` in `make test`). Every request these
clients make is a query, a save, a reset or a parameter set, which the node may safely get
twice. The backoff and the open requests are for slow answers: a get_graph of a large map
takes seconds to serialize (3 s at 10,000 nodes and a million swept cells), and a client that
gave up on each request after 1 s would never hear one, while asking every second would
keep the mapper busy answering.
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
from rclpy.task import Future
from std_srvs.srv import Trigger

__all__ = ['RESEND_S', 'GraphClient', 'NoAnswer', 'Resender', 'query_mapper']

#: Seconds without an answer before a request is sent again (module docstring).
RESEND_S = 1.0


class Resender:
    """One request, made again while unanswered: after RESEND_S, then after twice as long each
    time, every request kept open, the first answer to any of them taken (module docstring).
    Polled, from a blocking wait (`GraphClient.answer`) or a node's timer (`csom view`'s
    calls, csom_mapper/ros/view_node.py). `send()` makes a request (while `ready()`);
    `forget(future)` gives an open one up (default: cancel it)."""

    def __init__(self, send: Callable[[], Future], *,
                 forget: Callable[[Future], Any] = Future.cancel,
                 ready: Callable[[], bool] = lambda: True) -> None:
        self._send, self._forget, self._ready = send, forget, ready
        self._futures: list[Future] = []
        self._next = 0.0  # time.monotonic() of the next request: at once, the first time
        self._wait = RESEND_S

    def poll(self, now: float) -> Future | None:
        """The first request answered, else None (after asking again when it is time)."""
        for future in self._futures:
            if future.done():
                return future
        if now >= self._next and self._ready():
            self._futures.append(self._send())
            self._next = now + self._wait
            self._wait *= 2.0
        return None

    def drop(self) -> None:
        """Give up every request still open (a late answer to one is then dropped)."""
        for future in self._futures:
            if not future.done():
                self._forget(future)
        self._futures.clear()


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

    def answer(self, send: Callable[[], Future], timeout: float, what: str, *,
               end: float | None = None) -> Any:
        """The result of the request `send()` makes, made again while unanswered (`Resender`:
        the first answer to any of them is taken, the rest are cancelled). NoAnswer naming
        `what` and `timeout` when nothing answers by `end` (time.monotonic; default `timeout`
        s from now)."""
        end = time.monotonic() + timeout if end is None else end
        resender = Resender(send)
        answered: list[Future] = []

        def done() -> bool:
            future = resender.poll(time.monotonic())
            if future is not None:
                answered.append(future)
            return future is not None

        try:
            if not self.spin_until(done, max(0.0, end - time.monotonic())):
                raise NoAnswer(f'{what} did not answer within {timeout:g} s')
            return answered[0].result()
        finally:
            resender.drop()

    def call(self, srv_type: Any, name: str, request: Any, *, timeout: float) -> Any:
        """The response of service `name`; NoAnswer when it is absent or silent for `timeout` s."""
        end = time.monotonic() + timeout
        client = self.node.create_client(srv_type, name)
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                raise NoAnswer(f'no service {name} within {timeout:g} s')
            return self.answer(lambda: client.call_async(request), timeout, name, end=end)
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
