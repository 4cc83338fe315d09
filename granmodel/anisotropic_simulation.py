"""Simulation of the anisotropic (second-moment) free-surface problem of Chapters 4 and 6.

Composes a :class:`~granmodel.closures.base.SecondMomentClosure` with a boundary
into :class:`~granmodel.models.anisotropic_free_surface.AnisotropicFreeSurface`,
compiled once per structure (closure, boundary class, mesh, quadrature size,
truncation depth).  A cold solve starts from the isotropic (Chapter 5) solution of
the same problem, K̂ = 0, with m_t continuation as the fallback; warm starts reuse
a previous anisotropic solution.  The solve/refine/continuation logic is that of
:class:`granmodel.simulation.Simulation`.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from granmodel import registry
from granmodel.closures.base import ClosureSpec
from granmodel.models.anisotropic_free_surface import (
    AnisotropicFreeSurface,
    AnisotropicLayout,
)
from granmodel.models.anisotropic_outputs import TOP_VOLUME_FRACTION, AnisotropicOutputs
from granmodel.simulation import Simulation
from granmodel.solvers.collocation import CollocationProblem
from granmodel.solvers.newton import NewtonResult, solve_newton
from granmodel.solvers.solution import Solution

SUMMARY_KEYS = ("T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta", "T_n_base", "T_t_base",
                "T_tau_base", "T_n_top", "T_t_top", "T_tau_top")
VELOCITY_KEYS = ("u_t_base", "u_t_top", "u_tau_base", "u_tau_top", "mass_flow_t", "mass_flow_tau")
INCLINED_TRUNCATION = 10.0  # ζ_top for Φ > 0: du/dz in the dilute top carries round-off ~1e-16 e^{ζ}
# (docs/reconstructions.md, "Inclined beds"); the mass above, e^{-10} = 4.5e-5 of m_t, is not resolved
VELOCITY_FLOOR = 1e-3  # the error estimate measures u below 1e-3 T^½(0) (mass flows below 1e-3 m_t T^½(0))
# absolutely, to 1e-9 T^½ at the 1e-6 target: in a motionless bed u is zero only to the Newton tolerance


def zeta_mesh(n_intervals: int, grading: float, zeta_top: float) -> np.ndarray:
    """Mesh in ζ = −ln(1 − x) in three parts (a quarter, a half, a quarter of the intervals):

    * x ∈ [0, 0.1], x = 0.1 s^{g+1}: the thin anisotropic layer at the floor (the "hooks");
    * x ∈ [0.1, 0.99], x = 0.1 + 0.89(1 − (1 − s)^g): the dense bed and its transition to the
      dilute top, refined upward as in the isotropic mass mesh;
    * ζ ∈ [ln 100, ζ_top] uniform: the dilute top, where the fields relax slowly in ζ.
    """
    n_a = max(n_intervals // 4, 1)
    n_c = max(n_intervals // 4, 1)
    n_b = n_intervals - n_a - n_c
    s_a, s_b = np.linspace(0.0, 1.0, n_a + 1), np.linspace(0.0, 1.0, n_b + 1)[1:]
    x = np.concatenate([0.1 * s_a ** (grading + 1.0), 0.1 + 0.89 * (1.0 - (1.0 - s_b) ** grading)])
    zeta = -np.log1p(-x)
    return np.concatenate([zeta, np.linspace(zeta[-1], zeta_top, n_c + 1)[1:]])


@lru_cache(maxsize=16)
def _compiled(closure_name, radial_name, packing_limit, boundary_kind, n_intervals, degree, grading, n_nodes,
              zeta_top):
    radial = registry.radial_distributions[radial_name](packing_limit)
    closure = registry.closures[closure_name](radial)
    model = AnisotropicFreeSurface(closure, registry.boundaries[boundary_kind], AnisotropicLayout(n_nodes), zeta_top)
    compiled = CollocationProblem(model, n_intervals, degree, mesh=zeta_mesh(n_intervals, grading, zeta_top))
    compiled.fast_method = "chord"  # SuperLU on the banded Jacobian beats CasADi's sparse QR here
    return model, compiled


class AnisotropicSimulation(Simulation):
    """Solve one anisotropic :class:`~granmodel.parameters.problem.Problem` (closure 'anisotropic', 'dense', …)."""

    def __init__(self, problem):
        self._setup_common(problem)
        spec, opts = problem.closure, problem.solver
        key = (spec.name, spec.radial_distribution, spec.packing_limit, problem.boundary.kind)
        self.inclination = np.radians(problem.bed.inclination_deg)
        self.zeta_top = opts.truncation_depth if self.inclination == 0.0 else min(opts.truncation_depth,
                                                                                 INCLINED_TRUNCATION)
        tail = (opts.degree, opts.mesh_grading, self.n_nodes, self.zeta_top)
        self.model, self.compiled = _compiled(*key, opts.mesh_intervals, *tail)
        self._coarse_key = key + (max(opts.mesh_intervals // 2, 4),) + tail
        self.p = self._with_inclination(self.inclination)

    def _with_inclination(self, inclination_rad: float) -> ca.DM:
        problem = self.problem
        return ca.DM(self.model.layout.pack(
            problem.bed.mass_holdup, problem.particles.restitution, self.boundary.restitution, self.beta, self.rule,
            self.projector, inclination_rad, self.boundary.contact_distance()))

    # --- initial guess ---------------------------------------------------------------------
    def isotropic_counterpart(self, m_t: float | None = None) -> Solution:
        """The Chapter 5 solution of the same inputs (isotropic closure, same radial distribution)."""
        spec = self.problem.closure
        iso = self.problem.model_copy(update={"closure": ClosureSpec(
            name="isotropic", radial_distribution=spec.radial_distribution, packing_limit=spec.packing_limit)})
        if m_t is not None:
            iso = iso.replace("bed.mass_holdup", m_t)
        iso = iso.replace("bed.inclination_deg", 0.0).replace("solver.error_estimate", False)
        return Simulation(iso).solve()

    def initial_guess(self, m_t: float | None = None) -> np.ndarray:
        """Isotropic solution (K̂ = 0, uniform slip), its fluxes scaled to f = q/(w(1 − x)²); for an
        inclined bed, the flat-bed solution continued in Φ (:meth:`_inclination_continuation`)."""
        if self.inclination != 0.0 and m_t is None:
            return self._inclination_continuation()
        m_t = self.problem.bed.mass_holdup if m_t is None else m_t
        iso = self.isotropic_counterpart(m_t)
        if not iso.converged:
            raise RuntimeError(f"isotropic initial guess did not converge: {iso.solver.message}")
        out, u = iso._outputs, iso._outputs.base["u"]
        z_plateau = 4.0  # above: f at its dilute plateau (q/(1 − x)² is round-off there)
        w_c, q_c, _ = out.fields(np.array([1.0 - np.exp(-z_plateau)]))
        f_c = q_c[0] / (w_c[0] * np.exp(-2.0 * z_plateau))

        def profile(zeta):
            x = 1.0 - np.exp(-zeta)
            w, q, _ = out.fields(np.minimum(x, 1.0 - 1e-12))
            y = np.zeros((len(zeta), self.model.n_states))
            y[:, 0], y[:, 6], y[:, 7] = np.log(w), u[0], u[1]
            with np.errstate(over="ignore"):
                y[:, 8] = np.where(zeta > z_plateau, f_c, q / (w * np.exp(-2.0 * zeta)))
            lam = out.model.logit_from_pressure(m_t * np.cos(self.inclination) * np.exp(-zeta), w**2,
                                                          self.problem.particles.restitution)
            return y, lam

        return self._pack(self.compiled, profile)

    def _inclination_continuation(self, first_step: float = 1e-3) -> np.ndarray:
        """Solve the flat bed (Φ = 0) on this discretisation, then raise Φ geometrically (×4 per step,
        step factor square-rooted on failure, given up below 1.05) to the target: the unknowns at the
        last Φ reached (the solve that follows reports whether that is the target)."""
        opts = self.problem.solver
        flat = self.problem.replace("bed.inclination_deg", 0.0).replace("solver.error_estimate", False)
        flat = flat.replace("solver.truncation_depth", self.zeta_top).replace("solver.max_truncation_depth",
                                                                              self.zeta_top)
        start = AnisotropicSimulation(flat).solve()
        self._continued = (start.state, 0.0)
        if not start.converged:
            return start.state
        x, phi, factor = start.state, 0.0, 4.0
        while phi < self.inclination and factor > 1.05:
            trial_phi = min(self.inclination, max(phi * factor, first_step * self.inclination))
            res = solve_newton(self.compiled, x, self._with_inclination(trial_phi), opts.tolerance,
                               min(opts.max_iterations, 20))
            if res.converged:
                x, phi = res.x, trial_phi
            else:
                factor = factor ** 0.5
        self._continued = (x, phi)
        return x

    def _mass_continuation(self, start: float = 1.0):
        """m_t continuation (:meth:`Simulation._mass_continuation`); not for inclined beds, whose cold
        start is already a continuation (in Φ, from the flat bed)."""
        if self.inclination == 0.0:
            return super()._mass_continuation(start)
        return NewtonResult(self._continued[0], False, 0, np.inf, "Φ continuation",
                            f"Φ continuation from the flat bed stopped at Φ = {np.degrees(self._continued[1]):.4g}°")

    def _pack(self, compiled, profile) -> np.ndarray:
        """Collocation unknowns from ``profile(ζ) -> (states (n, 14), λ (n,))``."""
        zn, zc = compiled.mesh, compiled.collocation_x()
        yn, lam_n = profile(zn)
        yc, lam_c = profile(zc.ravel())
        ns = self.model.n_states
        return compiled.pack(yn, yc.reshape(zc.shape + (ns,)), lam_c.reshape(zc.shape + (1,)),
                             np.array([[lam_n[0]], [lam_n[-1]]]))

    def _warm_state(self, warm_start):
        if warm_start is None or warm_start.state is None or not isinstance(warm_start._outputs, AnisotropicOutputs):
            return None
        other = warm_start._outputs
        if len(warm_start.state) == self.compiled.n_unknowns and np.array_equal(other.compiled.mesh, self.compiled.mesh):
            return warm_start.state
        def profile(zeta):  # above the other truncation: same states, dilute ν ∝ P_33 ∝ e^{−ζ}
            y, lam = other.state(np.minimum(zeta, other.zeta_top))
            return y, lam - np.maximum(zeta - other.zeta_top, 0.0)

        return self._pack(self.compiled, profile)

    # --- results ---------------------------------------------------------------------------
    def _outputs(self, compiled, X):
        model = self.model if compiled is self.compiled else _compiled(*self._coarse_key)[0]
        return AnisotropicOutputs(model, compiled, X, self.p, self.problem.particles.restitution,
                                  self.problem.bed.mass_holdup, self.inclination)

    def _compact_fields(self, summary: dict, profiles: dict) -> None:
        summary.update({k: 0.0 for k in SUMMARY_KEYS[6:] + VELOCITY_KEYS})
        z = profiles["z"]
        for key in ("khat11", "khat22", "khat33", "k12", "k13", "k23", "dT_dz", "T_n", "T_t", "T_tau",
                    "q_tt", "q_tautau", "q_nn", "q_ttau", "q_taun", "q_tn"):
            profiles[key] = np.zeros_like(z)

    def _boundary_residuals(self, out, X, r) -> dict:
        nb = 2  # tangential momentum rows, then the six flux rows (3.2)
        top = np.abs(r[-6:])
        return {"momentum_base": float(np.max(np.abs(r[1:1 + nb]))),
                "second_moment_base": float(np.max(np.abs(r[1 + nb:1 + nb + 6]))),
                "flux_top": float(np.max(top))}

    def solve(self, warm_start: Solution | None = None) -> Solution:
        """Solve (and refine the mesh) as :meth:`Simulation.solve`; then, while the bed is still denser than
        the top definition ν = 1e-6 at the truncation ζ_top, re-solve with ζ_top deeper by 10."""
        sol = super().solve(warm_start)
        opts = sol.problem.solver
        if not (sol.converged and sol.state is not None and self.inclination == 0.0
                and opts.truncation_depth + 10.0 <= opts.max_truncation_depth):
            return sol
        nu_top = _top_volume_fraction(sol._outputs)
        if nu_top <= TOP_VOLUME_FRACTION:
            return sol
        deeper = AnisotropicSimulation(sol.problem.replace("solver.truncation_depth", opts.truncation_depth + 10.0))
        result = deeper.solve(warm_start=sol)
        result.solver.message = (f"truncation deepened from ζ = {opts.truncation_depth:g} (ν there "
                                 f"{nu_top:.2e} > {TOP_VOLUME_FRACTION:g}) " + result.solver.message).strip()
        result.solver.wall_time_s += sol.solver.wall_time_s
        return result

    def _flags(self, out) -> list:
        flags = []
        nu_top = _top_volume_fraction(out)
        if nu_top > TOP_VOLUME_FRACTION and self.inclination != 0.0:
            flags.append(f"inclined_truncated_top: Φ > 0 is solved on ζ <= {self.zeta_top:g} (ν = {nu_top:.2e} "
                         "there); top values are taken at ζ_top (docs/reconstructions.md, 'Inclined beds')")
        elif nu_top > TOP_VOLUME_FRACTION:
            flags.append(f"truncated top is denser (ν = {nu_top:.2e}) than the top definition ν = "
                         f"{TOP_VOLUME_FRACTION:g}: increase solver.max_truncation_depth")
        low, zeta = out.least_second_moment()
        if not low > 0.0:
            flags.append(f"non_realisable_second_moment: T I + K̂ has eigenvalue {low:.3g} <= 0 at z = "
                         f"{float(out.height(zeta)[0]):.3g}; the closure, linear in K̂ (Section 2.4), is outside "
                         "its range here (typically very strong driving)")
        return flags

    def _error_estimate(self, X, summary) -> float:
        """Max relative change of the summary on a mesh with half the intervals."""
        _, coarse = _compiled(*self._coarse_key)
        fine = self.compiled.interpolant(X)
        opts = self.problem.solver
        res = solve_newton(coarse, self._pack(coarse, lambda z: _states_and_logit(fine(z))), self.p,
                           opts.tolerance, opts.max_iterations)
        if not res.converged:
            return float("inf")
        other = self._outputs(coarse, res.x).summary()
        floor = VELOCITY_FLOOR * summary["T_sqrt_base"]
        scale_u = max(max(abs(summary[k]) for k in VELOCITY_KEYS[:4]), floor)
        scale_flow = max(abs(summary["mass_flow_t"]), abs(summary["mass_flow_tau"]), floor * self.problem.bed.mass_holdup)
        errs = [abs(summary[k] - other[k]) / max(abs(summary[k]), 1e-12) for k in SUMMARY_KEYS]
        errs += [abs(summary[k] - other[k]) / (scale_flow if k.startswith("mass") else scale_u) for k in VELOCITY_KEYS]
        return float(max(errs))


def _top_volume_fraction(out) -> float:
    """ν at the truncation ζ_top."""
    return float(out.model.packing(out.state(np.array([out.zeta_top]))[1])[0][0])


def _states_and_logit(interpolated):
    """(states, λ) from a collocation interpolant's (states, algebraics)."""
    y, a = interpolated
    return y, a[:, 0]
