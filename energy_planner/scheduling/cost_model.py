"""The optimal energy of a task as a function of its execution time (thesis 4.3.3).

With the optimal parameters θ*(T) nearly constant in T (thesis Fig. 4.3), the optimal
cost takes the forms of eq. 4.3.10:

    effort        C*(T) ≈ G₁/T³ + G₂/T + G₃ T
    energy loss   C*(T) ≈ G₁/T³ + G₂/T² + G₃/T + G₄ + G₅ T

The coefficients follow from optimizations at four execution times T₁ … T₄ (the minimum
feasible time, the free-time optimum, their long-time end and its midpoint) by the
weighted least squares of the thesis on values and slopes,

    G = {ω AᵀA + (1 − ω) A′ᵀA′}⁺ {ω Aᵀb + (1 − ω) A′ᵀb′},

with A, A′ the basis functions and their derivatives at T_i, b the optimal costs and b′
their slopes dC*/dT by the envelope theorem, in the thesis's units (seconds), unscaled:
with costs of order 10²–10⁴ and times of order 1 s the values dominate the fit even at
ω = 0.1, and the slopes decide the shape between samples.

Where θ*(T) does not stay constant, the form cannot follow C*(T): over [T₁, T₄] the
optimum of a UR10 task changes its motion (P1 of the shared benchmark rises by 7% between
T₂ and T₃ and falls again; the best coefficients of the form still miss a direct sweep by
4%). The model therefore adds to the fitted form the residuals at the samples,
interpolated by the monotone piecewise cubic of Fritsch and Carlson,

    C(T) = Σ_p G_p T^p + r(T),    r(T_i) = C*(T_i) − Σ_p G_p T_i^p,

so that it passes through every optimization and, between two of them, moves by a
cubic of the residuals that overshoots neither neighbour. The build adds samples between
the four (``build``), where the residual would otherwise be left to the form.

Where the cheapest sample is a stationary point of C*, dC*/dT = 0 there (the free-time
optimum T₂, as the build gives it), it is the least energy the task was found to need,
and the model is held at or above it:

    C(T) = max(Σ_p G_p T^p + r(T), C*(T₂)),

since the form's own minimum need not lie at T₂: on P5 of the shared benchmark the form
plus residual dipped 1.9 % below C*(T₂) between T₂ and the sample after it (4.2 % below
the swept C*(T) there), a saving no solve had shown. Samples of a cheapest point with a
slope (a curve whose minimum lies between them) leave the model as it is.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from energy_planner.trajectory.objective import Objective

DEFAULT_VALUE_WEIGHT = 0.1      # ω: the thesis uses 0.05 … 0.1


class ModelForm(enum.Enum):
    EFFORT = 'effort'               # G₁/T³ + G₂/T + G₃ T
    ENERGY_LOSS = 'energy_loss'     # G₁/T³ + G₂/T² + G₃/T + G₄ + G₅ T

    @classmethod
    def for_objective(cls, objective: Objective) -> 'ModelForm':
        if objective is Objective.EFFORT:
            return cls.EFFORT
        if objective in (Objective.ENERGY_LOSS, Objective.ENERGY_LOSS_SHARED_BUS):
            return cls.ENERGY_LOSS
        raise ValueError(f'no cost model form for objective {objective.value!r}')

    @property
    def powers(self) -> tuple[int, ...]:
        """Exponents p of the terms T^p."""
        return (-3, -1, 1) if self is ModelForm.EFFORT else (-3, -2, -1, 0, 1)

    def basis(self, t) -> np.ndarray:
        """T^p for each term, shape (len(t), n_terms)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        return t ** np.array(self.powers, dtype=float)

    def basis_derivative(self, t) -> np.ndarray:
        """d(T^p)/dT = p T^(p−1), shape (len(t), n_terms)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        p = np.array(self.powers, dtype=float)
        return p * t ** (p - 1.0)


@dataclass(frozen=True)
class CostSample:
    """One optimization of the task at a given execution time."""

    time_s: float
    cost: float
    slope: float          # dC*/dT at time_s


@dataclass(frozen=True)
class CostModel:
    """C*(T) of one robot-task pair.

    Attributes:
        form: Which of the forms of eq. 4.3.10.
        coefficients: G, one per term of the form.
        t_min_s: T₁, the minimum feasible execution time.
        t_opt_s: The execution time of least energy: the cheapest sample (T₂, unless one
            between is cheaper).
        t_max_s: T₄, the end of the fitted range.
        samples: The optimizations the fit used: T₁ … T₄, then the samples between them.
        max_relative_error: Largest relative error of the fitted form alone (without the
            interpolated residual, through which the model meets every sample) over the
            samples: how well eq. 4.3.10 describes the task.
    """

    form: ModelForm
    coefficients: np.ndarray
    t_min_s: float
    t_opt_s: float
    t_max_s: float
    samples: tuple[CostSample, ...]
    max_relative_error: float

    def __post_init__(self):
        times = np.array([s.time_s for s in self.samples], dtype=float)
        costs = np.array([s.cost for s in self.samples], dtype=float)
        residuals = costs - self.form.basis(times) @ self.coefficients
        object.__setattr__(self, '_residual', MonotoneCubic(times, residuals))
        cheapest = self.samples[int(np.argmin(costs))] if len(costs) else None
        object.__setattr__(self, '_least', cheapest.cost if cheapest is not None and
                           cheapest.slope == 0.0 else -np.inf)

    def _unclamped(self, t) -> np.ndarray:
        return self.form.basis(t) @ self.coefficients + self._residual(t)

    def __call__(self, t):
        """C*(T) (module docstring); a scalar for a scalar T, else an array."""
        value = np.maximum(self._unclamped(t), self._least)
        return float(value[0]) if np.ndim(t) == 0 else value

    def slope(self, t):
        """dC*/dT (zero where the model is held at the free-time optimum)."""
        value = self.form.basis_derivative(t) @ self.coefficients + self._residual.slope(t)
        value = np.where(self._unclamped(t) < self._least, 0.0, value)
        return float(value[0]) if np.ndim(t) == 0 else value

    def to_dict(self) -> dict:
        """Plain data (JSON-serializable)."""
        return {'form': self.form.value, 'coefficients': [float(c) for c in self.coefficients],
                't_min_s': self.t_min_s, 't_opt_s': self.t_opt_s, 't_max_s': self.t_max_s,
                'samples': [[s.time_s, s.cost, s.slope] for s in self.samples],
                'max_relative_error': self.max_relative_error}

    @classmethod
    def from_dict(cls, data: dict) -> 'CostModel':
        return cls(form=ModelForm(data['form']),
                   coefficients=np.asarray(data['coefficients'], dtype=float),
                   t_min_s=float(data['t_min_s']), t_opt_s=float(data['t_opt_s']),
                   t_max_s=float(data['t_max_s']),
                   samples=tuple(CostSample(*map(float, s)) for s in data['samples']),
                   max_relative_error=float(data['max_relative_error']))


def fit(form: ModelForm, samples, *, value_weight: float = DEFAULT_VALUE_WEIGHT) -> CostModel:
    """The weighted least-squares fit of thesis 4.3.3 through ``samples`` (≥ 2): T₁ … T₄,
    then any samples between them; the cheapest gives ``t_opt_s``."""
    samples = tuple(samples)
    if len(samples) < 2:
        raise ValueError('a cost model needs at least two samples')
    if not 0.0 <= value_weight <= 1.0:
        raise ValueError('value_weight must be in [0, 1]')
    t = np.array([s.time_s for s in samples])
    b = np.array([s.cost for s in samples])
    b_slope = np.array([s.slope for s in samples])
    a, a_slope = form.basis(t), form.basis_derivative(t)
    # The minimizer of the thesis's normal equations, computed from the stacked weighted
    # system: forming AᵀA would square its condition number (the terms T⁻³ … T are
    # nearly collinear over a short range of T). lstsq returns the minimum-norm solution,
    # as the pseudo-inverse does.
    stacked = np.vstack([np.sqrt(value_weight) * a, np.sqrt(1.0 - value_weight) * a_slope])
    target = np.concatenate([np.sqrt(value_weight) * b, np.sqrt(1.0 - value_weight) * b_slope])
    coefficients = np.linalg.lstsq(stacked, target, rcond=None)[0]
    fitted = a @ coefficients
    error = float(np.max(np.abs(fitted - b) / np.maximum(np.abs(b), 1e-12)))
    best = samples[int(np.argmin(b))]
    return CostModel(form=form, coefficients=coefficients, t_min_s=float(t.min()),
                     t_opt_s=best.time_s, t_max_s=float(t.max()), samples=samples,
                     max_relative_error=error)


class MonotoneCubic:
    """The monotone piecewise cubic Hermite interpolant of Fritsch and Carlson through
    (x_i, y_i), with Brodlie's slopes (those of PCHIP): at each interior x_i the weighted
    harmonic mean of the neighbouring secants (zero where they differ in sign or one is
    zero), at most three times either, and at the ends the end secant,
    so that y moves monotonically between neighbours wherever the data do. Constant
    beyond the ends (their values); zero without points. Points closer than 10⁻⁹ s to an
    earlier one are left out (equal times would leave the cubic undefined)."""

    def __init__(self, x: np.ndarray, y: np.ndarray):
        order = np.argsort(x, kind='stable')
        x, y = np.asarray(x, dtype=float)[order], np.asarray(y, dtype=float)[order]
        keep = np.concatenate([[True], np.diff(x) > 1e-9]) if len(x) else np.zeros(0, bool)
        self.x, self.y = x[keep], y[keep]
        self.m = np.zeros_like(self.y)
        if len(self.x) < 2:
            return
        h = np.diff(self.x)
        secant = np.diff(self.y) / h
        self.m[0], self.m[-1] = secant[0], secant[-1]
        w1, w2 = 2.0 * h[1:] + h[:-1], h[1:] + 2.0 * h[:-1]
        same_sign = secant[:-1] * secant[1:] > 0.0
        with np.errstate(divide='ignore', invalid='ignore'):
            mean = (w1 + w2) / (w1 / secant[:-1] + w2 / secant[1:])
        self.m[1:-1] = np.where(same_sign, mean, 0.0)

    def _locate(self, t):
        """t as an array, its span i, the span's length h and u = (t − x_i)/h ∈ [0, 1]
        (t clamped to the ends)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        inside = np.clip(t, self.x[0], self.x[-1])
        i = np.clip(np.searchsorted(self.x, inside) - 1, 0, len(self.x) - 2)
        h = self.x[i + 1] - self.x[i]
        return t, i, h, (inside - self.x[i]) / h

    def _combine(self, i, h, basis) -> np.ndarray:
        """Σ of the Hermite basis (h00, h10, h01, h11) times (y_i, h m_i, y_i+1, h m_i+1)."""
        h00, h10, h01, h11 = basis
        return (h00 * self.y[i] + h10 * h * self.m[i] + h01 * self.y[i + 1] +
                h11 * h * self.m[i + 1])

    def __call__(self, t) -> np.ndarray:
        if len(self.x) < 2:
            return np.full(np.shape(np.atleast_1d(t)), self.y[0] if len(self.y) else 0.0)
        t, i, h, u = self._locate(t)
        return self._combine(i, h, (2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u,
                                    -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2))

    def slope(self, t) -> np.ndarray:
        if len(self.x) < 2:
            return np.zeros(np.shape(np.atleast_1d(t)))
        t, i, h, u = self._locate(t)
        value = self._combine(i, h, (6 * u ** 2 - 6 * u, 3 * u ** 2 - 4 * u + 1,
                                     -6 * u ** 2 + 6 * u, 3 * u ** 2 - 2 * u)) / h
        return np.where((t < self.x[0]) | (t > self.x[-1]), 0.0, value)
