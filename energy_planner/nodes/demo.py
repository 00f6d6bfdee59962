"""`make demo`: the trajectory_service node answering planning requests over DDS.

Starts the installed ``trajectory_service`` executable as its own process, sends it the
motions of ``config/problems/ur10_demo.yaml`` as PlanTrajectory requests, prints each
plan against the time-optimal baseline at equal duration, and draws each trajectory.
"""
from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from energy_planner_msgs.srv import PlanTrajectory

from energy_planner import plots
from energy_planner.nodes import conversions
from energy_planner.problem_file import load_problem_file
from energy_planner.resources import config_dir

SERVICE_TIMEOUT_S = 60.0


def start_node(executable: str, env: dict) -> subprocess.Popen:
    """An installed node executable as a child process (``python -m`` from a checkout)."""
    path = shutil.which(executable)
    module = f'energy_planner.nodes.{executable}'
    command = [path] if path else [sys.executable, '-m', module]
    return subprocess.Popen(command, env=env)


def stop_node(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def run(args) -> int:
    out = Path(getattr(args, 'out', 'out'))
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    problems = load_problem_file(config_dir() / 'problems' / 'ur10_demo.yaml')

    print('== starting trajectory_service', flush=True)
    service = start_node('trajectory_service', env)
    rclpy.init()
    node = rclpy.create_node('energy_planner_demo')
    failures = 0
    try:
        client = node.create_client(PlanTrajectory, 'plan_trajectory')
        if not client.wait_for_service(timeout_sec=SERVICE_TIMEOUT_S):
            print('trajectory_service did not come up', file=sys.stderr)
            return 1
        header = (f'{"motion":28s} {"objective":24s} {"T [s]":>6s} {"cost":>10s} '
                  f'{"Ruckig@T":>10s} {"saving":>7s} {"Ruckig T*":>9s} {"solve":>8s} '
                  f'{"limits":>6s}')
        print(header)
        print('-' * len(header))
        for problem_id, spec in problems.problems.items():
            problem = spec.problem()
            request = PlanTrajectory.Request(problem=conversions.problem_to_msg(problem))
            started = time.monotonic()
            future = client.call_async(request)
            rclpy.spin_until_future_complete(node, future, timeout_sec=SERVICE_TIMEOUT_S)
            response = future.result()
            if response is None or not response.success:
                failures += 1
                reason = response.message if response is not None else 'no response'
                print(f'{problem_id:28s} FAILED: {reason}', flush=True)
                continue
            plan = response.plan
            report = plan.constraints
            worst = max(report.max_torque_ratio, report.max_velocity_ratio,
                        report.max_acceleration_ratio, report.max_position_ratio)
            equal = plan.baseline.equal_duration_cost
            print(f'{problem_id:28s} {problem.objective.value:24s} {plan.duration_s:6.3f} '
                  f'{plan.cost:10.2f} {equal:10.2f} {1 - plan.cost / equal:7.1%} '
                  f'{plan.baseline.time_optimal_duration_s:9.3f} '
                  f'{(time.monotonic() - started) * 1e3:6.0f}ms {worst:6.3f}', flush=True)
            samples, tau = conversions.samples_from_joint_trajectory(plan.trajectory)
            plots.plot_trajectory(problem.robot, samples, tau, out / f'{problem_id}.png',
                                  waypoint_times=list(plan.waypoint_times_s),
                                  title=f'{problem_id}: {problem.objective.value}, '
                                        f'cost {plan.cost:.2f}')
        print(f'\nplots in {out}/; cost = exact objective (effort [N²m²s] or energy [J]); '
              f'Ruckig@T = time-optimal baseline stretched to the same duration; '
              f'limits = largest |value|/limit')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        stop_node(service)
    return 1 if failures else 0
