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
        t_opt_s: T₂, the execution time of least energy.
        t_max_s: T₄, the end of the fitted range.
        samples: The optimizations the fit used.
        max_relative_error: Largest |C(T_i) − C*(T_i)| / C*(T_i) over the samples.
    """

    form: ModelForm
    coefficients: np.ndarray
    t_min_s: float
    t_opt_s: float
    t_max_s: float
    samples: tuple[CostSample, ...]
    max_relative_error: float

    def __call__(self, t):
        """C*(T); a scalar for a scalar T, else an array."""
        value = self.form.basis(t) @ self.coefficients
        return float(value[0]) if np.ndim(t) == 0 else value

    def slope(self, t):
        """dC*/dT."""
        value = self.form.basis_derivative(t) @ self.coefficients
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
    """The weighted least-squares fit of thesis 4.3.3 through ``samples`` (≥ 2), ordered
    T₁ … T₄ (T₂ is the sample of least cost)."""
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
