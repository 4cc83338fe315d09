"""Parameter sweeps over any field of a Problem, warm-started, with step halving on failure.

A sweep keeps what it solved: every value is validated before the first solve, a point whose solve
raises becomes a failed point carrying the reason (:meth:`Solution.failed`) and the sweep goes on
(unless ``stop_on_error``), and Ctrl-C returns the points finished so far (``interrupted``).
"""
from __future__ import annotations

import itertools
import logging
import time
from dataclasses import dataclass, field

import numpy as np
from pydantic import ValidationError
from tqdm import tqdm  # the terminal bar: tqdm.auto warns in a notebook kernel without ipywidgets

from granmodel import registry
from granmodel.discretisation.meshes import coarsening, same_mesh
from granmodel.errors import GranmodelError, InputError
from granmodel.io import atomic_write_json, atomic_write_text, envelope, read_result, strict
from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from granmodel.solution import Discrete, HalfMesh, Solution, declared_outputs
from granmodel.solvers.newton import NewtonSolver
from granmodel.version import __version__

log = logging.getLogger(__name__)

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
        out = {self.path: np.asarray(self.done, float)}
        for k in _numeric_keys(self.solutions):
            out[k] = np.array([s.summary.get(k, np.nan) for s in self.solutions], dtype=float)
        out["converged"] = np.array([bool(s.converged) for s in self.solutions], dtype=bool)
        out["status"] = np.array(self.statuses, dtype=object)
        return out

    def to_dict(self) -> dict:
        """What ``granmodel sweep --json`` writes (granmodel's one JSON shape, kind "sweep"): the swept
        field, values and problem, the table, and per point its value, status, summary, flags and
        solver report; ``failures``, ``flagged``, ``interrupted``, ``complete``.  :meth:`from_json`
        reads it back and :meth:`rerun` repeats it."""
        table = self.table()
        data = envelope("sweep", {
            "field": self.path,
            "values": list(self.values),
            "problem": None if self.problem is None else self.problem.model_dump(mode="json", by_alias=True),
            "table": {k: v.tolist() for k, v in table.items()},
            "points": [_point_record(v, s) for v, s in zip(self.values, self.solutions)],
            "failures": self.failures,
            "flagged": self.flagged,
            "interrupted": self.interrupted,
            "complete": self.complete,
            "stopped": self.stopped,
        })
        return data

    def to_json(self, path) -> None:
        """Write :meth:`to_dict` as strict JSON, atomically."""
        atomic_write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict) -> "SweepResult":
        """A SweepResult from :meth:`to_dict`'s data; its points are loaded :class:`Solution` records
        (summary, status, flags, solver report; no profiles)."""
        problem = None if data.get("problem") is None else Problem.model_validate(data["problem"])
        result = cls(data["field"], list(data["values"]), problem=problem, interrupted=bool(data["interrupted"]),
                     stopped=data.get("stopped", ""))
        result.solutions = [_point_solution(problem, data["field"], rec) for rec in data["points"]]
        return result

    @classmethod
    def from_json(cls, path) -> "SweepResult":
        """Read a sweep written by :meth:`to_json` (or ``granmodel sweep --json``)."""
        return cls.from_dict(read_result(path, "sweep"))

    def rerun(self, progress: bool = False) -> "SweepResult":
        """The same sweep solved again (its recorded problem, field and values)."""
        if self.problem is None:
            raise InputError("this sweep did not record its problem; it cannot be re-run")
        return sweep(self.problem, self.path, self.values, progress=progress)

    def to_dataframe(self, units: str = "dimensionless"):
        """The table as a :class:`pandas.DataFrame` indexed by the swept field: numeric summary keys,
        ``converged`` (bool), ``status``, ``flags`` (joined with '; '); ``units="si"`` converts every key
        the points' problems can make dimensional (per point: the swept field may be the particle size).
        ``df.attrs['units']`` maps columns to units."""
        import pandas as pd

        table = self.table()
        columns, units_of = {}, {}
        for key, values in table.items():
            if key in (self.path, "converged", "status"):
                continue
            out = _declared(self.solutions, key)
            columns[key], units_of[key] = _convert_column(values, out, self.solutions, units)
        frame = pd.DataFrame(columns, index=pd.Index(table[self.path], name=self.path))
        frame["converged"] = table["converged"].astype(bool)
        frame["status"] = list(table["status"])
        frame["flags"] = ["; ".join(s.reported_flags) for s in self.solutions]
        frame.attrs["units"] = units_of
        return frame

    def to_xarray(self, units: str = "dimensionless"):
        """The table as an :class:`xarray.Dataset` on the swept field (one variable per summary key with
        ``long_name``, ``units``, ``symbol``, ``scale``; ``converged``, ``status``); the problem in attrs."""
        import json

        import xarray as xr

        frame = self.to_dataframe(units)
        ds = xr.Dataset.from_dataframe(frame.drop(columns=["flags"]))
        ds["status"] = ds["status"].astype(str)
        for key in ds.data_vars:
            out = _declared(self.solutions, key)
            if out is not None:
                ds[key].attrs.update(long_name=out.long_name, symbol=out.symbol, scale=out.scale,
                                     units=frame.attrs["units"].get(key, out.scale))
        ds.attrs.update(granmodel_kind="sweep", field=self.path, units_system=units,
                        problem=json.dumps(None if self.problem is None else
                                           self.problem.model_dump(mode="json", by_alias=True)),
                        granmodel_version=__version__)
        return ds

    def to_csv(self, path, units: str = "dimensionless") -> None:
        """:meth:`to_dataframe` as CSV with a '# granmodel …' header line (the problem as JSON and the
        units), atomically; ``pandas.read_csv(path, comment='#', index_col=0)`` reads it."""
        import json

        frame = self.to_dataframe(units)
        problem = None if self.problem is None else self.problem.model_dump(mode="json", by_alias=True)
        head = (f"# granmodel sweep of {self.path}; units: {json.dumps(frame.attrs['units'], ensure_ascii=False)}\n"
                f"# problem: {json.dumps(problem, ensure_ascii=False)}\n")
        atomic_write_text(path, head + frame.to_csv())

    def plot(self, keys=None, path=None, si: bool | None = None):
        """One panel per summary key against the swept field (:func:`granmodel.plotting.plot_sweep_result`)."""
        from granmodel.plotting import plot_sweep_result

        return plot_sweep_result(self, keys=keys, path=path, si=si)


def _point_record(value, sol: Solution) -> dict:
    """One point of a sweep or grid in JSON: value(s), status, model, summary, flags, solver report."""
    from dataclasses import asdict

    record, _ = strict({"value": value, "status": sol.status, "model": sol.model, "summary": sol.summary,
                        "solver": asdict(sol.solver)})
    record["flags"] = sol.reported_flags
    return record


def _point_solution(problem: Problem | None, path, record: dict) -> Solution:
    """A loaded point of :func:`_point_record` (its problem rebuilt from the base and the value)."""
    from granmodel.solution import SolverReport

    target = problem
    if problem is not None:
        values = record["value"] if isinstance(path, (list, tuple)) else [record["value"]]
        paths = path if isinstance(path, (list, tuple)) else [path]
        for one, value in zip(paths, values):
            target = target.replace(one, value)
    summary = {k: (float("nan") if v is None else v) for k, v in record["summary"].items()}
    solver = {k: v for k, v in record["solver"].items()}
    for key in ("residual",):
        if solver.get(key) is None:
            solver[key] = float("nan")
    declared = declared_outputs(record["model"])
    return Solution(target, record["model"], summary, SolverReport(**solver), list(record["flags"]),
                    profiles={}, identities={}, outputs_declared=declared)


def _is_number(value) -> bool:
    """A numeric summary value (not a boolean such as ``converged``, not a string such as ``state``)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _numeric_keys(solutions) -> list:
    """The numeric summary keys of ``solutions``, in order of first appearance."""
    keys = []
    for sol in solutions:
        keys += [k for k, v in sol.summary.items() if _is_number(v) and k not in keys]
    return keys


def _declared(solutions, key):
    for sol in solutions:
        for out in sol.summary_outputs:
            if out.name == key:
                return out
    return None


def _convert_column(values, out, solutions, units: str):
    """A table column in ``units`` ('dimensionless' or 'si', per point's own scales) and its unit."""
    if units not in ("dimensionless", "si"):
        raise ValueError(f"units must be 'dimensionless' or 'si', got {units!r}")
    values = np.asarray(values, dtype=float)
    if out is None:
        return values, "1"
    if units == "dimensionless" or out.scale == "1":
        return values, out.scale
    converted, unit = [], None
    for value, sol in zip(values, solutions):
        scales = sol.problem.scales() if sol.problem is not None else None
        if scales is None or not scales.available(out.scale):
            return values, out.scale  # not convertible for every point: kept dimensionless, and labelled so
        q = scales.to_si(value, out.scale)
        converted.append(float(q.magnitude))
        unit = f"{q.units:~P}"
    return np.asarray(converted), unit


def _start_discretisation(problem: Problem, previous: Solution | None) -> Problem:
    """Start on the mesh the previous point ended on — or on the smaller one predicted from its error
    estimate to meet the target (:func:`~granmodel.discretisation.meshes.coarsening`), never below
    ``solver.mesh_intervals`` — and, for the anisotropic model, at its truncation depth."""
    opts = problem.solver
    if previous is None:
        return problem
    before = previous.problem.solver
    if before.truncation_depth > opts.truncation_depth:
        problem = problem.replace("solver.truncation_depth", before.truncation_depth)
    if previous.solver.mesh_intervals <= opts.mesh_intervals:
        return problem
    n = previous.solver.mesh_intervals
    if previous.solver.error_estimate is not None:  # (an estimate at or above the target keeps n)
        n = coarsening(n, previous.solver.error_estimate, opts.target_error, opts.degree)
    return problem.replace("solver.mesh_intervals", max(n, opts.mesh_intervals))


PREDICTOR_POINTS = 6  # the predictor's polynomial goes through up to this many last points: a quintic.  Residual
#   evaluations on the isotropic sweeps (θ 50 and 10 points, m_t 40, E 30), for 3 / 4 / 5 / 6 / 7 points:
#   366/348/330/318/317, 103/99/96/94/94, 383/368/355/341/339, 276/260/252/249/258; the anisotropic θ sweep's
#   fine-mesh Newton steps a point 5.07 → 4.41 (3 → 5); the secant (2) needs 15 % more than the quadratic.
#   Measured again with every evaluation counted (fine and half mesh; θ 50, m_t 40 on [2, 12], E 30 on [1, 10],
#   anisotropic θ 50) for 5 / 6 / 7: 331/318/317, 317/308/312, 258/248/257, 514/466/440 — six is the best or
#   within 1 % of it on every isotropic sweep


@dataclass(frozen=True)
class ChainPoint:
    """A converged point of a sweep's warm-start chain: the swept value and its solution."""

    value: object
    solution: Solution


class Chain:
    """The last converged points of a sweep's warm-start chain (:class:`ChainPoint`), most recent last: at most
    :data:`PREDICTOR_POINTS`, what :func:`prediction` extrapolates from."""

    def __init__(self, start: Solution | None = None, start_value=None):
        self.points: list = [] if start is None else [ChainPoint(start_value, start)]

    def add(self, value, solution: Solution) -> None:
        """Append a converged point (the oldest beyond PREDICTOR_POINTS is dropped)."""
        self.points = (self.points + [ChainPoint(value, solution)])[-PREDICTOR_POINTS:]

    @property
    def previous(self) -> tuple:
        """(solution, value) of the most recent point — the order :func:`solve_point` takes them — or
        (None, None)."""
        return (self.points[-1].solution, self.points[-1].value) if self.points else (None, None)


def _lagrange_weight(x: float, xs: list, k: int) -> float:
    """The Lagrange basis polynomial of node k of ``xs`` at x, Π_{j≠k} (x − x_j)/(x_k − x_j) (a plain loop: a
    generator per weight cost more than the predictor's products)."""
    weight, xk = 1.0, xs[k]
    for j, xj in enumerate(xs):
        if j != k:
            weight *= (x - xj) / (xk - xj)
    return weight


def prediction(value, chain: Chain) -> Discrete | None:
    """The unknowns at ``value`` extrapolated from the chain's last converged points (natural-parameter
    continuation's predictor): the Lagrange polynomial through those of the most recent point's model,
    build structure and mesh — up to :data:`PREDICTOR_POINTS` (a quintic; two: the secant) — or None: fewer
    than two, a value that is not a number, or two points at one value.  Where those points' error estimates
    share a half mesh, the half-mesh offsets (:class:`~granmodel.solution.HalfMesh`) are extrapolated by the
    same polynomial: the start of the point's own half-mesh Newton.  Only a first guess: the solve judges
    it on its residual and falls back to the previous point's unknowns (:meth:`Simulation.solve`), so a poor
    prediction costs iterations, never accuracy."""
    if not _is_number(value) or not chain.points:
        return None
    last = chain.points[-1].solution.discrete
    if last is None:
        return None
    xs, discretes = [], []  # back from the most recent point while the points share its discretisation
    for point in reversed(chain.points):
        d = point.solution.discrete
        if not _is_number(point.value) or d is None or d.model != last.model or d.structure != last.structure \
                or len(d.unknowns) != len(last.unknowns) or not same_mesh(d.mesh, last.mesh):
            break
        xs.append(float(point.value))
        discretes.append(d)
    if len(xs) < 2 or len(set(xs)) < len(xs):
        return None
    x = float(value)
    weights = np.array([_lagrange_weight(x, xs, k) for k in range(len(xs))])
    unknowns = weights @ np.array([d.unknowns for d in discretes])  # one product, not a Python sum of arrays
    halves = [d.half for d in discretes]
    half = None
    if all(h is not None and len(h.offset) == len(halves[0].offset) and same_mesh(h.mesh, halves[0].mesh)
           for h in halves):
        half = HalfMesh(halves[0].mesh, weights @ np.array([h.offset for h in halves]))
    return Discrete(last.model, last.mesh, unknowns, dict(last.structure), half)


def _solve_with_halving(problem: Problem, path: str, value, previous: Solution | None, previous_value,
                        solver: NewtonSolver, depth: int = 0, predicted: Discrete | None = None,
                        validated: Problem | None = None) -> Solution:
    target = _start_discretisation(problem.replace(path, value) if validated is None else validated, previous)
    sol = Simulation(target, solver).solve(warm_start=previous, predicted=predicted)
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
                solver: NewtonSolver, predicted: Discrete | None = None, validated: Problem | None = None) -> Solution:
    """One sweep point (warm start, step halving; ``predicted``: a first guess, :func:`prediction`;
    ``validated``: ``problem.replace(path, value)`` if the caller has it already, from :func:`validate_values`);
    a solve that raises one of :data:`POINT_ERRORS` gives :meth:`Solution.failed` with the reason instead."""
    t0 = time.perf_counter()
    try:
        return _solve_with_halving(problem, path, value, previous, previous_value, solver, predicted=predicted,
                                   validated=validated)
    except POINT_ERRORS as exc:
        target = problem.replace(path, value) if validated is None else validated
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
    problems = validate_values(problem, path, values)
    result = SweepResult(path, values, problem=problem)
    chain = Chain()
    solver = sweep_solver(problem) if solver is None else solver
    try:
        for value, validated in tqdm(list(zip(values, problems)), desc=path, disable=not progress, leave=False):
            previous, previous_value = chain.previous
            sol = solve_point(problem, path, value, previous, previous_value, solver, prediction(value, chain),
                              validated)
            result.solutions.append(sol)
            if sol.converged and sol.state is not None:
                chain.add(value, sol)
            elif stop_on_error and sol.summary.get("state") == "failed":
                result.stopped = f"stopped at {path} = {value!r}: {sol.solver.message}"
                break
    except KeyboardInterrupt:
        result.interrupted = True
        result.stopped = f"interrupted after {len(result.solutions)} of {len(values)} points"
    return result


@dataclass
class GridResult:
    """Solutions of a grid sweep: the product of the values of two or more fields.

    ``axes`` maps each swept path to its values (in the order given); ``solutions`` holds one
    :class:`Solution` per grid point in C order (the last path varying fastest), fewer when the run was
    ``interrupted``; :meth:`array` gives a summary key as an N-D array (NaN where a point failed or
    was not reached).
    """

    axes: dict
    solutions: list = field(default_factory=list)
    problem: Problem | None = None
    interrupted: bool = False
    stopped: str = ""

    @property
    def paths(self) -> list:
        return list(self.axes)

    @property
    def shape(self) -> tuple:
        return tuple(len(v) for v in self.axes.values())

    @property
    def points(self) -> list:
        """The value tuples of the grid in C order (all of them, solved or not)."""
        return list(itertools.product(*self.axes.values()))

    @property
    def complete(self) -> bool:
        return len(self.solutions) == int(np.prod(self.shape))

    @property
    def statuses(self) -> list:
        return [s.status for s in self.solutions]

    @property
    def failures(self) -> list:
        """Value tuples of the points that did not converge."""
        return [p for p, s in zip(self.points, self.solutions) if not s.converged]

    @property
    def flagged(self) -> list:
        return [p for p, s in zip(self.points, self.solutions) if s.status == "flagged"]

    def output(self, key: str):
        """The declared Output of summary ``key`` (None if no point declares it)."""
        return _declared(self.solutions, key)

    def array(self, key: str, units: str = "dimensionless") -> np.ndarray:
        """Summary ``key`` on the grid (shape :attr:`shape`; NaN where a point failed or was not reached)."""
        return self._column(key, units)[0]

    def _column(self, key: str, units: str):
        """(:meth:`array`, its unit) of summary ``key`` in ``units``."""
        flat = np.full(int(np.prod(self.shape)), np.nan)
        values = [s.summary.get(key, np.nan) for s in self.solutions]
        values = [v if _is_number(v) else np.nan for v in values]
        values, unit = _convert_column(values, self.output(key), self.solutions, units)
        flat[:len(values)] = values
        return flat.reshape(self.shape), unit

    def status_array(self) -> np.ndarray:
        """Status strings on the grid ('not_run' where the run stopped first)."""
        flat = np.array(self.statuses + ["not_run"] * (int(np.prod(self.shape)) - len(self.solutions)), dtype=object)
        return flat.reshape(self.shape)

    def to_xarray(self, units: str = "dimensionless"):
        """An N-D :class:`xarray.Dataset` with one dimension per swept path and one variable per summary
        key (attrs ``long_name``, ``units``, ``symbol``, ``scale``), plus ``status`` and ``converged``."""
        import json

        import xarray as xr

        data_vars = {}
        for key in _numeric_keys(self.solutions):
            out = self.output(key)
            values, unit = self._column(key, units)
            attrs = {"units": unit}
            if out is not None:
                attrs.update(long_name=out.long_name, symbol=out.symbol, scale=out.scale)
            data_vars[key] = (self.paths, values, attrs)
        status = self.status_array()
        data_vars["status"] = (self.paths, status.astype(str))
        data_vars["converged"] = (self.paths, np.vectorize(lambda s: s in ("converged", "flagged", "compact"),
                                                           otypes=[bool])(status))
        coords = {p: np.asarray(v, dtype=float) for p, v in self.axes.items()}
        return xr.Dataset(data_vars, coords=coords, attrs={
            "granmodel_kind": "grid", "units_system": units, "paths": json.dumps(self.paths),
            "problem": json.dumps(None if self.problem is None else self.problem.model_dump(mode="json", by_alias=True)),
            "granmodel_version": __version__})

    def to_dataframe(self, units: str = "dimensionless"):
        """The grid as a long table: a row per point (MultiIndex of the swept paths)."""
        return self.to_xarray(units).to_dataframe()

    def to_dict(self) -> dict:
        """What ``granmodel sweep --json`` writes for two or more fields (kind "grid")."""
        return envelope("grid", {
            "axes": {p: list(v) for p, v in self.axes.items()},
            "problem": None if self.problem is None else self.problem.model_dump(mode="json", by_alias=True),
            "points": [_point_record(list(p), s) for p, s in zip(self.points, self.solutions)],
            "failures": [list(p) for p in self.failures],
            "flagged": [list(p) for p in self.flagged],
            "interrupted": self.interrupted, "complete": self.complete, "stopped": self.stopped})

    def to_json(self, path) -> None:
        atomic_write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict) -> "GridResult":
        problem = None if data.get("problem") is None else Problem.model_validate(data["problem"])
        result = cls({p: list(v) for p, v in data["axes"].items()}, problem=problem,
                     interrupted=bool(data["interrupted"]), stopped=data.get("stopped", ""))
        result.solutions = [_point_solution(problem, result.paths, rec) for rec in data["points"]]
        return result

    @classmethod
    def from_json(cls, path) -> "GridResult":
        return cls.from_dict(read_result(path, "grid"))

    def rerun(self, progress: bool = False) -> "GridResult":
        if self.problem is None:
            raise InputError("this grid did not record its problem; it cannot be re-run")
        return grid_sweep(self.problem, self.axes, progress=progress)

    def plot(self, key: str, path=None):
        """A map of summary ``key`` over a two-field grid (:func:`granmodel.plotting.plot_grid`)."""
        from granmodel.plotting import plot_grid

        return plot_grid(self, key, path=path)


def _neighbour(index: tuple, done: dict):
    """The solved neighbour a point of the spine warm-starts from: one step back along the last axis that
    can step back and whose point converged; (axis, its index) or None."""
    for axis in reversed(range(len(index))):
        if index[axis] > 0:
            back = index[:axis] + (index[axis] - 1,) + index[axis + 1:]
            sol = done.get(back)
            if sol is not None and sol.converged and sol.state is not None:
                return axis, back
    return None


def solve_row(row_problem: Problem, path: str, values: list, start: Solution | None, start_value,
              detach: bool = False) -> list:
    """One row of a grid: ``row_problem`` with ``path`` set to each of ``values`` in turn, warm-started
    from ``start`` (the row's first point, already solved; None: cold), with its own Newton solver, so
    that the row's results do not depend on which process solves it or what it solved before.  The
    first value is ``start``'s own and is not solved again.  ``detach``: return picklable solutions
    (:meth:`Solution.detached`) for another process."""
    solver = sweep_solver(row_problem)
    out, chain = [], Chain(start, start_value)
    for value in values:
        previous, previous_value = chain.previous
        sol = solve_point(row_problem, path, value, previous, previous_value, solver, prediction(value, chain))
        out.append(sol.detached() if detach else sol)
        if sol.converged and sol.state is not None:
            chain.add(value, sol)
    return out


def grid_sweep(problem: Problem, axes: dict, progress: bool = True, workers: int | None = None,
               executor=None) -> GridResult:
    """Solve ``problem`` on the product grid of ``axes`` ({dotted path: values}, one or more paths).

    Two phases (so that a row never depends on another row):

    1. the *spine*: every point whose last index is 0, in C order, each warm-started from its solved
       neighbour one step back along the last axis that has one (step halving as in :func:`sweep`);
    2. the *rows*: for each spine point, the chain along the last path, warm-started point to point
       from the spine point, each row with its own Newton solver.

    Rows are independent, so they run in parallel on ``workers`` local processes (a
    :class:`concurrent.futures.ProcessPoolExecutor`) or on ``executor``, any object with
    ``submit(fn, *args)`` returning futures (a ``ProcessPoolExecutor`` or a ``dask.distributed.Client``:
    the same code submits to a cluster by address); the results are identical to the serial run
    (``workers=None``), bit for bit, in the same order.  Points solved elsewhere come back detached
    (summary, flags, solver report and unknowns; no profiles).

    Every point is validated before the first solve (:class:`InputError` naming the path and value).
    A point whose solve raises becomes a failed point; Ctrl-C returns the points finished so far, in
    C order up to the first unfinished row (``interrupted``).
    """
    axes = {str(p): list(v) for p, v in dict(axes).items()}
    if len(axes) < 1:
        raise InputError("grid sweep: give at least one field")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InputError(f"grid sweep: workers must be a whole number >= 1, got {workers!r}")
    for path, values in axes.items():
        validate_values(problem, path, values)
    result = GridResult(axes, problem=problem)
    shape = result.shape
    total = int(np.prod(shape))
    if total > 1_000_000:
        raise InputError(f"grid sweep of {total} points: at most 1000000 in one call")
    paths = result.paths
    last = paths[-1]
    spine_indices = list(itertools.product(*(range(n) for n in shape[:-1]))) or [()]
    targets = {}
    for lead in spine_indices:  # every point validated first (a row's problem, then each value on it)
        values = [axes[p][i] for p, i in zip(paths[:-1], lead)]
        target = problem
        try:
            for path, value in zip(paths[:-1], values):
                target = target.replace(path, value)
            for value in axes[last]:
                target.replace(last, value)
        except (ValidationError, ValueError, TypeError) as exc:
            raise InputError(f"grid sweep: a point of {dict(zip(paths[:-1], values))} is invalid ({exc})") from exc
        targets[lead] = target
    bar = tqdm(total=total, desc=" × ".join(paths), disable=not progress, leave=False)
    rows: dict = {}
    pool = None
    try:
        spine, spine_solver = {}, sweep_solver(problem)
        for lead in spine_indices:  # phase 1, always here
            near = _neighbour(lead, spine)
            first = axes[last][0]
            if near is None:
                sol = solve_point(targets[lead], last, first, None, None, spine_solver)
            else:
                axis, back = near
                path = paths[axis]
                base = targets[back].replace(last, first)
                sol = solve_point(base, path, axes[path][lead[axis]], spine[back], axes[path][back[axis]],
                                  spine_solver)
            spine[lead] = sol
            bar.update(1)
        tail = axes[last][1:]
        if workers is not None and workers > 1 and executor is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            pool = executor = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        if executor is None:
            for lead in spine_indices:  # phase 2, serial
                start = spine[lead] if spine[lead].converged and spine[lead].state is not None else None
                rows[lead] = solve_row(targets[lead], last, tail, start, axes[last][0])
                bar.update(len(tail))
        else:
            futures = {}
            for lead in spine_indices:
                start = spine[lead] if spine[lead].converged and spine[lead].state is not None else None
                futures[lead] = executor.submit(solve_row, targets[lead], last, tail,
                                                None if start is None else start.detached(), axes[last][0], True)
            for lead in spine_indices:  # in order: rows are kept in C order
                rows[lead] = futures[lead].result()
                bar.update(len(tail))
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown(wait=not result.interrupted, cancel_futures=True)
    for lead in spine_indices:
        if lead not in rows:
            break
        result.solutions.append(spine[lead])
        result.solutions.extend(rows[lead])
    if result.interrupted:
        result.stopped = f"interrupted after {len(result.solutions)} of {total} points (whole rows kept)"
    log.info("grid of %d points: %d solved, %d failed", total, len(result.solutions), len(result.failures))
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
