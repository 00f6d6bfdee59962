"""The QP subproblem of the SQP (``sqp``), solved by DAQP's dual active-set method.

    minimize ½ dᵀ B d + gᵀ d
    subject to c + J d ≤ 0,  A_eq (x + d) = b_eq,  l − x ≤ d ≤ u − x

DAQP (Arnström, Bemporad, Axehill 2022) factors B once and works on the dual, adding
and removing one row at a time; it is started from the active set of the previous
subproblem, which near convergence is the final one, so that most subproblems end after
a few pivots. Chosen by measurement against ProxQP, PIQP, HiGHS and quadprog on the
SQP's own subproblems (``bench/qp_solvers.py``; docs/BENCHMARKS.md, "QP subproblem"). The
second-order correction of a step (``Subproblem.correct``) changes only the rows' bounds,
so that it reuses the factorizations of B and of the rows (most of a solve's time at a
hundred variables and more: 5 of 5.5 ms at P5 refined to k = 16) and the working set
where the step ended.

Where the linearized rows admit no step (far from feasibility, or within a short step
bound), the subproblem is solved in its elastic form: a slack t_i ≥ 0 per inequality row,

    minimize ½ dᵀ B d + gᵀ d + ρ Σ t_i + ½ δ ‖t‖²   subject to  c + J d ≤ t,  t ≥ 0,  …,

a step that reduces the ℓ₁ violation of the linearization (the measure of the SQP's merit
function), with ρ large against ‖g‖.
"""
from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

# DAQP's representation of an absent bound.
INFINITY = 1e30
EQUALITY = 5
ACTIVE = 1
# Relative regularization of B (DAQP needs it positive definite).
REGULARIZATION = 1e-9
ELASTIC_WEIGHT = 1e3
ELASTIC_REGULARIZATION = 1e-3
DAQP_OPTIMAL = (1, 2)      # optimal; optimal with a soft constraint / subopt. bound
# DAQP's primal tolerance in ``least_change``: its default, 10⁻⁶, leaves a row violated
# by up to ten times the SQP's feasibility tolerance (10⁻⁷), which a projection onto the
# rows is there to meet.
PROJECTION_TOLERANCE = 1e-10


@dataclass(frozen=True)
class Step:
    """The QP's solution d and its multipliers (signs such that the stationarity of the
    Lagrangian reads B d + g + Jᵀλ + A_eqᵀμ + ν = 0, λ ≥ 0)."""

    d: np.ndarray
    multipliers: np.ndarray
    equality_multipliers: np.ndarray
    bound_multipliers: np.ndarray
    elastic: bool = False


class Subproblem:
    """The subproblems of one SQP run: fixed bounds and equalities, |d_i| ≤ ``step_bound``,
    and the active set carried from one solve to the next (over every row, also those a
    solve leaves out)."""

    def __init__(self, size: int, lower: np.ndarray, upper: np.ndarray, a_eq: np.ndarray,
                 b_eq: np.ndarray, step_bound: float = INFINITY):
        self.size = size
        self.step_bound = step_bound
        self.lower = np.where(np.isfinite(lower), lower, -INFINITY)
        self.upper = np.where(np.isfinite(upper), upper, INFINITY)
        self.a_eq = a_eq
        self.b_eq = b_eq
        self._active_bounds = np.zeros(size, bool)
        self._active_rows = None
        # The DAQP workspace of the last solve with its bounds, while it held its rows.
        self._model = None

    def active_rows(self, m: int) -> np.ndarray:
        """The rows active in the last solve (none before the first)."""
        if self._active_rows is None or len(self._active_rows) != m:
            return np.zeros(m, bool)
        return self._active_rows

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, c: np.ndarray,
              jacobian: np.ndarray, x: np.ndarray, rows: np.ndarray | None = None
              ) -> Step | None:
        """The step at x with the inequality rows ``rows`` (a mask over c; default all),
        ``jacobian`` their ∇c in order; None where DAQP finds no solution even to the
        elastic form. The multipliers of the rows left out are zero."""
        n, m_all, p = self.size, len(c), len(self.b_eq)
        rows = np.ones(m_all, bool) if rows is None else rows
        c_in, jac_in = c[rows], jacobian
        m = len(c_in)
        h = _regularized(hessian)
        a = np.vstack([jac_in, self.a_eq]) if p else jac_in
        eq_rhs = self.b_eq - self.a_eq @ x if p else np.zeros(0)
        upper = np.concatenate([np.minimum(self.upper - x, self.step_bound), -c_in, eq_rhs])
        lower = np.concatenate([np.maximum(self.lower - x, -self.step_bound),
                                np.full(m, -INFINITY), eq_rhs])
        sense = np.zeros(n + m + p, dtype=np.int32)
        sense[n + m:] = EQUALITY
        sense[:n][self._active_bounds] = ACTIVE
        sense[n:n + m][self.active_rows(m_all)[rows]] = ACTIVE
        model = daqp.Model()
        flag, _ = model.setup(h, gradient, np.ascontiguousarray(a), upper, lower, sense)
        if flag >= 0:
            d, _, flag, info = model.solve()
        elastic = flag not in DAQP_OPTIMAL
        self._model = None if elastic else (model, rows, upper, lower)
        if elastic:
            d, flag, lam = self._elastic(h, gradient, c_in, a, upper, lower, sense)
            if flag not in DAQP_OPTIMAL:
                return None
        else:
            lam = np.asarray(info['lam'])
        return self._step(d, lam, rows, elastic)

    def correct(self, c: np.ndarray) -> Step | None:
        """The last subproblem with the rows' values c in place of its own (the same B,
        gradient, Jacobian and x): the second-order correction of its step. DAQP keeps
        the factorizations and starts from the working set the last solve ended in.
        None where the last subproblem was elastic or this one has no solution."""
        if self._model is None:
            return None
        model, rows, upper, lower = self._model
        n, m = self.size, int(rows.sum())
        upper = upper.copy()
        upper[n:n + m] = -c[rows]
        if model.update(bupper=upper, blower=lower) < 0:
            return None
        d, _, flag, info = model.solve()
        if flag not in DAQP_OPTIMAL:
            return None
        return self._step(d, np.asarray(info['lam']), rows, False)

    def _step(self, d, lam, rows, elastic) -> Step:
        """The Step of DAQP's solution d and multipliers lam (bounds, rows, equalities),
        and the active set it leaves for the next solve."""
        n, m = self.size, int(rows.sum())
        multipliers = np.zeros(len(rows))
        multipliers[rows] = lam[n:n + m]
        self._active_bounds = lam[:n] != 0.0
        self._active_rows = multipliers != 0.0
        return Step(np.asarray(d)[:n], multipliers, lam[n + m:], lam[:n], elastic)

    def _elastic(self, h, gradient, c, a, upper, lower, sense):
        """The elastic form: variables (d, t), rows c_i + J_i d − t_i ≤ 0 and t ≥ 0 for the
        rows violated at x (c_i > 0), the others as they are: d = 0, t = c⁺ is feasible
        (x keeps the bounds and the linear equalities), and the ℓ₁ violation it minimizes
        is the merit function's, without letting a row that holds at x give way. One slack
        per violated row, not per row: the subproblem grows by the few rows a step broke
        (all of them where none is violated, as after a numerical failure).
        Returns (d, DAQP's flag, multipliers of the bounds on d, the rows and the
        equalities)."""
        n, m = self.size, len(c)
        p = len(a) - m
        soft = np.flatnonzero(c > 0.0)
        if not len(soft):
            soft = np.arange(m)
        k = len(soft)
        weight = ELASTIC_WEIGHT * (1.0 + float(np.abs(gradient).max()))
        h_e = np.zeros((n + k, n + k))
        h_e[:n, :n] = h
        h_e[n:, n:] = ELASTIC_REGULARIZATION * (1.0 + float(np.trace(h)) / n) * np.eye(k)
        slack = np.zeros((len(a), k))
        slack[soft, np.arange(k)] = -1.0
        a_e = np.ascontiguousarray(np.hstack([a, slack]))
        upper_e = np.concatenate([upper[:n], np.full(k, INFINITY), upper[n:]])
        lower_e = np.concatenate([lower[:n], np.zeros(k), lower[n:]])
        sense_e = np.zeros(len(upper_e), dtype=np.int32)
        sense_e[n + k + m:] = sense[n + m:]
        d, _, flag, info = daqp.solve(h_e, np.concatenate([gradient, np.full(k, weight)]),
                                      a_e, upper_e, lower_e, sense_e)
        if flag not in DAQP_OPTIMAL:
            return np.zeros(n), flag, np.zeros(n + m + p)
        lam = np.asarray(info['lam'])
        return np.asarray(d)[:n], flag, np.concatenate([lam[:n], lam[n + k:]])


def _regularized(hessian: np.ndarray) -> np.ndarray:
    """(B + Bᵀ)/2 + δ I, δ = REGULARIZATION · (1 + tr B / n)."""
    h = 0.5 * (hessian + hessian.T)
    delta = REGULARIZATION * (1.0 + max(float(np.trace(h)), 0.0) / len(h))
    return h + delta * np.eye(len(h))


def least_change(a: np.ndarray, b: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 a_eq: np.ndarray, b_eq: np.ndarray) -> np.ndarray | None:
    """The shortest step onto a polyhedron,

        argmin ½‖d‖²  subject to  a d ≤ b,  lower ≤ d ≤ upper,  a_eq d = b_eq,

    by DAQP, every row held to PROJECTION_TOLERANCE; None where no d satisfies them."""
    n = a.shape[1]
    rows = np.ascontiguousarray(np.vstack([a, a_eq]))
    upper_all = np.concatenate([np.minimum(upper, INFINITY), b, b_eq])
    lower_all = np.concatenate([np.maximum(lower, -INFINITY), np.full(len(b), -INFINITY),
                                b_eq])
    sense = np.zeros(len(upper_all), dtype=np.int32)
    sense[n + len(b):] = EQUALITY
    d, _, flag, _ = daqp.solve(np.eye(n), np.zeros(n), rows, upper_all, lower_all, sense,
                               primal_tol=PROJECTION_TOLERANCE)
    return np.asarray(d) if flag in DAQP_OPTIMAL else None

