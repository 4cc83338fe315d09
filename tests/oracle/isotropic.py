"""Oracle for the Chapter 5 isotropic free-surface problem (numpy/scipy only).

Equations (dimensionless: ρ_p = σ = 1, velocities in (σg)^{1/2}, T = w²).

Constitutive relations, the nearly elastic forms of Chapter 2 (e = 1 except in 1 − e, no
D_kk terms, as stated after (2.49)), with G = ν g_0 and g_0 of :mod:`tests.oracle.common`:

* pressure (2.41) at e = 1: P_nn = 4νGF w² = ν w² (1 + 4G), with F = 1 + 1/(4G) (5.3);
* energy flux (2.47): q = −5μM dT/dz, μ = 8νGw/(5√π) ((2.45) at e = 1) and (2.48) at e = 1,
  M = 1 + (9π/32)(1 + 5/(12G))² (5.7); i.e. q = −16νG M w² w′/√π = −4M P_nn w′/(√π F) (5.6);
* dissipation (2.49): Υ = −48(1 − e)νG w³/√π = −12(1 − e) w P_nn/(√π F) (5.5).

Balances (5.1), (5.4): dP_nn/dz = −ν, dq/dz = Υ.  In the mass coordinate m (dm = ν dz,
m = 0 at the floor) P_nn = m_t − m, and with x = m/m_t ∈ [0, 1]:

    dw/dx = −m_t √π (Fν) q / (4 (Mν²) P),     dq/dx = −12 m_t (1 − e) w P / (√π (Fν)),

Fν = ν + 1/(4g_0), Mν² = ν² + (9π/32)(ν + 5/(12 g_0))² (both regular as ν → 0).  ν(P, T) is
the root of P = T ν (1 + 4G(ν)) (monotone in ν on (0, ν_m)).

Boundary conditions.  Free surface x = 1: P = 0 (so ν = 0) and q = 0 (5.17), (5.20); there
q ≈ 24(1 − e) w P²/√π, so q/P → 0 and the right-hand sides are regular.  Floor x = 0, from
Chapter 3 with the nearly elastic rule 1 + e_w → 2 (everywhere but 1 − e_w):

* (5.11), (5.12) with S_nt = S_nτ = 0 (M_t = M_τ = 0 from (3.1), (3.29) with v = −u, K̂ = 0,
  no velocity gradient):  Σ_b [∫ s k_a k_b dΩ] u_b = (√π/(2√2)) ∫ k_a (T + k·β·k) dΩ,
  a, b ∈ {t, τ}, s = (k·(Tδ + β)·k)^{1/2}.  A singular system (flat wall: no tangential
  transfer at all) leaves the slip undetermined in its null space; it is set to 0 there.
* (5.13) M_n = P_nn(0) = m_t fixes νχ.
* energy (3.3): M·v + F_ii − D_ii = ½ Q_kii n_k, i.e. the corrected (5.14)
  0 = ½q + S_nt u_t + S_nτ u_τ − (1 + r)²/(2√(2π)A*) νχ [f − (1 − e_w) d]
  (the ½ on the flux is the ½ in (3.2); the trace of (3.34) is [(1 − e_w) − 2] d^(1)_ii + d^(2)_ii
  = (1 − e_w) d^(1)_ii since d^(2)_ii = 2 d^(1)_ii), f = 2∫ s k·β·k dΩ (5.15), d = ∫ s³ dΩ (5.16).
  Eliminating νχ: q(0) = √2 m_t [f − (1 − e_w) d] / B_n,
  B_n = ∫ k_n [√π/2 (T + k·β·k) − √2 s (u·k)] dΩ.

For the flat wall (k = n only) this is q(0) = 2√2 m_t [2β_nn − (1 − e_w)(T + β_nn)]/(√π (T + β_nn)^{1/2}).

Numerics: ``scipy.integrate.solve_bvp`` (4th-order Lobatto IIIA collocation with adaptive
mesh) in s = 1 − x for (w, Q = q/P), with the free surface as the regular singular point s = 0
(see :func:`solve_isotropic`) — a different method and different unknowns from granmodel's
Gauss–Legendre collocation in (ln w, q/w).  Cold, nearly packed beds have a thin dilute layer
at the free surface that solve_bvp resolves only to tol ≈ 1e-8.  The height is
z(x) = m_t ∫_0^x dx′/ν, β the height of 99 % of the mass; β_d the height of the density peak.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import pi, sqrt

import numpy as np
from scipy.integrate import solve_bvp
from scipy.optimize import brentq

from tests.oracle.common import NU_M, DirectionRule, g0_from_free

SQPI = sqrt(pi)
C_M = 9.0 * pi / 32.0


# ----------------------------------------------------------------------------- closure
def _state_from_lambda(lam, nu_m=NU_M):
    """ν and the free fraction 1 − ν/ν_m from λ = logit(ν/ν_m) (exact free fraction)."""
    lam = np.asarray(lam, float)
    with np.errstate(over="ignore"):
        free = 1.0 / (1.0 + np.exp(lam))
        nu = nu_m / (1.0 + np.exp(-lam))
    return nu, free


def packing(P, T, nu_m=NU_M):
    """ν(P, T) and 1 − ν/ν_m: the root of P = T ν (1 + 4ν g_0(ν)) (from (2.41)), vectorised.

    Newton on ln[ν(1 + 4νg_0)] − ln(P/T) in λ = logit(ν/ν_m) (monotone, slope between 1 and
    1 + 5ν_m/2), safeguarded by bisection; P = 0 gives ν = 0.
    """
    P = np.atleast_1d(np.asarray(P, float))
    T = np.broadcast_to(np.asarray(T, float), P.shape)
    nu_out = np.zeros_like(P)
    free_out = np.ones_like(P)
    pos = P > 0
    if not np.any(pos):
        return nu_out, free_out
    target = np.log(P[pos] / T[pos])
    lo = np.full(target.shape, -800.0)
    hi = np.full(target.shape, 800.0)
    lam = np.clip(target - np.log(nu_m), -700.0, 700.0)
    for _ in range(200):
        nu, free = _state_from_lambda(lam, nu_m)
        g0 = g0_from_free(free, nu_m)
        h = nu * (1.0 + 4.0 * nu * g0)
        res = np.log(h) - target
        lo = np.where(res < 0, lam, lo)
        hi = np.where(res > 0, lam, hi)
        dh = 1.0 + 8.0 * nu * g0 + 10.0 * nu**2 * g0 / free  # dh/dν, g_0' = (5/2) g_0/free
        slope = nu * free * dh / h  # d ln h / dλ
        step = res / slope
        new = lam - step
        bad = (new <= lo) | (new >= hi)
        new = np.where(bad, 0.5 * (lo + hi), new)
        if np.max(np.abs(new - lam)) < 1e-15 * max(1.0, float(np.max(np.abs(lam)))) and np.max(np.abs(res)) < 1e-14:
            lam = new
            break
        lam = new
    nu, free = _state_from_lambda(lam, nu_m)
    nu_out[pos], free_out[pos] = nu, free
    return nu_out, free_out


def _F_nu(nu, free):
    """Fν = ν + 1/(4 g_0)  ((5.3) times ν)."""
    return nu + 0.25 / g0_from_free(free)


def _M_nu2(nu, free):
    """Mν² = ν² + (9π/32)(ν + 5/(12 g_0))²  ((5.7) times ν²)."""
    return nu**2 + C_M * (nu + 5.0 / (12.0 * g0_from_free(free))) ** 2


# ----------------------------------------------------------------------------- floor
def slip_velocity(T: float, beta: np.ndarray, rule: DirectionRule) -> np.ndarray:
    """(u_t, u_τ) from M_t = M_τ = 0 ((5.11), (5.12) with S = 0), in the range of J."""
    k, W = rule.k, rule.W
    kbk = np.einsum("qi,ij,qj->q", k, beta, k)
    s = np.sqrt(T + kbk)
    J = np.einsum("q,qa,qb->ab", W * s, k[:, :2], k[:, :2])
    rhs = SQPI / (2.0 * sqrt(2.0)) * np.einsum("q,qa->a", W * (T + kbk), k[:, :2])
    scale = max(float(np.abs(J).max()), 1e-300)
    if scale < 1e-14 * float(W.sum()) * sqrt(T):  # no tangential transfer at all (flat wall)
        return np.zeros(2)
    u, *_ = np.linalg.lstsq(J, rhs, rcond=1e-12)
    return u


def base_flux(w0: float, m_t: float, e_w: float, beta: np.ndarray, rule: DirectionRule) -> float:
    """q(0) from the corrected energy condition (5.14) with νχ eliminated through (5.13)."""
    T = w0 * w0
    k, W = rule.k, rule.W
    kbk = np.einsum("qi,ij,qj->q", k, beta, k)
    s = np.sqrt(T + kbk)
    u = slip_velocity(T, beta, rule)
    uk = k[:, :2] @ u
    Bn = W @ (k[:, 2] * (0.5 * SQPI * (T + kbk) - sqrt(2.0) * s * uk))
    f = 2.0 * (W @ (s * kbk))
    d = W @ s**3
    return sqrt(2.0) * m_t * (f - (1.0 - e_w) * d) / Bn


# ----------------------------------------------------------------------------- BVP
@dataclass
class IsotropicSolution:
    """A solved bed; the BVP is stored in s = 1 − x (s = 0 at the free surface) for (w, Q = q/P)."""

    m_t: float
    e: float
    bvp: object
    u: np.ndarray

    def fields(self, x):
        """w, q, ν, free fraction at mass fractions x (ν = 0 at x = 1)."""
        x = np.atleast_1d(np.asarray(x, float))
        s = 1.0 - x
        w, Q = self.bvp.sol(s)
        P = self.m_t * s
        nu, free = packing(P, w * w)
        return w, P * Q, nu, free

    def dnu_dx(self, x):
        """dν/dx from d/dx[T ν(1 + 4G)] = −m_t with dT/dx = 2w dw/dx of the ODE (not the spline)."""
        x = np.atleast_1d(np.asarray(x, float))
        s = 1.0 - x
        w, Q = self.bvp.sol(s)
        dw_dx = -_rhs(s, np.array([w, Q]), self.m_t, self.e)[0]
        nu, free = packing(self.m_t * s, w * w)
        g0 = g0_from_free(free)
        h = nu * (1.0 + 4.0 * nu * g0)
        dh = 1.0 + 8.0 * nu * g0 + 10.0 * nu**2 * g0 / free
        return (-self.m_t - h * 2.0 * w * dw_dx) / (w * w * dh)

    def height(self, x_end: float, n_gauss: int = 16) -> float:
        """z(x_end) = m_t ∫_0^{x_end} dx/ν, Gauss–Legendre on every solve_bvp mesh interval."""
        mesh = np.sort(1.0 - self.bvp.x)
        edges = np.concatenate([mesh[mesh < x_end], [x_end]])
        g, wg = np.polynomial.legendre.leggauss(n_gauss)
        a, b = edges[:-1], edges[1:]
        nodes = (0.5 * (b - a)[:, None] * (g + 1.0) + a[:, None]).ravel()
        weights = (0.5 * (b - a)[:, None] * wg).ravel()
        nu = self.fields(nodes)[2]
        return float(self.m_t * (weights @ (1.0 / nu)))

    def density_peak(self) -> float:
        """Mass fraction of the maximum of ν (0 if ν decreases from the floor)."""
        x = np.linspace(0.0, 0.999, 2001)
        sl = self.dnu_dx(x)
        idx = np.nonzero((sl[:-1] > 0) & (sl[1:] <= 0))[0]
        if len(idx) == 0:
            return 0.0
        nus = self.fields(x[idx])[2]
        i = idx[int(np.argmax(nus))]
        return float(brentq(lambda s: self.dnu_dx(s)[0], x[i], x[i + 1], xtol=1e-15, rtol=1e-15))

    def summary(self) -> dict:
        w, q, nu, _ = self.fields(np.array([0.0, 1.0]))
        xp = self.density_peak()
        return {
            "T_sqrt_base": float(w[0]), "T_sqrt_top": float(w[1]),
            "nu_base": float(nu[0]), "nu_max": float(self.fields(xp)[2][0]),
            "beta_d": self.height(xp) if xp > 0 else 0.0, "beta": self.height(0.99),
            "q_base": float(q[0]), "u_t": float(self.u[0]), "u_tau": float(self.u[1]),
        }


S_SINGULAR = np.array([[0.0, 0.0], [0.0, -1.0]])


def _rhs(s, y, m_t, e):
    """Regular part f of y' = S y/s + f in s = 1 − x for y = (w, Q), Q = q/P, P = m_t s:

    dw/ds = m_t √π (Fν) Q/(4 Mν²);  dQ/ds = 12 m_t (1 − e) w/(√π Fν) − Q/s
    (from dq/dx above with q = m_t s Q; the −Q/s term is S y/s).
    """
    w, Q = y
    nu, free = packing(m_t * s, w * w)
    Fn, Mn2 = _F_nu(nu, free), _M_nu2(nu, free)
    dw = m_t * SQPI * Fn * Q / (4.0 * Mn2)
    dQ = 12.0 * m_t * (1.0 - e) * w / (SQPI * Fn)
    return np.vstack([dw, dQ])


def solve_isotropic(m_t: float, e: float, e_w: float, beta: np.ndarray, rule: DirectionRule,
                    tol: float = 1e-10, w_guess: float | None = None, nodes: int = 60) -> IsotropicSolution:
    """Solve the Chapter 5 free-surface problem with solve_bvp.

    Unknowns w and Q = q/P on s = 1 − x ∈ [0, 1] (free surface at s = 0), written as
    y' = S y/s + f(s, y) with S = diag(0, −1): the free-surface condition q = 0 is the
    regularity condition S y(0) = 0, i.e. Q(0) = 0, and the floor condition is
    m_t Q(1) = q(0) of :func:`base_flux`.  (Q is used instead of q so that no 0/0 is
    evaluated at the free surface, where q ∝ P².)
    """
    beta = np.asarray(beta, float)

    def bc(ya, yb):
        return np.array([ya[1], m_t * yb[1] - base_flux(yb[0], m_t, e_w, beta, rule)])

    s = np.linspace(0.0, 1.0, nodes) ** 1.5  # finer near the free surface
    guesses = [w_guess] if w_guess is not None else [2.0, 1.0, 4.0, 0.5, 8.0]
    last = None
    for wg in guesses:
        # initial guess: w uniform, Q from the dilute-top asymptote q ≈ 24(1 − e) w P²/√π
        y0 = np.vstack([np.full_like(s, wg), 24.0 * (1.0 - e) * wg * m_t * s / SQPI])
        res = solve_bvp(lambda ss, yy: _rhs(ss, yy, m_t, e), bc, s, y0, S=S_SINGULAR, tol=tol,
                        max_nodes=100000, bc_tol=1e-12)
        last = res
        if res.success and np.all(res.y[0] > 0):
            break
    if not (last.success and np.all(last.y[0] > 0)):
        raise RuntimeError(f"isotropic oracle did not converge: {last.message}")
    u = slip_velocity(float(last.sol(1.0)[0]) ** 2, beta, rule)
    return IsotropicSolution(m_t=m_t, e=e, bvp=last, u=u)
