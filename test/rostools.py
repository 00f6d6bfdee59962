"""Helpers for launch-free node tests: a private rclpy context with an executor."""
import contextlib

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor


@contextlib.contextmanager
def ros_session(*node_factories):
    """A private Context, the nodes made by ``node_factories(context=...)``, a client node
    and a multi-threaded executor spinning them; yields (executor, client, nodes)."""
    context = Context()
    rclpy.init(context=context)
    nodes = []
    try:
        nodes = [make(context=context) for make in node_factories]
        client = rclpy.create_node('test_client', context=context)
        nodes.append(client)
        executor = MultiThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        yield executor, client, nodes[:-1]
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def call(executor, client, request, timeout_s=30.0):
    """A service call through ``executor``; fails the test on timeout."""
    assert client.wait_for_service(timeout_sec=timeout_s), 'service not available'
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    assert future.done(), 'no response within the timeout'
    return future.result()
