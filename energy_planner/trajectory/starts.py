"""Initial guesses of a plan beyond ``DecisionLayout.initial_guess``: where its local
optimum depends on the basin it starts in, other starts reach other optima.

* **Held durations** (``held_durations``): where durations are free, the first
  iterations trade time against the path's shape before the shape has found its basin,
  and settle in the nearest one (a short effort plan that keeps the arm stretched, for
  one). The same problem with the guess's durations given first lets the path find the
  basin that this much time affords (folding the elbow, say); the free problem then
  moves the durations from there. Not for energy loss over a single sector (either
  objective): there the free plan from the guess itself finds as cheap an optimum,
  sooner. Measured on P4, the README's service example, O2 and 14 random single-sector
  problems of 0–8 kg: without the held start the same cost within 0.02 % in 14, 1.9 %
  less in two and 0.6 % more in one (a 0.56 J motion), in 0.38–0.97 of the CPU time
  (P4: 0.57). With a via point the held start pays (P6: 1.75 % cheaper), and for effort
  (P2: 10.9 %).
* **Stretched** (``stretched``): the guess with one sector's duration doubled before its
  durations are held (a given total keeps its value, so the others shrink): where
  passing times are free, the optimum depends on which sector takes the time (P5's
  C*(T) switches between a via point passed early and late); where only the total is
  free, a longer motion. These are starts 2 … S + 1 of ``options.starts``, where the
  durations are held at all (not for energy loss over a single sector).
* **Perturbed** (``perturbed``): the interior control points displaced at random and
  free durations scaled, seeded by the start's index so that plans are reproducible;
  the starts after those.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.problem import DecisionLayout, Duration, TrajectoryProblem

# Standard deviation of the displacement of interior control points in perturbed starts.
START_SPREAD_RAD = 0.5
# The names of the starts, which ``PlanResult.start`` reports.
DEFAULT_GUESS = 'default guess'
HELD_GUESS = 'default guess, durations held'


def given_name(index: int) -> str:
    """The name of ``plan``'s start ``initial[index]``."""
    return f'initial[{index}]'


def stretched_name(sector: int) -> str:
    return f'default guess, sector {sector} stretched, durations held'


def perturbed_name(first: str, index: int) -> str:
    """The name of start ``index``, a perturbed copy of the start named ``first``."""
    return f'{first}, perturbed ({index})'


def held_durations(problem: TrajectoryProblem, x: np.ndarray) -> TrajectoryProblem | None:
    """``problem`` with every free sector duration held at that of x (interior passing
    times and the total duration given); None where none is free, the objective is the
    duration itself, or energy over a single sector (module docstring). Free waypoint
    positions, velocities and accelerations stay free."""
    layout = problem.layout
    if problem.objective is Objective.TIME or all(i is None for i in layout.duration):
        return None
    if problem.objective is not Objective.EFFORT and problem.n_sectors == 1:
        return None
    times = np.concatenate([[0.0], np.cumsum(layout.durations(x))])
    last = len(problem.waypoints) - 1
    waypoints = tuple(dataclasses.replace(w, time=float(times[i])) if 0 < i < last else w
                      for i, w in enumerate(problem.waypoints))
    return dataclasses.replace(problem, waypoints=waypoints,
                               duration=Duration.given(float(times[-1])))


def stretched(layout: DecisionLayout, x: np.ndarray, sector: int) -> np.ndarray:
    """x with the duration of ``sector`` doubled, the trajectory uniformly time-scaled per
    sector (``DecisionLayout.warm_start``: given passing times and total kept)."""
    durations = layout.durations(x)
    durations[sector] *= 2.0
    return layout.warm_start(layout.reduced(x), durations)


def perturbed(layout: DecisionLayout, x0: np.ndarray, index: int) -> np.ndarray:
    """x0 with its interior control points displaced by N(0, START_SPREAD_RAD²) and its
    free durations scaled by U(0.7, 1.6), from the generator seeded by ``index``, within
    the bounds."""
    rng = np.random.default_rng(index)
    x = x0.copy()
    for block in layout.interior:
        x[block] += rng.normal(0.0, START_SPREAD_RAD, block.stop - block.start)
    for i in layout.duration:
        if i is not None:
            x[i] *= rng.uniform(0.7, 1.6)
    lower, upper = layout.bounds()
    return np.clip(x, lower, upper)
