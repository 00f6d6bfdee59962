"""Helpers for launch-free node tests: a private rclpy context with an executor."""
import contextlib
import time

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


def spin_until_done(executor, future, timeout_s: float) -> None:
    """Spin ``executor`` until ``future`` is done or ``timeout_s`` has passed.

    Not ``executor.spin_until_future_complete``: it adds a done callback to the future at
    every turn of its loop (ros2/rclpy#1371), and a module of many long waits then slows
    down build after build (refused goals answered in 3 s instead of 50 ms after 50 builds).
    """
    deadline = time.monotonic() + timeout_s
    while not future.done():
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        executor.spin_once(timeout_sec=min(0.1, left))


def call(executor, client, request, timeout_s=30.0):
    """A service call through ``executor``; fails the test on timeout."""
    assert client.wait_for_service(timeout_sec=timeout_s), 'service not available'
    future = client.call_async(request)
    spin_until_done(executor, future, timeout_s)
    assert future.done(), 'no response within the timeout'
    return future.result()
