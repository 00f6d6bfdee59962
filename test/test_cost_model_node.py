"""cost_model over real DDS, in-process, with a trajectory_service worker."""
import time

import numpy as np
import pytest
from energy_planner_msgs.action import BuildCostModel
from energy_planner_msgs.msg import CostModel as CostModelMsg, ErrorCode, TrajectoryProblem, Waypoint
from energy_planner_msgs.srv import GetCostModel
from rclpy.action import ActionClient
from rclpy.parameter import Parameter

from energy_planner.nodes import conversions
from energy_planner.nodes import qos
from energy_planner.nodes.cost_model import CostModelNode
from energy_planner.nodes.trajectory_service import TrajectoryServiceNode
from energy_planner.scheduling.build import INTERMEDIATE_STAGE, LocalSolver, build_cost_model
from rostools import call, ros_session, spin_until_done

A = [0.0, -1.8, 1.6, -1.4, -1.57, 0.0]
B = [1.4, -1.1, 0.9, -1.3, -1.57, 0.8]


def task(**fields):
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT)
    msg.waypoints = [Waypoint(positions=A), Waypoint(positions=B)]
    msg.options.interior_control_points = 3
    msg.options.quadrature_points = 12
    # The node's mechanics, without clearance (clearance over ROS:
    # test_collision_conversions, test_cell_nodes).
    msg.options.collisions = msg.options.COLLISIONS_OFF
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    cache = tmp_path_factory.mktemp('cache') / 'models.sqlite'

    def worker(context):
        # Defaults of its own, which a build's solves do not take (the cost_model node's
        # are its key's).
        return TrajectoryServiceNode(context=context, parameter_overrides=[
            Parameter('time_budget_s', value=30.0), Parameter('quadrature_points', value=20)])

    def cost_model(context):
        return CostModelNode(context=context,
                             parameter_overrides=[Parameter('cache_path', value=str(cache))])
    with ros_session(worker, cost_model) as (executor, client_node, _):
        build = ActionClient(client_node, BuildCostModel, 'build_cost_model')
        get = client_node.create_client(GetCostModel, 'get_cost_model')
        published = []
        client_node.create_subscription(CostModelMsg, 'cost_models', published.append,
                                        qos.COST_MODELS)
        yield executor, build, get, published
        build.destroy()


def build(session, goal, timeout_s=120):
    executor, client, _, _ = session
    assert client.wait_for_server(timeout_sec=10)
    feedback = []
    sent = client.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback))
    spin_until_done(executor, sent, 10)
    result = sent.result().get_result_async()
    spin_until_done(executor, result, timeout_s)
    assert result.done(), 'no build result in time'
    return result.result().result, feedback


def test_build_feeds_back_every_stage_caches_and_publishes(session):
    executor, _, get, published = session
    answer, feedback = build(session, BuildCostModel.Goal(task_id='p1', problem=task()))
    assert answer.success, answer.message
    assert not answer.from_cache
    stages = [f.stage for f in feedback]
    assert stages[:4] == [1, 2, 3, 4] and set(stages[4:]) <= {INTERMEDIATE_STAGE}
    progress = [f.progress for f in feedback]
    assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0)
    model = answer.model
    assert model.task_id == 'p1' and model.form == CostModelMsg.EFFORT_FORM
    assert len(model.coefficients) == 3
    times = model.sample_times_s
    assert len(times) == len(stages)                        # T1..T4, then those between
    assert times[0] == pytest.approx(model.t_min_s) and times[3] == pytest.approx(model.t_max_s)
    assert times[0] <= times[1] < times[2] < times[3]
    assert times[2] == pytest.approx(0.5 * (times[1] + times[3]))
    assert times[3] == pytest.approx(3.0 * times[1])       # default long_time_factor
    # T2 is the least-energy sample of the four; the model meets every sample.
    assert model.sample_costs[1] == min(model.sample_costs[:4])
    core = conversions.cost_model_from_msg(model)
    np.testing.assert_allclose(core(np.array(times)), model.sample_costs, rtol=1e-9)

    again, feedback = build(session, BuildCostModel.Goal(task_id='p1', problem=task()))
    assert again.success and again.from_cache and not feedback
    assert list(again.model.coefficients) == list(model.coefficients)

    response = call(executor, get, GetCostModel.Request(task_id='p1'))
    assert response.success and list(response.model.coefficients) == list(model.coefficients)
    response = call(executor, get, GetCostModel.Request(problem=task()))
    assert response.success and response.model.key == model.key

    deadline = 50
    while not published and deadline:
        executor.spin_once(timeout_sec=0.1)
        deadline -= 1
    assert published and published[-1].key == model.key


def test_a_build_plans_the_task_its_key_names_whatever_the_workers_defaults(session, ur10):
    """A goal that leaves its quadrature to the default is keyed by the cost_model
    node's (SolverOptions': 30 points), not the worker's (20): the model is the one
    built in process from the task its key names."""
    goal = task()
    goal.options.quadrature_points = 0
    answer, _ = build(session, BuildCostModel.Goal(task_id='defaults', problem=goal))
    assert answer.success, answer.message
    problem = conversions.cost_model_task_from_msg(goal, {'ur10': ur10},
                                                   conversions.RequestDefaults(), 'problem')
    assert problem.options.quadrature_points == 30
    expected = build_cost_model(problem, LocalSolver())
    np.testing.assert_allclose(answer.model.sample_times_s,
                               [s.time_s for s in expected.samples], rtol=1e-9)
    np.testing.assert_allclose(answer.model.sample_costs,
                               [s.cost for s in expected.samples], rtol=1e-9)


def test_an_unbuilt_model_is_not_built(session):
    executor, _, get, _ = session
    response = call(executor, get, GetCostModel.Request(task_id='never-built'))
    assert not response.success and response.error_code.value == ErrorCode.NOT_BUILT
    other = task(objective=TrajectoryProblem.ENERGY_LOSS)
    response = call(executor, get, GetCostModel.Request(problem=other))
    assert response.error_code.value == ErrorCode.NOT_BUILT


@pytest.mark.parametrize('mutate, code, field', [
    (lambda m: setattr(m, 'robot_id', 'nobody'), ErrorCode.UNKNOWN_ROBOT, 'problem.robot_id'),
    (lambda m: setattr(m, 'waypoints', m.waypoints[:1]), ErrorCode.INVALID_REQUEST,
     'problem.waypoints'),
    (lambda m: setattr(m, 'objective', TrajectoryProblem.TIME), ErrorCode.INVALID_REQUEST,
     'problem.objective'),
])
def test_bad_build_requests(session, mutate, code, field):
    msg = task()
    mutate(msg)
    answer, _ = build(session, BuildCostModel.Goal(task_id='bad', problem=msg))
    assert not answer.success and answer.error_code.value == code, answer.message
    assert field in answer.message


@pytest.mark.parametrize('workers, succeeds', [
    (['absent/plan_trajectory', 'plan_trajectory'], True),
    (['absent/plan_trajectory'], False),
])
def test_a_missing_worker_is_skipped_and_no_worker_fails_the_build_by_name(tmp_path, workers,
                                                                          succeeds):
    cache = tmp_path / 'models.sqlite'

    # A namespace of their own: the module's session (the same DDS domain) has a
    # plan_trajectory worker too, which would take this test's goals as well.
    def worker(context):
        return TrajectoryServiceNode(context=context, namespace='/skip')

    def cost_model(context):
        return CostModelNode(context=context, namespace='/skip', parameter_overrides=[
            Parameter('cache_path', value=str(cache)), Parameter('workers', value=workers)])
    with ros_session(worker, cost_model) as (executor, client_node, (_, node)):
        client = ActionClient(client_node, BuildCostModel, '/skip/build_cost_model')
        try:
            answer, _ = build((executor, client, None, None),
                              BuildCostModel.Goal(task_id='p1', problem=task()))
        finally:
            client.destroy()
        assert answer.success == succeeds, answer.message
        if not succeeds:
            assert 'minimum time (T1)' in answer.message and 'absent' in answer.message
            assert len(node.cache) == 0          # nothing half-built is cached


def test_concurrent_builds_do_not_starve_the_executor(session):
    """More concurrent builds than executor threads: each build waits on worker replies
    that the same executor must process."""
    executor, client, _, _ = session
    goals = [BuildCostModel.Goal(task_id=f'concurrent-{i}', rebuild=True,
                                 problem=task(objective=TrajectoryProblem.ENERGY_LOSS,
                                              duration_s=float(i)))
             for i in range(4)]
    for i, goal in enumerate(goals):
        goal.problem.waypoints[1].positions[0] = B[0] - 0.1 * i     # four different tasks
    sent = [client.send_goal_async(goal) for goal in goals]
    for future in sent:
        spin_until_done(executor, future, 10)
    results = [future.result().get_result_async() for future in sent]
    for future in results:
        spin_until_done(executor, future, 180)
    answers = [future.result().result for future in results if future.done()]
    assert len(answers) == 4, 'a build did not finish'
    assert all(answer.success for answer in answers), [a.message for a in answers]


def test_a_build_waits_for_a_worker_that_is_discovered_late(tmp_path):
    """The only worker starts 4 s after the goal (the long fault run: a cost_model just
    restarted on a loaded machine had not discovered its worker within 2 s): the build
    waits for it, beyond the first brief wait, and succeeds."""
    def cost_model(context):
        return CostModelNode(context=context, namespace='/late_cm', parameter_overrides=[
            Parameter('cache_path', value=str(tmp_path / 'models.sqlite')),
            Parameter('workers', value=['/late_worker/plan_trajectory'])])
    with ros_session(cost_model) as (executor, client_node, (node,)):
        client = ActionClient(client_node, BuildCostModel, '/late_cm/build_cost_model')
        assert client.wait_for_server(timeout_sec=10)
        sent = client.send_goal_async(BuildCostModel.Goal(task_id='late', problem=task()))
        spin_until_done(executor, sent, 10)
        result = sent.result().get_result_async()
        started = time.monotonic()
        while time.monotonic() < started + 4.0:
            executor.spin_once(timeout_sec=0.05)
        assert not result.done(), result.result().result.message
        worker = TrajectoryServiceNode(context=node.context, namespace='/late_worker',
                                       parameter_overrides=[Parameter('check_collisions',
                                                                      value=False)])
        executor.add_node(worker)
        try:
            spin_until_done(executor, result, 120)
            assert result.done() and result.result().result.success, \
                result.result().result.message
        finally:
            executor.remove_node(worker)
            worker.destroy_node()
        client.destroy()
