"""What every node executable shares: loading the robots it serves, and its main()."""
from __future__ import annotations

from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

from energy_planner.errors import ConfigError
from energy_planner.resources import robot_config
from energy_planner.robot import Robot, load_robot


def load_robots(entries) -> dict[str, Robot]:
    """Robots by id from a ``robots`` parameter: shipped ids (config/robots/<id>.yaml) or
    paths to robot YAML files.

    Raises:
        ConfigError: naming the file and key of a bad configuration.
    """
    robots = {}
    for entry in entries:
        path = Path(entry) if entry.endswith(('.yaml', '.yml')) else robot_config(entry)
        robot = load_robot(path)
        robots[robot.robot_id] = robot
    return robots


def main(node_class, name: str, args=None) -> None:
    """Run ``node_class()`` on a multi-threaded executor until shutdown. A bad
    configuration ends the process with status 1 and one line naming the file and key."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_class()
        executor = MultiThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as error:
        rclpy.logging.get_logger(name).fatal(f'bad configuration: {error}')
        raise SystemExit(1) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
