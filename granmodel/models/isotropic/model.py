"""Chapter 5: isotropic, nearly elastic bed over a vibrating boundary, exact free surface.

In the mass coordinate m = ∫_0^z ν dz' (x = m/m_t ∈ [0, 1]) the normal momentum
balance (5.1) integrates to P_nn = m_t − m with P_nn = 0 at the top (5.17), so the
free surface sits exactly at x = 1 and the fields stay smooth up to it.  The
unknowns are L = ln w (w = T^{1/2}) and Q = q/w, with q = Q_3ii the flux of tr K;
ν is algebraic.  In a cold, compact region both w and q decay exponentially with
depth in mass (rate √(3(1−e))/ν_m), so L and Q stay polynomial-friendly where w
and q would span many decades.

    algebraic   p(ν, w²) = m_t (1 − x)                     (5.1)–(5.3), (2.41)
    dw/dx = −m_t q / (2 w ν κ(ν, w²))                       (5.6): q = −κ dT/dz
    dq/dx =  m_t Γ_ii(ν, w²) / ν                            (5.4)–(5.5)
    ⇒ dL/dx = (dw/dx)/w,  dQ/dx = (dq/dx)/w − Q dL/dx
    base:   shear-free slip M_t = M_τ = 0 → (u_t, u_τ)      (5.11)–(5.12)
            νχ from M_n = P_nn(0) = m_t                      (5.13)
            ½ q(0) = M·v + F_ii − D_ii                       (3.3) (printed (5.14) corrected)
    top:    q(1) = 0                                          (5.20)

The base conditions are those of Chapter 3 with the boundary's collision rule
(see granmodel.boundaries.transfer); the factors (1+e_w)(1+r)²/A* cancel between
M and F, D once χ is eliminated, leaving

    q(0) = √2 m_t [f − (1 − e_w) d] / B_n,
    f = 2 Σ W s k·β·k,  d = Σ W s³,  B_n = Σ W k_n [√π/2 (T + k·β·k) − √2 s u·k]
(computed through the tensor rates of granmodel.boundaries.transfer).
"""
from __future__ import annotations

from collections import OrderedDict
from functools import cached_property, partial
from math import pi, sqrt

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from granmodel.boundaries import exact as exact_rates
from granmodel.boundaries import options as wall_options
from granmodel.discretisation import native
from granmodel.discretisation.collocation import NumericFunction, sparse_dm
from granmodel.discretisation.meshes import mass_mesh
from granmodel.layout import NamedLayout
from granmodel.memo import recall
from granmodel.models.base import Coordinate, Model, ModelMismatchError
from granmodel.models.common import logit_packing, wall_parameters, wall_symbols, wall_values
from granmodel.models.isotropic.compiled_summary import (
    COLLOCATION_FIELDS,
    COLLOCATION_REFINE_STEPS,
    IsotropicCompiledSummary,
    map_points,
    peak_function,
    point_function,
)
from granmodel.models.isotropic.outputs import COMMON_PROFILES, SUMMARY, IsotropicOutputs

BASE_OUTPUTS = ("u", "q0", "M", "F", "D")  # base_function's outputs, in order
GUESS_POINTS = 101  # the cold guess's dissipation integral (x = 1 − s², s uniform); 401 gave the same iterations
GUESS_XTOL = 1e-4  # its base temperature's tolerance in ln w, far below the isothermal guess's own error
GUESS_TABLE_STEP = 0.05  # ln s steps of its table of the isothermal dissipation rate (isothermal_rates)
LOGIT_NEWTON_STEPS = 3  # after logit_from_pressure's table or bisection
LOGIT_TABLE = np.linspace(-60.0, 60.0, 1201)  # λ of logit_from_pressure's table of log p(λ, T = 1), steps of 0.1
LOGIT_TOLERANCE = 1e-12  # |log p − log pressure| / max(1, |log pressure|) that the table's Newton steps must meet
PACKING_REFINE_STEPS = 2  # λ's Newton steps in the packing onto the half mesh (packing_function): a start only, and
#   the sweep's extrapolated offsets absorb what the steps leave; four (until 2026-12-25) changed no residual count
LOG_PRESSURE_TABLES_KEPT = 8  # restitutions whose table of log p(λ, 1) is kept (logit_from_pressure)
COMPILED_SUMMARIES_KEPT = 8  # compiled summaries kept, one per mesh, most recent first (compiled_summary)


class IsotropicFreeSurface(Model):
    """Chapter 5: isotropic nearly elastic bed, exact free surface in the mass coordinate."""

    name = "isotropic"
    requires = frozenset({"isotropic"})
    coordinate = Coordinate("x", "mass fraction below, m/m_t", "[0, 1] (free surface at x = 1)")
    states = NamedLayout([("ln_w", 1), ("q_over_w", 1)])  # L = ln T^½, Q = q/T^½
    algebraics = NamedLayout([("logit_nu", 1)])  # λ = logit(ν/ν_m)
    summary_outputs = SUMMARY
    profile_outputs = COMMON_PROFILES
    fast_method = "chord"  # warm starts: chord Newton from the neighbour's factors, 2x CasADi's sparse QR here
    chord_refresh_steps = 4.5  # a Jacobian and its band LU cost ~2.5 chord steps; fresh, 2 steps follow (docs/solver.md)
    vectorised_ends = True  # the base's rows are the wall's quadrature sums (Model.vectorised_ends)
    from granmodel.models.isotropic.symbolic import symbolic_summary  # noqa: E402  (exact sensitivities)

    @classmethod
    def check_problem(cls, problem, closure_cls) -> None:
        """The closure check of :class:`Model`, and a horizontal floor (Φ = 0): ModelMismatchError otherwise."""
        super().check_problem(problem, closure_cls)
        if problem.bed.inclination_deg != 0.0:
            raise ModelMismatchError(
                f"bed.inclination_deg = {problem.bed.inclination_deg:g}: the isotropic model (Chapter 5) is for "
                "horizontal floors (no shear stress); use closure 'anisotropic'")
        wall_options.check_wall_option(problem)

    @classmethod
    def structure_of(cls, problem) -> tuple:
        """The wall-rate option (``boundary.rates``, ``wall_motion``; none for the thesis's rates, docs/walls.md)."""
        return wall_options.wall_structure(problem)

    @cached_property
    def parameters(self) -> NamedLayout:
        return NamedLayout([("m_t", 1), ("e", 1)] + wall_parameters(self.n_nodes)
                           + wall_options.wall_option_parameters(self.structure))

    def parameter_values(self, setup) -> np.ndarray:
        return self.parameters.pack(m_t=setup.mass_holdup, e=setup.restitution, **wall_values(setup, self.n_nodes),
                                    **wall_options.wall_option_values(setup, self.structure))

    def mesh(self, n_intervals: int, grading: float) -> np.ndarray:
        return mass_mesh(n_intervals, grading)

    # --- fields -------------------------------------------------------------------------
    def packing(self, lam):
        """ν = ν_m/(1 + e^{−λ}) ∈ (0, ν_m) for every real λ, and the free fraction
        1 − ν/ν_m = 1/(1 + e^{λ}) computed without cancellation near close packing
        (CasADi symbols or numpy arrays, real or complex)."""
        return logit_packing(self.closure.packing_limit, lam)

    def rhs(self, x, y, a, p):
        P, Y = self.parameters.unpack(p), self.states.unpack(y)
        m_t, e = P["m_t"], P["e"]
        w = ca.exp(Y["ln_w"])
        Q = Y["q_over_w"]
        nu, free = self.packing(self.algebraics.unpack(a)["logit_nu"])
        T = w**2
        dL = -m_t * Q / (2.0 * w * nu * self.closure.conductivity(nu, T, e, free))  # (dw/dx)/w with q = Q w
        dq_over_w = m_t * self.closure.dissipation(nu, T, e, free) / (nu * w)
        return ca.vertcat(dL, dq_over_w - Q * dL)

    def algebraic(self, x, y, a, p):
        """log form of p(ν, T) = m_t(1 − x): well scaled down to the free surface."""
        P = self.parameters.unpack(p)
        nu, free = self.packing(self.algebraics.unpack(a)["logit_nu"])
        T = ca.exp(2.0 * self.states.unpack(y)["ln_w"])
        return ca.log(self.closure.pressure(nu, T, P["e"], free)) - ca.log(P["m_t"] * (1.0 - x))

    # --- boundary -----------------------------------------------------------------------
    def base_state(self, w0, p):
        """Slip u (5.11)–(5.12), required q(0) and the rates at the base, for w(0) = w0."""
        from granmodel.boundaries import transfer

        P = self.parameters.unpack(p)
        m_t, e_w = P["m_t"], P["e_w"]
        beta, rule, proj = wall_symbols(P, self.n_nodes)
        T0 = w0**2
        # M_t = M_τ = 0 (5.11)–(5.12):  S_ab u_b = √π/(2√2) Σ W k_a (T + k·β·k),  a, b ∈ {t, τ}
        S, _ = transfer.field_moments(rule, T0, beta)
        J = S[0:2, 0:2]
        rhs = sqrt(pi) / (2.0 * sqrt(2.0)) * transfer.geometric_drive(rule, T0, beta)[0:2]
        J_reg = ca.mtimes(proj, ca.mtimes(J, proj)) + (ca.DM.eye(2) - proj)
        u_tan = ca.solve(J_reg, ca.mtimes(proj, rhs))
        wall = wall_options.wall_spec(self.structure, P)
        if wall is not None:  # exact rates: M_t = M_τ = 0 is nonlinear in u; Newton from the linear u (docs/walls.md)
            u_tan = exact_rates.solve_shear_free_slip(rule, T0, beta, e_w, proj, u_tan, wall)
        u = ca.vertcat(u_tan, 0.0)
        unit = (self.boundary_cls.transfer_rates(rule, 1.0, T0, beta, -u, e_w) if wall is None else
                self.boundary_cls.transfer_rates(rule, 1.0, T0, beta, -u, e_w, wall=wall))
        nu_chi = m_t / unit.M[2]  # (5.13)
        M, F, D = nu_chi * unit.M, nu_chi * unit.F, nu_chi * unit.D
        energy = ca.dot(M, -u) + ca.trace(F) - ca.trace(D)  # (3.3)
        return {"u": u, "q0": 2.0 * energy, "M": M, "F": F, "D": D, "nu_chi": nu_chi}

    def base_function(self, symbols=ca.SX) -> ca.Function:
        """(w(0), p) ↦ (u, q(0), M, F, D) at the base, built once per model instance and kind of ``symbols``:
        ca.SX for graphs that embed it (the symbolic summary), ca.MX — the quadrature's sums as whole-vector
        operations (Model.vectorised_ends) — for evaluation at numbers (:meth:`base_values`)."""
        key = f"base_{symbols.__name__}"
        if key not in self._functions:
            w0 = symbols.sym("w0")
            p = symbols.sym("p", self.parameters.size)
            base = self.base_state(w0, p)
            outputs = [base[k] for k in BASE_OUTPUTS]
            self._functions[key] = ca.Function("base", [w0, p], ca.cse(outputs) if symbols is ca.MX else outputs)
        return self._functions[key]

    def slip_function(self) -> ca.Function:
        """(w(0), p) ↦ the slip u (3,) at the base: :meth:`base_function`'s first output alone, in the MX form (the
        graph holds only what u needs: the moments of (5.11)–(5.12), not the transfer rates), built once."""
        if "slip" not in self._functions:
            w0, p = ca.MX.sym("w0"), ca.MX.sym("p", self.parameters.size)
            self._functions["slip"] = ca.Function("slip", [w0, p], [self.base_state(w0, p)["u"]])
        return self._functions["slip"]

    def base_values(self, w0: float, p) -> dict:
        """:meth:`base_function` at numbers, numpy in and out: u (3,), q0, M (3,), F and D (3, 3) by name.  The
        MX build without DM conversions (p holds the wall's rule): ~0.03 ms a call instead of ~0.5 ms."""
        if "base_values" not in self._functions:
            self._functions["base_values"] = NumericFunction(self.base_function(ca.MX), native=True)
        values = dict(zip(BASE_OUTPUTS, self._functions["base_values"](w0, p)))  # flat, column-major
        values["q0"] = float(values["q0"][0])
        values["F"], values["D"] = (values[k].reshape(3, 3, order="F") for k in ("F", "D"))
        return values

    def base_supplies(self, ws: np.ndarray, p) -> np.ndarray:
        """q(0) of :meth:`base_values` at each base temperature w(0) of ``ws``: for more than one, one call of the
        base function mapped over them (the cold guess's grid: 25 calls of 18 µs → one of ~40 µs)."""
        ws = np.asarray(ws, float).ravel()
        if len(ws) == 1:
            return np.array([self.base_values(float(ws[0]), p)["q0"]])
        key = ("base_supplies", len(ws))
        if key not in self._functions:
            self._functions[key] = NumericFunction(self.base_function(ca.MX), native=True, map_size=len(ws), shared=(1,))
        return self._functions[key](ws, p)[BASE_OUTPUTS.index("q0")]

    def __init__(self, closure, boundary_cls, n_nodes: int, structure: tuple = ()):
        super().__init__(closure, boundary_cls, n_nodes, structure)
        self._functions = {}

    def boundary_residual(self, y0, y1, p, a0=None, a1=None):
        """Base: ½ q(0) = M·v + F_ii − D_ii (3.3), as Q(0) − q(0)/w(0); top: q(1) = 0 (5.20)."""
        Y0, Y1 = self.states.unpack(y0), self.states.unpack(y1)
        w0 = ca.exp(Y0["ln_w"])
        return ({"energy_base": Y0["q_over_w"] - self.base_state(w0, p)["q0"] / w0},
                {"flux_top": Y1["q_over_w"]})

    def to_states(self, w, q) -> np.ndarray:
        """State array (n, 2) from (w, q)."""
        return self.states.stack(ln_w=np.log(w), q_over_w=q / w)

    def from_states(self, y):
        """(w, q) from a state array (..., 2)."""
        Y = self.states.unpack(y)
        w = np.exp(Y["ln_w"])
        return w, Y["q_over_w"] * w

    # --- numeric helpers (numpy) --------------------------------------------------------
    def logit_from_pressure(self, pressure: np.ndarray, T: np.ndarray, e: float) -> np.ndarray:
        """λ = logit(ν/ν_m) solving p(ν, T) = pressure > 0 (vectorised).

        The closure's pressure is ∝ T at fixed ν ((2.29)–(2.30): p = νT(1 + 2(1 + e)G)), so
        log p(λ, T) = log T + log p(λ, 1), increasing in λ: λ is read off a table of log p(λ, 1) on
        :data:`LOGIT_TABLE` (linear interpolation in the cell that brackets it), then
        :data:`LOGIT_NEWTON_STEPS` Newton steps (:meth:`refine_logit`), each kept only if finite and inside
        the cell.  A value the table does not bracket, or whose pressure equation is then not met to
        :data:`LOGIT_TOLERANCE`, is found by :meth:`logit_by_bisection` instead (a closure whose pressure
        is not ∝ T gets the bisection everywhere)."""
        pressure = np.asarray(pressure, float)
        T = np.broadcast_to(np.asarray(T, float), pressure.shape)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            table = self._log_pressure_table(e)
            target = np.log(pressure) - np.log(T)
            k = np.searchsorted(table, target) if np.all(np.diff(table) > 0) else np.zeros(pressure.shape, int)
            found = (k > 0) & (k < len(LOGIT_TABLE))
            k = np.clip(k, 1, len(LOGIT_TABLE) - 1)
            lo, hi = LOGIT_TABLE[k - 1], LOGIT_TABLE[k]
            lam = lo + (target - table[k - 1]) / (table[k] - table[k - 1]) * (hi - lo)
            lam = self._newton_in_bracket(lam, lo, hi, pressure, T, e)
            log_p = np.log(pressure)
            met = np.abs(self.log_pressure(lam, T, e) - log_p) <= LOGIT_TOLERANCE * np.maximum(1.0, np.abs(log_p))
        redo = ~(found & met)
        if np.any(redo):
            lam = np.where(redo, 0.0, lam)
            lam[redo] = self.logit_by_bisection(pressure[redo], T[redo], e)
        return lam

    def _log_pressure_table(self, e: float) -> np.ndarray:
        """log p(λ, T = 1) on :data:`LOGIT_TABLE` (read-only), kept for the last few restitutions e: a function of
        the closure and e alone, which a cold guess asks for twice."""
        def build():
            table = self.log_pressure(LOGIT_TABLE, 1.0, e)
            table.flags.writeable = False
            return table

        return recall(self._functions.setdefault("log_pressure_table", OrderedDict()), e, build, LOG_PRESSURE_TABLES_KEPT)

    def logit_by_bisection(self, pressure: np.ndarray, T: np.ndarray, e: float) -> np.ndarray:
        """λ solving p(ν, T) = pressure > 0 for any closure whose log p increases with λ: bisection on
        λ ∈ [−800, 80] to a bracket of 1.3e-5 (26 halvings), then :data:`LOGIT_NEWTON_STEPS` Newton steps, each
        kept only if finite and inside the bracket — round-off from a bracket that narrow, where bisection
        alone needs 72 halvings."""
        pressure = np.asarray(pressure, float)
        T = np.broadcast_to(np.asarray(T, float), pressure.shape)
        lo = np.full(pressure.shape, -800.0)
        hi = np.full(pressure.shape, 80.0)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            for _ in range(26):
                mid = 0.5 * (lo + hi)
                above = self.log_pressure(mid, T, e) > np.log(pressure)
                hi = np.where(above, mid, hi)
                lo = np.where(above, lo, mid)
            return self._newton_in_bracket(0.5 * (lo + hi), lo, hi, pressure, T, e)

    def _newton_in_bracket(self, lam, lo, hi, pressure, T, e):
        """:data:`LOGIT_NEWTON_STEPS` Newton steps (:meth:`refine_logit`) from λ, each kept only if finite and
        inside [lo, hi] (logit_from_pressure's table cell, logit_by_bisection's bracket)."""
        for _ in range(LOGIT_NEWTON_STEPS):
            step = self.refine_logit(lam, pressure, T, e, steps=1)
            lam = np.where(np.isfinite(step) & (step >= lo) & (step <= hi), step, lam)
        return lam

    def log_pressure(self, lam, T, e):
        """log p(ν(λ), T) for numpy λ (real or complex)."""
        nu, free = self.packing(lam)
        return np.log(self.closure.pressure(nu, T, e, free))

    def refine_logit(self, lam: np.ndarray, pressure: np.ndarray, T: np.ndarray, e: float, steps: int = 4):
        """Newton steps (complex-step derivative) on log p(ν(λ), T) = log pressure from a nearby λ."""
        h = 1e-30
        with np.errstate(over="ignore"):
            for _ in range(steps):
                val = self.log_pressure(lam + 1j * h, T, e)
                lam = lam - (val.real - np.log(pressure)) / (val.imag / h)
        return lam

    def pack_profile(self, compiled, profile, m_t: float, e: float) -> np.ndarray:
        """Collocation unknowns from ``profile(x) -> (w, q)`` (ν solved from P_nn = m_t(1 − x))."""
        xn, xc = compiled.mesh, compiled.collocation_x()
        nodes = self.to_states(*profile(xn))
        wc, qc = profile(xc.ravel())
        lam = self.logit_from_pressure(m_t * (1.0 - xc.ravel()), wc**2, e)
        states = self.to_states(wc, qc).reshape(xc.shape + (self.states.size,))
        return compiled.pack(nodes, states, lam.reshape(xc.shape + (1,)))

    # --- pipeline hooks -----------------------------------------------------------------
    def outputs(self, compiled, X, p, setup) -> IsotropicOutputs:
        return IsotropicOutputs(self, compiled, X, p, setup)

    def local_function(self) -> ca.Function:
        """(y, a, x, m_t, e) ↦ w, q, ν, free, h, dν/dx at a point (compiled_summary.point_function), built once
        per model instance: the one SX form of the local formulas for the compiled and the symbolic summary."""
        if "point" not in self._functions:
            self._functions["point"] = point_function(self)
        return self._functions["point"]

    def packing_function(self, fine, coarse) -> NumericFunction:
        """(X, m_t, e) ↦ the unknowns of ``coarse`` from a solution X on ``fine`` (:meth:`IsotropicOutputs.pack_onto`),
        in one call: ``fine``'s collocation polynomials at ``coarse``'s nodes and Legendre points (one sparse
        product with X), λ there refined on p(ν, T) = m_t(1 − x) ((5.1)–(5.3)) by :data:`PACKING_REFINE_STEPS` of
        :func:`compiled_summary.point_function`'s Newton steps (native code where available, mapped over the points),
        put in ``coarse``'s order.
        Built once per pair of meshes (the most recent few kept) and native-code mode."""
        table = self._functions.setdefault("packings", OrderedDict())
        entry = recall(table, (id(fine), id(coarse)),
                       lambda: (fine, coarse, native.PerMode(partial(self._build_packing, fine, coarse))),
                       COMPILED_SUMMARIES_KEPT, valid=lambda found: found[0] is fine and found[1] is coarse)
        return entry[2]()

    def _build_packing(self, fine, coarse, current: str) -> NumericFunction:
        """:meth:`packing_function`'s function for native-code mode ``current``: :meth:`_packing_graph` as one
        piece of native code where the mode allows (:func:`granmodel.discretisation.native.whole`)."""
        return NumericFunction(native.whole(partial(self._packing_graph, fine, coarse), current))

    def _packing_graph(self, fine, coarse, current: str) -> ca.Function:
        """The packing as an MX function calling the λ point function (its native code for mode ``current``)."""
        ns, na = self.states.size, self.algebraics.size
        if "lam" not in self._functions:
            self._functions["lam"] = point_function(self, ("lam",), PACKING_REFINE_STEPS)
        xn, x = coarse.mesh, coarse.collocation_x().ravel()
        Ly, La = fine.interpolation_matrices(np.concatenate([xn, x]))
        X, m_t, e = ca.MX.sym("X", fine.n_unknowns), ca.MX.sym("m_t"), ca.MX.sym("e")
        y, a = ca.mtimes(sparse_dm(Ly), X), ca.mtimes(sparse_dm(La), X)
        states, guess = y[len(xn) * ns:], a[len(xn) * na:]
        lam = map_points(self._functions["lam"], current, ns, na, states, guess, x, m_t, e)
        pos = coarse.positions  # where each value goes in coarse's X
        target = np.concatenate([pos["nodes"].ravel(), pos["states"].ravel(), pos["algebraic"].ravel()])
        if coarse.n_end_algebraic or sorted(target.tolist()) != list(range(coarse.n_unknowns)):
            raise ValueError("packing_function: the coarse mesh has unknowns other than nodes and collocation values")
        values = ca.vertcat(y[:len(xn) * ns], states, ca.vec(lam))
        return ca.Function("pack", [X, m_t, e], [values[np.argsort(target).tolist()]])

    def compiled_summary(self, compiled) -> IsotropicCompiledSummary | None:
        """The evaluator's summary in one pass of compiled code (granmodel.models.isotropic.compiled_summary);
        the SX functions built once per model, the interpolation matrices once per mesh.  For this class
        only: a subclass (a plugin model built on this one, e.g. with other states or outputs) gets None, the
        evaluator's summary, unless it declares its own."""
        if type(self).compiled_summary is IsotropicFreeSurface.compiled_summary and type(self) is not IsotropicFreeSurface:
            return None
        f = self._functions
        if "height" not in f:
            f["height"] = point_function(self, ("h",))
        if "collocation" not in f:
            f["collocation"] = point_function(self, COLLOCATION_FIELDS, COLLOCATION_REFINE_STEPS)
        if ("peak", compiled.degree) not in f:
            f["peak", compiled.degree] = peak_function(self, compiled.degree, compiled.tau)
        # one summary per compiled mesh (the model serves every mesh of its structure: a sweep alternates the
        # fine and the half mesh), the most recent few kept
        return recall(f.setdefault("summaries", OrderedDict()), id(compiled),
                      lambda: IsotropicCompiledSummary(self, compiled, self.local_function(), f["collocation"], f["height"],
                                                       f["peak", compiled.degree], self.slip_function()),
                      COMPILED_SUMMARIES_KEPT, valid=lambda summary: summary.compiled is compiled)

    def _dissipation_profile(self, x, w, m_t, e):
        inside = x < 1.0
        nu, free = self.packing(self.logit_from_pressure(m_t * (1.0 - x[inside]), w[inside] ** 2, e))
        rate = np.zeros_like(x)
        rate[inside] = -m_t * self.closure.dissipation(nu, w[inside] ** 2, e, free) / nu
        return rate

    def homogeneous_in_temperature(self, e: float) -> bool:
        """Whether p ∝ T and Γ ∝ T^{3/2} at fixed ν for this closure — kinetic theory's scaling ((2.29), (2.49)),
        checked at a few densities (a plugin closure need not have it)."""
        nu = self.closure.packing_limit * np.array([1e-6, 1e-2, 0.3, 0.8, 0.95])
        free = 1.0 - nu / self.closure.packing_limit
        c = self.closure
        with np.errstate(all="ignore"):
            p1, p4 = c.pressure(nu, 1.0, e, free), c.pressure(nu, 4.0, e, free)
            g1, g4 = c.dissipation(nu, 1.0, e, free), c.dissipation(nu, 4.0, e, free)
        return bool(np.all(np.isfinite([p1, p4, g1, g4])) and np.allclose(p4, 4.0 * p1, rtol=1e-12, atol=0.0)
                    and np.allclose(g4, 8.0 * g1, rtol=1e-12, atol=0.0) and np.all(g1 < 0.0))

    def isothermal_rates(self, xs: np.ndarray, m_t: float, e: float, w_range: tuple):
        """ws ↦ (len(ws), len(xs)): the dissipation rate −m_t Γ/ν of isothermal beds at T = w² for w in
        ``w_range`` (the cold guess).  Where the closure is homogeneous in T (:meth:`homogeneous_in_temperature`),
        ν depends on x and w only through s = m_t(1 − x)/w², so rate(x; w) = w³ ψ(s) with one function ψ:
        tabulated once on ln s in steps of :data:`GUESS_TABLE_STEP` and interpolated as ln(ψ/s) (smooth: ψ ∝ s
        in both the dilute and the dense limit; relative error below 1e-5).  Otherwise each rate directly."""
        inside = xs < 1.0

        def direct(ws):
            w = np.asarray(ws, float)[:, None] * np.ones_like(xs)[None, :]
            return self._dissipation_profile(np.broadcast_to(xs, w.shape), w, m_t, e)

        if not self.homogeneous_in_temperature(e):
            return direct
        low = np.log(m_t * np.min(1.0 - xs[inside])) - 2.0 * np.log(w_range[1])
        high = np.log(m_t) - 2.0 * np.log(w_range[0])
        ell = np.arange(low - GUESS_TABLE_STEP, high + 2.0 * GUESS_TABLE_STEP, GUESS_TABLE_STEP)
        s = np.exp(ell)
        nu, free = self.packing(self.logit_from_pressure(s, 1.0, e))
        psi = -m_t * self.closure.dissipation(nu, 1.0, e, free) / nu
        if not np.all(np.isfinite(psi) & (psi > 0.0)):
            return direct
        shape = np.log(psi) - ell

        def tabulated(ws):
            w = np.asarray(ws, float)[:, None]
            rate = np.zeros((len(w), len(xs)))
            ln_s = np.log(m_t * (1.0 - xs[inside]))[None, :] - 2.0 * np.log(w)
            rate[:, inside] = w ** 3 * np.exp(np.interp(ln_s, ell, shape) + ln_s)
            return rate

        return tabulated

    def initial_guess(self, sim, mass_holdup: float | None = None) -> np.ndarray:
        """Isothermal bed whose total dissipation matches the base supply; q from dq/dx."""
        m_t = sim.problem.bed.mass_holdup if mass_holdup is None else mass_holdup
        e = sim.problem.particles.restitution
        p = sim.parameters_with(m_t=m_t)
        xs = 1.0 - np.linspace(0.0, 1.0, GUESS_POINTS) ** 2  # fine near the free surface
        xs = xs[::-1]
        w_range = (1e-3, 1e3)  # the base temperatures the guess searches
        grid = np.linspace(np.log(w_range[0]), np.log(w_range[1]), 25)
        rates = self.isothermal_rates(xs, m_t, e, w_range)

        def mismatches(logws):  # log supply − log dissipation at each base temperature, in one vectorised pass
            ws = np.exp(np.asarray(logws, float))
            supplies = self.base_supplies(ws, p)
            dissipated = np.trapezoid(rates(ws), xs, axis=1)
            return np.log(np.maximum(supplies, 1e-300)) - np.log(np.maximum(dissipated, 1e-300))

        def mismatch(logw):
            return float(mismatches([logw])[0])

        vals = mismatches(grid)
        sign = np.nonzero(np.diff(np.sign(vals)) != 0)[0]
        logw = (brentq(mismatch, grid[sign[0]], grid[sign[0] + 1], xtol=GUESS_XTOL) if len(sign)
                else grid[np.argmin(np.abs(vals))])
        w = np.exp(logw)
        rate = rates([w])[0]
        q_of_x = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(xs))])
        q_of_x = q_of_x[-1] - q_of_x
        return self.pack_profile(sim.compiled, lambda x: (np.full_like(x, w), np.interp(x, xs, q_of_x)), m_t, e)

    def warm_state(self, sim, solution):
        """The previous solution's (w, q) interpolated onto this mesh."""
        return self.pack_profile(sim.compiled, solution.warm_start_fields, sim.problem.bed.mass_holdup,
                                 sim.problem.particles.restitution)

    def boundary_diagnostics(self, out, setup) -> dict:
        M = out.base["M"]
        return {"slip_t": abs(float(M[0])) / setup.mass_holdup,  # M_t = S_nt = 0
                "slip_tau": abs(float(M[1])) / setup.mass_holdup}

    def flags(self, out, setup) -> list:
        """With exact wall rates the slip is a Newton solve inside the base condition (docs/walls.md): flagged
        if its M_t, M_τ are not at round-off."""
        if "wall_rates" not in self.structure:
            return []
        left = max(self.boundary_diagnostics(out, setup).values())
        return [f"wall_slip_not_converged: |M_t|/m_t = {left:.2e} after the slip's Newton steps"] if left > 1e-9 else []

    def discretisation_error(self, summary: dict, other: dict, setup) -> float:
        """Max relative change of the summary; velocities relative to the largest slip component."""
        keys = ["T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta", "u_t", "u_tau"]
        scale = max(abs(summary["u_t"]), abs(summary["u_tau"]), 1e-9 * summary["T_sqrt_base"])
        errs = [abs(summary[k] - other[k]) / (scale if k.startswith("u_") else max(abs(summary[k]), 1e-12))
                for k in keys]
        return float(max(errs))
