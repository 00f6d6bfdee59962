"""The ActionClient that records a request before its response can be handled
(ros2/rclpy#1123): a goal response taken by another thread while send_goal_async is
between sending and recording still completes the goal's future."""
import threading

import pytest
from energy_planner_msgs.action import BuildCostModel
from rclpy.action import ActionClient as RclpyActionClient

from energy_planner.nodes.action_client import ActionClient
from rostools import ros_session


class _Handle:
    """The client's C handle, with a response taken on another thread right after each
    goal request is sent (as an executor thread may), before send_goal_async goes on."""

    def __init__(self, client, real):
        self._client, self._real = client, real
        self.delivery = None

    def __getattr__(self, name):
        return getattr(self._real, name)

    def send_goal_request(self, request):
        sequence = self._real.send_goal_request(request)
        response = BuildCostModel.Impl.SendGoalService.Response(accepted=False)

        def deliver():
            coroutine = self._client.execute({'goal': (sequence, response)})
            try:
                coroutine.send(None)
            except StopIteration:
                pass
        self.delivery = threading.Thread(target=deliver)
        self.delivery.start()
        self.delivery.join(timeout=0.2)     # done at once where nothing holds it back
        return sequence


@pytest.mark.parametrize('kind', [ActionClient, RclpyActionClient])
def test_a_goal_response_taken_before_the_request_is_recorded_completes_the_future(kind):
    with ros_session() as (_, node, _):
        client = kind(node, BuildCostModel, 'race_build_cost_model')
        handle = _Handle(client, client._client_handle)
        client._client_handle = handle
        future = client.send_goal_async(BuildCostModel.Goal(task_id='race'))
        handle.delivery.join(timeout=5.0)
        client._client_handle = handle._real
        if kind is ActionClient:
            assert future.done() and not future.result().accepted
        else:   # rclpy's own drops the response: the race this module closes
            assert not future.done()
        client.destroy()
