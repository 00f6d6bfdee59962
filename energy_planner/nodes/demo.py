"""`make demo [CELL=name]`: the pick-and-place cell of thesis 4.4 (or another shipped
cell, ``--cell``: config/cells/line4.yaml, line12.yaml), run by the three nodes over DDS.

Starts, each as its own process: two trajectory_service workers (namespaces worker1,
worker2), the cost_model node (building on both workers), and one scheduler per
objective (namespaces energy_loss and energy_loss_shared_bus, both listening to
/object_arrivals). Then it plays the part of the cell's PLC bridge: it publishes the
ObjectArrivals of the objects on conveyor 1 (config/cells/pick_and_place.yaml) and waits
for both schedules. It prints the thesis Table 4.1 analog — our schedule against every
task done time-optimally (Ruckig) at the same picking times, with and without the idle
energy — and the clearance of the published timelines, checked here at every sample:
each robot against itself and the cell's obstacles, and the robots against each other.
It writes to ``--out``: per objective a Gantt chart, each robot's joint
trajectories (thesis Fig. 4.7), the C*(T) curves used, and an MCAP file of every topic it
received (open it in Foxglove or PlotJuggler). The nodes' log lines show the progress.

Cost models persist in the cost_model cache ($ROS_HOME/energy_planner/): a second run
skips their optimizations.
"""
from __future__ import annotations

import itertools
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import rclpy
from energy_planner_msgs.msg import CostModel as CostModelMsg
from energy_planner_msgs.msg import ObjectArrival, Schedule, ScheduledTask
from energy_planner_msgs.srv import GetCostModel
from trajectory_msgs.msg import JointTrajectory

from energy_planner import demo_page, plots, run_info
from energy_planner.cell_file import load_cell
from energy_planner.nodes import conversions, qos
from energy_planner.nodes.conversions import seconds_from_time
from energy_planner.nodes.recording import McapRecorder
from energy_planner.trajectory import evaluate
from energy_planner.trajectory.collision import CollisionGeometry, min_distance_between
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import CLEARANCE_TOLERANCE_M

CELL = 'pick_and_place'
OBJECTIVES = ('energy_loss', 'energy_loss_shared_bus')
WORKERS = ('worker1', 'worker2')
# The objects pass the conveyor's reference point this long after they are announced.
LEAD_S = 10.0
SCHEDULE_TIMEOUT_S = 3600.0


def start_node(executable: str, env: dict, *arguments: str) -> subprocess.Popen:
    """An installed node executable as a child process (``python -m`` from a checkout),
    with ROS arguments."""
    path = shutil.which(executable)
    module = f'energy_planner.nodes.{executable}'
    command = [path] if path else [sys.executable, '-m', module]
    return subprocess.Popen(command + (['--ros-args', *arguments] if arguments else []),
                            env=env)


def stop_node(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _list(values) -> str:
    return '[' + ', '.join(f"'{v}'" for v in values) + ']'


def start_cell(env: dict, out: Path, cell_name: str = CELL) -> list[subprocess.Popen]:
    actions = [f'/{w}/plan_trajectory' for w in WORKERS]
    # One solver process per worker: the workers share the machine's CPUs, and a plan
    # that has to share a core with another takes twice as long.
    per_worker = max(1, len(os.sched_getaffinity(0)) // len(WORKERS))
    processes = [start_node('trajectory_service', env, '-r', f'__ns:=/{w}',
                            '-p', f'solver_processes:={per_worker}') for w in WORKERS]
    processes.append(start_node('cost_model', env, '-p', f'workers:={_list(actions)}'))
    for objective in OBJECTIVES:
        journal = out / f'{objective}_journal.jsonl'     # a fresh cell every run
        journal.unlink(missing_ok=True)
        processes.append(start_node(
            'scheduler', env, '-r', f'__ns:=/{objective}',
            '-r', 'object_arrivals:=/object_arrivals',
            '-p', f'cell:={cell_name}', '-p', f'objective:={objective}',
            '-p', 'cost_model_action:=/build_cost_model',
            '-p', f'workers:={_list(actions)}', '-p', f'journal_path:={journal}'))
    return processes


def run(args) -> int:
    out = Path(getattr(args, 'out', 'out'))
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    cell_name = getattr(args, 'cell', None) or CELL
    cell = load_cell(cell_name)
    machine = run_info.machine()          # its load average before the nodes start
    run_started = time.monotonic()
    run_started_wall = time.time()        # cost models built before it came from the cache

    print(f'== cell {cell.cell_id}: {len(cell.robots)} robots, objectives '
          f'{", ".join(OBJECTIVES)}; starting the nodes', flush=True)
    processes = start_cell(env, out, cell_name)
    rclpy.init()
    node = rclpy.create_node('plc_bridge')
    recorder = McapRecorder(out / 'cell.mcap')
    lock = threading.Lock()
    schedules = {}

    def record(topic):
        def callback(msg):
            with lock:
                recorder.write(topic, msg, node.get_clock().now().nanoseconds)
                if isinstance(msg, Schedule):
                    schedules[topic.split('/')[1]] = msg
        return callback

    for objective in OBJECTIVES:
        node.create_subscription(Schedule, f'/{objective}/schedule',
                                 record(f'/{objective}/schedule'), qos.LATEST)
        for r in cell.robots:
            topic = f'/{objective}/{r.name}/joint_trajectory'
            node.create_subscription(JointTrajectory, topic, record(topic), qos.LATEST)
    node.create_subscription(CostModelMsg, '/cost_models', record('/cost_models'),
                             qos.COST_MODELS)
    arrivals = node.create_publisher(ObjectArrival, '/object_arrivals', qos.ARRIVALS)
    try:
        if not _wait(node, lambda: arrivals.get_subscription_count() >= len(OBJECTIVES), 60):
            print('the schedulers did not come up', file=sys.stderr)
            return 1
        reference = node.get_clock().now().nanoseconds * 1e-9 + LEAD_S
        objects = cell.demo_objects(reference)
        for a in objects:
            msg = conversions.arrival_to_msg(a, node.get_clock().now().to_msg())
            arrivals.publish(msg)
            recorder.write('/object_arrivals', msg, node.get_clock().now().nanoseconds)
        print(f'== published {len(objects)} ObjectArrivals; waiting for the schedules '
              f'(the first run optimizes the cost models: minutes)', flush=True)
        started = time.monotonic()
        if not _wait(node, lambda: len(schedules) == len(OBJECTIVES), SCHEDULE_TIMEOUT_S):
            print('no schedule in time', file=sys.stderr)
            return 1
        _spin_for(node, 1.0)       # the last timelines
        print(f'== both schedules in {time.monotonic() - started:.0f} s\n', flush=True)
        models, uses = cost_models(node, cell, built_before=run_started_wall)
        with lock:
            rows = table(schedules, len(objects))
            clearances = []
            failed = report(cell, schedules, rows, models, out, clearances)
            results = getattr(args, 'results', None)
            if results is not None:
                info = demo_page.RunInfo(
                    date=time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()),
                    commit=run_info.commit(Path(results).parent),
                    machine=run_info.machine_line(run_info.ended(machine)), cell=cell.cell_id,
                    duration_s=time.monotonic() - run_started)
                if getattr(args, 'section', False):
                    line = demo_page.LineRun(
                        command=f'make demo CELL={cell_name}', robots=len(cell.robots),
                        shared=cell.share_cost_models, models=tuple(uses),
                        unscheduled=unscheduled(schedules), clearances=tuple(clearances))
                    figures = page_figures(out, Path(results).parent,
                                           prefix=f'demo_{cell.cell_id}_', kinds=('gantt',))
                    demo_page.write_section(results, cell.cell_id, demo_page.line_section(
                        rows, info, line, figures))
                else:
                    demo_page.write(results, rows, info,
                                    figures=page_figures(out, Path(results).parent))
                print(f'wrote {results}')
    finally:
        recorder.close()
        node.destroy_node()
        rclpy.try_shutdown()
        for process in reversed(processes):
            stop_node(process)
    return 1 if failed else 0


def model_tasks(cell):
    """(objective, label, task problem) of every cost model the demo's schedules use: per
    objective of OBJECTIVES, one per group of robots placed alike (``Cell.model_robot``),
    labelled with all their names, from home and from the place pose."""
    for objective in OBJECTIVES:
        for i in range(len(cell.robots)):
            if cell.model_robot(i) != i:
                continue
            names = '/'.join(o.name for k, o in enumerate(cell.robots)
                             if cell.model_robot(k) == i)
            for from_home in (True, False):
                yield (objective, f'{names} from {"home" if from_home else "place"}',
                       cell.task_problem(i, Objective(objective), from_home=from_home))


def cost_models(node, cell, built_before: float = math.inf) -> tuple[dict, list]:
    """{objective: [(label, CostModel)]}: the models of ``model_tasks``, from the
    cost_model node's cache (GetCostModel by the task's definition). And the same models
    as ``demo_page.ModelUse``, from the cache where built before ``built_before`` (s since
    the epoch)."""
    client = node.create_client(GetCostModel, '/get_cost_model')
    models, uses = {}, []
    if not client.wait_for_service(timeout_sec=10.0):
        return models, uses
    for objective, label, problem in model_tasks(cell):
        future = client.call_async(GetCostModel.Request(
            problem=conversions.problem_to_msg(problem)))
        rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
        response = future.result()
        if response is not None and response.success:
            models.setdefault(objective, []).append(
                (label, conversions.cost_model_from_msg(response.model)))
            built_at = seconds_from_time(response.model.built_at)
            uses.append(demo_page.ModelUse(objective, label, built_at < built_before))
    return models, uses


def unscheduled(schedules) -> tuple:
    """(objective, object id, reason) of every object a schedule could not take."""
    return tuple((objective, t.object_id, t.reason) for objective in OBJECTIVES
                 for t in schedules[objective].tasks
                 if t.status == ScheduledTask.UNSCHEDULABLE)


def _wait(node, condition, timeout_s) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.1)
    return True


def _spin_for(node, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)


def report(cell, schedules, rows, models, out: Path, clearances=None) -> bool:
    """Prints the tables (``rows``: ``table``), writes the plots; True if an object went
    unscheduled or, where the cell checks collisions, a timeline comes closer than the
    margin. Appends each objective's ``demo_page.ClearanceResult`` to ``clearances``
    where given."""
    failed = False
    print('Table 4.1 analog [J]: ours = optimized trajectories at the scheduled times; '
          'time-optimal = Ruckig through the same waypoints, picking at the same times')
    header = (f'{"objective":24s} {"ours":>9s} {"+ idle":>9s} {"time-optimal":>12s} '
              f'{"+ idle":>9s} {"saving":>7s} {"saving w/ idle":>14s}')
    print(header)
    print('-' * len(header))
    for row in rows:
        if not row.baseline_motion_energy_j:
            print(f'{row.objective:24s} nothing scheduled')
            continue
        ours_idle = row.motion_energy_j + row.idle_energy_j
        print(f'{row.objective:24s} {row.motion_energy_j:9.2f} {ours_idle:9.2f} '
              f'{row.baseline_motion_energy_j:12.2f} '
              f'{row.baseline_motion_energy_j + row.baseline_idle_energy_j:9.2f} '
              f'{-row.change:7.1%} {-row.change_with_idle:14.1%}')
    for objective in OBJECTIVES:
        s = schedules[objective]
        print(f'\n{objective}: tasks')
        print(f'  {"object":10s} {"robot":8s} {"start [s]":>9s} {"pick [s]":>9s} '
              f'{"T [s]":>6s} {"C*(T)":>8s} {"energy":>8s}')
        origin = min((seconds_from_time(t.start) for t in s.tasks
                      if t.status != ScheduledTask.UNSCHEDULABLE), default=0.0)
        for t in s.tasks:
            if t.status == ScheduledTask.UNSCHEDULABLE:
                failed = True
                print(f'  {t.object_id:10s} UNSCHEDULABLE: {t.reason}')
                continue
            start = seconds_from_time(t.start) - origin
            print(f'  {t.object_id:10s} {t.robot_id:8s} {start:9.2f} '
                  f'{seconds_from_time(t.pick_time) - origin:9.2f} {t.execution_time_s:6.2f} '
                  f'{t.predicted_energy:8.2f} {t.realized_energy:8.2f}')
        _plots(cell, objective, s, origin, models, out)
        failed |= _clearance(cell, s, objective, clearances)
    print(f'\ntimes from the first start; plots and cell.mcap in {out}/')
    return failed


# The figures of the results page: the first objective's Gantt chart and timelines,
# copied beside the page from the run's output directory.
PAGE_FIGURES = (('gantt', 'which robot takes which object, and when'),
                ('timelines', "each robot's joint positions over the schedule (thesis Fig. 4.7)"))


def page_figures(out: Path, docs: Path, prefix: str = 'demo_',
                 kinds=tuple(kind for kind, _ in PAGE_FIGURES)) -> list[tuple[str, str]]:
    """Copy the first objective's figures of ``out`` of the ``kinds`` of PAGE_FIGURES into
    ``docs`` as ``<prefix><kind>.png``; returns (caption, file name) of those written."""
    figures = []
    docs.mkdir(parents=True, exist_ok=True)
    for kind, what in PAGE_FIGURES:
        source = out / f'{OBJECTIVES[0]}_{kind}.png'
        if kind in kinds and source.is_file():
            shutil.copyfile(source, docs / f'{prefix}{kind}.png')
            figures.append((f'{OBJECTIVES[0]}: {what}', f'{prefix}{kind}.png'))
    return figures


def table(schedules, objects: int) -> list[demo_page.ObjectiveResult]:
    """The Table 4.1 analog of the Schedule messages, by objective (``demo_page``)."""
    rows = []
    for objective in OBJECTIVES:
        s = schedules[objective]
        rows.append(demo_page.ObjectiveResult(
            objective, s.realized_energy, s.idle_energy,
            s.baseline_energy - s.baseline_idle_energy, s.baseline_idle_energy,
            sum(t.status != ScheduledTask.UNSCHEDULABLE for t in s.tasks), objects))
    return rows


def _clearance(cell, s, objective: str = '', results=None) -> bool:
    """Prints the smallest distance of the schedule's timelines at their published
    samples: each robot to itself and its obstacles, and between the robots on the cell
    clock's sample instants (a resting robot holds its pose). True if one is closer than
    the margin (− CLEARANCE_TOLERANCE_M) where the cell checks collisions. Appends the
    smallest of each kind as a ``demo_page.ClearanceResult`` of ``objective`` to
    ``results`` where given."""
    margin = cell.options.collision_margin_m
    robots = {r.name: r.robot for r in cell.robots if r.robot.collision is not None}
    timelines = {}
    for name, trajectory in zip(s.robot_ids, s.timelines):
        samples, _ = conversions.samples_from_joint_trajectory(trajectory)
        if name in robots and len(samples.t):
            timelines[name] = (samples.t + seconds_from_time(trajectory.header.stamp), samples.q)
    found = [(name, CollisionGeometry(robots[name]).clearance(q))
             for name, (_, q) in timelines.items()]
    for (a, (ta, qa)), (b, (tb, qb)) in itertools.combinations(timelines.items(), 2):
        grid = np.arange(min(ta[0], tb[0]), max(ta[-1], tb[-1]) + cell.sample_period_s / 2,
                         cell.sample_period_s)
        q = [evaluate.positions_at(grid, t, qq) for t, qq in ((ta, qa), (tb, qb))]
        found.append((f'{a}-{b}', min_distance_between(robots[a], q[0], robots[b], q[1])))
    if not found:
        return False
    checked = cell.options.check_collisions
    print(f'  clearance at the published samples (margin {margin:g} m, '
          f'{"checked" if checked else "not checked"} in planning):')
    closer = False
    for name, c in found:
        below = c.distance < margin - CLEARANCE_TOLERANCE_M
        closer |= below
        print(f'    {name:16s} {c.distance:7.4f} m  {c.pair[0]} / {c.pair[1]}'
              f'{"  CLOSER THAN THE MARGIN" if below else ""}')
    if results is not None:
        # found: one row per robot, then one per pair of robots
        own = min(found[:len(timelines)], key=lambda f: f[1].distance, default=('', None))
        pair = min(found[len(timelines):], key=lambda f: f[1].distance, default=('', None))
        results.append(demo_page.ClearanceResult(
            objective, own[1].distance if own[1] is not None else math.inf, own[0],
            pair[1].distance if pair[1] is not None else math.inf, pair[0],
            f'{pair[1].pair[0]} / {pair[1].pair[1]}' if pair[1] is not None else '', margin, closer))
    return closer and checked


def _plots(cell, objective, s, origin, models, out):
    names = [r.name for r in cell.robots]
    tasks = [SimpleNamespace(robot=names.index(t.robot_id), object_id=t.object_id,
                             start_s=seconds_from_time(t.start) - origin,
                             finish_s=seconds_from_time(t.finish) - origin,
                             pick_time_s=seconds_from_time(t.pick_time) - origin)
             for t in s.tasks if t.status != ScheduledTask.UNSCHEDULABLE]
    plots.plot_gantt(tasks, out / f'{objective}_gantt.png', robot_names=names,
                     title=f'{cell.cell_id}: {objective}')
    timelines, bounds = {}, {}
    for name, trajectory in zip(s.robot_ids, s.timelines):
        samples, _ = conversions.samples_from_joint_trajectory(trajectory)
        begin = seconds_from_time(trajectory.header.stamp) - origin
        timelines[name] = SimpleNamespace(t=samples.t + begin, q=samples.q, qd=samples.qd)
        bounds[name] = [(t.start_s, t.finish_s) for t in tasks if names[t.robot] == name]
    if timelines:                   # none where nothing was scheduled
        plots.plot_timelines(timelines, out / f'{objective}_timelines.png',
                             joint_names=list(cell.robots[0].robot.joint_names),
                             task_bounds=bounds, title=f'{cell.cell_id}: {objective}')
    curves = models.get(objective, [])
    if curves:
        plots.plot_cost_curves(curves, out / f'{objective}_cost_models.png', unit='J',
                               title=f'C*(T) of the tasks ({objective})')
