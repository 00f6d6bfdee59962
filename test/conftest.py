"""Test session set-up: DDS isolation and shared fixtures.

Every session gets its own ROS domain and discovers only this host, so parallel runs on
one machine never see each other's nodes. This must happen before rclpy initializes,
hence at import time of the conftest.
"""
import os
import random

import pytest

os.environ['ROS_DOMAIN_ID'] = str(random.Random(os.getpid()).randint(1, 101))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture(scope='session')
def ur10():
    from energy_planner.resources import robot_config
    from energy_planner.robot import load_robot
    return load_robot(robot_config('ur10'))
