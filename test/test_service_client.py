"""GraphClient against a real service over DDS: a request left unanswered is sent again, and a
slow answer is waited for.

The server stands in for the Fast DDS race of the module csom_mapper.ros.service_client: it
takes the first request and never answers it (its coroutine callback waits for good), as a
service whose response writer had not yet matched the client's reader drops the answer.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.task import Future
from std_srvs.srv import Trigger

from csom_mapper.core.som import ConstructiveSOM
from csom_mapper.formats.mapfile import som_to_dict
from csom_mapper.ros.service_client import GraphClient, NoAnswer
from csom_mapper.ros.view_node import CALL_TIMEOUT_S, ViewRos
from csom_mapper.view.model import ViewStore

pytestmark = pytest.mark.ros

SERVICE = '/client_test/ask'


class _ForgetfulServer:
    """A Trigger service in a context of its own: the first `drop` requests are taken and never
    answered; the others are answered with their number (or `message`), each `delay` s after
    it came. `times`: when each request came (time.monotonic)."""

    def __init__(self, drop: int, delay: float = 0.0, *, name: str = SERVICE,
                 message: str | None = None) -> None:
        self.drop = drop
        self.delay = delay
        self.message = message
        self.taken = 0
        self.times: list[float] = []
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('forgetful', context=self.context,
                                      start_parameter_services=False)
        # reentrant: an unanswered request must not hold the service's callback group
        self.node.create_service(Trigger, name, self._on_request,
                                 callback_group=ReentrantCallbackGroup())
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    async def _on_request(self, request: Any, response: Any) -> Any:
        self.taken += 1
        self.times.append(time.monotonic())
        number = self.taken
        if number <= self.drop:
            await Future()  # never done: this request gets no answer
        if self.delay > 0.0:  # a slow answer (a large map's serialization)
            later: Future = Future()

            def ready() -> None:
                timer.cancel()
                later.set_result(True)

            timer = self.node.create_timer(self.delay, ready)
            await later
        response.success = True
        response.message = str(number) if self.message is None else self.message
        return response

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(timeout=10.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def client() -> Iterator[GraphClient]:
    with GraphClient('client_test') as c:
        yield c


@pytest.mark.parametrize('drop', [1, 2])
def test_an_unanswered_request_is_sent_again(client: GraphClient, drop: int) -> None:
    """The answer comes from request drop + 1, after `drop` resends."""
    server = _ForgetfulServer(drop)
    try:
        res = client.call(Trigger, SERVICE, Trigger.Request(), timeout=20.0)
        assert res.success and res.message == str(drop + 1)
        assert server.taken == drop + 1
    finally:
        server.close()


def test_a_service_that_never_answers_is_no_answer_in_time(client: GraphClient) -> None:
    """Every request dropped: NoAnswer naming the service once the time is up, each resend
    taken by the server (so the time is spent asking, not waiting on one request)."""
    server = _ForgetfulServer(drop=1000)
    try:
        with pytest.raises(NoAnswer, match=f'{SERVICE} did not answer within 4 s'):
            client.call(Trigger, SERVICE, Trigger.Request(), timeout=4.0)
        assert server.taken >= 2
    finally:
        server.close()


def test_a_slow_service_is_waited_for_and_not_flooded(client: GraphClient) -> None:
    """A service that takes 1.8 s for every answer (requests go at 0, 1, 3, 7 s): an answer
    is taken, the first request's (it comes while the second is open) or, should Fast DDS
    drop that one (the race above), the second's; and the service was asked at most three
    times, not every second. Giving up on each request after 1 s, nothing would come."""
    server = _ForgetfulServer(drop=0, delay=1.8)
    try:
        res = client.call(Trigger, SERVICE, Trigger.Request(), timeout=10.0)
        assert res.success and res.message in ('1', '2')
        assert server.taken <= 3
    finally:
        server.close()


def test_the_view_asks_again_for_a_map_left_unanswered() -> None:
    """`csom view`'s node against a get_graph that drops its first request: it asks again
    after a second (not after CALL_TIMEOUT_S, 10 s, as before), and the store gets the map
    the second request brought."""
    graph = som_to_dict(ConstructiveSOM())
    server = _ForgetfulServer(1, name='/viewtest/csom/get_graph', message=json.dumps(graph))
    store = ViewStore()
    view = ViewRos(store, namespace='/viewtest', period=60.0)  # no refresh: the first ask only
    view.start()
    try:
        end = time.monotonic() + CALL_TIMEOUT_S - 2.0
        while store.graph_at is None and time.monotonic() < end:
            time.sleep(0.05)
        assert store.graph_at is not None, f'no map in {CALL_TIMEOUT_S - 2.0:g} s'
        assert server.taken >= 2 and 0.5 <= server.times[1] - server.times[0] < 3.0
    finally:
        view.close()
        server.close()
