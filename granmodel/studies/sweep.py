"""Parameter sweeps over any field of a Problem, warm-started, with step halving on failure."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from granmodel.solution import Solution
from granmodel.solvers.newton import NewtonSolver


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


def _start_discretisation(problem: Problem, previous: Solution | None) -> Problem:
    """Start on the mesh the previous point ended on (halved if its error estimate was far below
    target) and, for the anisotropic model, at its truncation depth."""
    opts = problem.solver
    if previous is None:
        return problem
    before = previous.problem.solver
    if before.truncation_depth > opts.truncation_depth:
        problem = problem.replace("solver.truncation_depth", before.truncation_depth)
    if previous.solver.mesh_intervals <= opts.mesh_intervals:
        return problem
    n = previous.solver.mesh_intervals
    if previous.solver.error_estimate < opts.target_error / 100.0:
        n //= 2
    return problem.replace("solver.mesh_intervals", max(n, opts.mesh_intervals))


def _solve_with_halving(problem: Problem, path: str, value, previous: Solution | None, previous_value,
                        solver: NewtonSolver, depth: int = 0) -> Solution:
    target = _start_discretisation(problem.replace(path, value), previous)
    sol = Simulation(target, solver).solve(warm_start=previous)
    if sol.converged or previous is None or depth >= 4 or not isinstance(value, (int, float)):
        return sol
    middle = 0.5 * (previous_value + value)  # natural-parameter continuation: halve the step
    mid = _solve_with_halving(problem, path, middle, previous, previous_value, solver, depth + 1)
    if not mid.converged:
        return sol
    return _solve_with_halving(problem, path, value, mid, middle, solver, depth + 1)


def sweep_solver(problem: Problem) -> NewtonSolver:
    """The one Newton solver of a sweep: its points share factorisations (each starts from its
    neighbour's Jacobian), on purpose and visibly."""
    return NewtonSolver(problem.solver.tolerance, problem.solver.max_iterations)


def sweep(problem: Problem, path: str, values, progress: bool = True, solver: NewtonSolver | None = None) -> SweepResult:
    """Solve ``problem`` with the dotted field ``path`` set to each of ``values`` in turn.

    One compiled CasADi problem per mesh serves the whole sweep; each point starts from the
    previous converged solution on the mesh that point ended on (refined meshes carry
    over; halved when the error estimate had a factor 100 to spare), and a failed step is
    retried through midpoints.
    """
    values = list(values)
    result = SweepResult(path, values)
    previous, previous_value = None, None
    solver = sweep_solver(problem) if solver is None else solver
    for value in tqdm(values, desc=path, disable=not progress, leave=False):
        sol = _solve_with_halving(problem, path, value, previous, previous_value, solver)
        result.solutions.append(sol)
        if sol.converged and sol.state is not None:
            previous, previous_value = sol, value
    return result


@dataclass
class Optimum:
    """Maximiser of a summary key over one field; ``converged`` only if every solve it used converged."""

    path: str
    key: str
    value: float
    objective: float
    converged: bool
    evaluations: int
    solution: Solution | None = None
    message: str = ""


def maximise(problem: Problem, path: str, key: str, low: float, high: float, grid: int = 10,
             xtol: float = 0.05) -> Optimum:
    """Maximise ``summary[key]`` over ``path`` ∈ [low, high] (e.g. the θ of largest mass flow, Fig 6.38).

    A warm-started sweep on ``grid`` points brackets the maximum; bounded Brent
    (scipy ``minimize_scalar``) refines it to ``xtol``, each solve a sweep step from the
    nearest converged solution (its mesh, warm start and step halving).  A failed solve anywhere makes the result unconverged.
    """
    from scipy.optimize import minimize_scalar

    values = list(np.linspace(low, high, grid))
    solver = sweep_solver(problem)
    coarse = sweep(problem, path, values, progress=False, solver=solver)
    if coarse.failures:
        return Optimum(path, key, np.nan, np.nan, False, grid, message=f"failed at {path} = {coarse.failures}")
    objective = np.array([s.summary[key] for s in coarse.solutions])
    if np.ptp(objective) <= 1e-9 * (1.0 + np.max(np.abs(objective))):  # summaries are O(1) (units σ, g)
        return Optimum(path, key, np.nan, float(objective[0]), True, grid,
                       message=f"{key} is constant on the grid: no maximiser")
    best = int(np.argmax(objective))
    solved = dict(zip(values, coarse.solutions))

    def negative(v):
        near = min(solved, key=lambda u: abs(u - v))
        sol = _solve_with_halving(problem, path, float(v), solved[near], near, solver)
        solved[float(v)] = sol
        return -sol.summary[key] if sol.converged else np.inf

    lo, hi = values[max(best - 1, 0)], values[min(best + 1, grid - 1)]
    res = minimize_scalar(negative, bounds=(lo, hi), method="bounded", options={"xatol": xtol})
    sol = solved[float(res.x)]
    failed = [v for v, s in solved.items() if not s.converged]
    return Optimum(path, key, float(res.x), -float(res.fun), not failed and sol.converged, len(solved), sol,
                   f"failed at {path} = {failed}" if failed else "")
