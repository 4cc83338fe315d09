"""The one simulation pipeline: Problem → model → discretisation → Newton → Solution, for every model.

    build       the model (from the registry) and its compiled collocation problem (explicit cache)
    guess       a warm start from a previous solution, else the model's cold start / initial guess
    Newton      fast full-step Newton for warm starts, damped Newton otherwise (owned solver state)
    continue    the model's fallback when the direct cold solve fails (default: m_t continuation)
    estimate    the summary on half the mesh intervals, compared by the model's error measure
    refine      double the intervals while the estimate exceeds ``solver.target_error``;
                then the model's domain refinement, if it asks for one
    outputs     :class:`~granmodel.solution.Solution` with the model's declared outputs

The model supplies only what is model-specific (:class:`granmodel.models.base.Model`); nothing
here branches on which model it is.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from granmodel import registry
from granmodel.discretisation.cache import CompiledCache, default_cache
from granmodel.discretisation.meshes import refinement, same_mesh
from granmodel.errors import NoSteadyStateError, NotConvergedError
from granmodel.models.base import ProblemSetup
from granmodel.models.outputs import MASS_FRACTION_HEIGHT
from granmodel.parameters.problem import Problem
from granmodel.solution import Discrete, HalfMesh, Solution, SolverReport
from granmodel.solvers.continuation import geometric_continuation
from granmodel.solvers.newton import NewtonResult, NewtonSolver

MASS_CONTINUATION_START = 1.0  # m_t of the first, shallow bed of the m_t continuation


class Simulation:
    """Solve one :class:`Problem`; ``solve(warm_start=…)`` reuses a previous solution.

    ``solver``: the :class:`NewtonSolver` (strategy and factorisations) to use — a fresh one by
    default, so that a simulation never depends on another; pass one solver to several simulations
    to let them share factorisations on purpose (sweeps do).  ``cache``: where compiled
    discretisations are kept (:data:`granmodel.discretisation.cache.default_cache`).
    """

    def __init__(self, problem: Problem, solver: NewtonSolver | None = None, cache: CompiledCache | None = None):
        self.problem = problem
        self.model_cls = registry.models[registry.model_name(problem)]
        self.model_cls.check_problem(problem, registry.closures[problem.closure.name])
        opts = problem.solver
        self.solver = NewtonSolver(opts.tolerance, opts.max_iterations) if solver is None else solver
        self.cache = default_cache if cache is None else cache
        self.setup = ProblemSetup.from_problem(problem)
        self.model, self.compiled = self.cache.get(self.model_cls, problem, self.setup.n_nodes)
        # the parameter vector as a numpy vector: every consumer takes one, and converting a DM of this size
        # (the wall's quadrature rule is in it) costs ~0.15 ms a time, several times a point
        values = self.model.parameter_values(self.setup)
        self.p = np.array(values.full() if isinstance(values, ca.DM) else values, float).ravel().copy()
        self.p.flags.writeable = False  # frozen: NumericFunction copies it into its buffers once, not every call

    # --- building blocks the models' hooks use ------------------------------------------------
    @property
    def parameters(self):
        """The model's parameter layout (named blocks of :attr:`p`)."""
        return self.model.parameters

    def parameters_with(self, **values) -> np.ndarray:
        """:attr:`p` with named parameters replaced (e.g. ``m_t=2.5`` for continuation)."""
        return self.parameters.replace(self.p, **values)

    def newton(self, x0, p=None, fast: bool = True, compiled=None, max_iterations: int | None = None) -> NewtonResult:
        """Newton from ``x0`` with this simulation's solver, on its compiled problem and parameters unless
        ``compiled`` / ``p`` are given; ``fast`` first tries the full-step fast path, then damped Newton."""
        return self.solver.solve(self.compiled if compiled is None else compiled, x0, self.p if p is None else p,
                                 fast=fast, max_iterations=max_iterations)

    def spawn(self, problem: Problem) -> "Simulation":
        """A simulation of another problem that is part of this run (a model's guess or continuation):
        it shares this simulation's solver and cache."""
        return Simulation(problem, self.solver, self.cache)

    def coarse(self):
        """(model, compiled problem) on half the mesh intervals (at least 4): the error estimate's mesh."""
        n = max(self.problem.solver.mesh_intervals // 2, 4)
        return self.cache.get(self.model_cls, self.problem, self.setup.n_nodes, n)

    def mass_continuation(self, start: float = MASS_CONTINUATION_START) -> NewtonResult:
        """Continuation in m_t from a shallow bed (easy) to the target, halving failed steps.

        Deep, dissipative beds have a cold compact top whose temperature is exponentially small in
        the mass above the thermalised layer; the model's cold guess is far from it, a shallower
        converged bed is not.
        """
        target = self.problem.bed.mass_holdup
        m = min(start, 0.5 * target)
        first = self._guess_and_solve(m, self.parameters_with(m_t=m))
        res, reached, steps = geometric_continuation(
            lambda x, value: self.newton(x, self.parameters_with(m_t=value)), first, m, target,
            factor=2.0, regrow=lambda f: min(2.0, f ** 1.5), min_factor=1.001, max_steps=200)
        if res.converged and reached == target:
            res.method, res.message = f"{res.method} + m_t continuation ({steps} steps)", ""
            return res
        res.converged = False
        if not first.converged:
            res.message = f"m_t continuation could not start at m_t = {m:.6g}: {first.message}"
        else:
            res.message = f"m_t continuation stopped at m_t = {reached:.6g} of {target:.6g}"
        return res

    # --- the pipeline --------------------------------------------------------------------------
    def solve(self, warm_start: Solution | None = None, predicted: Discrete | None = None) -> Solution:
        """Run the pipeline (module docstring) and return the :class:`~granmodel.solution.Solution`;
        ``warm_start``, a previous solution of the same model, is the first guess.  ``predicted``: unknowns
        predicted for this problem on this mesh (a sweep's predictor, :func:`granmodel.studies.sweep.prediction`),
        tried before ``warm_start``, and its half-mesh offsets, if any, as the error estimate's start; ignored
        unless it is of this model on this mesh."""
        t0 = time.perf_counter()
        reason = self.model.degenerate(self.setup)
        if reason:
            return self._compact_bed(reason, t0)
        if self.problem.particles.restitution == 1.0 and self.setup.boundary.restitution == 1.0:
            raise NoSteadyStateError("particles.restitution = boundary.restitution = 1: nothing dissipates the "
                                     "energy supplied by the vibration, so no steady state exists")
        result = None
        for x0 in (self._same_mesh(predicted), self._warm_unknowns(warm_start)):
            if x0 is not None and (result is None or not result.converged):
                result = self.newton(x0)
        if result is None or not result.converged:
            result = self._cold_solve()
        sol = self._package(result, t0, warm_start, predicted)
        opts = self.problem.solver
        if sol.converged and opts.error_estimate and sol.solver.error_estimate > opts.target_error \
                and opts.mesh_intervals < opts.max_mesh_intervals:
            n = min(refinement(opts.mesh_intervals, sol.solver.error_estimate, opts.target_error, opts.degree),
                    opts.max_mesh_intervals)
            finer = Simulation(self.problem.replace("solver.mesh_intervals", n), self.solver, self.cache)
            refined = finer.solve(warm_start=sol)
            refined.solver.message = (f"mesh refined from {opts.mesh_intervals} intervals (error estimate "
                                      f"{sol.solver.error_estimate:.2e} > target {opts.target_error:g}) "
                                      + refined.solver.message).strip()
            refined.solver.method = f"{sol.solver.method}, then {refined.solver.method} on the refined mesh"
            refined.solver.wall_time_s += sol.solver.wall_time_s
            return refined
        if sol.converged:
            larger = self.model.refine_domain(sol)
            if larger is not None:
                problem, why = larger
                deeper = Simulation(problem, self.solver, self.cache).solve(warm_start=sol)
                deeper.solver.message = f"{why} {deeper.solver.message}".strip()
                deeper.solver.wall_time_s += sol.solver.wall_time_s
                return deeper
        return sol

    def _on_this_mesh(self, d: Discrete) -> bool:
        return self._fits(d.unknowns, d.mesh, self.compiled)

    @staticmethod
    def _fits(unknowns, mesh, compiled) -> bool:
        """Whether ``unknowns`` on ``mesh`` are a vector of ``compiled``'s discretisation."""
        return len(unknowns) == compiled.n_unknowns and same_mesh(mesh, compiled.mesh)

    def _same_build(self, d: Discrete | None) -> bool:
        """Whether ``d`` is of this model with this build structure."""
        return d is not None and d.model == self.model_cls.name and d.structure == dict(self.model.structure)

    def _same_mesh(self, d: Discrete | None):
        """The unknowns of ``d`` if it is of this model, on this mesh, with this build structure, else None."""
        return d.unknowns if self._same_build(d) and self._on_this_mesh(d) else None

    def _warm_unknowns(self, warm_start: Solution | None):
        """A previous solution of the same model: its unknowns as they are on the same mesh, else the
        model's interpolation onto this one; None for no warm start or another model's solution."""
        d = None if warm_start is None else warm_start.discrete
        if d is None or d.model != self.model_cls.name:
            return None
        if self._on_this_mesh(d):
            return d.unknowns
        return self.model.warm_state(self, self.attached(warm_start))

    def attached(self, solution: Solution) -> Solution:
        """``solution`` with its model's evaluator: itself if it has one, else (a detached solution, e.g. a
        grid row's start sent to a worker process) one rebuilt from its problem and unknowns, the evaluator
        the pipeline built for it where it was solved, so that interpolating it onto another mesh gives the
        same numbers in every process.  Left detached if its unknowns do not fit its problem's build."""
        if solution.has_evaluator or solution.discrete is None:
            return solution
        source, d = Simulation(solution.problem, self.solver, self.cache), solution.discrete
        if not (d.model == source.model_cls.name and d.structure == dict(source.model.structure)
                and self._fits(d.unknowns, d.mesh, source.compiled)):
            return solution
        return solution.with_evaluator(source.model.outputs(source.compiled, solution.discrete.unknowns, source.p,
                                                            source.setup))

    def _guess_and_solve(self, mass_holdup: float | None = None, p=None) -> NewtonResult:
        """Damped Newton from the model's initial guess; a guess that cannot be built is a failed attempt
        (its reason in the message), not an exception."""
        try:
            x0 = self.model.initial_guess(self, mass_holdup)
        except NotConvergedError as exc:
            return NewtonResult(None, False, 0, np.inf, "initial guess", str(exc))
        return self.newton(x0, p, fast=False)

    def _cold_solve(self) -> NewtonResult:
        result = self.model.cold_start(self)
        if result is None:
            result = self._guess_and_solve()
        if not result.converged:
            second = self.model.fallback(self)
            if second is not None:
                if not second.converged:
                    second.message = f"direct solve: {result.message}; {second.message}"
                result = second
        return result

    # --- results -------------------------------------------------------------------------------
    def _compact_bed(self, reason: str, t0: float) -> Solution:
        nu_m = self.model.closure.packing_limit
        m_t = self.problem.bed.mass_holdup
        height = m_t / nu_m
        z = np.linspace(0.0, height, 50)
        summary = {
            "T_sqrt_base": 0.0, "T_sqrt_top": 0.0, "T_base": 0.0, "T_top": 0.0,
            "nu_base": nu_m, "nu_max": nu_m, "beta_d": 0.0, "beta": MASS_FRACTION_HEIGHT * height,
            "u_t": 0.0, "u_tau": 0.0, "slip": 0.0, "slip_direction_deg": 0.0, "q_base": 0.0,
        }
        profiles = {"z": z, "m": nu_m * z, "nu": np.full_like(z, nu_m), "T": np.zeros_like(z),
                    "T_sqrt": np.zeros_like(z), "q": np.zeros_like(z),
                    "u_t": np.zeros_like(z), "u_tau": np.zeros_like(z)}
        extra_summary, extra_profiles = self.model.compact_profiles(self.setup, z)
        summary.update(extra_summary)
        summary.update({"converged": True, "state": "compact"})
        profiles.update(extra_profiles)
        report = SolverReport(True, 0, 0.0, 0, 0, 0, "compact-bed", time.perf_counter() - t0,
                              message=reason, error_estimate=0.0)
        identities = {"base_normal_stress": 0.0, "mass_integral": 0.0, "energy_balance": 0.0}
        return Solution(self.problem, self.model_cls.name, summary, report, ["compact_unthermalized", reason],
                        profiles=profiles, identities=identities, outputs_declared=self._declared())

    def _declared(self) -> tuple:
        return self.model.summary_outputs, self.model.profile_outputs

    def _package(self, result: NewtonResult, t0: float, warm_start: Solution | None = None,
                 predicted: Discrete | None = None) -> Solution:
        if result.x is None:
            return self._no_solution(result, t0)
        X = result.x.copy()
        out = self.model.outputs(self.compiled, X, self.p, self.setup)
        summary = self._summary(self.model, self.compiled, X, self.p, out)
        r = result.residual_at(self.compiled, self.p)  # R at X as Newton evaluated it, else evaluated here
        r = self.compiled.residual_values(X, self.p) if r is None else r
        residuals = self.compiled.boundary_residuals(r)
        residuals.update(self.model.boundary_diagnostics(out, self.setup))
        flags = list(self.model.flags(out, self.setup))
        report = SolverReport(
            converged=bool(result.converged), iterations=result.iterations, residual=float(np.max(np.abs(r))),
            mesh_points=self.compiled.n_intervals * self.compiled.degree + self.compiled.n_intervals + 1,
            mesh_intervals=self.compiled.n_intervals, degree=self.compiled.degree, method=result.method,
            wall_time_s=0.0, message=result.message, boundary_residuals=residuals,
        )
        if self.setup.tangential_rank < 2:
            flags.append("slip_partly_indeterminate: the wall transmits no tangential momentum along "
                         "a direction; the slip there is reported as 0")
        half = None
        if result.converged and self.problem.solver.error_estimate:
            report.error_estimate, half = self._error_estimate(out, summary, warm_start, predicted)
        summary["converged"] = report.converged
        summary["state"] = "thermalized"
        report.wall_time_s = time.perf_counter() - t0
        if not report.converged:
            flags.append(f"not converged: {result.message}")
        discrete = Discrete(self.model_cls.name, self.compiled.mesh, X, dict(self.model.structure), half)  # read-only mesh
        return Solution(self.problem, self.model_cls.name, summary, report, flags, outputs=out, discrete=discrete,
                        outputs_declared=self._declared())

    def _no_solution(self, result: NewtonResult, t0: float) -> Solution:
        """Nothing to evaluate (no guess could be built): every declared output NaN, not converged."""
        summary = {o.name: float("nan") for o in self.model.summary_outputs}
        summary.update({"converged": False, "state": "failed"})
        report = SolverReport(False, result.iterations, float("inf"), 0, self.compiled.n_intervals,
                              self.compiled.degree, result.method, time.perf_counter() - t0, message=result.message)
        return Solution(self.problem, self.model_cls.name, summary, report, [f"not converged: {result.message}"],
                        profiles={}, identities={}, outputs_declared=self._declared())

    def _error_estimate(self, out, summary: dict, warm_start: Solution | None = None,
                        predicted: Discrete | None = None) -> tuple:
        """(the model's error measure between this solution and the solve on half the intervals, that
        solve as a :class:`~granmodel.solution.HalfMesh`, or (inf, None) if it does not converge).

        The half-mesh Newton starts from the packed solution plus a half-mesh offset: ``predicted``'s (a
        sweep's offsets extrapolated from its last points), else ``warm_start``'s (the neighbour's: the packed
        fine solution is as far from the half-mesh solution as the two discretisations differ, which the
        neighbour's offset cancels), and if that does not converge, from the packed solution itself.  Either
        way the half-mesh solution is Newton's to the same tolerance, so the estimate depends on the start
        only through that tolerance (≤ 0.4 % of the estimate on the θ sweeps, docs/solver.md)."""
        model, coarse = self.coarse()
        packed = out.pack_onto(coarse)
        res = None
        d = None if warm_start is None else warm_start.discrete
        for start in (predicted, d):
            if (res is None or not res.converged) and self._same_build(start) and start.half is not None \
                    and self._fits(start.half.offset, start.half.mesh, coarse):
                res = self.newton(packed + start.half.offset, compiled=coarse)
        if res is None or not res.converged:
            res = self.newton(packed, compiled=coarse)
        if not res.converged:
            return float("inf"), None
        other = self._summary(model, coarse, res.x, self.p)
        half = HalfMesh(coarse.mesh, res.x - packed)  # the build's read-only mesh
        return float(self.model.discretisation_error(summary, other, self.setup)), half

    def _summary(self, model, compiled, X, p, out=None) -> dict:
        """The model's summary of X: its compiled summary where it has one (the evaluator's summary as the
        fallback it may return), else the evaluator's."""
        def evaluator():
            return (model.outputs(compiled, X, p, self.setup) if out is None else out).summary()

        fast = model.compiled_summary(compiled)
        return evaluator() if fast is None else fast(X, p, evaluator)


def solve(problem: Problem, warm_start: Solution | None = None) -> Solution:
    """Solve ``problem`` (convenience wrapper around :class:`Simulation`)."""
    return Simulation(problem).solve(warm_start)
