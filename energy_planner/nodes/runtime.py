"""What every node executable shares: loading the robots it serves, checking its
parameters, running blocking work off the executor, and its main()."""
from __future__ import annotations

import contextlib
import threading
from pathlib import Path

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.task import Future

from energy_planner.errors import ConfigError, EnergyPlannerError
from energy_planner.resources import config_file
from energy_planner.robot import Robot, load_robot

# The longest the executor waits before it looks at the context again (``main``) [s].
SHUTDOWN_POLL_S = 0.5


def load_robots(entries) -> dict[str, Robot]:
    """Robots by id from a ``robots`` parameter: shipped ids (config/robots/<id>.yaml) or
    paths to robot YAML files.

    Raises:
        ConfigError: naming the file and key of a bad configuration.
    """
    robots = {}
    for entry in entries:
        robot = load_robot(config_file('robots', entry))
        robots[robot.robot_id] = robot
    return robots


@contextlib.contextmanager
def parameters(prefix: str = 'options.'):
    """Re-raise the core's errors about a configuration built from parameters as a
    ConfigError naming the parameter (``options.time_budget_s`` -> ``parameter
    time_budget_s``)."""
    try:
        yield
    except ConfigError:
        raise
    except EnergyPlannerError as error:
        name = error.field[len(prefix):] if error.field.startswith(prefix) else error.field
        raise ConfigError(f'parameter {name}', error.reason) from None


def check_parameter(name: str, value, valid: bool, requirement: str) -> None:
    """Raises ConfigError naming the parameter unless ``valid``."""
    if not valid:
        raise ConfigError(f'parameter {name}', f'{requirement}, got {value!r}')


async def in_thread(node, function, *args, name: str = 'work', start=None):
    """Await ``function(*args)`` run on a thread of its own (``start``: a callable that
    runs a callable on some thread, e.g. a ThreadPoolExecutor's ``submit``), without
    holding an executor thread: a callback that blocks for a whole solve or build leaves,
    with as many requests as executor threads, no thread to take the next request (or a
    worker's answer)."""
    done, resumed = Future(), threading.Event()

    def run():
        try:
            done.set_result(function(*args))
        except BaseException as error:   # re-raised in the awaiting callback
            done.set_exception(error)
        # Nothing else need wake the executor, and a wake while the awaiting task is
        # still marked as executing is missed: wake it until the task has resumed.
        executor = node.executor
        while executor is not None and node.context.ok():
            executor.wake()
            if resumed.wait(0.05):
                break
            executor = node.executor
    if start is None:
        threading.Thread(target=run, name=name, daemon=True).start()
    else:
        start(run)
    try:
        return await done
    finally:
        resumed.set()


def main(node_class, name: str, args=None) -> None:
    """Run ``node_class()`` on a multi-threaded executor until shutdown (SIGINT, SIGTERM).
    A bad configuration ends the process with status 1 and one line naming the file and
    key.

    The executor looks at the context at least every SHUTDOWN_POLL_S: on SIGTERM, rclpy's
    signal handling wakes it before it shuts the context down (rclpy 7.1,
    ``signal_handler.cpp``: the guard conditions first, then the contexts), so that an
    executor that looks in between waits on for ever (trajectory_service did, in 3 of 11
    runs of test_readme.py's shutdown)."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_class()
        executor = MultiThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=SHUTDOWN_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ParameterException) as error:
        # ParameterException: a parameter of the wrong type (rclpy names it).
        rclpy.logging.get_logger(name).fatal(f'bad configuration: {error}')
        raise SystemExit(1) from None
    except Exception:
        # Stopped (SIGINT, SIGTERM) while the node was being made: its context is gone,
        # and rclpy's calls on it fail; nothing went wrong.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
