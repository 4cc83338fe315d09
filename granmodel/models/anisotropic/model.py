"""Chapters 4 and 6: anisotropic bed (full second moment) over a vibrating bumpy floor.

Independent variable ζ = −ln(1 − x), x = m/m_t the mass fraction below (so
d/dζ = h d/dz with h = dz/dζ = m_t(1 − x)/ν, which tends to the top temperature
in the dilute region).  Normal momentum (4.5) and tangential momentum (4.1), (4.3)
integrate exactly in the mass coordinate with the free-surface conditions (4.41)–(4.43):

    P_nn = m_t cos Φ (1 − x),   S_nt = −m_t sin Φ (1 − x),   S_nτ = 0.

Per collocation point the unknowns are 14 states and λ = logit(ν/ν_m):

    y = [ln w, a_22, a_33, a_12, a_13, a_23, u_t, u_τ, f_ii, f̂_22, f̂_33, f_12, f_13, f_23]

(named blocks ``ln_w``, ``a``, ``u``, ``f``; tensor components in granmodel.layout's one order)

with K̂ = T a (T = w²) and the fluxes q = Q_3·· (4.19)–(4.24) scaled as q = w (1 − x)² f:
in the dilute top every flux vanishes like (1 − x)² (it is a mass integral of
collisional sources ∝ νG ~ ν²), so f stays O(1) and the K̂ fluxes — collisional
only, ∝ νG — are inverted without cancellation.  Everything is taken from the
tensor closure: du/dz from P_31, P_32 = S (4.2), (4.4) (affine in du/dz), the six
gradients dw/dz, dK̂/dz from q = Q_3·· (a linear system), and dq/dz from the steady
second-moment balance (2.18) = (4.7)–(4.12), 0 = −dq_ij/dz − (P Lᵀ + L Pᵀ)_ij + Γ_ij.

Base (ζ = 0), with νχ eliminated by M_n = P_nn(0) (4.30):
    M_t = S_nt(0), M_τ = S_nτ(0)                                   (4.25), (4.29) via (3.29)–(3.32)
    ½ q_ij = ½(M_i v_j + M_j v_i) + F_ij − D_ij,  v = −u(0)         (3.2) = (4.35)–(4.40) corrected
Top (ζ = ζ_top): the free-surface conditions q = 0 at x = 1 (4.44)–(4.49) are imposed in
their asymptotic form df/dζ = 0 (no (1 − x)^{−2} mode in f, i.e. q → 0 at the surface);
the mass above ζ_top, a fraction e^{−ζ_top}, carries the same constant fields.
"""
from __future__ import annotations

from collections import OrderedDict
from functools import cached_property

import casadi as ca
import numpy as np

from granmodel.boundaries import options as wall_options
from granmodel.closures.base import ClosureSpec
from granmodel.closures.tensor import as_symbolic
from granmodel.discretisation.collocation import NumericFunction
from granmodel.discretisation.meshes import zeta_mesh
from granmodel.errors import NotConvergedError
from granmodel.layout import NamedLayout, deviator_from_pairs, trace_and_deviator
from granmodel.memo import recall
from granmodel.models.anisotropic import components as comp
from granmodel.models.anisotropic.outputs import KHAT, PROFILES, SUMMARY, AnisotropicOutputs
from granmodel.models.base import Coordinate, Model
from granmodel.models.common import inclined_bed_parameters, inclined_bed_values, logit_packing, wall_symbols
from granmodel.models.outputs import TOP_VOLUME_FRACTION, summary_change
from granmodel.solvers.continuation import geometric_continuation
from granmodel.solvers.newton import NewtonResult

INCLINED_TRUNCATION = 10.0  # ζ_top for Φ > 0: du/dz in the dilute top carries round-off ~1e-16 e^{ζ}
# (docs/reconstructions.md, "Inclined beds"); the mass above, e^{-10} = 4.5e-5 of m_t, is not resolved
VELOCITY_FLOOR = 1e-3  # the error estimate measures u below 1e-3 T^½(0) (mass flows below 1e-3 m_t T^½(0))
# absolutely, to 1e-9 T^½ at the 1e-6 target: in a motionless bed u is zero only to the Newton tolerance
ERROR_KEYS = ("T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta", "T_n_base", "T_t_base",
              "T_tau_base", "T_n_top", "T_t_top", "T_tau_top")
VELOCITY_KEYS = ("u_t_base", "u_t_top", "u_tau_base", "u_tau_top", "mass_flow_t", "mass_flow_tau")
SIZES_KEPT = 32  # mapped local functions kept, one per (function, point count): mapped, mapped_values
DEEPENING = 10.0  # the truncation deepens by this while the bed at ζ_top is denser than the top definition


class AnisotropicFreeSurface(Model):
    """Chapters 4/6: second-moment (anisotropic) bed, ζ = −ln(1 − m/m_t), free surface asymptotic."""

    name = "anisotropic"
    requires = frozenset({"second_moment"})
    coordinate = Coordinate("zeta", "ζ = −ln(1 − m/m_t)", "[0, ζ_top] (truncated; mass e^{−ζ_top} m_t above)")
    states = NamedLayout([("ln_w", 1), ("a", 5), ("u", 2), ("f", 6)])  # a = K̂/T, f = q/(w(1 − x)²)
    algebraics = NamedLayout([("logit_nu", 1)])
    end_algebraics = NamedLayout([("logit_nu", 1)])  # ν(0) enters du/dz in M; df/dζ = 0 at the top needs ν
    summary_outputs = SUMMARY
    profile_outputs = PROFILES
    from granmodel.models.anisotropic.symbolic import symbolic_summary  # noqa: E402  (exact sensitivities)
    fast_method = "chord"  # the band LU of the banded Jacobian beats CasADi's sparse QR here
    vectorised_ends = True  # the residual's ends 105 -> 16 us (Model.vectorised_ends); Jacobians are few

    def __init__(self, closure, boundary_cls, n_nodes: int, structure: tuple = ()):
        super().__init__(closure, boundary_cls, n_nodes, structure)
        self.zeta_top = float(self.structure["zeta_top"])
        self._local, self.normal_stress, refine = self._local_function()
        self._functions, self._mapped = {"local": self._local, "refine_logit": refine}, OrderedDict()

    @classmethod
    def structure_of(cls, problem) -> tuple:
        """The truncation depth ζ_top: ``solver.truncation_depth``, at most INCLINED_TRUNCATION when Φ > 0."""
        opts = problem.solver
        depth = opts.truncation_depth if problem.bed.inclination_deg == 0.0 else min(opts.truncation_depth,
                                                                                     INCLINED_TRUNCATION)
        return (("zeta_top", float(depth)),) + wall_options.wall_structure(problem)  # + the wall-rate option (docs/walls.md)

    @classmethod
    def check_problem(cls, problem, closure_cls) -> None:
        """The closure check of :class:`Model`, and a harmonic wall only for a single-frequency β."""
        super().check_problem(problem, closure_cls)
        wall_options.check_wall_option(problem)

    @cached_property
    def parameters(self) -> NamedLayout:
        return NamedLayout(inclined_bed_parameters(self.n_nodes) + wall_options.wall_option_parameters(self.structure))

    def parameter_values(self, setup, inclination_rad: float | None = None) -> np.ndarray:
        return self.parameters.pack(**inclined_bed_values(setup, self.n_nodes, inclination_rad),
                                    **wall_options.wall_option_values(setup, self.structure))

    def mesh(self, n_intervals: int, grading: float) -> np.ndarray:
        return zeta_mesh(n_intervals, grading, self.zeta_top)

    # --- fields -------------------------------------------------------------------------
    def packing(self, lam):
        """ν(λ) and 1 − ν/ν_m: the logit map of :func:`granmodel.models.common.logit_packing`."""
        return logit_packing(self.closure.packing_limit, lam)

    GRADIENTS = NamedLayout([("dw_dz", 1), ("dkhat_dz", 5)])  # d/dz of w and of K̂ (DEVIATORIC_PAIRS order)
    LOCAL = NamedLayout([("m_t", 1), ("e", 1), ("cos_phi", 1), ("sin_phi", 1)])

    def local_parameters(self, p):
        """[m_t, e, cos Φ, sin Φ]: the only parameters the field equations need (the rule enters at the wall)."""
        P = self.parameters.unpack(p)
        return ca.vertcat(*(P[n] for n in self.LOCAL.names))

    def mapped(self, name: str, n: int) -> ca.Function:
        """The local function ('local') or two Newton steps for λ on P_33 ('refine_logit') mapped over
        n points, built once per n (the most recent SIZES_KEPT kept)."""
        return recall(self._mapped, (name, n), lambda: self._functions[name].map(n), SIZES_KEPT)

    def mapped_values(self, name: str, n: int) -> NumericFunction:
        """:meth:`mapped` for numbers: numpy in and out without DM conversions (the evaluator's batches)."""
        return recall(self._mapped, (name, n, "numeric"),
                      lambda: NumericFunction(self._functions[name], native=True, map_size=n), SIZES_KEPT)

    def _local_function(self):
        """(ζ, y, λ, [m_t, e, cos Φ, sin Φ]) ↦ (du/dz (2), d(w, K̂)/dz (6), dq/dz (6), h): built once;
        (y, λ, ·) ↦ P_33 (4.6); and (ζ, y, λ, ·) ↦ λ after two Newton steps on P_33 = m_t cos Φ e^{−ζ}.
        du/dz solves S = P_31, P_32 (4.2), (4.4); the gradients solve q = Q_3·· (4.19)–(4.24); dq/dz is
        the steady balance (2.18) = (4.7)–(4.12)."""
        zeta, lam = ca.SX.sym("zeta"), ca.SX.sym("lam")
        y, p = ca.SX.sym("y", self.states.size), ca.SX.sym("local_p", self.LOCAL.size)
        Y, P = self.states.unpack(y), self.LOCAL.unpack(p)
        m_t, e, sin_phi = P["m_t"], P["e"], P["sin_phi"]  # cos Φ enters only through P_nn
        eps = ca.exp(-zeta)
        w = ca.exp(Y["ln_w"])
        T = w * w
        a = Y["a"]  # K̂/T in DEVIATORIC_PAIRS order (22, 33, 12, 13, 23)
        nu, free = self.packing(lam)
        dU, grads = ca.SX.sym("dU", 2), ca.SX.sym("g", self.GRADIENTS.size)  # du/dz; GRADIENTS
        G = self.GRADIENTS.unpack(grads)
        state = {"nu": nu, "w": w, "dut": dU[0], "dutau": dU[1], "dw": G["dw_dz"],
                 **{name: T * a[k] for k, name in enumerate(KHAT)},
                 **{f"d{name}": G["dkhat_dz"][k] for k, name in enumerate(KHAT)}}
        c = comp.components(self.closure, state, e, free)
        shear = ca.vertcat(c["S_nt"], c["S_ntau"])
        target = ca.vertcat(-sin_phi * m_t * eps, 0.0)  # (4.1), (4.3) integrated from the top
        A_u = ca.jacobian(shear, dU)
        du = ca.solve(A_u, target - ca.substitute(shear, dU, ca.DM.zeros(2)))
        q_vec = ca.vertcat(*trace_and_deviator(c["q"]))
        A_q = ca.jacobian(q_vec, grads) / (eps * eps)  # affine in the gradients; scaled as f
        g = ca.solve(A_q, w * Y["f"])  # (q/ε²) = w f
        rate = ca.vertcat(*trace_and_deviator(c["production"]))  # dq/dz from (2.18)
        rate = ca.substitute(rate, ca.vertcat(dU, grads), ca.vertcat(du, g))
        h = m_t * eps / nu
        p_nn = ca.substitute(c["P_nn"], dU, ca.DM.zeros(2))  # P_33 does not depend on du/dz (D_33 = tr D = 0)
        log_p = ca.Function("log_p", [y, lam, p], [ca.log(p_nn), ca.jacobian(ca.log(p_nn), lam)])
        refined = lam
        for _ in range(2):  # Newton on ln P_33 = ln(m_t cos Φ) − ζ (4.5), (4.6)
            value, slope = log_p(y, refined, p)
            refined = refined - (value - ca.log(m_t * P["cos_phi"]) + zeta) / slope
        return (ca.Function("local", [zeta, y, lam, p], [du, g, rate, h]),
                ca.Function("normal_stress", [y, lam, p], [p_nn]),
                ca.Function("refine_logit", [zeta, y, lam, p], [refined]))

    def rhs(self, zeta, y, a, p):
        """d y/dζ = h d y/dz: dw/dz and dK̂/dz from (4.19)–(4.24), du/dz from (4.2), (4.4), dq/dz from
        (4.7)–(4.12) (via (2.18)), with the scalings a = K̂/T and f = q/(w(1 − x)²)."""
        lam = self.algebraics.unpack(a)["logit_nu"]
        du, g, rate, h = self._local(zeta, y, lam, self.local_parameters(p))
        Y = self.states.unpack(y)
        w = ca.exp(Y["ln_w"])
        T = w * w
        eps = ca.exp(-zeta)
        G = self.GRADIENTS.unpack(g)
        dlnw = h * G["dw_dz"] / w
        da = h * (G["dkhat_dz"] / T - 2.0 * Y["a"] * G["dw_dz"] / w)
        f = Y["f"]
        df = h * rate / (w * eps * eps) - f * dlnw + 2.0 * f
        return ca.vertcat(dlnw, da, h * du, df)

    def algebraic(self, zeta, y, a, p):
        """log P_33(ν, T, K̂) = log(m_t cos Φ (1 − x))  (4.5), (4.6)."""
        P = self.parameters.unpack(p)
        lam = self.algebraics.unpack(a)["logit_nu"]
        return ca.log(self.normal_stress(y, lam, self.local_parameters(p))) - ca.log(P["m_t"] * P["cos_phi"]) + zeta

    # --- boundary -----------------------------------------------------------------------
    def base_rates(self, y0, lam0, p):
        """Wall rates M, F, D at ζ = 0 with νχ from (4.30), and the required fluxes (3.2).

        All three come from the boundary's ``transfer_rates`` hook (M to first order in K̂ and in the
        velocity gradient at the contact, (3.29)–(3.32)), so a boundary with other collision
        dynamics changes this model as it changes the isotropic one."""
        P, Y = self.parameters.unpack(p), self.states.unpack(y0)
        beta, rule, proj = wall_symbols(P, self.n_nodes)
        w0 = ca.exp(Y["ln_w"])
        T0 = w0 * w0
        Khat = as_symbolic(deviator_from_pairs(*[T0 * Y["a"][k] for k in range(5)]))
        v = -ca.vertcat(Y["u"], 0.0)  # slip U − u(0)
        du = ca.vertcat(self._local(0.0, y0, lam0, self.local_parameters(p))[0], 0.0)
        wall = wall_options.wall_spec(self.structure, P)  # None: the thesis's rates; else exact (docs/walls.md)
        unit = self.boundary_cls.transfer_rates(rule, 1.0, T0, beta, v, P["e_w"], Khat=Khat, velocity_gradient=du,
                                                contact_distance=P["contact_distance"],
                                                **({} if wall is None else {"wall": wall}))
        nu_chi = P["m_t"] * P["cos_phi"] / unit.M[2]  # (4.30)
        M = nu_chi * unit.M
        half_q = 0.5 * (ca.mtimes(M, v.T) + ca.mtimes(v, M.T)) + nu_chi * (unit.F - unit.D)  # (3.2)
        return {"M": M, "q": ca.vertcat(*trace_and_deviator(2.0 * half_q)), "proj": proj,
                "S": ca.vertcat(-P["sin_phi"] * P["m_t"], 0.0)}

    def boundary_residual(self, y0, y1, p, a0=None, a1=None):
        """Base: tangential momentum (Π-projected; slip 0 along directions the wall cannot push)
        and the six flux conditions (3.2); top: df/dζ = 0 (4.44)–(4.49)."""
        lam0, lam1 = self.end_algebraics.unpack(a0)["logit_nu"], self.end_algebraics.unpack(a1)["logit_nu"]
        b = self.base_rates(y0, lam0, p)
        Y0, proj = self.states.unpack(y0), b["proj"]
        slip = ca.mtimes(proj, b["M"][0:2] - b["S"]) / self.parameters.unpack(p)["m_t"] \
            + ca.mtimes(ca.DM.eye(2) - proj, Y0["u"])
        flux = Y0["f"] - b["q"] / ca.exp(Y0["ln_w"])
        top = self.rhs(self.zeta_top, y1, lam1, p)[self.states.slice("f")]
        return {"momentum_base": slip, "second_moment_base": flux}, {"flux_top": top}

    # --- pipeline hooks -----------------------------------------------------------------
    def outputs(self, compiled, X, p, setup) -> AnisotropicOutputs:
        return AnisotropicOutputs(self, compiled, X, p, setup)

    def pack_profile(self, compiled, profile) -> np.ndarray:
        """Collocation unknowns from ``profile(ζ) -> (states (n, 14), λ (n,))``."""
        zn, zc = compiled.mesh, compiled.collocation_x()
        yn, lam_n = profile(zn)
        yc, lam_c = profile(zc.ravel())
        ns = self.states.size
        return compiled.pack(yn, yc.reshape(zc.shape + (ns,)), lam_c.reshape(zc.shape + (1,)),
                             np.array([[lam_n[0]], [lam_n[-1]]]))

    def isotropic_counterpart(self, sim, mass_holdup: float | None = None):
        """The Chapter 5 solution of the same inputs (isotropic closure, same radial distribution), through
        the public pipeline."""
        spec = sim.problem.closure
        iso = sim.problem.model_copy(update={"model": None, "closure": ClosureSpec(
            name="isotropic", radial_distribution=spec.radial_distribution, packing_limit=spec.packing_limit)})
        if mass_holdup is not None:
            iso = iso.replace("bed.mass_holdup", mass_holdup)
        iso = iso.replace("bed.inclination_deg", 0.0).replace("solver.error_estimate", False)
        return sim.spawn(iso).solve()

    def initial_guess(self, sim, mass_holdup: float | None = None) -> np.ndarray:
        """Isotropic solution (K̂ = 0, uniform slip), its fluxes scaled to f = q/(w(1 − x)²)."""
        m_t = sim.problem.bed.mass_holdup if mass_holdup is None else mass_holdup
        iso = self.isotropic_counterpart(sim, m_t)
        if not iso.converged:
            raise NotConvergedError(f"isotropic initial guess (m_t = {m_t:g}) did not converge: {iso.solver.message}")
        u = (iso.summary["u_t"], iso.summary["u_tau"])
        z_plateau = 4.0  # above: f at its dilute plateau (q/(1 − x)² is round-off there)
        c = iso.evaluate_mass(("T_sqrt", "q"), np.array([1.0 - np.exp(-z_plateau)]))
        f_c = c["q"][0] / (c["T_sqrt"][0] * np.exp(-2.0 * z_plateau))

        def profile(zeta):
            x = 1.0 - np.exp(-zeta)
            fl = iso.evaluate_mass(("T_sqrt", "q", "nu", "free"), np.minimum(x, 1.0 - 1e-12))
            w, q = fl["T_sqrt"], fl["q"]
            f = np.zeros((len(zeta), 6))
            with np.errstate(over="ignore"):
                f[:, 0] = np.where(zeta > z_plateau, f_c, q / (w * np.exp(-2.0 * zeta)))
            y = self.states.stack(ln_w=np.log(w), a=np.zeros((len(zeta), 5)), u=np.tile(u, (len(zeta), 1)), f=f)
            with np.errstate(divide="ignore"):
                lam = np.log1p(-fl["free"]) - np.log(fl["free"])  # logit(ν/ν_m) of the isotropic bed
            return y, lam

        return self.pack_profile(sim.compiled, profile)

    def cold_start(self, sim):
        """Inclined beds: the flat bed (Φ = 0) on this discretisation, then Φ raised geometrically (×4 per
        step, step factor square-rooted on failure, given up below 1.05) to the target; then damped Newton
        from the last Φ reached."""
        phi_target = np.radians(sim.problem.bed.inclination_deg)
        if phi_target == 0.0:
            return None
        flat = sim.problem.replace("bed.inclination_deg", 0.0).replace("solver.error_estimate", False)
        flat = flat.replace("solver.truncation_depth", self.zeta_top).replace("solver.max_truncation_depth",
                                                                              self.zeta_top)
        start = sim.spawn(flat).solve()
        self_start = NewtonResult(start.state, start.converged, 0, 0.0, "flat bed")
        reached = 0.0
        x = start.state
        if start.converged:
            res, reached, _ = geometric_continuation(
                lambda x, phi: sim.newton(x, self.parameter_values(sim.setup, phi),
                                          max_iterations=min(sim.problem.solver.max_iterations, 20)),
                self_start, 0.0, phi_target, factor=4.0, min_factor=1.05 + 1e-12, max_steps=10**6,
                first_step=1e-3 * phi_target)
            x = res.x
        result = sim.newton(x, fast=False)
        if not result.converged:
            result.message = (f"Φ continuation from the flat bed stopped at Φ = {np.degrees(reached):.4g}°; "
                              f"{result.message}")
            result.x = x
        return result

    def fallback(self, sim):
        """m_t continuation for flat beds; none for inclined beds, whose cold start already was a
        continuation (in Φ, from the flat bed)."""
        if sim.problem.bed.inclination_deg == 0.0:
            return sim.mass_continuation()
        return None

    def warm_state(self, sim, solution):
        """The previous solution's states and λ interpolated onto this mesh (and truncation)."""
        return self.pack_profile(sim.compiled, solution.warm_start_fields)

    def compact_profiles(self, setup, z):
        summary = {k: 0.0 for k in ERROR_KEYS[6:] + VELOCITY_KEYS}
        summary["nu_truncation"] = self.closure.packing_limit
        keys = [o.name for o in PROFILES if o.name not in ("z", "m", "nu", "T", "T_sqrt", "q", "u_t", "u_tau")]
        return summary, {k: np.zeros_like(z) for k in keys}

    def flags(self, out, setup) -> list:
        """A truncated top denser than ν = TOP_VOLUME_FRACTION, and a second moment T I + K̂ that is not
        positive definite somewhere (``non_realisable_second_moment``)."""
        flags = []
        nu_top = out.top_volume_fraction()
        inclined = setup.problem.bed.inclination_deg != 0.0
        if nu_top > TOP_VOLUME_FRACTION and inclined:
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

    def discretisation_error(self, summary: dict, other: dict, setup) -> float:
        """Max relative change of the summary; velocities and mass flows against floors (VELOCITY_FLOOR)."""
        return summary_change(summary, other, ERROR_KEYS, VELOCITY_KEYS, VELOCITY_FLOOR, setup.mass_holdup)

    def refine_domain(self, solution):
        """While the bed at the truncation is denser than the top definition ν = 1e-6, ζ_top + 10 (flat beds,
        up to ``solver.max_truncation_depth``)."""
        opts = solution.problem.solver
        if solution.problem.bed.inclination_deg != 0.0 or opts.truncation_depth + DEEPENING > opts.max_truncation_depth:
            return None
        nu_top = solution.summary["nu_truncation"]
        if nu_top <= TOP_VOLUME_FRACTION:
            return None
        return (solution.problem.replace("solver.truncation_depth", opts.truncation_depth + DEEPENING),
                f"truncation deepened from ζ = {opts.truncation_depth:g} (ν there {nu_top:.2e} > "
                f"{TOP_VOLUME_FRACTION:g})")
