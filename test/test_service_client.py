"""GraphClient against a real service over DDS: a request left unanswered is sent again.

The server stands in for the Fast DDS race of the module csom_mapper.ros.service_client: it
takes the first request and never answers it (its coroutine callback waits for good), as a
service whose response writer had not yet matched the client's reader drops the answer.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.task import Future
from std_srvs.srv import Trigger

from csom_mapper.ros.service_client import GraphClient, NoAnswer

SERVICE = '/client_test/ask'


class _ForgetfulServer:
    """A Trigger service in a context of its own: the first `drop` requests are taken and never
    answered; the others are answered with their number."""

    def __init__(self, drop: int) -> None:
        self.drop = drop
        self.taken = 0
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('forgetful', context=self.context,
                                      start_parameter_services=False)
        # reentrant: an unanswered request must not hold the service's callback group
        self.node.create_service(Trigger, SERVICE, self._on_request,
                                 callback_group=ReentrantCallbackGroup())
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    async def _on_request(self, request: Any, response: Any) -> Any:
        self.taken += 1
        if self.taken <= self.drop:
            await Future()  # never done: this request gets no answer
        response.success = True
        response.message = str(self.taken)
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
