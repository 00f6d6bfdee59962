"""What every node executable shares (``nodes.runtime``): its main() ends on shutdown."""
import subprocess
import sys
import textwrap

# rclpy's SIGTERM handling as it can happen: the context shut down (rcl_shutdown, as its
# signal thread does) after the executor last looked at it, and nothing wakes the executor.
NODE = textwrap.dedent('''
    import threading
    import rclpy
    from rclpy.node import Node
    from energy_planner.nodes import runtime

    def shut_down_unseen():
        handle = rclpy.get_default_context().handle
        with handle:
            handle.shutdown()

    class Idle(Node):
        def __init__(self):
            super().__init__('idle')
            threading.Timer(1.0, shut_down_unseen).start()

    runtime.main(Idle, 'idle')
    print('ended')
''')


def test_main_ends_when_the_context_is_shut_down_without_waking_the_executor():
    # A generous bound: main looks at the context every SHUTDOWN_POLL_S; without that it
    # would wait for ever.
    completed = subprocess.run([sys.executable, '-c', NODE], capture_output=True, text=True,
                               timeout=120)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == 'ended'


# Stopped while the node is being made: its next call on the context fails.
STOPPED_WHILE_MADE = textwrap.dedent('''
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    from energy_planner.nodes import runtime

    class Stopped(Node):
        def __init__(self):
            super().__init__('stopped')
            rclpy.get_default_context().shutdown()
            self.create_publisher(String, 'never', 1)

    runtime.main(Stopped, 'stopped')
    print('ended')
''')


def test_main_ends_quietly_when_stopped_while_the_node_is_being_made():
    completed = subprocess.run([sys.executable, '-c', STOPPED_WHILE_MADE],
                               capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == 'ended'
    assert 'Traceback' not in completed.stderr
