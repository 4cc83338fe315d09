"""Parameter sweeps over any field of a Problem, warm-started, with step halving on failure.

A sweep keeps what it solved: every value is validated before the first solve, a point whose solve
raises becomes a failed point carrying the reason (:meth:`Solution.failed`) and the sweep goes on
(unless ``stop_on_error``), and Ctrl-C returns the points finished so far (``interrupted``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydantic import ValidationError
from tqdm.auto import tqdm

from granmodel import registry
from granmodel.errors import GranmodelError, InputError
from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from granmodel.solution import Solution
from granmodel.solvers.newton import NewtonSolver

#: Exceptions of one point's solve that make it a failed point instead of ending the sweep.
POINT_ERRORS = (GranmodelError, ValueError, RuntimeError, ArithmeticError)


@dataclass
class SweepResult:
    """Solutions of a sweep in input order; failed points stay in, flagged ``converged = False``.

    ``values`` are the requested values, ``solutions`` those attempted (fewer than ``values`` when
    the sweep was ``interrupted`` or stopped at an error: ``stopped`` says why); ``problem`` is the
    swept problem.
    """

    path: str
    values: list
    solutions: list = field(default_factory=list)
    problem: Problem | None = None
    interrupted: bool = False
    stopped: str = ""

    @property
    def done(self) -> list:
        """The values attempted (in order), one per solution."""
        return self.values[:len(self.solutions)]

    @property
    def complete(self) -> bool:
        return len(self.solutions) == len(self.values)

    @property
    def failures(self) -> list:
        """Values whose point did not converge (including those whose solve raised)."""
        return [v for v, s in zip(self.values, self.solutions) if not s.converged]

    @property
    def statuses(self) -> list:
        return [s.status for s in self.solutions]

    @property
    def flagged(self) -> list:
        """Values whose point converged with a model limit exceeded (status "flagged")."""
        return [v for v, s in zip(self.values, self.solutions) if s.status == "flagged"]

    def table(self) -> dict:
        """Column per numeric summary key (NaN where a point lacks it, e.g. a failed point) plus the
        swept values, ``converged`` (bool) and ``status`` (str)."""
        keys = []
        for s in self.solutions:
            keys += [k for k, v in s.summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
                     and k not in keys]
        out = {self.path: np.asarray(self.done, float)}
        for k in keys:
            out[k] = np.array([s.summary.get(k, np.nan) for s in self.solutions], dtype=float)
        out["converged"] = np.array([bool(s.converged) for s in self.solutions], dtype=bool)
        out["status"] = np.array(self.statuses, dtype=object)
        return out

    def to_dict(self) -> dict:
        """What ``granmodel sweep --json`` writes: the swept problem, the table, and per point its
        status, flags and solver message; ``failures``, ``flagged``, ``interrupted``, ``complete``."""
        table = self.table()
        return {
            "field": self.path,
            "values": list(self.values),
            "problem": None if self.problem is None else self.problem.model_dump(mode="json", by_alias=True),
            "table": {k: v.tolist() for k, v in table.items()},
            "points": [{"value": v, "status": s.status, "model": s.model,
                        "flags": list(s.flags) + [n for n in s.limit_notes if n not in s.flags],
                        "message": s.solver.message, "mesh_intervals": s.solver.mesh_intervals,
                        "error_estimate": s.solver.error_estimate}
                       for v, s in zip(self.values, self.solutions)],
            "failures": self.failures,
            "flagged": self.flagged,
            "interrupted": self.interrupted,
            "complete": self.complete,
            "stopped": self.stopped,
        }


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
    if previous.solver.error_estimate is not None and previous.solver.error_estimate < opts.target_error / 100.0:
        n //= 2
    return problem.replace("solver.mesh_intervals", max(n, opts.mesh_intervals))


def _solve_with_halving(problem: Problem, path: str, value, previous: Solution | None, previous_value,
                        solver: NewtonSolver, depth: int = 0) -> Solution:
    target = _start_discretisation(problem.replace(path, value), previous)
    sol = Simulation(target, solver).solve(warm_start=previous)
    if sol.converged or previous is None or depth >= 4 or not isinstance(value, (int, float)):
        return sol
    middle = 0.5 * (previous_value + value)  # natural-parameter continuation: halve the step
    try:
        mid = _solve_with_halving(problem, path, middle, previous, previous_value, solver, depth + 1)
    except POINT_ERRORS:
        return sol
    if not mid.converged:
        return sol
    return _solve_with_halving(problem, path, value, mid, middle, solver, depth + 1)


def sweep_solver(problem: Problem) -> NewtonSolver:
    """The one Newton solver of a sweep: its points share factorisations (each starts from its
    neighbour's Jacobian), on purpose and visibly."""
    return NewtonSolver(problem.solver.tolerance, problem.solver.max_iterations)


def _model_name(problem: Problem) -> str:
    try:
        return registry.model_name(problem)
    except Exception:  # noqa: BLE001 - only a label for the failed record
        return "?"


def validate_values(problem: Problem, path: str, values) -> list:
    """The problems of a sweep, each validated (``Problem.replace``) before anything is solved;
    :class:`InputError` naming the field and the first invalid value."""
    values = list(values)
    if not values:
        raise InputError(f"sweep of '{path}': no values given")
    problems = []
    for value in values:
        try:
            problems.append(problem.replace(path, value))
        except ValidationError as exc:
            why = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()[:3])
            raise InputError(f"sweep of '{path}': value {value!r} is invalid ({why})") from exc
        except KeyError as exc:  # no such field
            raise InputError(f"sweep of '{path}': {exc.args[0] if exc.args else exc}") from exc
        except (ValueError, TypeError) as exc:
            raise InputError(f"sweep of '{path}': value {value!r}: {exc}") from exc
    return problems


def solve_point(problem: Problem, path: str, value, previous: Solution | None, previous_value,
                solver: NewtonSolver) -> Solution:
    """One sweep point (warm start, step halving); a solve that raises one of :data:`POINT_ERRORS`
    gives :meth:`Solution.failed` with the reason instead."""
    t0 = time.perf_counter()
    try:
        return _solve_with_halving(problem, path, value, previous, previous_value, solver)
    except POINT_ERRORS as exc:
        target = problem.replace(path, value)
        return Solution.failed(target, _model_name(target), exc, time.perf_counter() - t0)


def sweep(problem: Problem, path: str, values, progress: bool = True, solver: NewtonSolver | None = None,
          stop_on_error: bool = False) -> SweepResult:
    """Solve ``problem`` with the dotted field ``path`` set to each of ``values`` in turn.

    One compiled CasADi problem per mesh serves the whole sweep; each point starts from the
    previous converged solution on the mesh that point ended on (refined meshes carry
    over; halved when the error estimate had a factor 100 to spare), and a failed step is
    retried through midpoints.

    Every value is validated first (:class:`InputError` before any solve).  A point whose solve
    raises becomes a failed point (status "not_converged", the reason in its flags and
    ``solver.message``); the sweep goes on, or stops there if ``stop_on_error`` (``stopped`` says
    why).  Ctrl-C (KeyboardInterrupt) returns the points finished so far with ``interrupted = True``.
    """
    values = list(values)
    validate_values(problem, path, values)
    result = SweepResult(path, values, problem=problem)
    previous, previous_value = None, None
    solver = sweep_solver(problem) if solver is None else solver
    try:
        for value in tqdm(values, desc=path, disable=not progress, leave=False):
            sol = solve_point(problem, path, value, previous, previous_value, solver)
            result.solutions.append(sol)
            if sol.converged and sol.state is not None:
                previous, previous_value = sol, value
            elif stop_on_error and sol.summary.get("state") == "failed":
                result.stopped = f"stopped at {path} = {value!r}: {sol.solver.message}"
                break
    except KeyboardInterrupt:
        result.interrupted = True
        result.stopped = f"interrupted after {len(result.solutions)} of {len(values)} points"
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
    if coarse.interrupted:
        raise KeyboardInterrupt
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
        sol = solve_point(problem, path, float(v), solved[near], near, solver)
        solved[float(v)] = sol
        return -sol.summary[key] if sol.converged else np.inf

    lo, hi = values[max(best - 1, 0)], values[min(best + 1, grid - 1)]
    res = minimize_scalar(negative, bounds=(lo, hi), method="bounded", options={"xatol": xtol})
    sol = solved[float(res.x)]
    failed = [v for v, s in solved.items() if not s.converged]
    return Optimum(path, key, float(res.x), -float(res.fun), not failed and sol.converged, len(solved), sol,
                   f"failed at {path} = {failed}" if failed else "")
