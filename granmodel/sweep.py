"""Parameter sweeps over any field of a Problem, warm-started, with step halving on failure."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from granmodel.solvers.solution import Solution


@dataclass
class SweepResult:
    """Solutions of a sweep in input order; failed points stay in, flagged ``converged = False``."""

    path: str
    values: list
    solutions: list = field(default_factory=list)

    @property
    def failures(self) -> list:
        return [v for v, s in zip(self.values, self.solutions) if not s.converged]

    def table(self) -> dict:
        """Column per summary key (numeric keys only) plus the swept values."""
        keys = [k for k, v in self.solutions[0].summary.items() if isinstance(v, (int, float, bool))]
        out = {self.path: np.asarray(self.values, float)}
        for k in keys:
            out[k] = np.array([s.summary.get(k, np.nan) for s in self.solutions], dtype=float)
        return out


def _solve_with_halving(problem: Problem, path: str, value, previous: Solution | None, previous_value,
                        depth: int = 0) -> Solution:
    target = problem.replace(path, value)
    sol = Simulation(target).solve(warm_start=previous)
    if sol.converged or previous is None or depth >= 4 or not isinstance(value, (int, float)):
        return sol
    middle = 0.5 * (previous_value + value)  # natural-parameter continuation: halve the step
    mid = _solve_with_halving(problem, path, middle, previous, previous_value, depth + 1)
    if not mid.converged:
        return sol
    return _solve_with_halving(problem, path, value, mid, middle, depth + 1)


def sweep(problem: Problem, path: str, values, progress: bool = True) -> SweepResult:
    """Solve ``problem`` with the dotted field ``path`` set to each of ``values`` in turn.

    One compiled CasADi problem serves the whole sweep; each point starts from the
    previous converged solution, and a failed step is retried through midpoints.
    """
    values = list(values)
    result = SweepResult(path, values)
    previous, previous_value = None, None
    for value in tqdm(values, desc=path, disable=not progress, leave=False):
        sol = _solve_with_halving(problem, path, value, previous, previous_value)
        result.solutions.append(sol)
        if sol.converged and sol.state is not None:
            previous, previous_value = sol, value
    return result
