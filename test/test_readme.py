"""The README's examples, run as written: the trajectory service started by its command
line, the ``ros2 service call`` and ``ros2 action send_goal`` requests, the Python client
and every ``energy-planner`` command.

No ``ros2`` command here (it is not on the package index): a request's YAML is read into
the message the way ``ros2 service call`` does (``rosidl_runtime_py.set_message_fields``:
field by field, nested mappings into nested messages, lists of mappings into sequences of
messages) and sent from an rclpy client to the service started from the README's command
line; ``ros2 run energy_planner trajectory_service`` runs the executable that colcon
installs where ``ros2 run`` looks for it, with the same arguments.
"""
import importlib
import re
import shlex
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml
from energy_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from energy_planner_msgs.srv import PlanTrajectory

from energy_planner import cli
from energy_planner.cli.common import EXIT_SUCCESS
from energy_planner.nodes.action_client import ActionClient
from rostools import call, ros_session, spin_until_done

REPO = Path(__file__).resolve().parent.parent
README = (REPO / 'README.md').read_text()
WAIT_S = 60.0


def code_blocks(language: str) -> list[str]:
    return re.findall(rf'```{language}\n(.*?)```', README, re.DOTALL)


def command_lines(program: str) -> list[list[str]]:
    """The README's shell commands that start with ``program``, split as a shell does."""
    lines = [line for block in code_blocks('bash') for line in block.splitlines()]
    return [shlex.split(line) for line in lines if line.startswith(program + ' ')]


def request_yaml(command: str) -> dict:
    """The YAML request of the README's ``ros2 <command>`` line."""
    (words,) = [w for w in command_lines('ros2') if w[1] == command]
    return yaml.safe_load(words[-1])


def set_fields(msg, values: dict, path: str = '') -> None:
    """``values`` into ``msg`` as ``ros2 service call`` fills a request."""
    types = msg.get_fields_and_field_types()
    for name, value in values.items():
        assert name in types, f'{path}{name} is not a field of {type(msg).__name__}'
        kind = types[name]
        if isinstance(value, dict):
            set_fields(getattr(msg, name), value, f'{path}{name}.')
        elif kind.startswith('sequence<') and '/' in kind:
            package, element = kind[len('sequence<'):-1].split(',')[0].split('/')
            element_type = getattr(importlib.import_module(f'{package}.msg'), element)
            items = []
            for i, item in enumerate(value):
                items.append(element_type())
                set_fields(items[-1], item, f'{path}{name}[{i}].')
            setattr(msg, name, items)
        elif kind in ('double', 'float') or kind.startswith(('sequence<double', 'sequence<float')):
            setattr(msg, name, [float(v) for v in value] if isinstance(value, list)
                    else float(value))
        else:
            setattr(msg, name, value)


@pytest.fixture(scope='module')
def service(tmp_path_factory):
    """trajectory_service started by the README's command line (the wheels' form), its
    output in a file (a pipe nobody reads would block it once full)."""
    (words,) = command_lines('trajectory_service')
    path = shutil.which(words[0])
    if path is None:
        pytest.fail('trajectory_service is not on PATH: run the tests as make test does '
                    '(source scripts/workspace.sh)')
    log = tmp_path_factory.mktemp('service') / 'trajectory_service.log'
    with open(log, 'w') as output:
        process = subprocess.Popen([path, *words[1:]], stdout=output,
                                   stderr=subprocess.STDOUT, text=True)
        yield process
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            pytest.fail('trajectory_service did not stop within 30 s of SIGTERM; its '
                        f'output:\n{log.read_text()[-3000:]}')


def test_ros2_run_starts_the_same_node_where_ros2_run_looks_for_it():
    (run,) = [w for w in command_lines('ros2') if w[1] == 'run']
    (wheels,) = command_lines('trajectory_service')
    assert run[2:4] == ['energy_planner', 'trajectory_service'] and run[4:] == wheels[1:]
    installed = REPO / 'install' / 'energy_planner' / 'lib' / 'energy_planner'
    if not installed.is_dir():
        pytest.fail('the workspace is not built: run the tests as make test does (make build)')
    assert (installed / 'trajectory_service').is_file()


def test_the_service_call_plans_the_ur10_motion(service):
    request = PlanTrajectory.Request()
    values = request_yaml('service')
    set_fields(request, values)
    with ros_session() as (executor, node, _):
        client = node.create_client(PlanTrajectory, '/plan_trajectory')
        response = call(executor, client, request, timeout_s=WAIT_S)
    assert response.success and response.error_code.value == 0, response.message
    plan = response.plan
    assert list(plan.trajectory.joint_names)[0] == 'shoulder_pan_joint'
    points = plan.trajectory.points
    assert len(points) >= 2 and len(points[0].effort) == 6
    first, last = values['problem']['waypoints'][0], values['problem']['waypoints'][-1]
    assert list(points[0].positions) == pytest.approx(first['positions'], abs=1e-9)
    assert list(points[-1].positions) == pytest.approx(last['positions'], abs=1e-9)
    assert plan.cost > 0 and plan.duration_s > 0 and plan.baseline.available


def test_the_action_plans_the_panda_motion_with_feedback(service):
    goal = PlanTrajectoryAction.Goal()
    set_fields(goal, request_yaml('action'))
    with ros_session() as (executor, node, _):
        client = ActionClient(node, PlanTrajectoryAction, '/plan_trajectory')
        assert client.wait_for_server(timeout_sec=WAIT_S), 'no action server'
        feedback = threading.Event()
        sent = client.send_goal_async(goal, feedback_callback=lambda _: feedback.set())
        spin_until_done(executor, sent, WAIT_S)
        assert sent.done() and sent.result().accepted
        result = sent.result().get_result_async()
        spin_until_done(executor, result, WAIT_S)
        client.destroy()
    assert result.done()
    outcome = result.result().result
    assert outcome.success, outcome.message
    assert len(outcome.plan.trajectory.joint_names) == 7
    assert outcome.plan.duration_s == pytest.approx(2.0)
    assert feedback.is_set(), 'no feedback while it solved'


def test_the_python_client_runs_as_written(service):
    (script,) = code_blocks('python')
    completed = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                               timeout=2 * WAIT_S)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.startswith('True ') and ' J ' in completed.stdout


@pytest.mark.parametrize('words', command_lines('energy-planner'),
                         ids=lambda words: ' '.join(words[1:3]))
def test_every_command_line_example_runs_as_written(words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(words[1:]) == EXIT_SUCCESS, capsys.readouterr()
    for option in ('--plot', '--json', '--cache'):
        if option in words:
            assert (tmp_path / words[words.index(option) + 1]).stat().st_size > 0
