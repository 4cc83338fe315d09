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

from dataclasses import dataclass
from math import pi, sqrt

import casadi as ca
import numpy as np

from granmodel.boundaries import transfer
from granmodel.closures.base import IsotropicClosure
from granmodel.geometry.quadrature import PAIRS, CollisionRule, RuleArrays


@dataclass(frozen=True)
class ParameterLayout:
    """Order of the numeric parameter vector fed to the compiled problem.

    [m_t, e, e_w | β (6) | rule: monomials (6N), weights (N), μ (3), I (27) | Π (3)]
    """

    n_nodes: int

    @property
    def size(self) -> int:
        return 3 + 6 + 7 * self.n_nodes + 30 + 3

    def pack(self, mass_holdup: float, e: float, e_w: float, beta: np.ndarray, rule: CollisionRule,
             projector: np.ndarray) -> np.ndarray:
        arr = rule.padded(self.n_nodes).arrays()
        return np.concatenate([
            [mass_holdup, e, e_w],
            [beta[i, j] for i, j in PAIRS],
            arr.monomials.ravel(order="F"), arr.weights, arr.mu, arr.I3.ravel(order="F"),
            [projector[0, 0], projector[1, 1], projector[0, 1]],
        ])

    def unpack(self, p):
        """Symbolic views: m_t, e, e_w, β (3×3), rule arrays, tangential projector Π (2×2)."""
        n = self.n_nodes
        m_t, e, e_w = p[0], p[1], p[2]
        b = p[3:9]
        beta = ca.vertcat(
            ca.horzcat(b[0], b[3], b[4]), ca.horzcat(b[3], b[1], b[5]), ca.horzcat(b[4], b[5], b[2])
        )
        o = 9
        mono = ca.reshape(p[o:o + 6 * n], n, 6)
        o += 6 * n
        weights = p[o:o + n]
        mu = p[o + n:o + n + 3]
        I3 = ca.reshape(p[o + n + 3:o + n + 30], 3, 9)
        q = p[o + n + 30:o + n + 33]
        proj = ca.vertcat(ca.horzcat(q[0], q[2]), ca.horzcat(q[2], q[1]))
        return m_t, e, e_w, beta, RuleArrays(mono, weights, mu, I3), proj


class IsotropicFreeSurface:
    """Equations of the Chapter 5 problem for a given closure and boundary class."""

    n_states = 2  # L = ln w, Q = q / w
    n_algebraic = 1  # λ = logit(ν/ν_m)

    def __init__(self, closure: IsotropicClosure, boundary_cls, layout: ParameterLayout):
        self.closure = closure
        self.boundary_cls = boundary_cls
        self.layout = layout

    # --- fields -------------------------------------------------------------------------
    def packing(self, lam):
        """ν = ν_m/(1 + e^{−λ}) ∈ (0, ν_m) for every real λ, and the free fraction
        1 − ν/ν_m = 1/(1 + e^{λ}) computed without cancellation near close packing
        (CasADi symbols or numpy arrays, real or complex)."""
        if isinstance(lam, (ca.SX, ca.MX)):
            return self.closure.packing_limit / (1.0 + ca.exp(-lam)), 1.0 / (1.0 + ca.exp(lam))
        with np.errstate(over="ignore"):  # e^λ → ∞ gives the exact limits ν = ν_m, free = 0
            return self.closure.packing_limit / (1.0 + np.exp(-lam)), 1.0 / (1.0 + np.exp(lam))

    def rhs(self, x, y, lam, p):
        m_t, e = p[0], p[1]
        w = ca.exp(y[0])
        Q = y[1]
        nu, free = self.packing(lam)
        T = w**2
        dL = -m_t * Q / (2.0 * w * nu * self.closure.conductivity(nu, T, e, free))  # (dw/dx)/w with q = Q w
        dq_over_w = m_t * self.closure.dissipation(nu, T, e, free) / (nu * w)
        return ca.vertcat(dL, dq_over_w - Q * dL)

    def algebraic(self, x, y, lam, p):
        """log form of p(ν, T) = m_t(1 − x): well scaled down to the free surface."""
        m_t, e = p[0], p[1]
        nu, free = self.packing(lam)
        return ca.log(self.closure.pressure(nu, ca.exp(2.0 * y[0]), e, free)) - ca.log(m_t * (1.0 - x))

    # --- boundary -----------------------------------------------------------------------
    def base_state(self, w0, p):
        """Slip u (5.11)–(5.12), required q(0) and the rates at the base, for w(0) = w0."""
        m_t, e, e_w, beta, rule, proj = self.layout.unpack(p)
        T0 = w0**2
        # M_t = M_τ = 0 (5.11)–(5.12):  S_ab u_b = √π/(2√2) Σ W k_a (T + k·β·k),  a, b ∈ {t, τ}
        S, _ = transfer.field_moments(rule, T0, beta)
        J = S[0:2, 0:2]
        rhs = sqrt(pi) / (2.0 * sqrt(2.0)) * transfer.geometric_drive(rule, T0, beta)[0:2]
        J_reg = ca.mtimes(proj, ca.mtimes(J, proj)) + (ca.DM.eye(2) - proj)
        u_tan = ca.solve(J_reg, ca.mtimes(proj, rhs))
        u = ca.vertcat(u_tan, 0.0)
        unit = self.boundary_cls.transfer_rates(rule, 1.0, T0, beta, -u, e_w)
        nu_chi = m_t / unit.M[2]  # (5.13)
        M, F, D = nu_chi * unit.M, nu_chi * unit.F, nu_chi * unit.D
        energy = ca.dot(M, -u) + ca.trace(F) - ca.trace(D)  # (3.3)
        return {"u": u, "q0": 2.0 * energy, "M": M, "F": F, "D": D, "nu_chi": nu_chi}

    def boundary_residual(self, y0, y1, p):
        w0 = ca.exp(y0[0])
        return y0[1] - self.base_state(w0, p)["q0"] / w0, y1[1]

    @staticmethod
    def to_states(w, q):
        """(L, Q) from (w, q)."""
        return np.log(w), q / w

    @staticmethod
    def from_states(y):
        """(w, q) from states y[..., 0:2]."""
        w = np.exp(y[..., 0])
        return w, y[..., 1] * w

    # --- numeric helpers (numpy) --------------------------------------------------------
    def logit_from_pressure(self, pressure: np.ndarray, T: np.ndarray, e: float) -> np.ndarray:
        """λ = logit(ν/ν_m) solving p(ν, T) = pressure > 0: bisection on λ ∈ [−800, 80] (vectorised)."""
        pressure = np.asarray(pressure, float)
        T = np.broadcast_to(np.asarray(T, float), pressure.shape)
        lo = np.full(pressure.shape, -800.0)
        hi = np.full(pressure.shape, 80.0)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            for _ in range(72):
                mid = 0.5 * (lo + hi)
                above = self.log_pressure(mid, T, e) > np.log(pressure)
                hi = np.where(above, mid, hi)
                lo = np.where(above, lo, mid)
        return 0.5 * (lo + hi)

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
