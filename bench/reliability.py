"""Load and fault figures of trajectory_service over DDS (docs/RELIABILITY.md, section 3).

Not part of ``make test`` or ``make bench``: it starts ``trajectory_service`` executables
(installed by colcon; ``source scripts/workspace.sh`` first) and drives them from client
processes, each with its own rclpy context, the way separate programs would.

Scenarios (``--only`` picks some):

    load      ``--requests`` PlanTrajectory service requests, all in flight at once, from
              ``--clients`` processes against one server, then against two servers in
              two namespaces (clients split between them): answered / lost, latency
              p50/p95/p99, throughput.
    busy      the same burst against one server with ``max_pending_requests`` = 4: how
              many are refused with BUSY, how fast, and how the others queue.
    budget    single requests with a small ``time_budget_s`` on problems of growing size:
              the reported ``solve_time_s`` (a TIMEOUT answer has none) and the response
              latency against the budget.
    cancel    action goals canceled mid-solve: time from the cancel request to the result.

Usage:
    source scripts/workspace.sh
    python bench/reliability.py [--requests 200] [--clients 4] [--only load busy ...]
                                [--json results.json]

Prints markdown tables (pasted into docs/RELIABILITY.md). DDS is isolated as in the test
suite: a random ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import random
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

A = [0.0, -1.8, 1.6, -1.4, -1.57, 0.0]
B = [1.4, -1.1, 0.9, -1.3, -1.57, 0.8]
CODE_NAMES = ('SUCCESS', 'INVALID_REQUEST', 'UNKNOWN_ROBOT', 'INFEASIBLE', 'TIMEOUT',
              'NOT_BUILT', 'CANCELED', 'INTERNAL', 'NOT_CONVERGED', 'BUSY')
# How long a client waits for every answer before counting the rest as lost: far longer
# than a burst takes to be planned, so that "lost" means lost, not slow.
ANSWER_DEADLINE_S = 300.0


def _isolate_dds() -> None:
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random(os.getpid()).randint(102, 200)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


# --- requests ----------------------------------------------------------------------------

def small_problem(seed: int, *, duration_s: float = 2.0, budget_s: float = 2.0):
    """A small given-duration problem (k = 3, 8 Gauss points, no baseline, no collision
    clearance, as docs/RELIABILITY.md measured it) from A to a point near B, different per
    seed: tens of milliseconds of solving."""
    from energy_planner_msgs.msg import TrajectoryProblem, Waypoint
    rng = random.Random(seed)
    goal = [b + rng.uniform(-0.2, 0.2) for b in B]
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT,
                            duration_mode=TrajectoryProblem.DURATION_GIVEN,
                            duration_s=duration_s)
    msg.waypoints = [Waypoint(positions=A), Waypoint(positions=goal)]
    msg.options.interior_control_points = 3
    msg.options.quadrature_points = 8
    msg.options.time_budget_s = budget_s
    msg.options.sample_period_s = 0.05
    msg.options.skip_baseline = True
    msg.options.collisions = msg.options.COLLISIONS_OFF
    return msg


def sized_problem(waypoints: int, k: int, quadrature: int, budget_s: float,
                  objective: int = 1):
    """A free-duration problem alternating A, B over ``waypoints`` waypoints (no collision
    clearance)."""
    from energy_planner_msgs.msg import TrajectoryProblem, Waypoint
    msg = TrajectoryProblem(robot_id='ur10', objective=objective,
                            duration_mode=TrajectoryProblem.DURATION_FREE)
    msg.waypoints = [Waypoint(positions=A if i % 2 == 0 else B) for i in range(waypoints)]
    msg.options.interior_control_points = k
    msg.options.quadrature_points = quadrature
    msg.options.time_budget_s = budget_s
    msg.options.sample_period_s = 0.05
    msg.options.skip_baseline = True
    msg.options.collisions = msg.options.COLLISIONS_OFF
    return msg


# --- servers -----------------------------------------------------------------------------

EXECUTABLE = None

class Server:
    """A trajectory_service executable in its own namespace (``EXECUTABLE``: another path
    to it, see ``--executable``)."""

    def __init__(self, namespace: str, **parameters):
        exe = EXECUTABLE or shutil.which('trajectory_service')
        if exe is None:
            raise SystemExit('trajectory_service is not on PATH: source scripts/workspace.sh')
        args = [exe, '--ros-args', '-r', f'__ns:={namespace}']
        for name, value in parameters.items():
            args += ['-p', f'{name}:={value}']
        self.namespace = namespace
        # Its log, for when it does not come up.
        self.log = Path(tempfile.gettempdir()) / f'reliability{namespace.replace("/", "_")}.log'
        with self.log.open('w') as log:
            self.process = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT,
                                            start_new_session=True)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


# --- client processes --------------------------------------------------------------------

def _client(index: int, service: str, seeds: list, barrier, queue,
            problem_kwargs: dict) -> None:
    """One client process: wait for the service, then at the barrier send every request
    at once and collect the answers (send and receive times on CLOCK_MONOTONIC, which
    all processes share)."""
    import rclpy
    from energy_planner_msgs.srv import PlanTrajectory
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f'reliability_client_{index}', context=context)
    # The node's deep request queue on this side too: a burst of BUSY answers arrives at
    # once, and rclpy's default response queue (10) would drop most of them.
    from energy_planner.nodes.trajectory_service import REQUEST_QUEUE
    client = node.create_client(PlanTrajectory, service, qos_profile=REQUEST_QUEUE)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    records = []
    try:
        if not client.wait_for_service(timeout_sec=60.0):
            queue.put((index, 'service not available', []))
            barrier.abort()
            return
        requests = [PlanTrajectory.Request(problem=small_problem(seed, **problem_kwargs))
                    for seed in seeds]
        barrier.wait(timeout=120)
        answered = {}
        sent = []
        for j, request in enumerate(requests):
            sent.append(time.monotonic())
            future = client.call_async(request)
            future.add_done_callback(
                lambda f, j=j: answered.__setitem__(j, (time.monotonic(), f.result())))
        deadline = time.monotonic() + ANSWER_DEADLINE_S
        while len(answered) < len(requests) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for j in range(len(requests)):
            if j in answered:
                received, response = answered[j]
                records.append({'sent': sent[j], 'received': received,
                                'success': bool(response.success),
                                'code': int(response.error_code.value),
                                'solve_time_s': float(response.plan.solve_time_s),
                                'message': response.message[:200]})
            else:
                records.append({'sent': sent[j], 'received': None})
        queue.put((index, None, records))
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def burst(services: list[str], requests: int, clients: int, seed: int = 0,
          **problem_kwargs) -> list[dict]:
    """``requests`` requests split over ``clients`` processes, client i talking to
    ``services[i % len(services)]``; every record of every request."""
    spawn = multiprocessing.get_context('spawn')
    barrier = spawn.Barrier(clients)
    queue = spawn.Queue()
    shares = [list(range(seed + i, seed + requests, clients)) for i in range(clients)]
    processes = [spawn.Process(target=_client,
                               args=(i, services[i % len(services)], shares[i], barrier, queue,
                                     problem_kwargs))
                 for i in range(clients)]
    for process in processes:
        process.start()
    records = []
    for _ in processes:
        index, error, part = queue.get(timeout=ANSWER_DEADLINE_S + 180)
        if error:
            raise RuntimeError(f'client {index}: {error}')
        for record in part:
            record['service'] = services[index % len(services)]
        records += part
    for process in processes:
        process.join(timeout=30)
    return records


# --- statistics --------------------------------------------------------------------------

def percentile(values, p: float) -> float:
    """The p-th percentile (linear interpolation between order statistics)."""
    values = sorted(values)
    if not values:
        return math.nan
    position = (len(values) - 1) * p / 100.0
    low, high = math.floor(position), math.ceil(position)
    return values[low] + (values[high] - values[low]) * (position - low)


def describe(records: list[dict]) -> dict:
    answered = [r for r in records if r['received'] is not None]
    latency = [r['received'] - r['sent'] for r in answered]
    codes = {}
    for r in answered:
        name = CODE_NAMES[r['code']] if r['code'] < len(CODE_NAMES) else str(r['code'])
        codes[name] = codes.get(name, 0) + 1
    span = (max(r['received'] for r in answered) - min(r['sent'] for r in records)) \
        if answered else math.nan
    solve = [r['solve_time_s'] for r in answered if r['success']]
    busy = [r['received'] - r['sent'] for r in answered if r['code'] == 9]
    return {'requests': len(records), 'answered': len(answered),
            'lost': len(records) - len(answered), 'codes': codes,
            'latency_p50_s': percentile(latency, 50), 'latency_p95_s': percentile(latency, 95),
            'latency_p99_s': percentile(latency, 99),
            'latency_max_s': max(latency) if latency else math.nan,
            'throughput_per_s': len(answered) / span if span > 0 else math.nan,
            'span_s': span,
            'solve_time_median_s': statistics.median(solve) if solve else math.nan,
            'busy_latency_max_s': max(busy) if busy else math.nan,
            'busy_latency_median_s': statistics.median(busy) if busy else math.nan}


# --- scenarios ---------------------------------------------------------------------------

def scenario_load(requests: int, clients: int) -> dict:
    out = {}
    for label, namespaces in [('one server', ['/rel_a']), ('two servers', ['/rel_a', '/rel_b'])]:
        # A pending limit above the burst: this scenario measures queueing, not refusal.
        servers = [Server(ns, max_pending_requests=requests + 1) for ns in namespaces]
        try:
            records = burst([f'{ns}/plan_trajectory' for ns in namespaces], requests, clients)
        finally:
            for server in servers:
                server.stop()
        out[label] = describe(records)
        per_server = {}
        for ns in namespaces:
            part = [r for r in records if r['service'].startswith(ns + '/')]
            per_server[ns] = describe(part)
        out[label]['per_server'] = per_server
        print(f'  load, {label}: {json.dumps(out[label], default=float)[:400]}', flush=True)
    return out


def scenario_busy(requests: int, clients: int, limit: int = 4) -> dict:
    out = {}
    for label in ['one server']:
        server = Server('/rel_busy', max_pending_requests=limit)
        try:
            # The same small requests: a burst of them is far more than 4 at once.
            records = burst(['/rel_busy/plan_trajectory'], requests, clients, seed=1000)
        finally:
            server.stop()
        result = describe(records)
        result['max_pending_requests'] = limit
        out[label] = result
        print(f'  busy, {label}: {json.dumps(result, default=float)[:400]}', flush=True)
    return out


def _single_call(node, executor, client, request, timeout_s=120.0):
    started = time.monotonic()
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    return time.monotonic() - started, future.result()


def scenario_budget(repetitions: int = 3) -> list[dict]:
    import rclpy
    from energy_planner_msgs.srv import PlanTrajectory
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    cases = [('2 waypoints, k=3, 8 Gauss', 2, 3, 8), ('8 waypoints, k=5, 30 Gauss', 8, 5, 30),
             ('2 waypoints, k=24, 120 Gauss', 2, 24, 120),
             ('20 waypoints, k=3, 8 Gauss', 20, 3, 8), ('2 waypoints, k=64, 200 Gauss', 2, 64, 200)]
    server = Server('/rel_budget')
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('reliability_budget', context=context)
    client = node.create_client(PlanTrajectory, '/rel_budget/plan_trajectory')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    rows = []
    try:
        assert client.wait_for_service(timeout_sec=60.0)
        for label, waypoints, k, quadrature in cases:
            for budget in (0.25, 1.0):
                solve, latency, codes = [], [], []
                for _ in range(repetitions):
                    elapsed, response = _single_call(node, executor, client, PlanTrajectory.Request(
                        problem=sized_problem(waypoints, k, quadrature, budget)))
                    latency.append(elapsed)
                    solve.append(response.plan.solve_time_s if response.success else math.nan)
                    codes.append(CODE_NAMES[response.error_code.value])
                row = {'problem': label, 'budget_s': budget, 'codes': codes,
                       'solve_time_max_s': max((s for s in solve if math.isfinite(s)),
                                               default=math.nan),
                       'latency_max_s': max(latency)}
                rows.append(row)
                print(f'  budget: {row}', flush=True)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
        server.stop()
    return rows


def scenario_cancel(repetitions: int = 10) -> list[dict]:
    import rclpy
    from energy_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
    from rclpy.action import ActionClient
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    cases = [('2 waypoints, k=24, 120 Gauss, loss', sized_problem(2, 24, 120, 60.0)),
             ('20 waypoints, k=3, 8 Gauss, loss', sized_problem(20, 3, 8, 60.0))]
    server = Server('/rel_cancel')
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('reliability_cancel', context=context)
    action = ActionClient(node, PlanTrajectoryAction, '/rel_cancel/plan_trajectory')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    rng = random.Random(7)
    rows = []
    try:
        assert action.wait_for_server(timeout_sec=60.0)
        for label, problem in cases:
            latencies, statuses = [], []
            for _ in range(repetitions):
                sent = action.send_goal_async(PlanTrajectoryAction.Goal(problem=problem))
                executor.spin_until_future_complete(sent, timeout_sec=30)
                handle = sent.result()
                wait = time.monotonic() + rng.uniform(0.3, 1.5)
                while time.monotonic() < wait:
                    executor.spin_once(timeout_sec=0.02)
                canceled_at = time.monotonic()
                cancel = handle.cancel_goal_async()
                result = handle.get_result_async()
                executor.spin_until_future_complete(result, timeout_sec=120)
                latencies.append(time.monotonic() - canceled_at)
                statuses.append(CODE_NAMES[result.result().result.error_code.value])
                executor.spin_until_future_complete(cancel, timeout_sec=10)
            row = {'problem': label, 'n': repetitions, 'codes': statuses,
                   'cancel_to_result_median_s': statistics.median(latencies),
                   'cancel_to_result_max_s': max(latencies)}
            rows.append(row)
            print(f'  cancel: {row}', flush=True)
    finally:
        action.destroy()
        node.destroy_node()
        rclpy.shutdown(context=context)
        server.stop()
    return rows


# --- report ------------------------------------------------------------------------------

def _ms(value: float) -> str:
    return '–' if not math.isfinite(value) else f'{value * 1e3:.0f}'


def markdown(results: dict, args) -> str:
    lines = [f'Reproduce: `source scripts/workspace.sh && python bench/reliability.py '
             f'--requests {args.requests} --clients {args.clients}`; '
             f'{os.cpu_count()} CPUs, load average at start '
             f'{results["load_average"]:.2f}.', '']
    if 'load' in results or 'busy' in results:
        lines += ['| scenario | requests | answered | lost | codes | latency p50 / p95 / p99 / '
                  'max [ms] | BUSY answers median / max [ms] | throughput [1/s] |',
                  '|---|---|---|---|---|---|---|---|']
        rows = [(f'load, {label}', r) for label, r in results.get('load', {}).items()]
        rows += [(f'max_pending_requests = {r["max_pending_requests"]}, {label}', r)
                 for label, r in results.get('busy', {}).items()]
        for label, r in rows:
            codes = ', '.join(f'{k} {v}' for k, v in sorted(r['codes'].items()))
            lines.append(f'| {label} | {r["requests"]} | {r["answered"]} | {r["lost"]} | '
                         f'{codes} | {_ms(r["latency_p50_s"])} / {_ms(r["latency_p95_s"])} / '
                         f'{_ms(r["latency_p99_s"])} / {_ms(r["latency_max_s"])} | '
                         f'{_ms(r["busy_latency_median_s"])} / {_ms(r["busy_latency_max_s"])} | '
                         f'{r["throughput_per_s"]:.1f} |')
        lines.append('')
    if 'budget' in results:
        lines += ['| problem | time_budget_s | codes | max solve_time_s | max latency [s] |',
                  '|---|---|---|---|---|']
        for r in results['budget']:
            lines.append(f'| {r["problem"]} | {r["budget_s"]:g} | {", ".join(r["codes"])} | '
                         f'{r["solve_time_max_s"]:.2f} | {r["latency_max_s"]:.2f} |')
        lines.append('')
    if 'cancel' in results:
        lines += ['| problem | cancels | codes | cancel → result median / max [ms] |',
                  '|---|---|---|---|']
        for r in results['cancel']:
            codes = {c: r['codes'].count(c) for c in set(r['codes'])}
            lines.append(f'| {r["problem"]} | {r["n"]} | '
                         f'{", ".join(f"{k} {v}" for k, v in sorted(codes.items()))} | '
                         f'{_ms(r["cancel_to_result_median_s"])} / '
                         f'{_ms(r["cancel_to_result_max_s"])} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--requests', type=int, default=200)
    parser.add_argument('--clients', type=int, default=4)
    parser.add_argument('--only', nargs='*', choices=('load', 'busy', 'budget', 'cancel'),
                        default=['load', 'busy', 'budget', 'cancel'])
    parser.add_argument('--json', type=Path, help='also write every figure here')
    parser.add_argument('--executable', help='the trajectory_service executable (default: on '
                        'PATH); a copy under another name is safe from name-based kills by '
                        'other jobs on a shared machine')
    args = parser.parse_args(argv)
    global EXECUTABLE
    EXECUTABLE = args.executable
    _isolate_dds()
    results = {'load_average': os.getloadavg()[0]}
    if 'load' in args.only:
        results['load'] = scenario_load(args.requests, args.clients)
    if 'busy' in args.only:
        results['busy'] = scenario_busy(args.requests, args.clients)
    if 'budget' in args.only:
        results['budget'] = scenario_budget()
    if 'cancel' in args.only:
        results['cancel'] = scenario_cancel()
    print()
    print(markdown(results, args))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))
    return 0


if __name__ == '__main__':
    sys.exit(main())
