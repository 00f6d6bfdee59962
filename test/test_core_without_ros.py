"""The numerical core imports and plans without ROS."""
import subprocess
import sys

CORE_MODULES = [
    'energy_planner.robot', 'energy_planner.errors', 'energy_planner.resources',
    'energy_planner.trajectory.spline', 'energy_planner.trajectory.quadrature',
    'energy_planner.trajectory.dynamics', 'energy_planner.trajectory.energy',
    'energy_planner.trajectory.problem', 'energy_planner.trajectory.optimizer',
    'energy_planner.trajectory.evaluate', 'energy_planner.trajectory.baseline',
    'energy_planner.trajectory.ik', 'energy_planner.trajectory.comparison',
    'energy_planner.trajectory.result',
]


def test_core_imports_and_plans_without_rclpy_or_messages():
    script = f"""
import sys, importlib
for name in {CORE_MODULES!r}:
    importlib.import_module(name)
from energy_planner.resources import robot_config
from energy_planner.robot import load_robot
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import Duration, TrajectoryProblem, Waypoint
robot = load_robot(robot_config('ur10'))
result = plan(TrajectoryProblem(robot, (Waypoint([0.0, -1.8, 1.6, -1.4, -1.57, 0.0]),
                                        Waypoint([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])),
                                duration=Duration.given(2.0)))
assert result.success, result.message
leaked = [m for m in sys.modules if m.startswith(('rclpy', 'energy_planner_msgs',
                                                  'trajectory_msgs', 'geometry_msgs'))]
assert not leaked, leaked
"""
    completed = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
