"""Reliability of the nodes (docs/RELIABILITY.md): bad input, broken configuration, faults.

1. Property-based bad input (hypothesis) against an in-process trajectory_service
   (PlanTrajectory service and action) and an in-process cost_model with a
   trajectory_service worker (BuildCostModel, GetCostModel). Each generated request is a
   well-formed small problem with at most one known defect; the answer must carry that
   defect's error code and a message starting with its field, or, without a defect, be a
   correct plan (limits by the node's report and by an independent look at the samples)
   or a solver-status failure. Never a hang, never a traceback in a message, never
   INTERNAL, the pending count back to 0 after every example, and a good request
   planned after the defect classes.
2. Broken configuration files at start-up of the installed executables: exit status 1,
   one line naming the file and the key, no traceback.
3. Faults: cost_model killed with SIGKILL during cache writes (the SQLite cache stays
   readable, holds whole models only, and keeps every model whose build was
   acknowledged); a worker killed mid-build; action cancel mid-solve.

4. Bugs the property tests found (fixed), requests in flight at once (BUSY beyond
   ``max_pending_requests``, none lost), the time budget. Load figures are in
   bench/reliability.py. The test marked ``xfail(strict=True)`` pins down an open bug
   (docs/RELIABILITY.md); it passes once the bug is fixed, and then the marker must go.

``make test`` runs a sample (one example per defect class, fewer classes for the action
and the builds) and short fault runs, about 45 s here; ``ENERGY_PLANNER_LONG_TESTS=1``
(``make test-long``) runs every class, at least 1000 examples per interface
(``ENERGY_PLANNER_RELIABILITY_EXAMPLES=N`` changes the number) and the long fault runs. Set
``ENERGY_PLANNER_RELIABILITY_COUNTS=/path.json`` to write the outcome counts of the
property tests there.
"""
from __future__ import annotations

import collections
import contextlib
import json
import math
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import rclpy
import yaml
from action_msgs.msg import GoalStatus
from energy_planner_msgs.action import BuildCostModel
from energy_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from energy_planner_msgs.msg import ErrorCode, TrajectoryProblem, Waypoint
from energy_planner_msgs.srv import GetCostModel, PlanTrajectory
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from energy_planner.nodes.cost_model import CostModelNode
from energy_planner.nodes.trajectory_service import REQUEST_QUEUE, TrajectoryServiceNode
from energy_planner.resources import robot_config
from energy_planner.robot import load_robot
from energy_planner.scheduling import build
from energy_planner.scheduling.cache import TABLE, CostModelCache
from energy_planner.trajectory.solver_process import CANCEL_GRACE_S, hard_stop_s
from rostools import ros_session, spin_until_done

LONG = os.environ.get('ENERGY_PLANNER_LONG_TESTS') == '1'
LONG_ONLY = pytest.mark.skipif(not LONG, reason='long run only (ENERGY_PLANNER_LONG_TESTS=1)')
# Generated requests per interface in the long run (spread over the defect classes);
# make test runs a sample: a few per class, some classes only for the slower interfaces.
EXAMPLES = int(os.environ.get('ENERGY_PLANNER_RELIABILITY_EXAMPLES', 1000))
# An answer later than this is a hang (budgets here are at most 2 s per solve).
HANG_S = 60.0
LIMIT_TOLERANCE = 1e-3
CONFIG = Path(robot_config('ur10')).parent
ROBOT = load_robot(robot_config('ur10'))
LOW, HIGH = ROBOT.limits.position_min, ROBOT.limits.position_max
A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])

OK = ErrorCode.SUCCESS
INVALID = ErrorCode.INVALID_REQUEST
UNKNOWN = ErrorCode.UNKNOWN_ROBOT
INFEASIBLE = ErrorCode.INFEASIBLE
TIMEOUT = ErrorCode.TIMEOUT
NOT_BUILT = ErrorCode.NOT_BUILT
CANCELED = ErrorCode.CANCELED
NOT_CONVERGED = ErrorCode.NOT_CONVERGED
BUSY = ErrorCode.BUSY
CODE_NAMES = {getattr(ErrorCode, name): name for name in (
    'SUCCESS', 'INVALID_REQUEST', 'UNKNOWN_ROBOT', 'INFEASIBLE', 'TIMEOUT', 'NOT_BUILT',
    'CANCELED', 'INTERNAL', 'NOT_CONVERGED', 'BUSY')}
# What a well-formed problem may end in besides success: the solver's statuses.
SOLVER_FAILURES = frozenset({INFEASIBLE, TIMEOUT, NOT_CONVERGED})
STATUS_PREFIXES = ('infeasible: ', 'timeout: ', 'not_converged: ')

OUTCOMES = collections.defaultdict(collections.Counter)


@pytest.fixture(scope='module', autouse=True)
def _outcome_counts():
    yield
    path = os.environ.get('ENERGY_PLANNER_RELIABILITY_COUNTS')
    if path:
        previous = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        previous.update({k: dict(v) for k, v in OUTCOMES.items()})
        Path(path).write_text(json.dumps(previous, indent=1, sort_keys=True))


def record(interface: str, expect, code: int, message: str) -> None:
    name = CODE_NAMES.get(code, str(code))
    OUTCOMES[interface][f'{expect.label} -> {name}'] += 1
    OUTCOMES[interface][f'= {name}'] += 1
    OUTCOMES[interface]['= examples'] += 1
    for codes, start in expect.known_bugs:
        if code in codes and message.startswith(start):
            OUTCOMES[interface][f'= known bug: {start}'] += 1


# --- requests: a well-formed small problem, then at most one defect ----------------------

class Expect:
    """What a request must get: ``codes`` and a message starting with one of ``fields``
    (empty: no field check). ``None`` codes: a well-formed request (success or a solver
    failure)."""

    def __init__(self, label, codes=None, fields=()):
        self.label = label
        self.codes = None if codes is None else frozenset(codes)
        self.fields = tuple(fields)
        self.defect = None          # the name in DEFECTS, set by plan_case
        # (codes, message start) accepted because of a known bug (docs/RELIABILITY.md;
        # an xfail test pins each down).
        self.known_bugs = []


WELL_FORMED = Expect('well formed')


def joint_wp(q, **fields) -> Waypoint:
    return Waypoint(space=Waypoint.JOINT_SPACE, positions=[float(v) for v in q], **fields)


def task_wp(q, **fields) -> Waypoint:
    """A task-space waypoint at the tool pose of joint positions ``q`` (reachable)."""
    pose = ROBOT.tool_pose(np.asarray(q, dtype=float))
    x, y, z, w = pin.Quaternion(pose.rotation).coeffs()
    msg = Waypoint(space=Waypoint.TASK_SPACE, **fields)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, pose.translation)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = float(x), float(y), float(z), float(w)
    return msg


small = st.floats(-0.2, 0.2)


@st.composite
def well_formed_problem(draw, *, objectives=(0, 1, 2, 3), min_waypoints=2, max_waypoints=4):
    """A small well-formed TrajectoryProblem: 2…max_waypoints waypoints from near A to near
    B, each condition given or free, task-space waypoints at reachable poses, a modest
    payload, small solver options (k 2–3, 6–10 Gauss points, budget ≤ 2 s)."""
    msg = TrajectoryProblem(robot_id='ur10')
    msg.objective = draw(st.sampled_from(objectives))
    n = draw(st.integers(min_waypoints, max_waypoints))
    modes = [TrajectoryProblem.DURATION_FREE, TrajectoryProblem.DURATION_BOUNDED]
    if msg.objective != TrajectoryProblem.TIME:
        modes.append(TrajectoryProblem.DURATION_GIVEN)
    msg.duration_mode = draw(st.sampled_from(modes))
    per_sector = draw(st.floats(2.0, 3.5))
    if msg.duration_mode == TrajectoryProblem.DURATION_GIVEN:
        msg.duration_s = per_sector * (n - 1)
    elif msg.duration_mode == TrajectoryProblem.DURATION_BOUNDED:
        msg.duration_min_s = draw(st.floats(0.1, 1.0))
        msg.duration_max_s = 4.0 * (n - 1) + draw(st.floats(0.0, 3.0))
    ends = [A + np.array(draw(st.lists(small, min_size=6, max_size=6))),
            B + np.array(draw(st.lists(small, min_size=6, max_size=6)))]
    waypoints = []
    for i in range(n):
        alpha = i / (n - 1)
        q = np.clip((1 - alpha) * ends[0] + alpha * ends[1], LOW + 0.01, HIGH - 0.01)
        interior = 0 < i < n - 1
        if draw(st.integers(0, 4)) == 0:        # task space, at rest or free derivatives
            free = interior and draw(st.booleans())
            waypoints.append(task_wp(q, velocity_free=free, acceleration_free=free))
            continue
        wp = joint_wp(q)
        if interior:
            wp.position_free = draw(st.booleans())
            if wp.position_free and draw(st.booleans()):
                wp.positions = []                     # no guess: interpolated
            wp.velocity_free = draw(st.booleans())
            if not wp.velocity_free and draw(st.booleans()):
                wp.velocities = [float(v) for v in 0.2 * ROBOT.limits.velocity *
                                 np.array(draw(st.lists(st.floats(-1, 1), min_size=6,
                                                        max_size=6)))]
            wp.acceleration_free = draw(st.booleans())
            if draw(st.booleans()):
                wp.time_given = True
                wp.time_s = per_sector * i * draw(st.floats(0.9, 1.1))
        waypoints.append(wp)
    msg.waypoints = waypoints
    if draw(st.booleans()):
        msg.payload.mass = draw(st.floats(0.1, 10.0))
        msg.payload.center_of_mass.z = draw(st.floats(0.0, 0.1))
        msg.payload.ixx, msg.payload.iyy, msg.payload.izz = (
            draw(st.floats(0.0, 0.05)) for _ in range(3))
    options = msg.options
    options.interior_control_points = draw(st.integers(2, 3))
    options.quadrature_points = draw(st.integers(6, 10))
    options.time_budget_s = draw(st.floats(0.3, 2.0))
    options.sample_period_s = draw(st.sampled_from([0.0, 0.02, 0.05, 0.1]))
    options.skip_baseline = draw(st.booleans())
    options.compute_duration_slope = draw(st.booleans())
    return msg


def _bad_float(draw, *, allow_zero=True, negative=True):
    choices = [math.nan, math.inf, -math.inf]
    if allow_zero:
        choices.append(0.0)
    if negative:
        choices.append(-draw(st.floats(1e-300, 1e300)))
    return draw(st.sampled_from(choices))


def _identifiers():
    return st.text(st.characters(codec='utf-8'), max_size=24)


def _wp(draw, msg, *, interior=None):
    """A waypoint index (interior only / ends only when asked)."""
    n = len(msg.waypoints)
    if interior is True:
        return draw(st.integers(1, n - 2))
    if interior is False:
        return draw(st.sampled_from([0, n - 1]))
    return draw(st.integers(0, n - 1))


def _make_joint(msg, i):
    """Waypoint i as a joint-space waypoint with given position (its pose's joints)."""
    wp = msg.waypoints[i]
    if wp.space != Waypoint.JOINT_SPACE or wp.position_free or not len(wp.positions):
        q = A if i == 0 else B
        msg.waypoints[i] = joint_wp(q, velocity_free=wp.velocity_free and 0 < i,
                                    acceleration_free=wp.acceleration_free and 0 < i)
    return msg.waypoints[i]


def _field(i, name):
    return f'problem.waypoints[{i}].{name}'


# Each defect: (name, applicable(msg) -> bool, apply(draw, msg) -> Expect).
def d_robot_id(draw, msg):
    robot_id = draw(_identifiers().filter(lambda s: s.split('\x00')[0] != 'ur10'))
    msg.robot_id = robot_id
    return Expect('unknown robot id', {UNKNOWN}, ['problem.robot_id'])


def d_positions_length(draw, msg):
    i = _wp(draw, msg)
    wp = _make_joint(msg, i)
    size = draw(st.sampled_from([0, 1, 5, 7, 12]))
    wp.positions = [0.1] * size
    return Expect('wrong length positions', {INVALID}, [_field(i, 'positions')])


def d_positions_nan(draw, msg):
    i = _wp(draw, msg)
    wp = _make_joint(msg, i)
    q = list(wp.positions)
    q[draw(st.integers(0, 5))] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    wp.positions = q
    return Expect('NaN/inf position', {INVALID}, [_field(i, 'positions')])


def d_positions_out_of_limits(draw, msg):
    i = _wp(draw, msg)
    wp = _make_joint(msg, i)
    q = list(wp.positions)
    q[draw(st.integers(0, 5))] = draw(st.sampled_from([-1, 1])) * draw(st.floats(3.1417, 1e6))
    wp.positions = q
    return Expect('out-of-limit position', {INVALID}, [_field(i, 'positions')])


def d_velocities(draw, msg):
    i = _wp(draw, msg)
    wp = _make_joint(msg, i)
    wp.velocity_free = False
    kind = draw(st.sampled_from(['length', 'nan', 'limit']))
    if kind == 'length':
        wp.velocities = [0.0] * draw(st.sampled_from([1, 5, 7]))
    else:
        v = [0.0] * 6
        j = draw(st.integers(0, 5))
        v[j] = draw(st.sampled_from([math.nan, math.inf])) if kind == 'nan' else \
            draw(st.sampled_from([-1, 1])) * ROBOT.limits.velocity[j] * draw(st.floats(1.01, 1e6))
        wp.velocities = v
    return Expect(f'velocities ({kind})', {INVALID}, [_field(i, 'velocit')])


def d_accelerations(draw, msg):
    i = _wp(draw, msg)
    wp = _make_joint(msg, i)
    wp.acceleration_free = False
    kind = draw(st.sampled_from(['length', 'nan', 'limit']))
    if kind == 'length':
        wp.accelerations = [0.0] * draw(st.sampled_from([1, 5, 7]))
    else:
        a = [0.0] * 6
        j = draw(st.integers(0, 5))
        a[j] = draw(st.sampled_from([math.nan, -math.inf])) if kind == 'nan' else \
            draw(st.sampled_from([-1, 1])) * ROBOT.limits.acceleration[j] * \
            draw(st.floats(1.01, 1e6))
        wp.accelerations = a
    return Expect(f'accelerations ({kind})', {INVALID}, [_field(i, 'acceleration')])


def d_too_few_waypoints(draw, msg):
    msg.waypoints = msg.waypoints[:draw(st.integers(0, 1))]
    return Expect('fewer than 2 waypoints', {INVALID}, ['problem.waypoints:'])


def d_duration_given(draw, msg):
    msg.objective = draw(st.sampled_from([0, 1, 2]))
    msg.duration_mode = TrajectoryProblem.DURATION_GIVEN
    msg.duration_s = _bad_float(draw)
    return Expect('bad duration_s', {INVALID}, ['problem.duration_s'])


def d_duration_bounds(draw, msg):
    msg.duration_mode = TrajectoryProblem.DURATION_BOUNDED
    msg.duration_min_s, msg.duration_max_s = 0.5, 20.0
    which = draw(st.sampled_from(['duration_min_s', 'duration_max_s', 'order']))
    if which == 'order':
        msg.duration_min_s, msg.duration_max_s = 30.0, draw(st.floats(0.01, 29.0))
        # The core's name for duration_min_s (docs/RELIABILITY.md, field names).
        return Expect('bounds min > max', {INVALID},
                      ['problem.duration_min_s', 'problem.duration.minimum'])
    setattr(msg, which, _bad_float(draw))
    return Expect(f'bad {which}', {INVALID}, [f'problem.{which}'])


def d_duration_huge(draw, msg):
    msg.objective = draw(st.sampled_from([0, 1, 2]))
    msg.duration_mode = TrajectoryProblem.DURATION_GIVEN
    msg.duration_s = draw(st.floats(1e5, 1e300))
    for wp in msg.waypoints:
        wp.time_given = False
    msg.options.sample_period_s = 0.0
    return Expect('huge duration_s', {INVALID},
                  ['problem.options.sample_period_s', 'problem.duration_s'])


def d_duration_tiny(draw, msg):
    msg.objective = draw(st.sampled_from([0, 1, 2]))
    msg.duration_mode = TrajectoryProblem.DURATION_GIVEN
    msg.duration_s = draw(st.floats(1e-300, 1e-3))
    msg.waypoints = [joint_wp(A), joint_wp(B)]
    return Expect('tiny duration_s', {INFEASIBLE}, ['infeasible: sector 0'])


def d_objective(draw, msg):
    if draw(st.booleans()):
        msg.objective = draw(st.integers(4, 255))
        return Expect('unknown objective', {INVALID}, ['problem.objective'])
    msg.objective = TrajectoryProblem.TIME
    msg.duration_mode, msg.duration_s = TrajectoryProblem.DURATION_GIVEN, 3.0 * len(msg.waypoints)
    for wp in msg.waypoints:
        wp.time_given = False
    return Expect('TIME with a given duration', {INVALID}, ['problem.objective'])


def d_duration_mode(draw, msg):
    msg.duration_mode = draw(st.integers(3, 255))
    return Expect('unknown duration_mode', {INVALID}, ['problem.duration_mode'])


def d_space(draw, msg):
    i = _wp(draw, msg)
    msg.waypoints[i].space = draw(st.integers(2, 255))
    return Expect('unknown space', {INVALID}, [_field(i, 'space')])


def d_task_contradictions(draw, msg):
    i = _wp(draw, msg)
    q = B if i else A
    kind = draw(st.sampled_from(['position_free', 'joint values', 'accel without twist']))
    if kind == 'position_free':
        msg.waypoints[i] = task_wp(q, position_free=True)
        return Expect('task space, position_free', {INVALID}, [_field(i, 'position_free')])
    if kind == 'joint values':
        wp = task_wp(q)
        setattr(wp, draw(st.sampled_from(['positions', 'velocities', 'accelerations'])),
                [0.0] * draw(st.integers(1, 6)))
        msg.waypoints[i] = wp
        return Expect('task space with joint values', {INVALID}, [_field(i, 'positions')])
    msg.waypoints[i] = task_wp(q, velocity_free=True, acceleration_free=False)
    return Expect('accel given with twist free', {INVALID}, [_field(i, 'accel')])


def d_pose(draw, msg):
    i = _wp(draw, msg)
    wp = task_wp(B if i else A)
    kind = draw(st.sampled_from(['non-unit quaternion', 'NaN pose', 'unreachable']))
    o, p = wp.pose.orientation, wp.pose.position
    if kind == 'non-unit quaternion':
        quaternion = draw(st.lists(st.floats(-3, 3), min_size=4, max_size=4).filter(
            lambda c: abs(np.linalg.norm(c) - 1.0) > 1e-4))
        o.x, o.y, o.z, o.w = quaternion
        code = INVALID
    elif kind == 'NaN pose':
        setattr(draw(st.sampled_from([o, p])), draw(st.sampled_from('xyz')),
                draw(st.sampled_from([math.nan, math.inf])))
        code = INVALID
    else:
        p.x = draw(st.floats(3.0, 1e6))
        code = INFEASIBLE
    msg.waypoints[i] = wp
    return Expect(kind, {code}, [_field(i, 'pose')])


def d_twist(draw, msg):
    i = _wp(draw, msg)
    wp = task_wp(B if i else A)
    name = draw(st.sampled_from(['twist', 'accel']))
    part = getattr(getattr(wp, name), draw(st.sampled_from(['linear', 'angular'])))
    setattr(part, draw(st.sampled_from('xyz')), draw(st.sampled_from([math.nan, -math.inf])))
    msg.waypoints[i] = wp
    return Expect(f'NaN {name}', {INVALID}, [_field(i, name)])


def d_time_at_ends(draw, msg):
    i = _wp(draw, msg, interior=False)
    msg.waypoints[i].time_given = True
    msg.waypoints[i].time_s = draw(st.floats(0.0, 10.0))
    return Expect('time_given at the first/last waypoint', {INVALID}, [_field(i, 'time')])


def d_time_bad(draw, msg):
    i = _wp(draw, msg, interior=True)
    msg.waypoints[i].time_given = True
    msg.waypoints[i].time_s = _bad_float(draw)
    return Expect('bad interior time_s', {INVALID}, [_field(i, 'time')])


def d_time_order(draw, msg):
    msg.duration_mode = TrajectoryProblem.DURATION_FREE
    for wp, t in zip(msg.waypoints[1:3], (3.0, draw(st.floats(0.1, 3.0)))):
        wp.time_given, wp.time_s = True, t
    return Expect('decreasing passing times', {INVALID}, ['problem.waypoints:'])


def d_time_after_end(draw, msg):
    msg.objective = draw(st.sampled_from([0, 1, 2]))
    msg.duration_mode, msg.duration_s = TrajectoryProblem.DURATION_GIVEN, 4.0
    for wp in msg.waypoints:
        wp.time_given = False
    i = _wp(draw, msg, interior=True)
    msg.waypoints[i].time_given = True
    msg.waypoints[i].time_s = draw(st.floats(4.0, 100.0))
    return Expect('passing time after the end', {INVALID},
                  ['problem.duration_s', 'problem.duration.value'])


def d_end_free(draw, msg):
    i = _wp(draw, msg, interior=False)
    wp = _make_joint(msg, i)
    wp.position_free = True
    return Expect('first/last position free', {INVALID}, [_field(i, 'position')])


def d_payload(draw, msg):
    payload = msg.payload
    payload.mass = 1.0
    kind = draw(st.sampled_from(['mass', 'center_of_mass', 'indefinite inertia',
                                 'NaN inertia']))
    if kind == 'mass':
        payload.mass = _bad_float(draw, allow_zero=False)
        return Expect('bad payload mass', {INVALID}, ['problem.payload.mass'])
    if kind == 'center_of_mass':
        setattr(payload.center_of_mass, draw(st.sampled_from('xyz')),
                draw(st.sampled_from([math.nan, math.inf])))
        return Expect('bad payload COM', {INVALID}, ['problem.payload.center_of_mass'])
    if kind == 'indefinite inertia':
        payload.ixx, payload.iyy, payload.izz = 0.01, 0.01, 0.01
        if draw(st.booleans()):
            setattr(payload, draw(st.sampled_from(['ixx', 'iyy', 'izz'])),
                    -draw(st.floats(1e-3, 1e9)))
        else:
            setattr(payload, draw(st.sampled_from(['ixy', 'ixz', 'iyz'])),
                    draw(st.sampled_from([-1, 1])) * draw(st.floats(0.011, 1e9)))
        return Expect('indefinite payload inertia', {INVALID}, ['problem.payload.inertia'])
    setattr(payload, draw(st.sampled_from(['ixx', 'ixy', 'izz'])),
            draw(st.sampled_from([math.nan, math.inf])))
    return Expect('NaN payload inertia', {INVALID}, ['problem.payload.inertia'])


def d_payload_absurd(draw, msg):
    msg.payload.mass = draw(st.floats(1e7, 1e300))
    msg.options.time_budget_s = 0.5             # it may run to the end of its budget
    # Well formed, physically hopeless: a solver status (see docs: no static check yet).
    return Expect('absurd payload mass', SOLVER_FAILURES, STATUS_PREFIXES)


def d_options(draw, msg):
    options = msg.options
    name = draw(st.sampled_from(['interior_control_points', 'quadrature_points', 'starts',
                                 'solver', 'knot_placement', 'time_budget_s',
                                 'sample_period_s', 'smoothing_w']))
    if name == 'interior_control_points':
        options.interior_control_points = draw(st.integers(65, 2 ** 32 - 1))
    elif name == 'quadrature_points':
        options.quadrature_points = draw(st.sampled_from([1, 201, 10 ** 6, 2 ** 32 - 1]))
    elif name == 'starts':
        options.starts = draw(st.integers(65, 2 ** 32 - 1))
    elif name in ('solver', 'knot_placement'):
        known = ('sqp', 'slsqp', 'chebyshev-lobatto', 'uniform')
        setattr(options, name, draw(st.text(st.characters(min_codepoint=32, max_codepoint=126),
                                            min_size=1).filter(lambda s: s not in known)))
    else:
        setattr(options, name, _bad_float(draw, allow_zero=False))
    return Expect(f'bad options.{name}', {INVALID}, [f'problem.options.{name}'])


def d_sample_count(draw, msg):
    """Huge sample counts, for a given duration (a free one: the xfail test below). Not
    for cost-model tasks: their duration is free, and a free-time solve would return
    them all."""
    msg.objective = draw(st.sampled_from([0, 1, 2]))
    msg.duration_mode = TrajectoryProblem.DURATION_GIVEN
    msg.duration_s = 3.0 * len(msg.waypoints)
    for wp in msg.waypoints:
        wp.time_given = False
    msg.options.sample_period_s = draw(st.floats(1e-300, 1e-5))
    return Expect('huge sample count', {INVALID}, ['problem.options.sample_period_s'])


def d_warm_start(draw, msg):
    options = msg.options
    sectors = len(msg.waypoints) - 1
    k = draw(st.integers(1, 4))
    options.warm_start_interior_control_points = k
    good_coordinates = [float(v) for v in np.tile(A, sectors * (k + 6))]
    kind = draw(st.sampled_from(['durations', 'coordinates']))
    if kind == 'durations':
        options.warm_start_spline_coordinates = good_coordinates
        if draw(st.booleans()):
            options.warm_start_sector_durations_s = [1.0] * draw(
                st.sampled_from([0, sectors + 1, sectors + 5]))
        else:
            durations = [1.0] * sectors
            durations[draw(st.integers(0, sectors - 1))] = _bad_float(draw)
            options.warm_start_sector_durations_s = durations
        return Expect('bad warm-start durations', {INVALID},
                      ['problem.options.warm_start_sector_durations_s'])
    options.warm_start_sector_durations_s = [1.0] * sectors
    if draw(st.booleans()):
        options.warm_start_spline_coordinates = good_coordinates[:-draw(st.integers(1, 6))]
    else:
        good_coordinates[draw(st.integers(0, len(good_coordinates) - 1))] = math.nan
        options.warm_start_spline_coordinates = good_coordinates
    return Expect('bad warm-start coordinates', {INVALID},
                  ['problem.options.warm_start_spline_coordinates'])


def d_warm_start_garbage(draw, msg):
    """A warm start of the right shape with arbitrary finite values: well formed."""
    options = msg.options
    sectors = len(msg.waypoints) - 1
    k = draw(st.integers(1, 4))
    options.warm_start_interior_control_points = k
    size = sectors * (k + 6) * 6
    options.warm_start_spline_coordinates = draw(st.lists(st.floats(-10, 10), min_size=size,
                                                          max_size=size))
    options.warm_start_sector_durations_s = draw(st.lists(
        st.floats(0.01, 100.0), min_size=sectors, max_size=sectors))
    return Expect('garbage warm start of the right shape')


# name: (apply, fewest waypoints it needs)
DEFECTS = {
    'robot_id': (d_robot_id, 2), 'positions length': (d_positions_length, 2),
    'positions NaN': (d_positions_nan, 2), 'positions limits': (d_positions_out_of_limits, 2),
    'velocities': (d_velocities, 2), 'accelerations': (d_accelerations, 2),
    'few waypoints': (d_too_few_waypoints, 2), 'duration_s': (d_duration_given, 2),
    'duration bounds': (d_duration_bounds, 2), 'huge duration': (d_duration_huge, 2),
    'tiny duration': (d_duration_tiny, 2), 'objective': (d_objective, 2),
    'duration_mode': (d_duration_mode, 2), 'space': (d_space, 2),
    'task-space flags': (d_task_contradictions, 2), 'pose': (d_pose, 2),
    'twist/accel': (d_twist, 2), 'time at ends': (d_time_at_ends, 2),
    'interior time': (d_time_bad, 3), 'time order': (d_time_order, 4),
    'time after end': (d_time_after_end, 3), 'end free': (d_end_free, 2),
    'payload': (d_payload, 2), 'absurd payload': (d_payload_absurd, 2),
    'options': (d_options, 2), 'sample count': (d_sample_count, 2),
    'warm start': (d_warm_start, 2), 'warm start garbage': (d_warm_start_garbage, 2),
}
# Defects of the duration fields, which a cost-model task ignores.
DURATION_DEFECTS = {'duration_s', 'duration bounds', 'huge duration', 'duration_mode',
                    'time after end'}
# ... and the output sample period, which a build sets itself (two samples per solve).
IGNORED_BY_TASKS = DURATION_DEFECTS | {'sample count'}
# Defects found only by solving (slow in a cost-model build: five solves).
TASK_EXCLUDED = {'absurd payload', 'tiny duration', 'warm start garbage'}
TASK_DEFECTS = [name for name in DEFECTS if name not in TASK_EXCLUDED]


def examples(classes, *, quick_every=1, quick_per_class=1, quick_well_formed=2):
    """(defect classes, examples per class, well-formed examples) of one interface: in the
    long run every class and EXAMPLES in all (well-formed requests weighing three
    classes); in make test every ``quick_every``-th class."""
    classes = list(classes)
    if LONG:
        per_class = max(2, math.ceil(EXAMPLES / (len(classes) + 3)))
        return classes, per_class, 3 * per_class
    return classes[::quick_every], quick_per_class, quick_well_formed


def property_settings(examples: int):
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    print_blob=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much,
                                           HealthCheck.function_scoped_fixture])


@st.composite
def plan_case(draw, defect=None, *, objectives=(0, 1, 2, 3), max_waypoints=4):
    """(problem message, Expect): a well-formed problem with the defect ``defect`` (a
    DEFECTS name), or none."""
    fewest = DEFECTS[defect][1] if defect else 2
    msg = draw(well_formed_problem(objectives=objectives, min_waypoints=fewest,
                                   max_waypoints=max(max_waypoints, fewest)))
    if defect is None:
        return msg, WELL_FORMED
    expect = DEFECTS[defect][0](draw, msg)
    expect.defect = defect
    return msg, expect


# --- checks ------------------------------------------------------------------------------

def check_answer(expect: Expect, success, code, message, *, solver_failure_prefixes=STATUS_PREFIXES):
    """The properties every answer has, and the ones its defect demands."""
    assert 'Traceback' not in message and 'File "' not in message, message
    if any(code in codes and message.startswith(start) for codes, start in expect.known_bugs):
        return
    assert code != ErrorCode.INTERNAL, f'{expect.label}: INTERNAL: {message}'
    assert success == (code == OK), (success, code, message)
    if not success:
        assert message.strip(), f'{expect.label}: failure without a message'
    if expect.codes is None:
        assert code == OK or code in SOLVER_FAILURES, \
            f'{expect.label}: a well-formed request got {CODE_NAMES.get(code)}: {message}'
        if code != OK:
            assert message.startswith(solver_failure_prefixes), message
        return
    assert code in expect.codes, (f'{expect.label}: expected '
                                  f'{[CODE_NAMES[c] for c in expect.codes]}, got '
                                  f'{CODE_NAMES.get(code)}: {message}')
    if expect.fields and code != OK:
        assert message.startswith(expect.fields), \
            f'{expect.label}: the message does not start with {expect.fields}: {message}'


def seconds(duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def check_plan(plan, msg: TrajectoryProblem):
    """A successful plan: the node's own limit report, and an independent look at the
    returned samples (positions, velocities, accelerations, torques against the robot's
    limits; times; the given end positions and duration)."""
    report = plan.constraints
    ratios = (report.max_torque_ratio, report.max_velocity_ratio,
              report.max_acceleration_ratio, report.max_position_ratio)
    assert all(math.isfinite(r) for r in ratios), ratios
    assert max(ratios) <= 1.0 + LIMIT_TOLERANCE, ratios
    assert math.isfinite(plan.cost) and plan.duration_s > 0
    points = plan.trajectory.points
    assert len(points) >= 2
    t = np.array([seconds(p.time_from_start) for p in points])
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    assert t[-1] == pytest.approx(plan.duration_s, abs=1e-6)
    q, qd, qdd, tau = (np.array([getattr(p, name) for p in points])
                       for name in ('positions', 'velocities', 'accelerations', 'effort'))
    for values in (q, qd, qdd, tau):
        assert values.shape == (len(points), 6) and np.all(np.isfinite(values))
    limits = ROBOT.limits
    # Samples are not the node's dense grid: a little slack against interpolation; the
    # position ratio's tolerance is relative to the half range.
    slack = LIMIT_TOLERANCE * (HIGH - LOW) / 2 + 1e-6
    assert np.all(q >= LOW - slack) and np.all(q <= HIGH + slack)
    assert np.max(np.abs(qd) / limits.velocity) <= 1.0 + 1e-2
    assert np.max(np.abs(qdd) / limits.acceleration) <= 1.0 + 1e-2
    assert np.max(np.abs(tau) / limits.torque) <= 1.0 + 1e-2
    if msg.duration_mode == TrajectoryProblem.DURATION_GIVEN:
        assert plan.duration_s == pytest.approx(msg.duration_s, rel=1e-9)
    elif msg.duration_mode == TrajectoryProblem.DURATION_BOUNDED:
        assert msg.duration_min_s - 1e-6 <= plan.duration_s <= msg.duration_max_s + 1e-6
    for index, point in ((0, 0), (-1, -1)):
        wp = msg.waypoints[index]
        if wp.space == Waypoint.JOINT_SPACE:
            np.testing.assert_allclose(q[point], wp.positions, atol=1e-6)


GOOD = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT,
                         duration_mode=TrajectoryProblem.DURATION_GIVEN, duration_s=2.0,
                         waypoints=[joint_wp(A), joint_wp(B)])
GOOD.options.interior_control_points = 3
GOOD.options.quadrature_points = 8
GOOD.options.skip_baseline = True


def wait(executor, future, timeout_s, what):
    spin_until_done(executor, future, timeout_s)
    assert future.done(), f'{what}: no answer within {timeout_s:g} s (a hang)'
    return future.result()


# --- 1. property-based bad input: trajectory_service -------------------------------------

@pytest.fixture(scope='module')
def planner():
    def make(context):
        return TrajectoryServiceNode(
            context=context, namespace='/rel_planner',
            parameter_overrides=[Parameter('time_budget_s', value=2.0),
                                 Parameter('sample_period_s', value=0.05)])
    with ros_session(make) as (executor, client_node, (node,)):
        service = client_node.create_client(PlanTrajectory, '/rel_planner/plan_trajectory')
        action = ActionClient(client_node, PlanTrajectoryAction, '/rel_planner/plan_trajectory')
        assert service.wait_for_service(timeout_sec=20)
        assert action.wait_for_server(timeout_sec=20)
        yield executor, service, action, node
        action.destroy()


def plan_service(planner, msg, timeout_s=HANG_S):
    executor, service, _, _ = planner
    return wait(executor, service.call_async(PlanTrajectory.Request(problem=msg)), timeout_s,
                'PlanTrajectory service')


def plan_action(planner, msg, timeout_s=HANG_S, feedback=None):
    executor, _, action, _ = planner
    sent = action.send_goal_async(PlanTrajectoryAction.Goal(problem=msg),
                                  feedback_callback=feedback)
    handle = wait(executor, sent, 20.0, 'PlanTrajectory goal')
    assert handle.accepted
    return handle, wait(executor, handle.get_result_async(), timeout_s,
                        'PlanTrajectory result')


def still_healthy(planner):
    node = planner[3]
    response = plan_service(planner, GOOD)
    assert response.success, response.message
    assert node._pending == 0, 'the pending-request count leaked'


@pytest.fixture
def healthy_after(planner):
    """After each property test (every example of a defect class): a good request is
    still planned (make test: after the action's classes and the well-formed requests
    only). After each example the pending count is checked: cheaper."""
    yield
    still_healthy(planner)


@pytest.fixture
def healthy_after_long(planner):
    yield
    if LONG:
        still_healthy(planner)


SERVICE_CLASSES, SERVICE_PER_CLASS, SERVICE_WELL_FORMED = examples(DEFECTS)
# The action shares the service's validation and planning; make test samples its classes.
ACTION_CLASSES, ACTION_PER_CLASS, ACTION_WELL_FORMED = examples(DEFECTS, quick_every=4,
                                                                 quick_well_formed=1)


def _plan_service_example(planner, msg, expect):
    started = time.monotonic()
    response = plan_service(planner, msg)
    elapsed = time.monotonic() - started
    record('PlanTrajectory service', expect, response.error_code.value, response.message)
    check_answer(expect, response.success, response.error_code.value, response.message)
    if response.success:
        check_plan(response.plan, msg)
    budget = msg.options.time_budget_s if 0 < msg.options.time_budget_s < 2.0 else 2.0
    assert elapsed < budget + 10.0, f'{elapsed:.1f} s for a budget of {budget:g} s'
    assert planner[3]._pending == 0, 'the pending-request count leaked'


def _plan_action_example(planner, msg, expect):
    handle, answer = plan_action(planner, msg)
    result = answer.result
    record('PlanTrajectory action', expect, result.error_code.value, result.message)
    check_answer(expect, result.success, result.error_code.value, result.message)
    assert answer.status == (GoalStatus.STATUS_SUCCEEDED if result.success else
                             GoalStatus.STATUS_ABORTED)
    if result.success:
        check_plan(result.plan, msg)
    assert planner[3]._pending == 0, 'the pending-request count leaked'


@pytest.mark.parametrize('defect', SERVICE_CLASSES)
@property_settings(SERVICE_PER_CLASS)
@given(data=st.data())
def test_plan_service_answers_a_defect_with_its_code_and_field(planner, healthy_after_long,
                                                                defect,
                                                                data):
    _plan_service_example(planner, *data.draw(plan_case(defect), label='case'))


@property_settings(SERVICE_WELL_FORMED)
@given(case=plan_case())
def test_plan_service_plans_a_well_formed_request_within_the_limits(planner, healthy_after,
                                                                    case):
    _plan_service_example(planner, *case)


@pytest.mark.parametrize('defect', ACTION_CLASSES)
@property_settings(ACTION_PER_CLASS)
@given(data=st.data())
def test_plan_action_answers_a_defect_with_its_code_and_field(planner, healthy_after, defect,
                                                               data):
    _plan_action_example(planner, *data.draw(plan_case(defect), label='case'))


@property_settings(ACTION_WELL_FORMED)
@given(case=plan_case())
def test_plan_action_plans_a_well_formed_goal_within_the_limits(planner, case):
    _plan_action_example(planner, *case)


# --- 1. property-based bad input: cost_model ---------------------------------------------

@pytest.fixture(scope='module')
def builder(tmp_path_factory):
    cache = tmp_path_factory.mktemp('reliability_cache') / 'models.sqlite'

    def worker(context):
        return TrajectoryServiceNode(context=context, namespace='/rel_worker',
                                     parameter_overrides=[Parameter('time_budget_s', value=2.0),
                                                          Parameter('sample_period_s', value=0.05)])

    def cost_model(context):
        return CostModelNode(context=context, namespace='/rel_cm', parameter_overrides=[
            Parameter('cache_path', value=str(cache)),
            Parameter('workers', value=['/rel_worker/plan_trajectory']),
            Parameter('solve_timeout_s', value=30.0)])
    with ros_session(worker, cost_model) as (executor, client_node, (worker_node, node)):
        build = ActionClient(client_node, BuildCostModel, '/rel_cm/build_cost_model')
        get = client_node.create_client(GetCostModel, '/rel_cm/get_cost_model')
        assert build.wait_for_server(timeout_sec=20)
        assert get.wait_for_service(timeout_sec=20)
        yield executor, build, get, node, worker_node
        build.destroy()


def build_goal(builder, goal, timeout_s=120.0, feedback=None):
    executor, build, _, _, _ = builder
    sent = build.send_goal_async(goal, feedback_callback=feedback)
    handle = wait(executor, sent, 20.0, 'BuildCostModel goal')
    assert handle.accepted
    return handle, wait(executor, handle.get_result_async(), timeout_s, 'BuildCostModel result')


def get_model(builder, request):
    executor, _, get, _, _ = builder
    return wait(executor, get.call_async(request), HANG_S, 'GetCostModel')


def check_model(model):
    """A built model: T1 … T4 and up to three samples between them, spanning [t_min_s,
    t_max_s], T2 < T3 < T4, t_opt_s at the cheapest, a finite fit. (T1 is not always below
    T2: within a budget of 1 s the minimum-time solve may stop above the minimum;
    docs/RELIABILITY.md.)"""
    times, costs = list(model.sample_times_s), list(model.sample_costs)
    assert 4 <= len(times) <= 4 + build.MAX_INTERMEDIATE
    assert len(costs) == len(times) == len(model.sample_slopes)
    assert min(times) == pytest.approx(model.t_min_s)
    assert max(times) == pytest.approx(model.t_max_s) == pytest.approx(times[3])
    assert times[1] < times[2] < times[3]
    assert model.t_opt_s == pytest.approx(times[int(np.argmin(costs))])
    assert all(math.isfinite(c) for c in list(model.coefficients) + costs)
    assert math.isfinite(model.max_relative_error) and model.max_relative_error >= 0


_task_counter = iter(range(10 ** 9))


def g_t_max(draw, goal):
    goal.t_max_s = _bad_float(draw, allow_zero=False)
    return Expect('bad t_max_s', {INVALID}, ['t_max_s'])


def g_value_weight(draw, goal):
    goal.value_weight = _bad_float(draw, allow_zero=False) if draw(st.booleans()) else \
        draw(st.floats(1.0001, 1e300))
    return Expect('bad value_weight', {INVALID}, ['value_weight'])


def g_t_max_short(draw, goal):
    # Shorter than the minimum time of any of these tasks (about 1 s and more): refused
    # after the time-optimal solve, or that solve's own failure (a 1 s budget).
    goal.t_max_s = draw(st.floats(1e-6, 0.3))
    return Expect('t_max_s below the minimum time', {INFEASIBLE} | SOLVER_FAILURES,
                  ['t_max_s', 'build failed: minimum time (T1)'])


GOAL_DEFECTS = {'t_max_s': g_t_max, 'value_weight': g_value_weight,
                't_max_s short': g_t_max_short}


@st.composite
def build_case(draw, defect=None):
    """(BuildCostModel goal, Expect): a task with ``defect`` (of its problem, or of the
    goal's own fields), or none. A defect of the problem's duration fields is no defect,
    since a task's duration is ignored."""
    goal = BuildCostModel.Goal()
    goal.task_id = f'{next(_task_counter)}:{draw(_identifiers())}'.replace('\x00', '')
    goal.rebuild = draw(st.booleans())
    if defect in GOAL_DEFECTS:
        goal.problem = draw(well_formed_problem(objectives=(0, 1, 2), max_waypoints=3))
        expect = GOAL_DEFECTS[defect](draw, goal)
    else:
        goal.problem, expect = draw(plan_case(defect, objectives=(0, 1, 2), max_waypoints=3))
        if defect in IGNORED_BY_TASKS:
            expect = Expect(f'{expect.label} (ignored by a task)')
    # Five solves per build: cheap ones keep the run short.
    goal.problem.options.time_budget_s = min(goal.problem.options.time_budget_s, 1.0)
    return goal, expect


BUILD_FAILURE_PREFIXES = ('build failed: minimum time (T1)', 'build failed: free time (T2)',
                          'build failed: duration ')
BUILD_CLASSES, BUILD_PER_CLASS, BUILD_WELL_FORMED = examples(
    list(GOAL_DEFECTS) + TASK_DEFECTS, quick_well_formed=1)
if not LONG:    # five solves per good build: make test takes the classes refused early
    BUILD_CLASSES = ['t_max_s', 'value_weight', 't_max_s short', 'robot_id', 'positions NaN',
                     'pose', 'payload', 'warm start']


def _build_example(builder, goal, expect):
    _, _, _, node, worker = builder
    stored_before = len(node.cache)
    handle, answer = build_goal(builder, goal)
    result = answer.result
    record('BuildCostModel', expect, result.error_code.value, result.message)
    check_answer(expect, result.success, result.error_code.value, result.message,
                 solver_failure_prefixes=BUILD_FAILURE_PREFIXES)
    assert answer.status == (GoalStatus.STATUS_SUCCEEDED if result.success else
                             GoalStatus.STATUS_ABORTED)
    lookup = get_model(builder, GetCostModel.Request(task_id=goal.task_id))
    if result.success:
        check_model(result.model)
        assert len(node.cache) in (stored_before, stored_before + 1)
        stored = node.cache.get(result.model.key)
        np.testing.assert_array_equal(stored.coefficients, result.model.coefficients)
        if not result.from_cache:
            assert result.model.task_id == goal.task_id
            assert lookup.success and list(lookup.model.coefficients) == \
                list(result.model.coefficients)
    else:
        # Nothing half-built is cached: no new entry, nothing under this task id.
        assert len(node.cache) == stored_before
        assert lookup.error_code.value == NOT_BUILT, lookup.message
    assert worker._pending == 0, 'a worker solve outlived its build'


@pytest.mark.parametrize('defect', BUILD_CLASSES)
@property_settings(BUILD_PER_CLASS)
@given(data=st.data())
def test_build_cost_model_answers_a_defect_with_its_code_and_field(builder, defect, data):
    _build_example(builder, *data.draw(build_case(defect), label='case'))


@property_settings(BUILD_WELL_FORMED)
@given(case=build_case())
def test_build_cost_model_builds_a_well_formed_task(builder, case):
    _build_example(builder, *case)


KNOWN_TASK = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT,
                               waypoints=[joint_wp(A), joint_wp(A + 0.3)])
KNOWN_TASK.options.interior_control_points = 2
KNOWN_TASK.options.quadrature_points = 8


@pytest.fixture(scope='module')
def known_model(builder):
    _, answer = build_goal(builder, BuildCostModel.Goal(task_id='reliability-known',
                                                        problem=KNOWN_TASK, rebuild=True))
    assert answer.result.success, answer.result.message
    return answer.result.model


GET_CLASSES, GET_PER_CLASS, GET_WELL_FORMED = examples(
    TASK_DEFECTS + ['unknown task_id', 'known task_id'], quick_well_formed=3)


@st.composite
def get_case(draw, defect=None):
    """(GetCostModel request, Expect or None): None when the answer depends on what is
    cached (a well-formed task: SUCCESS if built, else NOT_BUILT)."""
    request = GetCostModel.Request()
    if defect == 'unknown task_id':
        request.task_id = draw(_identifiers().filter(
            lambda s: s.split('\x00')[0] != 'reliability-known'))
        return request, Expect('unknown task_id', {NOT_BUILT})
    if defect == 'known task_id':
        request.task_id = 'reliability-known'
        return request, Expect('known task_id', {OK})
    request.task_id = draw(st.sampled_from(['', 'reliability-known', 'another']))
    request.problem, expect = draw(plan_case(defect, objectives=(0, 1, 2, 3)))
    if len(request.problem.waypoints) == 0:            # no waypoints: by task_id
        known = request.task_id == 'reliability-known'
        return request, Expect(f'{expect.label}: by task_id', {OK if known else NOT_BUILT})
    if defect in IGNORED_BY_TASKS or defect is None:
        if request.problem.objective == TrajectoryProblem.TIME:
            return request, Expect(f'{expect.label}, TIME objective', {INVALID},
                                   ['problem.objective'])
        return request, None
    return request, expect


def _get_example(builder, known_model, request, expect, ask_known):
    node = builder[3]
    if expect is None:
        _, key = node._task(request.problem)
        built = node.cache.get(key) is not None
        expect = Expect('well-formed task ' + ('(built)' if built else '(never built)'),
                        {OK if built else NOT_BUILT})
    response = get_model(builder, request)
    record('GetCostModel', expect, response.error_code.value, response.message)
    check_answer(expect, response.success, response.error_code.value, response.message)
    if response.success:
        stored = node.cache.get(response.model.key)
        np.testing.assert_array_equal(stored.coefficients, response.model.coefficients)
    if ask_known:       # the known model stays there, by task and by problem
        for again in (GetCostModel.Request(task_id='reliability-known'),
                      GetCostModel.Request(problem=KNOWN_TASK)):
            response = get_model(builder, again)
            assert response.success and response.model.key == known_model.key


@pytest.mark.parametrize('defect', GET_CLASSES)
@property_settings(GET_PER_CLASS)
@given(data=st.data())
def test_get_cost_model_answers_a_defect_with_its_code_and_field(builder, known_model, defect,
                                                                  data):
    request, expect = data.draw(get_case(defect), label='case')
    _get_example(builder, known_model, request, expect, data.draw(st.booleans()))


@property_settings(GET_WELL_FORMED)
@given(case=get_case(), ask_known=st.booleans())
def test_get_cost_model_answers_a_well_formed_task(builder, known_model, case, ask_known):
    _get_example(builder, known_model, *case, ask_known)


# --- bugs found by the property tests, fixed (docs/RELIABILITY.md) -----------------------

def test_a_free_duration_with_a_tiny_sample_period_is_refused(planner):
    node = planner[3]
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT,
                            duration_mode=TrajectoryProblem.DURATION_FREE,
                            waypoints=[joint_wp(A), joint_wp(B)])
    msg.options.interior_control_points, msg.options.quadrature_points = 3, 8
    msg.options.skip_baseline = True
    # ≈ 1.3 s of motion: 256 000 samples here, 1.3e9 (and an out-of-memory node) at 1e-9.
    msg.options.sample_period_s = 5e-6
    response = plan_service(planner, msg)
    assert response.error_code.value == INVALID and \
        response.message.startswith('problem.options.sample_period_s'), \
        f'{response.message} with {len(response.plan.trajectory.points)} samples'


def test_bad_positions_beside_a_task_space_waypoint_name_the_positions(planner):
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT,
                            duration_mode=TrajectoryProblem.DURATION_FREE,
                            waypoints=[joint_wp([0.1]), task_wp(B)])
    response = plan_service(planner, msg)
    assert response.error_code.value == INVALID
    assert response.message.startswith('problem.waypoints[0].positions:'), response.message


def test_an_unusable_warm_start_is_no_internal_error(planner):
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT,
                            duration_mode=TrajectoryProblem.DURATION_FREE,
                            waypoints=[joint_wp(A), joint_wp(B)])
    msg.options.interior_control_points, msg.options.quadrature_points = 2, 6
    msg.options.time_budget_s = 1.0
    msg.options.warm_start_interior_control_points = 1
    msg.options.warm_start_spline_coordinates = [0.0] * 42     # 1 sector x 7 rows x 6
    msg.options.warm_start_sector_durations_s = [0.05]
    response = plan_service(planner, msg)
    # It was INTERNAL (a LinAlgError of the preconditioner's Cholesky factorization).
    assert response.success or response.error_code.value in SOLVER_FAILURES, response.message


def test_a_task_built_from_the_cache_is_found_by_its_task_id(builder, known_model):
    _, answer = build_goal(builder, BuildCostModel.Goal(task_id='same task, another id',
                                                        problem=KNOWN_TASK))
    assert answer.result.success and answer.result.from_cache
    assert answer.result.model.task_id == 'same task, another id'
    response = get_model(builder, GetCostModel.Request(task_id='same task, another id'))
    assert response.success, response.message
    assert response.model.key == answer.result.model.key
    assert response.model.task_id == 'same task, another id'


def test_a_long_t_max_is_built(builder):
    """A build asks its workers for two samples per solve: a long T4 no longer exceeds
    the output-sample limit (it failed NOT_CONVERGED)."""
    # 10^6 samples at the default period of 0.01 s; the limit is 2 x 10^5.
    _, answer = build_goal(builder, BuildCostModel.Goal(task_id='long t_max', problem=KNOWN_TASK,
                                                        t_max_s=1e4, rebuild=True))
    result = answer.result
    assert result.success, f'{CODE_NAMES[result.error_code.value]}: {result.message}'
    assert result.model.t_max_s == pytest.approx(1e4)


# --- requests in flight at once (the in-process node; figures in bench/reliability.py) ---

def _burst(executor, service, requests, timeout_s=60.0):
    """Send every request at once; (answers, seconds from the send to each answer), None
    for a request not answered within ``timeout_s``."""
    answered = {}
    started = time.monotonic()
    futures = [service.call_async(PlanTrajectory.Request(problem=r)) for r in requests]
    for i, future in enumerate(futures):
        future.add_done_callback(lambda f, i=i: answered.setdefault(i, time.monotonic()))
    deadline = time.monotonic() + timeout_s
    while len(answered) < len(futures) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return ([f.result() if f.done() else None for f in futures],
            [answered[i] - started if i in answered else None for i in range(len(futures))])


def _medium(seed):
    """A plan of some hundreds of milliseconds here."""
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.ENERGY_LOSS,
                            duration_mode=TrajectoryProblem.DURATION_GIVEN, duration_s=2.5,
                            waypoints=[joint_wp(A), joint_wp(B - 0.01 * seed)])
    msg.options.interior_control_points, msg.options.quadrature_points = 6, 30
    msg.options.skip_baseline = True
    return msg


def test_a_burst_beyond_max_pending_is_answered_in_full_and_the_excess_gets_busy_at_once():
    """30 requests at once, max_pending_requests = 4: none lost (rclpy's default request
    queue of 10 dropped the rest), 26 refused with BUSY within a second while the first
    four are still being planned (with the requests taken by executor threads only
    there were never more pending than threads), the four planned."""
    def make(context):
        return TrajectoryServiceNode(context=context, namespace='/rel_busy',
                                     parameter_overrides=[Parameter('max_pending_requests',
                                                                    value=4)])
    with ros_session(make) as (executor, client_node, (node,)):
        # A deep client queue too: 26 BUSY answers arrive at once.
        service = client_node.create_client(PlanTrajectory, '/rel_busy/plan_trajectory',
                                            qos_profile=REQUEST_QUEUE)
        assert service.wait_for_service(timeout_sec=20)
        answers, latencies = _burst(executor, service, [_medium(i) for i in range(30)])
        assert None not in answers, f'{answers.count(None)} of 30 requests never answered'
        codes = [a.error_code.value for a in answers]
        busy = [t for a, t in zip(answers, latencies) if a.error_code.value == BUSY]
        planned = [t for a, t in zip(answers, latencies) if a.error_code.value != BUSY]
        assert len(busy) == 26 and codes.count(OK) == 4, [CODE_NAMES[c] for c in codes]
        assert all('max_pending_requests' in a.message for a in answers
                   if a.error_code.value == BUSY)
        assert max(busy) < 1.0 and max(busy) < min(planned), (busy, planned)
        assert node._pending == 0
        assert wait(executor, service.call_async(PlanTrajectory.Request(problem=GOOD)), 30,
                    'after the burst').success


# Beyond hard_stop_s(budget) the solver pool ends the plan (trajectory.solver_process);
# passing the answer back and a loaded machine take the rest: beside a running make demo,
# the answer of the 20-waypoint case (a 38 s motion, its torques at every sample) came
# 1.6 s after the plan's end.
BUDGET_OVERRUN_S = 2.0


@pytest.mark.parametrize('waypoints, k, quadrature', [(3, 24, 120), (8, 5, 30), (20, 3, 8),
                                                      (2, 64, 200)])
def test_the_time_budget_holds(planner, waypoints, k, quadrature):
    """Also where one solver iteration, or the set-up, takes longer than the budget (the
    last two cases: in process they answered seconds late). Unbudgeted, the first and
    the third plan for longer than the bound, the last for minutes."""
    budget = 0.5
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.ENERGY_LOSS,
                            duration_mode=TrajectoryProblem.DURATION_FREE,
                            waypoints=[joint_wp(A if i % 2 == 0 else B)
                                       for i in range(waypoints)])
    msg.options.interior_control_points, msg.options.quadrature_points = k, quadrature
    msg.options.time_budget_s = budget
    msg.options.skip_baseline = True
    started = time.monotonic()
    response = plan_service(planner, msg)
    elapsed = time.monotonic() - started
    assert response.success or response.error_code.value == TIMEOUT, response.message
    bound = hard_stop_s(budget) + BUDGET_OVERRUN_S
    if response.success:
        assert response.plan.solve_time_s <= bound
    assert elapsed <= bound, f'{elapsed:.2f} s for a budget of {budget} s'


# --- 2. configuration files at start-up --------------------------------------------------

def _executable(name):
    path = shutil.which(name)
    if path is None:
        pytest.skip(f'{name} is not on PATH (source scripts/workspace.sh)')
    return path


def _ros_args(namespace, parameters):
    args = ['--ros-args', '-r', f'__ns:={namespace}']
    for name, value in parameters.items():
        if isinstance(value, (list, tuple)):
            value = '[' + ', '.join(f"'{v}'" for v in value) + ']'
        args += ['-p', f'{name}:={value}']
    return args


def _robot_files(tmp_path, edit_yaml=None, urdf_text=None):
    """A copy of the ur10 configuration in tmp_path, edited; returns the YAML path."""
    urdf = tmp_path / 'robot.urdf'
    urdf.write_text(urdf_text if urdf_text is not None else (CONFIG / 'ur10.urdf').read_text())
    config = yaml.safe_load((CONFIG / 'ur10.yaml').read_text())
    config['urdf'] = urdf.name
    if edit_yaml:
        edit_yaml(config)
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(config))
    return path


def _drop(section, key):
    def edit(config):
        del config[section][key]
    return edit


def _rename_joint(config):
    config['joints'][2] = 'forearm_joint'


def _short_limit(config):
    config['limits']['velocity'] = config['limits']['velocity'][:5]


CONFIG_CASES = {
    'broken URDF': (dict(urdf_text='<robot name="ur10"><link name="base"'), 'urdf'),
    'missing motor parameter': (dict(edit_yaml=_drop('motors', 'resistance')),
                                'motors.resistance'),
    'mismatched joint names': (dict(edit_yaml=_rename_joint), 'joints'),
    'joint count of a limit': (dict(edit_yaml=_short_limit), 'limits.velocity'),
    'missing URDF file': (dict(edit_yaml=lambda c: c.update(urdf='absent.urdf')), 'urdf'),
}


# A broken URDF, a missing motor parameter and mismatched joint names run in make test (for
# trajectory_service), the rest in the long run.
LONG_CONFIG_CASES = {'joint count of a limit', 'missing URDF file'}


def _start_and_wait(args, timeout_s=30.0):
    started = time.monotonic()
    try:
        done = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as error:
        pytest.fail(f'{args[0]} did not exit within {timeout_s:g} s: {error.stderr!r}')
    return done, time.monotonic() - started


@pytest.mark.parametrize('executable', ['trajectory_service', 'cost_model'])
@pytest.mark.parametrize('case', list(CONFIG_CASES))
def test_a_bad_robot_configuration_stops_the_node_naming_file_and_key(tmp_path, executable,
                                                                      case):
    if not LONG and (case in LONG_CONFIG_CASES or (executable == 'cost_model') !=
                     (case == 'missing motor parameter')):
        pytest.skip('the same loader for every case and both nodes: long run only')
    files, key = CONFIG_CASES[case]
    path = _robot_files(tmp_path, **files)
    parameters = {'robots': [str(path)]}
    if executable == 'cost_model':
        parameters['cache_path'] = str(tmp_path / 'models.sqlite')
    done, elapsed = _start_and_wait(
        [_executable(executable)] + _ros_args('/rel_config', parameters))
    output = done.stdout + done.stderr
    assert done.returncode == 1, output
    assert 'Traceback' not in output, output
    lines = [line for line in done.stderr.splitlines() if 'bad configuration' in line]
    assert len(lines) == 1, done.stderr
    assert f'{path}: {key}' in lines[0], lines[0]


@LONG_ONLY
def test_a_cache_file_of_another_kind_stops_cost_model_and_is_left_untouched(tmp_path):
    foreign = tmp_path / 'notes.sqlite'
    foreign.write_text('not a database\n')
    done, _ = _start_and_wait([_executable('cost_model')] + _ros_args(
        '/rel_config', {'cache_path': str(foreign)}))
    assert done.returncode == 1 and 'Traceback' not in done.stderr, done.stderr
    assert f'bad configuration: {foreign}: is not an SQLite database' in done.stderr
    assert foreign.read_text() == 'not a database\n'


@pytest.mark.parametrize('executable, parameter', [
    ('trajectory_service', 'interior_control_points:=0'),
    pytest.param('trajectory_service', 'time_budget_s:=-1.0', marks=LONG_ONLY),
    pytest.param('trajectory_service', 'sample_period_s:=0.0', marks=LONG_ONLY),
    pytest.param('trajectory_service', 'max_pending_requests:=0', marks=LONG_ONLY),
    pytest.param('trajectory_service', 'time_budget_s:=soon', marks=LONG_ONLY),
    pytest.param('trajectory_service', 'collision_margin_m:=2.0', marks=LONG_ONLY),
    pytest.param('trajectory_service', 'check_collisions:=maybe', marks=LONG_ONLY),
    pytest.param('cost_model', 'long_time_factor:=0.5', marks=LONG_ONLY),
    pytest.param('cost_model', 'value_weight:=2.0', marks=LONG_ONLY),
    ('cost_model', 'intermediate_samples:=4'),
    ('scheduler', 'build_timeout_s:=0.0'),
])
def test_a_bad_parameter_stops_the_node_naming_it(tmp_path, executable, parameter):
    args = [_executable(executable), '--ros-args', '-r', '__ns:=/rel_param', '-p', parameter]
    if executable == 'cost_model':
        args += ['-p', f'cache_path:={tmp_path / "models.sqlite"}']
    try:
        # About 1 s on an idle machine; once, on a fresh clone under load, more than 8 s.
        done = subprocess.run(args, capture_output=True, text=True, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail(f'{parameter}: the node started and kept running')
    assert done.returncode == 1, done.stderr[-300:]
    assert 'Traceback' not in done.stderr, done.stderr[-300:]
    lines = [line for line in done.stderr.splitlines() if 'bad configuration' in line]
    assert len(lines) == 1 and parameter.split(':=')[0] in lines[0], done.stderr


# --- 3. faults ---------------------------------------------------------------------------

class Process:
    """An installed node executable in its own namespace, its output in a file."""

    def __init__(self, name, namespace, parameters, log_dir: Path):
        self.log = log_dir / f'{name}{namespace.replace("/", "_")}.log'
        self._file = self.log.open('ab')
        self.process = subprocess.Popen(
            [_executable(name)] + _ros_args(namespace, parameters), stdout=self._file,
            stderr=subprocess.STDOUT, start_new_session=True)
        self.pid = self.process.pid

    def cpu_s(self) -> float:
        """User + system CPU time so far of the process and its live descendants (a
        trajectory_service plans in solver child processes), from /proc."""
        stats = {}
        for entry in Path('/proc').iterdir():
            if entry.name.isdigit():
                try:
                    fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
                except OSError:             # ended meanwhile
                    continue
                stats[int(entry.name)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
        tree = {self.pid}
        for _ in range(8):                  # parent links, a few generations deep
            tree |= {pid for pid, (parent, _) in stats.items() if parent in tree}
        ticks = sum(stats[pid][1] for pid in tree if pid in stats)
        return ticks / os.sysconf('SC_CLK_TCK')

    def kill(self) -> None:
        if self.process.poll() is None:
            os.kill(self.pid, signal.SIGKILL)
        self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()
        self._file.close()


@contextlib.contextmanager
def client_context(name):
    """A private rclpy context with one node and a single-threaded executor."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def _task(seed: int, objective=TrajectoryProblem.EFFORT, k=2, quadrature=8):
    """A small task, a different one (another cache key) per seed."""
    rng = np.random.default_rng(seed)
    msg = TrajectoryProblem(robot_id='ur10', objective=objective,
                            waypoints=[joint_wp(A), joint_wp(B + rng.uniform(-0.3, 0.3, 6))])
    msg.options.interior_control_points, msg.options.quadrature_points = k, quadrature
    return msg


def _check_cache_file(path: Path, acknowledged: dict) -> int:
    """The cache after the kills: SQLite's integrity check, every row a whole model with
    its metadata, and every acknowledged build there (or a later one under its key)."""
    connection = sqlite3.connect(path)
    try:
        assert connection.execute('PRAGMA integrity_check').fetchone()[0] == 'ok'
        rows = connection.execute(f'SELECT key, model, metadata FROM {TABLE}').fetchall()
    finally:
        connection.close()
    for key, model, metadata in rows:
        assert json.loads(model) and json.loads(metadata), key
    with CostModelCache(path) as cache:
        assert len(cache) == len(rows)
        for key in cache.keys():
            model = cache.get(key)                  # raises CacheError on a damaged entry
            metadata = cache.get_metadata(key)
            assert 4 <= len(model.samples) <= 4 + build.MAX_INTERMEDIATE
            assert np.all(np.isfinite(model.coefficients))
            assert {'robot_id', 'task_id', 'objective', 'built_at_ns', 'build_time_s',
                    'options'} <= set(metadata)
        for key, built_at_ns in acknowledged.items():
            assert key in cache, f'acknowledged model {key} lost'
            assert cache.get_metadata(key)['built_at_ns'] >= built_at_ns
        return len(cache)


def _kill_during_builds(tmp_path, repetitions, seed=20240601):
    """Start cost_model ``repetitions`` times on one cache file and SIGKILL it at a random
    moment while it builds models (one build at a time, rebuilt over and over): within
    1.5 s after the first build it acknowledged, so that some builds of every start are
    acknowledged and the kill hits a later one (in a solve or in its cache write)."""
    rng = random.Random(seed)
    cache_path = tmp_path / 'models.sqlite'
    worker = Process('trajectory_service', '/kill_worker',
                     {'time_budget_s': 2.0, 'sample_period_s': 0.1}, tmp_path)
    acknowledged, builds, in_flight_at_kill = {}, 0, 0
    try:
        with client_context('kill_client') as (node, executor):
            for rep in range(repetitions):
                namespace = f'/kill_cm{rep}'
                cost_model = Process('cost_model', namespace, {
                    'cache_path': str(cache_path), 'workers': ['/kill_worker/plan_trajectory'],
                    'solve_timeout_s': 20.0}, tmp_path)
                client = ActionClient(node, BuildCostModel, f'{namespace}/build_cost_model')
                try:
                    # It starts (so it opened the cache the last kill left behind).
                    assert client.wait_for_server(timeout_sec=30), \
                        f'cost_model did not come up: {cost_model.log.read_text()[-500:]}'
                    kill_at, delay = math.inf, rng.uniform(0.0, 1.5)
                    result, deadline = None, time.monotonic() + 60
                    while time.monotonic() < min(kill_at, deadline):
                        if result is None:
                            goal = BuildCostModel.Goal(task_id=f'kill-{rep}-{builds}',
                                                       problem=_task(rng.randrange(6)),
                                                       rebuild=True)
                            for _ in range(2):      # once more if the first answer was
                                sent = client.send_goal_async(goal)   # lost to discovery
                                spin_until_done(executor, sent, 10)
                                if sent.done():
                                    break
                            assert sent.done() and sent.result().accepted
                            result = sent.result().get_result_async()
                        executor.spin_once(timeout_sec=0.01)
                        if result.done():
                            answer = result.result().result
                            assert answer.success, answer.message
                            builds += 1
                            acknowledged[answer.model.key] = \
                                answer.model.built_at.sec * 10 ** 9 + answer.model.built_at.nanosec
                            result = None
                            kill_at = min(kill_at, time.monotonic() + delay)
                    in_flight_at_kill += result is not None
                    cost_model.kill()
                finally:
                    client.destroy()
                    cost_model.stop()
    finally:
        worker.stop()
    stored = _check_cache_file(cache_path, acknowledged)
    return builds, stored, in_flight_at_kill


def test_sigkill_of_cost_model_during_builds_keeps_the_cache_whole(tmp_path):
    repetitions = 20 if LONG else 1
    builds, stored, in_flight = _kill_during_builds(tmp_path, repetitions)
    OUTCOMES['cost_model SIGKILL'].update({'repetitions': repetitions,
                                           'acknowledged builds': builds,
                                           'models stored': stored,
                                           'kills with a build in flight': in_flight})
    # The kills hit running builds, after some had been stored.
    assert builds >= repetitions and stored >= 1 and in_flight >= 1


def _build_with_a_killed_worker(tmp_path, kill: bool, solve_timeout_s=4.0):
    """cost_model over workers /fw1 and /fw2; with ``kill``, SIGKILL the worker that is
    solving after the first stage is reported (or 1.5 s). Returns (result, seconds,
    killed name, cache entries)."""
    cache_path = tmp_path / 'models.sqlite'
    workers = {name: Process('trajectory_service', f'/{name}', {'time_budget_s': 3.0},
                             tmp_path) for name in ('fw1', 'fw2')}
    cost_model = Process('cost_model', '/fcm', {
        'cache_path': str(cache_path),
        'workers': ['/fw1/plan_trajectory', '/fw2/plan_trajectory'],
        'solve_timeout_s': solve_timeout_s}, tmp_path)
    killed = None
    try:
        with client_context('worker_kill_client') as (node, executor):
            client = ActionClient(node, BuildCostModel, '/fcm/build_cost_model')
            try:
                assert client.wait_for_server(timeout_sec=30)
                # Some tenths of a second per solve, back to back: the kill lands in one.
                task = _task(7, objective=TrajectoryProblem.ENERGY_LOSS, k=4, quadrature=20)
                feedback = []
                started = time.monotonic()
                sent = client.send_goal_async(BuildCostModel.Goal(task_id='worker-kill',
                                                                  problem=task),
                                              feedback_callback=feedback.append)
                handle = wait(executor, sent, 20, 'goal')
                result = handle.get_result_async()
                if kill:
                    deadline = time.monotonic() + 1.5
                    while not feedback and not result.done() and time.monotonic() < deadline:
                        executor.spin_once(timeout_sec=0.02)
                    before = {name: w.cpu_s() for name, w in workers.items()}
                    deadline = time.monotonic() + 0.3
                    while time.monotonic() < deadline:
                        executor.spin_once(timeout_sec=0.02)
                    assert not result.done(), f'the build ended before the kill: {result.result()}'
                    used = {name: w.cpu_s() - before[name] for name, w in workers.items()}
                    killed = max(used, key=used.get)
                    assert used[killed] > 0.1, f'no worker was solving: {used}'
                    workers[killed].kill()
                answer = wait(executor, result, 10 * solve_timeout_s + 120, 'build').result
                elapsed = time.monotonic() - started
            finally:
                client.destroy()
    finally:
        cost_model.stop()
        for worker in workers.values():
            worker.stop()
    with CostModelCache(cache_path) as cache:
        entries = {key: cache.get(key) for key in cache.keys()}
    return answer, elapsed, killed, entries


@LONG_ONLY     # 15 s or more
def test_a_worker_killed_mid_build_is_replaced_and_nothing_corrupt_is_cached(tmp_path):
    answer, elapsed, killed, entries = _build_with_a_killed_worker(tmp_path, kill=True)
    OUTCOMES['worker SIGKILL'].update({f'killed {killed}, build {"ok" if answer.success else "failed"}'
                                       f' after {elapsed:.1f} s': 1})
    if answer.success:
        assert list(entries) == [answer.model.key]
        stored = entries[answer.model.key]
        np.testing.assert_array_equal(stored.coefficients, answer.model.coefficients)
        check_model(answer.model)
    else:
        assert answer.message.startswith(BUILD_FAILURE_PREFIXES), answer.message
        assert not entries


def _slow_problem(k=24, quadrature=120):
    """Energy from A through W to B, W's passing time, velocity and acceleration free:
    seconds of solving at k = 24 (the held-duration start, then the free plan), with
    feedback from its first evaluation on."""
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.ENERGY_LOSS,
                            duration_mode=TrajectoryProblem.DURATION_FREE,
                            waypoints=[joint_wp(A), joint_wp(W, velocity_free=True,
                                                             acceleration_free=True),
                                       joint_wp(B)])
    msg.options.interior_control_points, msg.options.quadrature_points = k, quadrature
    msg.options.time_budget_s = 30.0
    msg.options.skip_baseline = True
    return msg


# The solver pool's grace after a cancel, then passing the answer back on a loaded machine.
CANCEL_BOUND_S = CANCEL_GRACE_S + 1.5


# k = 64: one solver iteration takes about 3 s, longer than the bound.
@pytest.mark.parametrize('k, quadrature', [(24, 120), (64, 200)])

def test_cancel_mid_solve_stops_it_promptly_and_the_node_stays_healthy(planner, k, quadrature):
    executor, _, action, node = planner
    rng = random.Random(5)
    latencies = []
    for _ in range(20 if LONG else 2):
        feedback = []
        goal = PlanTrajectoryAction.Goal(problem=_slow_problem(k, quadrature))
        sent = action.send_goal_async(goal, feedback_callback=feedback.append)
        handle = wait(executor, sent, 20, 'goal')
        deadline = time.monotonic() + 20
        while not feedback and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        assert feedback, 'no feedback before the cancel'
        pause = time.monotonic() + rng.uniform(0.0, 1.0)
        while time.monotonic() < pause:
            executor.spin_once(timeout_sec=0.02)
        canceled_at = time.monotonic()
        cancel = handle.cancel_goal_async()
        answer = wait(executor, handle.get_result_async(), 30, 'canceled result')
        latencies.append(time.monotonic() - canceled_at)
        wait(executor, cancel, 10, 'cancel response')
        assert answer.status == GoalStatus.STATUS_CANCELED
        assert answer.result.error_code.value == CANCELED and not answer.result.success
        assert 'Traceback' not in answer.result.message
        assert node._pending == 0
    OUTCOMES['action cancel'].update({f'max cancel-to-result {max(latencies) * 1e3:.0f} ms': 1})
    assert max(latencies) < CANCEL_BOUND_S, latencies
    still_healthy(planner)


def test_canceling_a_build_cancels_the_worker_solve_and_caches_nothing(builder):
    executor, build, _, node, worker = builder
    task = _task(11, objective=TrajectoryProblem.ENERGY_LOSS, k=8, quadrature=40)
    stored = len(node.cache)
    sent = build.send_goal_async(BuildCostModel.Goal(task_id='canceled build', problem=task,
                                                     rebuild=True))
    handle = wait(executor, sent, 20, 'goal')
    deadline = time.monotonic() + 20
    while worker._pending == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    assert worker._pending == 1, 'the worker never started solving'
    canceled_at = time.monotonic()
    handle.cancel_goal_async()
    answer = wait(executor, handle.get_result_async(), 30, 'canceled build')
    assert answer.status == GoalStatus.STATUS_CANCELED
    assert answer.result.error_code.value == CANCELED
    while worker._pending and time.monotonic() - canceled_at < 10:
        executor.spin_once(timeout_sec=0.01)
    assert worker._pending == 0, 'the worker kept solving a canceled build'
    assert time.monotonic() - canceled_at < CANCEL_BOUND_S + 1.0
    assert len(node.cache) == stored
    assert get_model(builder, GetCostModel.Request(task_id='canceled build')).error_code.value \
        == NOT_BUILT
