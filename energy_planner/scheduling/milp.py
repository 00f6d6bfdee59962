"""Energy-optimal scheduling of many robots by a mixed-integer linear program (HiGHS).

The problem is the dynamic program's (``scheduler``: eq. 4.3.5 under Assumptions
4.2.1–4.2.4) on the same time grid τ_g = g·Δ: the tasks in the arranged order S
(4.3.1, Propositions 4.1–4.2, the same order on every robot), every start and finish a
grid point, execution times L·Δ with L ≥ 1 grid steps, the first motion of a robot, from
its home, charged ``first_cost``. Where the DP's state space grows as N_tⁿ, the program
below grows as n·m (one block of variables per robot-task pair), so that 12 robots and
100 tasks fit.

Variables, for every pair (i, k) of robot i and the k-th task of S that robot i can take
(``scheduler.arranged_stages`` has a grid move for it), with the pair's window grid points
w_lo … w_hi and the robot's options o ∈ {later, first} (one option, "any", where
``first_cost`` is ``cost`` on the grid):

    x_iko ∈ {0, 1}   robot i does task k as option o;   x_ik = Σ_o x_iko
    s_ik  ∈ ℤ        its start grid point,   w_lo·x_ik ≤ s_ik ≤ w_hi·x_ik
    L_iko ∈ ℤ        its length in grid steps,   L⁻_o·x_iko ≤ L_iko ≤ L⁺_o·x_iko
    z_iko ∈ ℝ        its effective cost c_o(L) = C_o(L·Δ) − Pᵢ·L·Δ (the DP's cᵢ(L))
    F_ik  ∈ ℝ        the grid point from which robot i is free after S₁ … S_k

and per task y_k ∈ [0, 1], "unscheduled", only with ``allow_unscheduled``.

    minimize   Σ z_iko  +  Σᵢ Pᵢ·t^complete  +  penalty · Σ_k y_k
    subject to Σ_i x_ik + y_k = 1                                  every task once
               z_iko ≥ a_l·x_iko + b_l·L_iko       for every edge a_l + b_l·L of the lower
                                                   convex hull of {(L, c_o(L))} (epigraph)
               Σ_o L_iko ≥ least length of s_ik    (below: start-dependent least duration)
               F_ik ≥ F_i,k−1,   F_ik ≥ s_ik + Σ_o L_iko,   F_ik ≤ N_t − 1
               s_ik ≥ F_i,k−1 − M_ik·(1 − x_ik)                     no overlap (eq. 4.1.2)
               x_ik + x_ik′ ≤ 1   where task k′ < k cannot finish before k's window closes
               first motion:   H_ik = H_i,k−1 + x_ik,first ≤ 1,   x_ik,later ≤ H_i,k−1

F_i,0 = 0: every robot is free from grid point 0 on, as at the DP's home state. The
first-motion rows say that a robot has at most one first motion and that every later
motion has a first one before it in S, so the first motion is the robot's first task:
the DP's extra state, without a state. s_ik = 0 where x_ik = 0, so M_ik is the latest
finish of the robot's earlier tasks (no larger, so that the LP relaxation stays tight).

Why it is the DP's problem. Only lengths L ≤ L⁺_o are offered, L⁺_o the largest over the
window's starts of argmin_{L ≥ shortest(s)} c_o(L): a longer motion from start s is
never better than the cheapest admissible one, which finishes earlier. Where c_o is
convex on the grid (the forms of eq. 4.3.10 with positive G are), every grid length is
a vertex of the hull and the epigraph is exact at integer L, so the MILP's optimum is
the DP's. Where it is not, the MILP optimizes over the convex envelope: its bound is
still a lower bound of the grid problem, and the schedule it returns is valued by the
true costs, the gap saying how far apart the two are. A least duration d(tˢ) that
depends on the start enters as the DP's least grid length shortest(s) of each window
point: where shortest(s) is convex over one interval of starts (constant, or linear),
by the lines of its lower convex hull, Σ_o L_iko ≥ α_h·x_ik + β_h·s_ik, exact; where it
is not (a ceiling of a slope is a staircase), by a binary σ_ikw per window point w,
Σ_w σ_ikw = x_ik, s_ik = Σ_w w·σ_ikw, Σ_o L_iko ≥ Σ_w shortest(w)·σ_ikw, exact too.

Start. HiGHS starts from a greedy schedule (``_greedy_start``: each task in S to the
robot whose cheapest admissible move from its earliest start costs least), so that it
holds a schedule, and a gap, from its root node on; on a line of many robots with room
to spare the greedy schedule is close to the bound, where HiGHS's own heuristics find
their first schedule only after many root-node rounds.

Stopping and determinism. HiGHS's branch and bound, run single-threaded, is
deterministic: the same problem and options give the same schedule with the same
HiGHS build, as long as the search is stopped by something that does not depend on
speed. The
primary stops are therefore the relative gap (``relative_gap``) and a node limit
(``node_limit``); the wall-clock ``time_limit_s`` is a safety net whose result (on a
slow machine, a worse schedule with a wider gap) is the only one that may differ
between machines, and the result says which of the stops ended the search.

Result: the ``scheduler.Schedule`` of the DP, with ``method`` 'milp', ``lower_bound``
(HiGHS's proven dual bound of the objective, t^complete's idle energy included; with
``allow_unscheduled`` the penalties too) and ``gap`` = (objective − bound)/|objective|.
The schedule is read back on the grid and checked against the pairs
(``scheduler.schedule_violations``) before it is returned.

The core is pure numpy and highspy; it never imports rclpy.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import highspy
import numpy as np

from energy_planner.scheduling.scheduler import (
    AssumptionError, Schedule, ScheduledTask, SchedulingError, SchedulingProblem,
    ScheduleStatus, UnscheduledTask, _drop_reason, _why_not, arranged_stages,
    check_assumptions, default_penalty, schedule_violations)

_LOG = logging.getLogger(__name__)

DEFAULT_RELATIVE_GAP = 1e-4
DEFAULT_NODE_LIMIT = 200_000
DEFAULT_TIME_LIMIT_S = 60.0


@dataclass(frozen=True)
class MilpOptions:
    """How far HiGHS searches (see the module docstring on determinism).

    Attributes:
        relative_gap: Stop once the schedule is proven within this fraction of optimal.
        node_limit: Stop after this many branch-and-bound nodes (deterministic).
        time_limit_s: Stop after this wall-clock time (safety net).
    """

    relative_gap: float = DEFAULT_RELATIVE_GAP
    node_limit: int = DEFAULT_NODE_LIMIT
    time_limit_s: float = DEFAULT_TIME_LIMIT_S

    def __post_init__(self):
        if not (math.isfinite(self.relative_gap) and self.relative_gap >= 0.0):
            raise SchedulingError('relative_gap', 'must be finite and ≥ 0')
        if not isinstance(self.node_limit, (int, np.integer)) or self.node_limit < 1:
            raise SchedulingError('node_limit', 'must be an integer ≥ 1')
        if not (self.time_limit_s > 0.0):
            raise SchedulingError('time_limit_s', 'must be > 0 (inf for none)')


def lower_hull(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lines y = a + b·x through consecutive vertices of the lower convex hull of
    the points (x, y), x ascending and distinct; their maximum is the largest convex
    function below every point, and equals y at the hull's vertices. One point gives
    the constant line. Returns (a, b), one entry per line."""
    hull = []
    for p in range(len(x)):
        while len(hull) >= 2:
            q, r = hull[-2], hull[-1]
            # r is above (or on) the segment q–p: not a vertex of the lower hull.
            if (y[r] - y[q]) * (x[p] - x[q]) >= (y[p] - y[q]) * (x[r] - x[q]):
                hull.pop()
            else:
                break
        hull.append(p)
    if len(hull) == 1:
        return np.array([float(y[hull[0]])]), np.zeros(1)
    q, r = np.array(hull[:-1]), np.array(hull[1:])
    slope = (y[r] - y[q]) / (x[r] - x[q])
    return y[q] - slope * x[q], slope


def _hull_value(a: np.ndarray, b: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.max(a[None, :] + b[None, :] * np.asarray(x, dtype=float)[:, None], axis=1)


@dataclass
class _Option:
    """One way robot i may do one task: as its first motion, a later one, or either."""

    kind: str                   # 'first', 'later' or 'any'
    table: np.ndarray           # C(L·Δ) per grid length L, inf where not allowed
    effective: np.ndarray       # c(L) = table − Pᵢ·L·Δ
    l_lo: int                   # L⁻
    l_hi: int                   # L⁺
    a: np.ndarray               # epigraph lines c(L) ≥ a + b·L
    b: np.ndarray
    x_col: int = -1
    l_col: int = -1
    z_col: int = -1


@dataclass
class _Pair:
    """Robot i and the k-th task of S, on the grid (scratch, per call)."""

    robot: int
    stage: int
    task: int
    starts: np.ndarray          # window grid points with a finite least length
    shortest: np.ndarray        # the least grid length from each
    g_a: np.ndarray             # least-length lines L ≥ g_a + g_b·s (their lower hull)
    g_b: np.ndarray
    per_start: bool             # the hull is not exact: a binary σ_w per start instead
    options: list
    latest_finish: int          # w_hi + the longest offered length
    s_col: int = -1
    f_col: int = -1
    h_col: int = -1
    sigma_cols: tuple = ()


def _pair(problem: SchedulingProblem, robot: int, stage: int, task: int, tr,
          split: bool) -> _Pair | None:
    """The pair's grid data (``None`` if no start has a finite least length)."""
    nt = problem.n_time_points
    finite = tr.shortest < nt
    if not finite.any():
        return None
    starts, shortest = tr.starts[finite], tr.shortest[finite]
    g_a, g_b = lower_hull(starts.astype(float), shortest.astype(float))
    # The hull is exact where shortest(s) is convex over one interval of starts;
    # elsewhere each start gets its own binary.
    per_start = bool(np.any(np.diff(starts) != 1) or
                     np.any(_hull_value(g_a, g_b, starts) < shortest - 1e-9))
    lengths = np.arange(nt)
    kinds = (('later', tr.cost), ('first', tr.first)) if split else (('any', tr.cost),)
    options = []
    for kind, table in kinds:
        effective = table - tr.idle * lengths
        best = []
        for s, least in zip(starts, shortest):
            admissible = np.nonzero(np.isfinite(effective) & (lengths >= max(least, 1)) &
                                    (lengths <= nt - 1 - s))[0]
            if admissible.size:
                best.append(int(admissible[np.argmin(effective[admissible])]))
        if not best:
            continue
        # The allowed lengths are one interval ([d, T_max] on the grid), so the offered
        # ones are too: from the shortest finite one on.
        finite_lengths = np.nonzero(np.isfinite(effective) &
                                    (lengths >= max(int(shortest.min()), 1)))[0]
        l_lo, l_hi = int(finite_lengths[0]), max(best)
        span = np.arange(l_lo, l_hi + 1)
        a, b = lower_hull(span.astype(float), effective[span])
        options.append(_Option(kind=kind, table=table, effective=effective, l_lo=l_lo,
                               l_hi=l_hi, a=a, b=b))
    if not options:
        return None
    return _Pair(robot=robot, stage=stage, task=task, starts=starts, shortest=shortest,
                 g_a=g_a, g_b=g_b, per_start=per_start, options=options,
                 latest_finish=int(min(nt - 1, starts[-1] + max(o.l_hi for o in options))))


class _Model:
    """Columns and rows of a sparse MILP, assembled row-wise for ``highspy``."""

    def __init__(self):
        self.lower, self.upper, self.cost, self.integer = [], [], [], []
        self.row_lower, self.row_upper, self.start, self.index, self.value = \
            [], [], [0], [], []

    def column(self, lower: float, upper: float, cost: float = 0.0,
               integer: bool = False) -> int:
        self.lower.append(lower)
        self.upper.append(upper)
        self.cost.append(cost)
        self.integer.append(integer)
        return len(self.lower) - 1

    def row(self, terms: dict, lower: float, upper: float) -> None:
        """lower ≤ Σ coefficient·column ≤ upper, ``terms`` column → coefficient."""
        for col, coef in terms.items():
            if coef != 0.0:
                self.index.append(col)
                self.value.append(float(coef))
        self.start.append(len(self.index))
        self.row_lower.append(lower)
        self.row_upper.append(upper)

    def lp(self, offset: float) -> highspy.HighsLp:
        lp = highspy.HighsLp()
        lp.num_col_ = len(self.lower)
        lp.num_row_ = len(self.row_lower)
        lp.col_cost_ = np.array(self.cost, dtype=float)
        lp.col_lower_ = np.array(self.lower, dtype=float)
        lp.col_upper_ = np.array(self.upper, dtype=float)
        lp.row_lower_ = np.array(self.row_lower, dtype=float)
        lp.row_upper_ = np.array(self.row_upper, dtype=float)
        lp.offset_ = float(offset)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.start_ = np.array(self.start, dtype=np.int32)
        lp.a_matrix_.index_ = np.array(self.index, dtype=np.int32)
        lp.a_matrix_.value_ = np.array(self.value, dtype=float)
        lp.integrality_ = [highspy.HighsVarType.kInteger if i else
                           highspy.HighsVarType.kContinuous for i in self.integer]
        return lp


def _build(problem: SchedulingProblem, pairs_by_robot: dict, order: tuple,
           penalty: float | None) -> tuple[_Model, list]:
    """The MILP of the module docstring; returns it and the columns y_k (or [])."""
    nt = problem.n_time_points
    model = _Model()
    inf = highspy.kHighsInf
    assigned = {k: {} for k in range(len(order))}    # stage → {column of x_iko: 1}
    for robot, pairs in pairs_by_robot.items():
        f_prev, h_prev, latest_prev = None, None, 0
        for p in pairs:
            w_lo, w_hi = int(p.starts[0]), int(p.starts[-1])
            p.s_col = model.column(0.0, w_hi, integer=True)
            x_terms = {}
            for o in p.options:
                o.x_col = model.column(0.0, 1.0, integer=True)
                o.l_col = model.column(0.0, o.l_hi, integer=True)
                o.z_col = model.column(-inf, inf, cost=1.0)
                x_terms[o.x_col] = 1.0
                model.row({o.l_col: 1.0, o.x_col: -o.l_lo}, 0.0, inf)
                model.row({o.l_col: 1.0, o.x_col: -o.l_hi}, -inf, 0.0)
                for a, b in zip(o.a, o.b):           # z ≥ a·x + b·L
                    model.row({o.z_col: 1.0, o.x_col: -a, o.l_col: -b}, 0.0, inf)
                assigned[p.stage][o.x_col] = 1.0
            lengths = {o.l_col: 1.0 for o in p.options}
            if p.per_start:
                # Σ_w σ_w = x, s = Σ_w s_w·σ_w, Σ L ≥ Σ_w shortest_w·σ_w.
                p.sigma_cols = tuple(model.column(0.0, 1.0, integer=True) for _ in p.starts)
                model.row({**{c: 1.0 for c in p.sigma_cols},
                           **{c: -1.0 for c in x_terms}}, 0.0, 0.0)
                model.row({p.s_col: 1.0, **{c: -float(w) for c, w in
                                            zip(p.sigma_cols, p.starts)}}, 0.0, 0.0)
                model.row({**lengths, **{c: -float(least) for c, least in
                                         zip(p.sigma_cols, p.shortest)}}, 0.0, inf)
            else:
                model.row({p.s_col: 1.0, **{c: -w_lo for c in x_terms}}, 0.0, inf)
                model.row({p.s_col: 1.0, **{c: -w_hi for c in x_terms}}, -inf, 0.0)
                for a, b in zip(p.g_a, p.g_b):       # Σ L ≥ a·x + b·s
                    model.row({**lengths, **{c: -a for c in x_terms}, p.s_col: -b}, 0.0, inf)
            p.f_col = model.column(0.0, p.latest_finish if f_prev is None else
                                   max(p.latest_finish, latest_prev))
            model.row({p.f_col: 1.0, p.s_col: -1.0, **{c: -1.0 for c in lengths}}, 0.0, inf)
            if f_prev is not None:
                model.row({p.f_col: 1.0, f_prev: -1.0}, 0.0, inf)
                # s ≥ F_prev − M(1 − x): an unassigned pair has s = 0, so M is the
                # latest F_prev.
                model.row({p.s_col: 1.0, f_prev: -1.0,
                           **{c: -latest_prev for c in x_terms}}, -latest_prev, inf)
            by_kind = {o.kind: o for o in p.options}
            if 'first' in by_kind or 'later' in by_kind:
                p.h_col = model.column(0.0, 1.0)
                terms = {p.h_col: 1.0}
                if h_prev is not None:
                    terms[h_prev] = -1.0
                if 'first' in by_kind:
                    terms[by_kind['first'].x_col] = -1.0
                model.row(terms, 0.0, 0.0)
                if 'later' in by_kind:
                    later = {by_kind['later'].x_col: 1.0}
                    if h_prev is not None:
                        later[h_prev] = -1.0
                    model.row(later, -inf, 0.0)
                h_prev = p.h_col
            f_prev, latest_prev = p.f_col, max(latest_prev, p.latest_finish)
        # Tasks that cannot both be on this robot: k′ cannot finish before k's window
        # closes (implied by the rows above, but not by their LP relaxation).
        for a_index, p in enumerate(pairs):
            lo_finish = int(p.starts[0]) + min(o.l_lo for o in p.options)
            for q in pairs[a_index + 1:]:
                if int(q.starts[-1]) >= lo_finish:
                    break
                model.row({**{o.x_col: 1.0 for o in p.options},
                           **{o.x_col: 1.0 for o in q.options}}, -inf, 1.0)
    dropped = []
    for k in range(len(order)):
        terms = dict(assigned[k])
        if penalty is not None:
            col = model.column(0.0, 1.0, cost=penalty)
            dropped.append(col)
            terms[col] = 1.0
        model.row(terms, 1.0, 1.0)
    return model, dropped


def _greedy_start(problem: SchedulingProblem, pairs_by_robot: dict, m: int,
                  n_columns: int, dropped_cols: list) -> np.ndarray | None:
    """A feasible point of the MILP to start HiGHS from (None if the greedy rule leaves a
    task out and no task may be left out): the tasks in the order S, each given to the
    robot whose cheapest admissible move from its earliest possible start (the window's
    start or its free point, whichever is later) has the least effective cost c(L),
    that move taken (ties: the earlier finish, then the lower robot index)."""
    nt = problem.n_time_points
    values = np.zeros(n_columns)
    by_stage = {}
    for robot, pairs in pairs_by_robot.items():
        for p in pairs:
            by_stage.setdefault(p.stage, []).append(p)
    free = {i: 0 for i in pairs_by_robot}
    started = {i: False for i in pairs_by_robot}
    choice = {}
    for k in range(m):
        best = None
        for p in by_stage.get(k, []):
            later = np.nonzero(p.starts >= free[p.robot])[0]
            if later.size == 0:
                continue
            w = int(later[0])
            s = int(p.starts[w])
            kinds = {o.kind: o for o in p.options}
            o = kinds.get('any') or kinds.get('later' if started[p.robot] else 'first')
            if o is None:
                continue
            least = max(int(p.shortest[w]), o.l_lo)
            lengths = np.arange(least, min(o.l_hi, nt - 1 - s) + 1)
            if lengths.size == 0 or not np.isfinite(o.effective[lengths]).any():
                continue
            length = int(lengths[np.argmin(o.effective[lengths])])
            key = (float(o.effective[length]), s + length, p.robot)
            if best is None or key < best[0]:
                best = (key, p, o, w, length)
        if best is None:
            if not dropped_cols:
                return None
            values[dropped_cols[k]] = 1.0
            continue
        _, p, o, w, length = best
        choice[(p.robot, k)] = (o, w, length)
        free[p.robot] = int(p.starts[w]) + length
        started[p.robot] = True
    for robot, pairs in pairs_by_robot.items():
        f_prev, h_prev = 0.0, 0.0
        for p in pairs:
            picked = choice.get((robot, p.stage))
            if picked is not None:
                o, w, length = picked
                s = int(p.starts[w])
                values[o.x_col], values[p.s_col], values[o.l_col] = 1.0, s, length
                if p.sigma_cols:
                    values[p.sigma_cols[w]] = 1.0
                values[o.z_col] = float(np.max(o.a + o.b * length))
                f_prev = max(f_prev, s + length)
                h_prev += 1.0 if o.kind == 'first' else 0.0
            for o in p.options:
                if picked is None or o is not picked[0]:
                    values[o.z_col] = 0.0
            values[p.f_col] = f_prev
            if p.h_col >= 0:
                values[p.h_col] = h_prev
    return values


def schedule_milp(problem: SchedulingProblem, *, check: bool = True,
                  allow_unscheduled: bool = False, unscheduled_penalty: float | None = None,
                  options: MilpOptions = MilpOptions()) -> Schedule:
    """The energy-optimal schedule of ``problem`` on its time grid by the MILP of the
    module docstring, solved by HiGHS within ``options``.

    Args and the result as for ``scheduler.schedule``; the result also carries
    ``method`` = 'milp', ``lower_bound`` and ``gap`` (see the module docstring). A
    search stopped by a limit before it found any schedule returns status LIMIT.

    Raises:
        AssumptionError: ``check`` and an assumption fails.
        SchedulingError: malformed input.
    """
    started = time.perf_counter()
    if check:
        violations = check_assumptions(problem)
        if violations:
            raise AssumptionError(violations)
    n, m, nt = problem.n_robots, problem.n_tasks, problem.n_time_points
    dt = problem.time_step
    order, grid, transitions = arranged_stages(problem)
    split = {i: any(not np.array_equal(tr.first, tr.cost) for stage in transitions
                    for r, tr in stage.items() if r == i) for i in range(n)}
    pairs_by_robot = {i: [] for i in range(n)}
    for k, (j, stage) in enumerate(zip(order, transitions)):
        for i, tr in stage.items():
            p = _pair(problem, i, k, j, tr, split[i])
            if p is not None:
                pairs_by_robot[i].append(p)
    takers = {k: [p.robot for ps in pairs_by_robot.values() for p in ps if p.stage == k]
              for k in range(m)}
    penalty = None
    if allow_unscheduled:
        penalty = default_penalty(transitions) if unscheduled_penalty is None else \
            float(unscheduled_penalty)
        if not (math.isfinite(penalty) and penalty > 0.0):
            raise SchedulingError('unscheduled_penalty', 'must be finite and > 0')
    else:
        nobody = next((k for k in range(m) if not takers[k]), None)
        if nobody is not None:
            return _infeasible(problem, order, nobody, started,
                               '; '.join(_why_not(problem, order[nobody], i, dt)
                                         for i in range(n)))
    idle_total = sum(problem.idle_power_of(i) * problem.completion_time for i in range(n))
    model, dropped_cols = _build(problem, pairs_by_robot, order, penalty)
    if highspy.Highs.getThreadSchedulerNumThreads() not in (0, 1):
        # HiGHS runs the solves of a process on one scheduler, whose thread count the
        # first solve fixes; a solve that asks for another fails at once (model status
        # "Not Set"). Another user of HiGHS in the process, with its default threads,
        # may have set it up: set it up again for one.
        highspy.Highs.resetGlobalScheduler(True)
    highs = highspy.Highs()
    highs.setOptionValue('output_flag', False)
    highs.setOptionValue('threads', 1)
    highs.setOptionValue('random_seed', 0)
    highs.setOptionValue('mip_rel_gap', float(options.relative_gap))
    highs.setOptionValue('mip_max_nodes', int(options.node_limit))
    highs.setOptionValue('time_limit', float(options.time_limit_s))
    highs.passModel(model.lp(idle_total))
    start = _greedy_start(problem, pairs_by_robot, m, len(model.lower), dropped_cols)
    if start is not None:
        warm = highspy.HighsSolution()
        warm.col_value = start.tolist()
        warm.value_valid = True
        highs.setSolution(warm)
    highs.run()
    status = highs.getModelStatus()
    info = highs.getInfo()
    if status == highspy.HighsModelStatus.kInfeasible:
        # Name the first task that cannot be placed, as the DP does: schedule again with
        # the unscheduled option and report the first task it drops.
        relaxed = schedule_milp(problem, check=False, allow_unscheduled=True,
                                options=options)
        first = min((relaxed.order.index(u.task) for u in relaxed.unscheduled), default=0)
        return _infeasible(problem, order, first, started,
                           'no schedule places it together with every other task')
    if info.primal_solution_status != 2:      # kSolutionStatusFeasible
        message = (f'the MILP stopped ({highs.modelStatusToString(status)}) after '
                   f'{info.mip_node_count} nodes, {time.perf_counter() - started:.3g} s, '
                   f'before it found a schedule')
        _LOG.warning('schedule_milp: %s', message)
        return Schedule(status=ScheduleStatus.LIMIT, message=message, tasks=(), order=order,
                        time_step_s=dt, solve_time_s=time.perf_counter() - started,
                        method='milp', lower_bound=float(info.mip_dual_bound))
    values = np.asarray(highs.getSolution().col_value)
    placed = []
    for i, pairs in pairs_by_robot.items():
        first_done = False
        for p in pairs:
            chosen = [o for o in p.options if values[o.x_col] > 0.5]
            if not chosen:
                continue
            o = chosen[0]
            s = int(round(values[p.s_col]))
            length = int(round(values[o.l_col]))
            first = o.kind == 'first' or (o.kind == 'any' and not first_done)
            first_done = True
            placed.append(ScheduledTask(task=p.task, robot=i, start_s=float(grid[s]),
                                        finish_s=float(grid[s + length]),
                                        duration_s=float(length * dt),
                                        cost=float(o.table[length]), first_motion=first))
    placed.sort(key=lambda t: (order.index(t.task)))
    dropped = [order[k] for k in range(m) if not any(t.task == order[k] for t in placed)]
    motion = float(sum(t.cost for t in placed))
    idle = sum(problem.idle_power_of(i) * (problem.completion_time -
                                           sum(t.duration_s for t in placed if t.robot == i))
               for i in range(n))
    objective = motion + idle + (penalty or 0.0) * len(dropped)
    bound = min(float(info.mip_dual_bound), objective)
    gap = (objective - bound) / max(abs(objective), 1e-12)
    unscheduled = tuple(UnscheduledTask(task=j, reason=_drop_reason(
        problem, j, transitions[order.index(j)], dt)) for j in dropped)
    stop = {highspy.HighsModelStatus.kOptimal: f'proven within {options.relative_gap:.3g}',
            highspy.HighsModelStatus.kSolutionLimit: 'node limit',
            highspy.HighsModelStatus.kTimeLimit: 'time limit'}.get(
        status, highs.modelStatusToString(status))
    message = (f'{len(placed)} of {m} tasks scheduled on {n} robots by the MILP, N_t = {nt} '
               f'(Δ = {dt:.4g} s): motion {motion:.6g}, idle {idle:.6g}, total '
               f'{motion + idle:.6g}; bound {bound:.6g}, gap {100 * gap:.3g}% '
               f'({stop}, {info.mip_node_count} nodes)')
    if unscheduled:
        message += '; unscheduled: ' + ', '.join(str(u.task) for u in unscheduled)
    result = Schedule(status=ScheduleStatus.PARTIAL if unscheduled else ScheduleStatus.SUCCESS,
                      message=message, tasks=tuple(placed), order=order,
                      unscheduled=unscheduled, motion_cost=motion, idle_energy=idle,
                      total_cost=motion + idle, time_step_s=dt,
                      solve_time_s=time.perf_counter() - started, method='milp',
                      lower_bound=bound, gap=gap)
    broken = schedule_violations(problem, result)
    if broken:
        raise RuntimeError('the MILP returned a schedule that breaks its constraints: ' +
                           '; '.join(broken))
    _LOG.debug('schedule_milp: %s', message)
    return result


def _infeasible(problem, order, k, started, why) -> Schedule:
    message = (f'task {order[k]} (number {k + 1} in start order) cannot be scheduled: '
               f'{why}')
    _LOG.info('schedule_milp: infeasible: %s', message)
    return Schedule(status=ScheduleStatus.INFEASIBLE, message=message, tasks=(), order=order,
                    infeasible_task=order[k], time_step_s=problem.time_step,
                    solve_time_s=time.perf_counter() - started, method='milp')
