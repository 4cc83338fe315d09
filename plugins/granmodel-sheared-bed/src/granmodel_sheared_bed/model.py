"""Isotropic nearly elastic bed with a height-dependent mean velocity (inclined floors).

The Chapter 5 model (granmodel's ``isotropic``) solves the isotropic closure of Section 2.3 with
no shear stress, so the mean velocity is one uniform slip.  On a floor inclined by Φ the weight
of the mass above has a tangential component and the bed shears.  In the mass coordinate
x = m/m_t (dz/dx = m_t/ν) the momentum balances (2.17) — (4.1), (4.3), (4.5) with gravity tilted
by Φ, t down the slope — integrate exactly with the free-surface conditions (4.41)–(4.43):

    P_nn = m_t cos Φ (1 − x),   S_nt = −m_t sin Φ (1 − x),   S_nτ = 0.

Unknowns: states L = ln w (w = T^½), Q = q/w (q = Q_3ii) and u = (u_t, u_τ); algebraic
λ = logit(ν/ν_m) at the collocation points and at the floor (ν(0) enters the wall rates):

    algebraic   p(ν, w²) = m_t cos Φ (1 − x)                         (2.41) = (5.2), tilted (4.5)
    dw/dx  = −m_t q/(2 w ν κ)                                         (2.47) = (5.6)
    du/dx  = (m_t/ν) du/dz,  P_31, P_32 (du/dz) = (S_nt, S_nτ)        (2.44) with (2.43)
    dq/dx  = (m_t/ν) [Γ_ii − 2 (S_nt du_t/dz + S_nτ du_τ/dz)]          (2.19) steady, Γ_ii of (2.49)
                                                                      × the shear factor of (2.38)
    floor:  Π(M_t, M_τ) = Π(S_nt(0), S_nτ(0)), νχ from M_n = P_nn(0)   (3.1) = (4.25), (4.29), (4.30)
            ½ q(0) = M·v + F_ii − D_ii,  v = −u(0)                    (3.3)
    top:    q(1) = 0                                                  (5.20)

The constitutive terms come from the tensor core (:mod:`granmodel_sheared_bed.components`); the
normal stress, conductivity and the unsheared dissipation are the closure's own, so any closure
with capability ``isotropic`` can be used.  At Φ = 0 every shear term vanishes identically and
the model is granmodel's ``isotropic`` model (uniform slip).  README.md has the derivation.
"""
from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from granmodel.closures import tensor
from granmodel.closures.tensor import as_symbolic
from granmodel.layout import NamedLayout, pairs_of
from granmodel.models.base import Model, ModelMismatchError, ProblemSetup
from granmodel.models.common import inclined_bed_parameters, inclined_bed_values, wall_symbols
from granmodel.models.isotropic import IsotropicFreeSurface
from granmodel.models.outputs import summary_change
from granmodel.solvers.continuation import geometric_continuation
from granmodel.solvers.newton import NewtonResult
from granmodel_sheared_bed.components import ELASTIC, shear_components
from granmodel_sheared_bed.outputs import PROFILES, SUMMARY, VELOCITY_KEYS, ShearedOutputs

VELOCITY_FLOOR = 1e-3  # velocities below 1e-3 T^½(0) (mass flows below 1e-3 m_t T^½(0)) are measured
# absolutely by the error estimate (a motionless bed has u = 0 only to the Newton tolerance)
ERROR_KEYS = ("T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta")


class ShearedIsotropic(IsotropicFreeSurface):
    """Isotropic nearly elastic bed with shear: u_t(z), u_τ(z) on an inclined floor (x = m/m_t, exact free surface)."""

    name = "sheared_isotropic"
    requires = frozenset({"isotropic"})
    states = NamedLayout([("ln_w", 1), ("q_over_w", 1), ("u", 2)])  # L = ln T^½, Q = q/T^½, (u_t, u_τ)
    algebraics = NamedLayout([("logit_nu", 1)])  # λ = logit(ν/ν_m)
    end_algebraics = NamedLayout([("logit_nu", 1)])  # ν(0) for the wall; the top row is a placeholder
    summary_outputs = SUMMARY
    profile_outputs = PROFILES
    LOCAL = NamedLayout([("m_t", 1), ("e", 1), ("cos_phi", 1), ("sin_phi", 1)])

    def __init__(self, closure, boundary_cls, n_nodes: int, structure: tuple = ()):
        super().__init__(closure, boundary_cls, n_nodes, structure)
        self._local = self._local_function()
        self._mapped = {}

    # --- declaration -------------------------------------------------------------------------
    @classmethod
    def check_problem(cls, problem, closure_cls) -> None:
        """The closure must be isotropic; an inclined floor must transmit tangential momentum along t."""
        Model.check_problem.__func__(cls, problem, closure_cls)  # capabilities (not the horizontal-only check)
        if problem.bed.inclination_deg != 0.0:
            setup = ProblemSetup.from_problem(problem)
            if np.linalg.norm((np.eye(2) - setup.projector) @ np.array([1.0, 0.0])) > 1e-12:
                raise ModelMismatchError(
                    f"bed.inclination_deg = {problem.bed.inclination_deg:g}: boundary '{problem.boundary.kind}' "
                    "transmits no tangential momentum down the slope (t), so it cannot hold an inclined bed "
                    "(M_t = S_nt(0) = −m_t sin Φ has no solution)")

    @cached_property
    def parameters(self) -> NamedLayout:
        return NamedLayout(inclined_bed_parameters(self.n_nodes))

    def parameter_values(self, setup, inclination_rad: float | None = None) -> np.ndarray:
        return self.parameters.pack(**inclined_bed_values(setup, self.n_nodes, inclination_rad))

    def local_parameters(self, p):
        P = self.parameters.unpack(p)
        return ca.vertcat(*(P[n] for n in self.LOCAL.names))

    # --- local constitutive relations -------------------------------------------------------
    def _local_function(self) -> ca.Function:
        """(x, y, λ, [m_t, e, cos Φ, sin Φ]) ↦ (du/dz (2), Γ_ii (1), viscous work (1), K̂ (6, SYMMETRIC_PAIRS)).

        du/dz solves P_31, P_32 (du/dz) = (−m_t sin Φ (1 − x), 0): (2.44) is linear in D̂ without
        offset, so one linear solve; Γ_ii is the closure's (2.49) times tr γ(K̂, D)/tr γ(0, 0) of (2.38)."""
        x, lam = ca.SX.sym("x"), ca.SX.sym("lam")
        y, lp = ca.SX.sym("y", self.states.size), ca.SX.sym("lp", self.LOCAL.size)
        Y, P = self.states.unpack(y), self.LOCAL.unpack(lp)
        T = ca.exp(2.0 * Y["ln_w"])
        nu, free = self.packing(lam)
        dU = ca.SX.sym("dU", 2)
        c = shear_components(self.closure, nu, T, dU[0], dU[1], free)
        shear = ca.vertcat(c["S_nt"], c["S_ntau"])
        target = ca.vertcat(-P["m_t"] * P["sin_phi"] * (1.0 - x), 0.0)
        du = ca.solve(ca.jacobian(shear, dU), target)  # shear(0) = 0: linear in du/dz
        at = {k: ca.substitute(v, dU, du) for k, v in
              (("work", c["work"]), ("factor", c["dissipation_factor"]),
               ("khat", ca.vertcat(*pairs_of(as_symbolic(c["Khat"])))))}
        dissipation = self.closure.dissipation(nu, T, P["e"], free) * at["factor"]
        return ca.Function("sheared_local", [x, y, lam, lp], [du, dissipation, at["work"], at["khat"]])

    def local(self, x, y, lam, p):
        """du/dz, Γ_ii, work, K̂ pairs (CasADi) at one point."""
        return self._local(x, y, lam, self.local_parameters(p))

    def mapped_local(self, n: int) -> ca.Function:
        if n not in self._mapped:
            self._mapped[n] = self._local.map(n)
        return self._mapped[n]

    # --- field equations --------------------------------------------------------------------
    def rhs(self, x, y, a, p):
        P, Y = self.parameters.unpack(p), self.states.unpack(y)
        m_t, e = P["m_t"], P["e"]
        lam = self.algebraics.unpack(a)["logit_nu"]
        w = ca.exp(Y["ln_w"])
        Q = Y["q_over_w"]
        nu, free = self.packing(lam)
        T = w**2
        du, dissipation, work, _ = self.local(x, y, lam, p)
        dL = -m_t * Q / (2.0 * w * nu * self.closure.conductivity(nu, T, e, free))  # (dw/dx)/w, q = −κ dT/dz
        dq_over_w = m_t * (dissipation + work) / (nu * w)  # (2.19): dq/dz = Γ_ii − 2 P_i3 du_i/dz
        return ca.vertcat(dL, dq_over_w - Q * dL, m_t * du / nu)

    def algebraic(self, x, y, a, p):
        """log p(ν, T) = log(m_t cos Φ (1 − x)); at the free surface (x = 1, only the top end
        algebraic) ν = 0 has no logit: the placeholder row λ = 0 (λ there is never used)."""
        lam = self.algebraics.unpack(a)["logit_nu"]
        if not isinstance(x, (ca.SX, ca.MX)) and float(x) >= 1.0:
            return lam
        P = self.parameters.unpack(p)
        nu, free = self.packing(lam)
        T = ca.exp(2.0 * self.states.unpack(y)["ln_w"])
        return ca.log(self.closure.pressure(nu, T, P["e"], free)) - ca.log(P["m_t"] * P["cos_phi"] * (1.0 - x))

    # --- floor ------------------------------------------------------------------------------
    def base_state(self, y0, lam0, p):
        """Wall rates M, F, D with νχ from M_n = P_nn(0) = m_t cos Φ (4.30), the flux q(0) required by
        (3.3) and the tangential momentum residual M_a − S_na(0) (4.25), (4.29).

        M keeps its first-order terms in the slip, in K̂(0) (from (2.43): the nearly elastic closure's
        own anisotropy) and in σ̄ du/dz(0) (3.29)–(3.32), through the boundary's ``transfer_rates``
        hook; F and D stay at lowest order (as the boundary computes them).  All three first-order
        terms vanish with the shear at Φ = 0 except the slip one, which is the isotropic model's."""
        P, Y = self.parameters.unpack(p), self.states.unpack(y0)
        m_t, e_w = P["m_t"], P["e_w"]
        beta, rule, proj = wall_symbols(P, self.n_nodes)
        T0 = ca.exp(2.0 * Y["ln_w"])
        u = ca.vertcat(Y["u"], 0.0)
        du, _, _, khat = self.local(0.0, y0, lam0, p)
        Khat = ca.vertcat(ca.horzcat(khat[0], khat[3], khat[4]), ca.horzcat(khat[3], khat[1], khat[5]),
                          ca.horzcat(khat[4], khat[5], khat[2]))
        unit = self.boundary_cls.transfer_rates(rule, 1.0, T0, beta, -u, e_w, Khat=Khat,
                                                velocity_gradient=ca.vertcat(du, 0.0),
                                                contact_distance=P["contact_distance"])
        nu_chi = m_t * P["cos_phi"] / unit.M[2]  # (4.30) = (5.13) tilted
        M, F, D = nu_chi * unit.M, nu_chi * unit.F, nu_chi * unit.D
        energy = ca.dot(M, -u) + ca.trace(F) - ca.trace(D)  # (3.3): ½ q(0) = M·v + F_ii − D_ii
        S = ca.vertcat(-m_t * P["sin_phi"], 0.0)  # S_nt(0), S_nτ(0)
        momentum = ca.mtimes(proj, M[0:2] - S) / m_t + ca.mtimes(ca.DM.eye(2) - proj, Y["u"])
        return {"u": u, "q0": 2.0 * energy, "M": M, "F": F, "D": D, "nu_chi": nu_chi, "momentum": momentum,
                "du": du}

    def base_function(self) -> ca.Function:
        """(y(0), λ(0), p) ↦ (u, q(0), M, F, D, du/dz(0)) at the floor: built once per model instance."""
        if "sheared_base" not in self._functions:
            y0, lam0 = ca.SX.sym("y0", self.states.size), ca.SX.sym("lam0")
            p = ca.SX.sym("p", self.parameters.size)
            b = self.base_state(y0, lam0, p)
            self._functions["sheared_base"] = ca.Function("sheared_base", [y0, lam0, p],
                                                          [b[k] for k in ("u", "q0", "M", "F", "D", "du")])
        return self._functions["sheared_base"]

    def base_values(self, w0, p):
        """Not defined here: the floor state depends on y(0) and λ(0), not on w(0) alone (:meth:`base_function`)."""
        raise NotImplementedError("sheared_isotropic's floor state is a function of (y(0), λ(0), p): "
                                  "use base_function()(y0, lam0, p)")

    def boundary_residual(self, y0, y1, p, a0=None, a1=None):
        """Floor: ½ q(0) = M·v + F_ii − D_ii (3.3) as Q(0) − q(0)/w(0), and Π(M_t − S_nt, M_τ − S_nτ)/m_t
        (directions the wall cannot push: u = 0 there); top: q(1) = 0 (5.20)."""
        lam0 = self.end_algebraics.unpack(a0)["logit_nu"]
        Y0, Y1 = self.states.unpack(y0), self.states.unpack(y1)
        b = self.base_state(y0, lam0, p)
        w0 = ca.exp(Y0["ln_w"])
        return ({"energy_base": Y0["q_over_w"] - b["q0"] / w0, "momentum_base": b["momentum"]},
                {"flux_top": Y1["q_over_w"]})

    # --- packing -----------------------------------------------------------------------------
    def to_states(self, w, q, u) -> np.ndarray:
        return self.states.stack(ln_w=np.log(w), q_over_w=q / w, u=u)

    def velocity(self, y):
        return self.states.unpack(y)["u"]

    def pack_profile(self, compiled, profile, m_t: float, e: float, cos_phi: float = 1.0) -> np.ndarray:
        """Collocation unknowns from ``profile(x) -> (w, q, u (n, 2))``; ν from P_nn = m_t cos Φ (1 − x)."""
        xn, xc = compiled.mesh, compiled.collocation_x()
        wn, qn, un = profile(xn)
        wc, qc, uc = profile(xc.ravel())
        lam = self.logit_from_pressure(m_t * cos_phi * (1.0 - xc.ravel()), wc**2, e)
        lam0 = self.logit_from_pressure(np.array([m_t * cos_phi]), wn[:1] ** 2, e)
        states = self.to_states(wc, qc, uc).reshape(xc.shape + (self.states.size,))
        return compiled.pack(self.to_states(wn, qn, un), states, lam.reshape(xc.shape + (1,)),
                             np.array([[lam0[0]], [0.0]]))

    # --- pipeline hooks ----------------------------------------------------------------------
    def outputs(self, compiled, X, p, setup) -> ShearedOutputs:
        return ShearedOutputs(self, compiled, X, p, setup)

    def flat_counterpart(self, sim, mass_holdup: float | None = None):
        """granmodel's isotropic model (Chapter 5, uniform slip) of the same inputs at Φ = 0, solved
        through the public pipeline."""
        iso = sim.problem.model_copy(update={"model": "isotropic"})
        if mass_holdup is not None:
            iso = iso.replace("bed.mass_holdup", mass_holdup)
        iso = iso.replace("bed.inclination_deg", 0.0).replace("solver.error_estimate", False)
        return sim.spawn(iso).solve()

    def initial_guess(self, sim, mass_holdup: float | None = None) -> np.ndarray:
        """The isotropic model's w, q and slip at Φ = 0, with the velocity increment of its fields,
        du/dx = (m_t/ν) m_t sin Φ (1 − x)/(μE) ((2.44)–(2.46)), added for an inclined bed."""
        m_t = sim.problem.bed.mass_holdup if mass_holdup is None else mass_holdup
        e = sim.problem.particles.restitution
        phi = np.radians(sim.problem.bed.inclination_deg)
        iso = self.flat_counterpart(sim, m_t)
        if not iso.converged:
            raise RuntimeError(f"isotropic initial guess did not converge: {iso.solver.message}")
        slip = np.array([iso.summary["u_t"], iso.summary["u_tau"]])
        xs = 1.0 - np.linspace(0.0, 1.0, 801) ** 2
        xs = np.minimum(xs[::-1], 1.0 - 1e-9)
        f = iso.evaluate_mass(("T", "nu", "free"), xs)
        G = self.closure.radial.G(f["nu"], f["free"])
        mu, E = tensor.nearly_elastic_viscosity(f["nu"], G, f["T"], ELASTIC)
        rate = m_t * m_t * np.sin(phi) * (1.0 - xs) / (f["nu"] * mu * E)
        u_t = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(xs))])

        def profile(x):
            w, q = iso.warm_start_fields(x)
            u = np.tile(slip, (len(x), 1))
            u[:, 0] += np.interp(x, xs, u_t)
            return w, q, u

        return self.pack_profile(sim.compiled, profile, m_t, e, np.cos(phi))

    def fallback(self, sim):
        """Flat beds: m_t continuation; inclined beds: this model at Φ = 0 on the same mesh, then Φ
        raised geometrically (×4 per step, factor square-rooted on failure) to the target."""
        phi_target = np.radians(sim.problem.bed.inclination_deg)
        if phi_target == 0.0:
            return sim.mass_continuation()
        flat = sim.problem.replace("bed.inclination_deg", 0.0).replace("solver.error_estimate", False)
        start = sim.spawn(flat).solve()
        if not start.converged or len(start.state) != sim.compiled.n_unknowns:
            return NewtonResult(self.initial_guess(sim), False, 0, np.inf, "Φ continuation",
                                f"the flat bed (Φ = 0) did not converge: {start.solver.message}")
        res, reached, steps = geometric_continuation(
            lambda x, phi: sim.newton(x, self.parameter_values(sim.setup, phi), fast=False),
            NewtonResult(start.state, True, 0, 0.0, "flat bed"), 0.0, phi_target, factor=4.0,
            min_factor=1.05, max_steps=200, first_step=1e-2 * phi_target)
        if res.converged and reached == phi_target:
            res.method, res.message = f"{res.method} + Φ continuation ({steps} steps)", ""
            return res
        res.converged = False
        res.message = f"Φ continuation from the flat bed stopped at Φ = {np.degrees(reached):.4g}°"
        return res

    def warm_state(self, sim, solution):
        d = solution.discrete
        if d is None or d.model != self.name:
            return None
        if len(d.unknowns) == sim.compiled.n_unknowns and np.array_equal(d.mesh, sim.compiled.mesh):
            return d.unknowns
        return self.pack_profile(sim.compiled, solution.warm_start_fields, sim.problem.bed.mass_holdup,
                                 sim.problem.particles.restitution, np.cos(np.radians(sim.problem.bed.inclination_deg)))

    def compact_profiles(self, setup, z):
        """The compact bed at rest (ν = ν_m, m = ν_m z): no motion, the shear stress of the weight above."""
        m_t = setup.mass_holdup
        x = np.minimum(self.closure.packing_limit * np.asarray(z, float) / m_t, 1.0)
        shear = -m_t * np.sin(np.radians(setup.problem.bed.inclination_deg)) * (1.0 - x)
        return ({k: 0.0 for k in VELOCITY_KEYS},
                {"du_t_dz": np.zeros_like(z), "du_tau_dz": np.zeros_like(z), "S_nt": shear})

    def boundary_diagnostics(self, out, setup) -> dict:
        return {}  # the tangential momentum balance is a row of the system ('momentum_base')

    def flags(self, out, setup) -> list:
        low, z = out.least_second_moment()
        if not low > 0.0:
            return [f"non_realisable_second_moment: T I + K̂ of (2.43) has eigenvalue {low:.3g} <= 0 at z = {z:.3g}; "
                    "the nearly elastic reduction (linear in D̂) is outside its range here"]
        return []

    def discretisation_error(self, summary: dict, other: dict, setup) -> float:
        """Max relative change of the summary; velocities and mass flows against floors (VELOCITY_FLOOR)."""
        return summary_change(summary, other, ERROR_KEYS, VELOCITY_KEYS, VELOCITY_FLOOR, setup.mass_holdup)
