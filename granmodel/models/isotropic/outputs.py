"""Profiles, summary quantities and conservation checks of a solved Chapter 5 problem."""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import simpson

from granmodel.discretisation.meshes import interval_index
from granmodel.models.base import Output
from granmodel.models.outputs import (
    COMMON_PROFILES,
    COMMON_SUMMARY,
    MASS_FLOW,
    MASS_FRACTION_HEIGHT,
    Outputs,
    gauss_points,
    slip_direction_deg,
)

SUMMARY = COMMON_SUMMARY + (
    Output("mass_flow_t", "mass flow along t, ∫ν u_t dz = m_t u_t", MASS_FLOW, r"$\int\nu u_t\,dz$"),
    Output("mass_flow_tau", "mass flow along τ, ∫ν u_τ dz = m_t u_τ", MASS_FLOW, r"$\int\nu u_\tau\,dz$"),
)
__all__ = ["COMMON_PROFILES", "COMMON_SUMMARY", "HEIGHT_RULE", "MASS_FRACTION_HEIGHT", "SUMMARY", "IsotropicOutputs",
           "interval_rule", "peak_scan", "scan_points"]
PROFILE_TOP = 0.9999  # profiles stop at 99.99 % of the mass (z → ∞ at the free surface)
HEIGHT_RULE_POINTS = 8  # Gauss–Legendre points of the height integral over a part of a mesh interval
HEIGHT_RULE = np.polynomial.legendre.leggauss(HEIGHT_RULE_POINTS)  # (nodes, weights) on [−1, 1]


COLLOCATION_RULE_MIN_DEGREE = 5  # from this degree up, whole mesh intervals are integrated at their collocation points


def interval_rule(compiled) -> tuple:
    """(x (N, k), weights (N, k), at_collocation): the height integral's rule on every whole mesh interval.

    From degree :data:`COLLOCATION_RULE_MIN_DEGREE` up: the d-point Gauss–Legendre rule, whose nodes are the
    interval's Legendre collocation points (``at_collocation`` True) — where the solution's own unknowns hold the
    states and λ, with no interpolation.  Its error, O(h^2d), is below the solution's own from 16 intervals
    on: against the 16-point rule, 1e-13 of β on the 32×5 default mesh, 2e-10 on a bed of m_t = 20 (error
    estimate 1e-6); on a coarse 8×5 mesh it dominates, β 3e-8 from a converged reference against 6e-9 with
    the 8-point rule.
    Below that degree the d-point rule is visibly less accurate than the solution on coarse meshes (β 20×
    worse at 8×2), so :data:`HEIGHT_RULE` on the interpolated solution is used, as on a part of an interval
    (docs/solver.md)."""
    h = np.diff(np.asarray(compiled.mesh, float))
    if compiled.degree < COLLOCATION_RULE_MIN_DEGREE:
        g, w = HEIGHT_RULE
        return (np.asarray(compiled.mesh, float)[:-1, None] + h[:, None] * 0.5 * (g + 1.0)[None, :],
                0.5 * h[:, None] * w[None, :], False)
    g, w = np.polynomial.legendre.leggauss(compiled.degree)
    if not np.allclose(0.5 * (g + 1.0), compiled.tau[1:], rtol=0.0, atol=1e-13):
        raise ValueError("the collocation points are not the Gauss-Legendre points")
    return compiled.collocation_x(), 0.5 * h[:, None] * w[None, :], True


def peak_scan(compiled) -> np.ndarray:
    """The density peak's scan: every mesh node and Legendre collocation point up to PROFILE_TOP, in order
    (the bracket of dν/dx's sign change then lies inside one mesh interval)."""
    x = np.concatenate([np.asarray(compiled.mesh, float)[:-1, None], compiled.collocation_x()], axis=1).ravel()
    return x[x <= PROFILE_TOP]


def scan_points(mesh: np.ndarray, per_interval: int) -> np.ndarray:
    """``per_interval`` equally spaced points from the start of every mesh interval, up to PROFILE_TOP
    (the profiles' points and the density peak's scan)."""
    mesh = np.asarray(mesh, float)
    pts = [np.linspace(mesh[i], mesh[i + 1], per_interval, endpoint=False) for i in range(len(mesh) - 1)]
    x = np.concatenate(pts + [[1.0]])
    return x[x <= PROFILE_TOP]


def chebyshev_root(f, a: float, b: float, points: int = 12, rounds: int = 2) -> float:
    """The root of ``f`` (vectorised, analytic on [a, b], one sign change) by Chebyshev interpolation:
    ``points`` values per round in one call, the interpolant's root, then the same on a bracket 10⁴
    times narrower around it.  Interpolation error ~ (width/4)^points, so two rounds reach round-off
    with two calls of ``f`` where bisection-type searches need a call per step."""
    cheb = np.polynomial.chebyshev
    t = np.cos(np.pi * (np.arange(points) + 0.5) / points)  # Chebyshev nodes of the first kind
    lo, hi, root = float(a), float(b), 0.5 * (a + b)
    for _ in range(rounds):
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        coef = cheb.chebfit(t, f(mid + half * t), points - 1)
        roots = cheb.chebroots(coef)
        real = roots[(np.abs(roots.imag) < 1e-9) & (np.abs(roots.real) <= 1.0 + 1e-12)].real
        if len(real) == 0:  # no root of the interpolant inside: keep the bracket's best point
            break
        root = float(mid + half * real[np.argmin(np.abs(real))])
        width = 1e-4 * half
        lo, hi = max(float(a), root - width), min(float(b), root + width)
    return root


class IsotropicOutputs(Outputs):
    """Evaluate a collocation solution X of IsotropicFreeSurface at any mass fraction x."""

    def __init__(self, model, compiled, X, p, setup):
        super().__init__(model, compiled, X, p, setup)
        ln_w0 = compiled.positions["nodes"][0][model.states.slice("ln_w").start]  # node 0's ln w, by name
        self.base = model.base_values(math.exp(float(np.asarray(X, float)[ln_w0])), p)

    @property
    def coordinate_top(self) -> float:
        """PROFILE_TOP: heights are finite below the free surface x = 1."""
        return PROFILE_TOP

    def state(self, x):
        """w, q, ν, free fraction 1 − ν/ν_m and λ at mass fractions x (x < 1).

        λ = logit(ν/ν_m) solves p(ν, w²) = m_t(1 − x) exactly (Newton from the
        interpolated collocation values).
        """
        x = np.asarray(x, float)
        y, a = self._interp(x)
        w, q = self.model.from_states(y)
        lam = self._refined_logit(x, w, a)
        nu, free = self.model.packing(lam)
        return w, q, nu, free, lam

    def _refined_logit(self, x, w, a):
        """λ at x from the interpolated λ (in ``a``) by the model's Newton steps on p(ν, w²) = m_t(1 − x)
        ((5.1)–(5.3): the normal stress is the weight of the mass above)."""
        return self.model.refine_logit(self.model.algebraics.unpack(a)["logit_nu"], self.m_t * (1.0 - x), w**2, self.e)

    def fields(self, x):
        """w, q, ν at mass fractions x ∈ [0, 1] (ν = 0 at the free surface x = 1)."""
        x = np.asarray(x, float)
        w, q = self.model.from_states(self._interp(x)[0])
        nu = np.zeros_like(x)
        below = x < 1.0
        nu[below] = self.state(x[below])[2]
        return w, q, nu

    def _h(self, x):
        """h = m_t(1 − x)/ν = T(1 + 4G): dz/dx = h/(1 − x); h(1) = T at the free surface."""
        x = np.asarray(x, float)
        out = np.empty_like(x)
        top = x >= 1.0
        out[top] = self.model.from_states(self._interp(x[top])[0])[0] ** 2
        w, _, nu, free, _ = self.state(x[~top])
        out[~top] = w**2 * (1.0 + 4.0 * self.model.closure.radial.G(nu, free))
        return out

    def height(self, x):
        """z(x) = ∫_0^x h/(1−x') dx', with the log singularity at x = 1 subtracted analytically: whole mesh
        intervals by :func:`interval_rule`, the part of x's interval by :data:`HEIGHT_RULE`."""
        x = np.atleast_1d(np.asarray(x, float))
        h_top = float(self._h(np.array([1.0]))[0])
        g, wgl = HEIGHT_RULE

        def smooth_integral(a, b):
            nodes = 0.5 * (b - a)[:, None] * (g[None, :] + 1.0) + a[:, None]
            vals = (self._h(nodes.ravel()).reshape(nodes.shape) - h_top) / (1.0 - nodes)
            return 0.5 * (b - a) * (vals @ wgl)

        mesh = self.compiled.mesh
        xc, wc, _ = interval_rule(self.compiled)  # whole intervals
        whole = ((self._h(xc.ravel()).reshape(xc.shape) - h_top) / (1.0 - xc) * wc).sum(axis=1)
        cumulative = np.concatenate([[0.0], np.cumsum(whole)])
        i = interval_index(mesh, x)
        partial = smooth_integral(mesh[i], x)
        with np.errstate(divide="ignore"):
            return cumulative[i] + partial - h_top * np.log1p(-x)

    def _dense_x(self, per_interval: int = 12) -> np.ndarray:
        return scan_points(self.compiled.mesh, per_interval)

    def density_slope(self, x):
        """dν/dx from differentiating p(ν(λ), T) = m_t(1 − x), with dT/dx = −m_t q/(νκ) (5.6)."""
        return self._slope_and_density(x)[0]

    def _slope_and_density(self, x):
        """(dν/dx, ν) at mass fractions x < 1 (:meth:`density_slope`), from one evaluation of the state."""
        w, q, nu, free, lam = self.state(x)
        T = w**2
        h = 1e-30
        dlogp = np.imag(self.model.log_pressure(lam + 1j * h, T, self.e)) / h  # complex step: exact
        dT = -self.m_t * q / (nu * self.model.closure.conductivity(nu, T, self.e, free))
        dlam = (-1.0 / (1.0 - np.asarray(x)) - dT / T) / dlogp  # p ∝ T at fixed λ
        return nu * free * dlam, nu

    def density_peak(self) -> float:
        """Mass fraction of the maximum of ν: root of dν/dx (x = 0 if ν decreases from the base), bracketed by
        the sign change with the largest ν on :func:`peak_scan`."""
        x = peak_scan(self.compiled)
        slope, nu = self._slope_and_density(x)
        down = np.nonzero((slope[:-1] > 0) & (slope[1:] <= 0))[0]
        if len(down) == 0:
            return 0.0
        k = max(down, key=lambda i: nu[i])
        return chebyshev_root(self.density_slope, x[k], x[k + 1])

    def summary(self) -> dict:
        """The SUMMARY keys; "top" values at the free surface x = 1; u is uniform (the floor slip)."""
        w, q, nu = self.fields(np.array([0.0, 1.0]))
        x_peak = self.density_peak()
        nu_max = float(self.fields(np.array([x_peak]))[2][0])
        z = self.height(np.array([x_peak, MASS_FRACTION_HEIGHT]))
        u = np.asarray(self.base["u"]).ravel()
        slip = float(np.hypot(u[0], u[1]))
        return {
            "T_sqrt_base": float(w[0]), "T_sqrt_top": float(w[1]),
            "T_base": float(w[0] ** 2), "T_top": float(w[1] ** 2),
            "nu_base": float(nu[0]), "nu_max": nu_max,
            "beta_d": float(z[0]), "beta": float(z[1]),
            "u_t": float(u[0]), "u_tau": float(u[1]),
            "slip": slip,
            "slip_direction_deg": slip_direction_deg(u[0], u[1], float(w[0])),
            "q_base": float(q[0]),
            # ∫ν u dz = m_t u with the uniform velocity of the Chapter 5 model (Section 5.1) and (4.50)
            "mass_flow_t": self.m_t * float(u[0]), "mass_flow_tau": self.m_t * float(u[1]),
        }

    def profile_fields(self, x) -> dict:
        x = np.asarray(x, float)
        w, q, nu = self.fields(x)
        u = np.asarray(self.base["u"]).ravel()
        return {
            "z": self.height(x), "m": self.m_t * x, "nu": nu, "T": w**2, "T_sqrt": w, "q": q,
            "u_t": np.full_like(x, u[0]), "u_tau": np.full_like(x, u[1]),
        }

    def profiles(self) -> dict:
        """The profile fields at 12 points per mesh interval up to x = PROFILE_TOP (99.99 % of the mass)."""
        return self.profile_fields(self._dense_x())

    def local_state_at(self, x: float) -> dict:
        """ν, G, T, K̂ = 0 and ∇T = (0, 0, dT/dz) at mass fraction x (dT/dz = −q/κ (5.6))."""
        w, q, nu, free, _ = self.state(np.array([x]))
        T = w**2
        G = float(self.model.closure.radial.G(nu, free)[0])
        dT_dz = -q / self.model.closure.conductivity(nu, T, self.e, free)
        return {"nu": float(nu[0]), "G": G, "T": float(T[0]), "Khat": np.zeros((3, 3)),
                "gradT": np.array([0.0, 0.0, float(dT_dz[0])]), "e": self.e}

    def fields_at_mass(self, x, names) -> dict:
        w, q, nu, free, _ = self.state(np.asarray(x, float))
        u = self.base["u"]
        all_ = {"T_sqrt": w, "T": w**2, "q": q, "nu": nu, "free": free, "u_t": np.full_like(w, u[0]),
                "u_tau": np.full_like(w, u[1])}
        return {k: all_[k] for k in names}

    def warm_start_fields(self, x):
        """(w, q) at mass fractions x."""
        return self.fields(x)[:2]

    def pack_onto(self, compiled) -> np.ndarray:
        """This solution's collocation polynomials evaluated at the other mesh's nodes and Legendre points,
        with λ there refined on the pressure equation (5.1)–(5.3) (as :meth:`state` does; one compiled call,
        :meth:`IsotropicFreeSurface.packing_function`): the interpolated λ is a degree-(d−1) polynomial whose
        error near the free surface left a start residual of 5e-2 on the half mesh, the refined one 2e-5 (the
        error estimate's Newton then needs 1–2 chord steps, not 4–5)."""
        if compiled.n_end_algebraic:
            fine = self._interp
            return self.model.pack_profile(compiled, lambda x: self.model.from_states(fine(x)[0]), self.m_t, self.e)
        return self.model.packing_function(self.compiled, compiled)(self.X, self.m_t, self.e)[0]

    def identities(self, profiles: dict) -> dict:
        """Relative residuals of the conservation identities (should sit at solver/quadrature accuracy)."""
        w0, _, nu0 = self.fields(np.array([0.0]))
        p0 = float(self.model.closure.pressure(nu0, w0**2, self.e)[0])
        mass = simpson(profiles["nu"], x=profiles["z"])
        nodes, weights = gauss_points(self.compiled.mesh, 16)
        wn, _, nun, freen, _ = self.state(nodes)
        diss = self.m_t * self.model.closure.dissipation(nun, wn**2, self.e, freen) / nun
        total_dissipation = -float(weights @ diss)
        q0 = float(self.fields(np.array([0.0]))[1][0])
        return {
            "base_normal_stress": abs(p0 - self.m_t) / self.m_t,  # P_nn(0) = m_t
            "mass_integral": abs(mass - profiles["m"][-1]) / self.m_t,  # ∫ν dz = m
            "energy_balance": abs(q0 - total_dissipation) / max(abs(q0), 1e-300),  # q(0) = ∫ −Γ dz
        }
