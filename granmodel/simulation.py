"""Simulation: compose a Problem into closure, boundary, model and compiled solver; solve it.

Compiled collocation problems are cached by structure (closure, boundary class,
mesh, quadrature size), so problems that differ only in numbers (θ, E, m_t,
e, e_w, spacings, r, …) reuse one CasADi build and are warm-started.
"""
from __future__ import annotations

import time
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from granmodel import registry
from granmodel.boundaries.base import QuadratureOptions
from granmodel.closures.base import IsotropicClosure, SecondMomentClosure
from granmodel.models.isotropic_free_surface import IsotropicFreeSurface, ParameterLayout
from granmodel.models.isotropic_outputs import MASS_FRACTION_HEIGHT, IsotropicOutputs
from granmodel.parameters.problem import Problem
from granmodel.solvers.collocation import CollocationProblem
from granmodel.solvers.newton import solve_newton
from granmodel.solvers.solution import Solution, SolverReport


class NoSteadyStateError(ValueError):
    """The inputs admit no steady thermalised state (e.g. no dissipation anywhere)."""


def compiled_rule_size(rule_size: int) -> int:
    """Node count of the compiled problem: the rule's size rounded up to a multiple of 64.

    Geometries whose rules fit the same size (e.g. every rectangular or every hexagonal
    cell at the same quadrature resolution) share one CasADi build; padding nodes have
    zero weight.
    """
    return 64 * -(-rule_size // 64)


@lru_cache(maxsize=32)
def _compiled(closure_name, radial_name, packing_limit, boundary_kind, n_intervals, degree, grading, n_nodes):
    radial = registry.radial_distributions[radial_name](packing_limit)
    closure = registry.closures[closure_name](radial)
    if not isinstance(closure, IsotropicClosure):
        raise NotImplementedError(
            f"closure '{closure_name}' is not isotropic; only the isotropic free-surface model (Chapter 5) exists yet"
        )
    model = IsotropicFreeSurface(closure, registry.boundaries[boundary_kind], ParameterLayout(n_nodes))
    compiled = CollocationProblem(model, n_intervals, degree, grading)
    w0 = ca.SX.sym("w0")
    p = ca.SX.sym("p", model.layout.size)
    base = model.base_state(w0, p)
    base_fn = ca.Function("base", [w0, p], [base["u"], base["q0"], base["M"], base["F"], base["D"]])
    return model, compiled, base_fn


@lru_cache(maxsize=256)
def _collision_rule(kind: str, boundary_json: str, quadrature_json: str):
    """Collision rules depend only on the boundary geometry: cached across a sweep."""
    cls = registry.boundaries[kind]
    boundary = cls(cls.Parameters.model_validate_json(boundary_json))
    return boundary.collision_rule(QuadratureOptions.model_validate_json(quadrature_json))


class Simulation:
    """Solve one :class:`Problem`; ``solve(warm_start=…)`` reuses a previous solution.

    Problems with a second-moment closure ('anisotropic', 'dense') are dispatched to
    :class:`granmodel.anisotropic_simulation.AnisotropicSimulation`.
    """

    def __new__(cls, problem: Problem):
        if cls is Simulation and issubclass(registry.closures[problem.closure.name], SecondMomentClosure):
            from granmodel.anisotropic_simulation import AnisotropicSimulation

            return super().__new__(AnisotropicSimulation)
        return super().__new__(cls)

    def _setup_common(self, problem: Problem) -> None:
        self.problem = problem
        self.boundary = registry.boundaries[problem.boundary.kind](problem.boundary)
        self.rule = _collision_rule(problem.boundary.kind, problem.boundary.model_dump_json(),
                                    problem.solver.quadrature.model_dump_json())
        self.n_nodes = compiled_rule_size(self.rule.size)
        self.beta = problem.beta()
        self.tangential_rank, self.projector = self.rule.tangential_rank()

    def __init__(self, problem: Problem):
        if problem.bed.inclination_deg != 0.0:
            raise ValueError(f"bed.inclination_deg = {problem.bed.inclination_deg:g}: the isotropic model "
                             "(Chapter 5) is for horizontal floors (no shear stress); use closure 'anisotropic'")
        self._setup_common(problem)
        spec, opts = problem.closure, problem.solver
        key = (spec.name, spec.radial_distribution, spec.packing_limit, problem.boundary.kind)
        self.model, self.compiled, self.base_fn = _compiled(*key, opts.mesh_intervals, opts.degree,
                                                            opts.mesh_grading, self.n_nodes)
        self._coarse_key = key + (max(opts.mesh_intervals // 2, 4), opts.degree, opts.mesh_grading, self.n_nodes)
        self.p = ca.DM(self.model.layout.pack(problem.bed.mass_holdup, problem.particles.restitution,
                                              self.boundary.restitution, self.beta, self.rule, self.projector))

    # --- degenerate inputs ------------------------------------------------------------------
    def energy_input_capacity(self) -> float:
        """Σ W k·β·k: zero iff no collision can receive energy from the vibration (F_ii ≡ 0)."""
        K, W = self.rule.directions, self.rule.weights
        return float(W @ np.einsum("qi,ij,qj->q", K, self.beta, K))

    def _compact_bed(self, reason: str, t0: float) -> Solution:
        nu_m = self.model.closure.packing_limit
        m_t = self.problem.bed.mass_holdup
        height = m_t / nu_m
        z = np.linspace(0.0, height, 50)
        summary = {
            "T_sqrt_base": 0.0, "T_sqrt_top": 0.0, "T_base": 0.0, "T_top": 0.0,
            "nu_base": nu_m, "nu_max": nu_m, "beta_d": 0.0, "beta": MASS_FRACTION_HEIGHT * height,
            "u_t": 0.0, "u_tau": 0.0, "slip": 0.0, "slip_direction_deg": 0.0, "q_base": 0.0,
            "converged": True, "state": "compact",
        }

        profiles = {"z": z, "m": nu_m * z, "nu": np.full_like(z, nu_m), "T": np.zeros_like(z),
                    "T_sqrt": np.zeros_like(z), "q": np.zeros_like(z),
                    "u_t": np.zeros_like(z), "u_tau": np.zeros_like(z)}
        report = SolverReport(True, 0, 0.0, 0, 0, 0, "compact-bed", time.perf_counter() - t0,
                              message=reason, error_estimate=0.0)
        identities = {"base_normal_stress": 0.0, "mass_integral": 0.0, "energy_balance": 0.0}
        self._compact_fields(summary, profiles)
        return Solution(self.problem, summary, report, ["compact_unthermalized", reason],
                        profiles=profiles, identities=identities)

    def _compact_fields(self, summary: dict, profiles: dict) -> None:
        """Model-specific keys of a compact (unthermalised) bed; the isotropic model has none."""

    # --- initial guess ---------------------------------------------------------------------
    def _dissipation_profile(self, x, w, m_t):
        e = self.problem.particles.restitution
        inside = x < 1.0
        nu, free = self.model.packing(self.model.logit_from_pressure(m_t * (1.0 - x[inside]), w[inside] ** 2, e))
        rate = np.zeros_like(x)
        rate[inside] = -m_t * self.model.closure.dissipation(nu, w[inside] ** 2, e, free) / nu
        return rate

    def _with_mass(self, m_t: float) -> ca.DM:
        p = ca.DM(self.p)
        p[0] = m_t
        return p

    def initial_guess(self, m_t: float | None = None) -> np.ndarray:
        """Isothermal bed whose total dissipation matches the base supply; q from dq/dx."""
        m_t = self.problem.bed.mass_holdup if m_t is None else m_t
        p = self._with_mass(m_t)
        xs = 1.0 - np.linspace(0.0, 1.0, 401) ** 2  # fine near the free surface
        xs = xs[::-1]

        def mismatch(logw):
            w = np.exp(logw)
            rate = self._dissipation_profile(xs, np.full_like(xs, w), m_t)
            supply = float(self.base_fn(w, p)[1])
            return np.log(max(supply, 1e-300)) - np.log(max(np.trapezoid(rate, xs), 1e-300))

        grid = np.linspace(np.log(1e-3), np.log(1e3), 25)
        vals = np.array([mismatch(g) for g in grid])
        sign = np.nonzero(np.diff(np.sign(vals)) != 0)[0]
        logw = brentq(mismatch, grid[sign[0]], grid[sign[0] + 1]) if len(sign) else grid[np.argmin(np.abs(vals))]
        w = np.exp(logw)
        rate = self._dissipation_profile(xs, np.full_like(xs, w), m_t)
        q_of_x = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(xs))])
        q_of_x = q_of_x[-1] - q_of_x
        return self._pack_profile(self.compiled, lambda x: (np.full_like(x, w), np.interp(x, xs, q_of_x)), m_t)

    def _pack_profile(self, compiled, profile, m_t: float | None = None) -> np.ndarray:
        """Collocation unknowns from ``profile(x) -> (w, q)`` (ν solved from P_nn)."""
        e = self.problem.particles.restitution
        m_t = self.problem.bed.mass_holdup if m_t is None else m_t
        xn, xc = compiled.mesh, compiled.collocation_x()
        nodes = np.stack(self.model.to_states(*profile(xn)), axis=1)
        wc, qc = profile(xc.ravel())
        lam = self.model.logit_from_pressure(m_t * (1.0 - xc.ravel()), wc**2, e)
        states = np.stack(self.model.to_states(wc, qc), axis=1).reshape(xc.shape + (2,))
        return compiled.pack(nodes, states, lam.reshape(xc.shape + (1,)))

    def _mass_continuation(self, start: float = 1.0):
        """Continuation in m_t from a shallow bed (easy) to the target, halving failed steps.

        Deep, dissipative beds have a cold compact top whose temperature is exponentially
        small in the mass above the thermalised layer; the isothermal cold guess is far
        from it, a shallower converged bed is not.
        """
        opts = self.problem.solver
        target = self.problem.bed.mass_holdup
        m = min(start, 0.5 * target)
        res = solve_newton(self.compiled, self.initial_guess(m), self._with_mass(m), opts.tolerance,
                           opts.max_iterations, fast=False)
        steps, factor = 0, 2.0
        while res.converged and m < target and steps < 200:
            m_next = min(target, m * factor)
            trial = solve_newton(self.compiled, res.x, self._with_mass(m_next), opts.tolerance, opts.max_iterations)
            steps += 1
            if trial.converged:
                res, m, factor = trial, m_next, min(2.0, factor**1.5)
            else:
                factor = factor**0.5
                if factor < 1.001:
                    break
        if res.converged and m == target:
            res.method, res.message = f"{res.method} + m_t continuation ({steps} steps)", ""
            return res
        res.converged = False
        res.message = f"m_t continuation stopped at m_t = {m:.6g} of {target:.6g}"
        return res

    # --- solve -------------------------------------------------------------------------------
    def solve(self, warm_start: Solution | None = None) -> Solution:
        t0 = time.perf_counter()
        e, e_w = self.problem.particles.restitution, self.boundary.restitution
        if self.energy_input_capacity() <= 1e-14 * (1.0 + np.trace(self.beta)):
            return self._compact_bed("no energy input: the vibration has no component along any "
                                     "collision normal of this boundary (F_ii = 0)", t0)
        if e == 1.0 and e_w == 1.0:
            raise NoSteadyStateError("particles.restitution = boundary.restitution = 1: nothing dissipates the "
                                     "energy supplied by the vibration, so no steady state exists")
        opts = self.problem.solver
        x0 = self._warm_state(warm_start)
        compatible = x0 is not None
        x0 = x0 if compatible else self.initial_guess()
        result = solve_newton(self.compiled, x0, self.p, opts.tolerance, opts.max_iterations, fast=compatible)
        if not result.converged and compatible:
            result = solve_newton(self.compiled, self.initial_guess(), self.p, opts.tolerance, opts.max_iterations,
                                  fast=False)
        if not result.converged:
            first = result
            result = self._mass_continuation()
            if not result.converged:
                result.message = f"direct solve: {first.message}; {result.message}"
        sol = self._package(result, t0)
        if sol.converged and opts.error_estimate and sol.solver.error_estimate > opts.target_error \
                and 2 * opts.mesh_intervals <= opts.max_mesh_intervals:
            finer = Simulation(self.problem.replace("solver.mesh_intervals", 2 * opts.mesh_intervals))
            refined = finer.solve(warm_start=sol)
            refined.solver.message = (f"mesh refined from {opts.mesh_intervals} intervals (error estimate "
                                      f"{sol.solver.error_estimate:.2e} > target {opts.target_error:g}) "
                                      + refined.solver.message).strip()
            refined.solver.method = f"{sol.solver.method}, then {refined.solver.method} on the refined mesh"
            refined.solver.wall_time_s += sol.solver.wall_time_s
            return refined
        return sol

    def _warm_state(self, warm_start: Solution | None):
        """Collocation unknowns from a previous solution: as is on the same mesh, else interpolated."""
        if warm_start is None or warm_start.state is None:
            return None
        if len(warm_start.state) == self.compiled.n_unknowns and \
                np.array_equal(warm_start._outputs.compiled.mesh, self.compiled.mesh):
            return warm_start.state
        return self._pack_profile(self.compiled, lambda x: warm_start._outputs.fields(x)[:2])

    def _outputs(self, compiled, X):
        w0 = float(self.model.from_states(compiled.unpack(X)["nodes"][0])[0])
        u, q0, M, F, D = self.base_fn(w0, self.p)
        base = {"u": np.asarray(u).ravel(), "q0": float(q0), "M": np.asarray(M).ravel(),
                "F": np.asarray(F), "D": np.asarray(D)}
        return IsotropicOutputs(self.model, compiled, X, self.p, base)

    def _package(self, result, t0) -> Solution:
        flags = []
        X = result.x.copy()
        out = self._outputs(self.compiled, X)
        summary = out.summary()
        r = np.asarray(self.compiled.residual(X, self.p)).ravel()
        flags += self._flags(out)
        report = SolverReport(
            converged=bool(result.converged), iterations=result.iterations, residual=float(np.max(np.abs(r))),
            mesh_points=self.compiled.n_intervals * self.compiled.degree + self.compiled.n_intervals + 1,
            mesh_intervals=self.compiled.n_intervals, degree=self.compiled.degree, method=result.method,
            wall_time_s=0.0, message=result.message,
            boundary_residuals=self._boundary_residuals(out, X, r),
        )
        if self.tangential_rank < 2:
            flags.append("slip_partly_indeterminate: the wall transmits no tangential momentum along "
                         "a direction; the slip there is reported as 0")
        if result.converged and self.problem.solver.error_estimate:
            report.error_estimate = self._error_estimate(X, summary)
        summary["converged"] = report.converged
        summary["state"] = "thermalized"
        report.wall_time_s = time.perf_counter() - t0
        if not report.converged:
            flags.append(f"not converged: {result.message}")
        return Solution(self.problem, summary, report, flags, outputs=out, state=X)

    def _boundary_residuals(self, out, X, r) -> dict:
        return {
            "energy_base": abs(float(r[0])),  # [q(0) − 2(M·v + F_ii − D_ii)]/w(0), (3.3)
            "flux_top": abs(float(self.model.from_states(self.compiled.unpack(X)["nodes"][-1])[1])),  # (5.20)
            "slip_t": abs(float(out.base["M"][0])) / self.problem.bed.mass_holdup,  # M_t = S_nt = 0
            "slip_tau": abs(float(out.base["M"][1])) / self.problem.bed.mass_holdup,
        }

    def _flags(self, out) -> list:
        return []

    def _error_estimate(self, X, summary) -> float:
        """Max relative change of the summary on a mesh with half the intervals."""
        _, coarse, _ = _compiled(*self._coarse_key)
        fine = self.compiled.interpolant(X)
        x0 = self._pack_profile(coarse, lambda x: self.model.from_states(fine(x)[0]))
        opts = self.problem.solver
        res = solve_newton(coarse, x0, self.p, opts.tolerance, opts.max_iterations)
        if not res.converged:
            return float("inf")
        other = self._outputs(coarse, res.x).summary()
        keys = ["T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta", "u_t", "u_tau"]
        scale = max(abs(summary["u_t"]), abs(summary["u_tau"]), 1e-9 * summary["T_sqrt_base"])
        errs = [abs(summary[k] - other[k]) / (scale if k.startswith("u_") else max(abs(summary[k]), 1e-12))
                for k in keys]
        return float(max(errs))


def solve(problem: Problem, warm_start: Solution | None = None) -> Solution:
    """Solve ``problem`` (convenience wrapper around :class:`Simulation`)."""
    return Simulation(problem).solve(warm_start)
