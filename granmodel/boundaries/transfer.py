"""Transfer rates of momentum and second moment at a bumpy vibrating wall (Section 3.2).

All rates are dimensionless (ρ_p = σ = 1, velocities in a = (σg)^{1/2}) and are
written once in tensor form over a collision rule (k_q, W_q), W_q = (d+σ)²/(4A) dk_q,
so that they serve flat, bumpy and ridged walls alike and accept numpy arrays or
CasADi symbols.  Mean fields are evaluated at the wall; the flow is an isotropic
Maxwellian (K = T δ, K̂ = 0) without velocity gradient at the wall (Chapter 5), at
Φ = 0 — the lowest order in the slip for F and D, first order for M, as the thesis
states before (3.29).

With s_q = (k·(Tδ+β)·k)^{1/2}, the node sums needed are the geometric moments
μ_i = Σ W k_i, I_ilm = Σ W k_i k_l k_m (4.26), and the field-weighted
S_ij = Σ W s k_i k_j, S³_ij = Σ W s³ k_i k_j, from which

    M_i  = (1+e_w)/√π  νχ [√π/2 (T μ_i + β_lm I_ilm) + √2 S_ij v_j]               (3.29)–(3.31)
    F_ij = (1+e_w)/√(2π) νχ (β S + S β)_ij                                           (3.33), (3.35)
    D_ij = (1+e_w)/√(2π) νχ [−(1+e_w) S³ + 2T S + β S + S β]_ij                     (3.34), (3.36), (3.37)

((1−e_w) − 2 = −(1+e_w) in (3.34)), so tr D = (1+e_w)(1−e_w)/√(2π) νχ Σ W s³:
only inelastic wall collisions dissipate.  v = U − u is the slip (3.2).

For an anisotropic flow (Chapters 4, 6) M keeps its other first-order terms
(:func:`momentum_rate`): the deviatoric second moment, √π/2 K̂_lm I_ilm, and the
change of the mean velocity between the contact point x + σ̄k and x + σ̄n,
u(x + σ̄k) = u + σ̄ (k − n)·∇u, which enters through the slip at the contact:

    M_i += (1+e_w)/√π νχ [√π/2 K̂_lm I_ilm − √2 σ̄ ∂u_j/∂x_3 Σ W s (k_3 − 1) k_i k_j]   (3.29), (3.32)

σ̄ = (d + σ)/2 is the centre-to-centre distance at contact (in σ: (1 + r)/(2r),
r = σ/d).  The sign follows from the Taylor expansion and agrees with the printed
(4.25) (−√2(𝓘 − I) with (4.27), (4.28)); (3.29) prints +√2σI (docs/reconstructions.md).
F and D stay at their lowest order (no K̂, Φ = 0), as the thesis states.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import pi, sqrt

import casadi as ca
import numpy as np

from granmodel.geometry.quadrature import PAIRS, CollisionRule, RuleArrays
from granmodel.layout import symmetric_from_pairs


@dataclass
class TransferRates:
    """M (3,), F (3, 3), D (3, 3) in (t, τ, n) components."""

    M: object
    F: object
    D: object


def _arrays(rule) -> RuleArrays:
    if isinstance(rule, CollisionRule):
        rule = rule.arrays()
    if isinstance(rule, RuleArrays) and isinstance(rule.monomials, np.ndarray):
        return RuleArrays(*(ca.DM(x) for x in (rule.monomials, rule.weights, rule.mu, rule.I3)))
    return rule


def field_moments(rule, T, beta):
    """(S, S³) = (Σ W s k k, Σ W s³ k k) as 3×3 matrices; s² = T + k·β·k."""
    r = _arrays(rule)
    b6 = ca.vertcat(*[beta[i, j] * (1.0 if i == j else 2.0) for i, j in PAIRS])
    s = ca.sqrt(T + ca.mtimes(r.monomials, b6))
    ws = r.weights * s
    return symmetric_from_pairs(ca.mtimes(r.monomials.T, ws)), symmetric_from_pairs(ca.mtimes(r.monomials.T, ws * s**2))


def geometric_drive(rule, T, beta):
    """T μ_i + β_lm I_ilm = Σ W k_i (T + k·β·k), the slip-free part of (3.29)."""
    r = _arrays(rule)
    return T * r.mu + ca.mtimes(r.I3, ca.vec(beta))


def _casadi(a):
    return a if isinstance(a, (ca.SX, ca.MX)) else ca.DM(a)


def normal_weighted_moment(rule, T, beta):
    """Σ W s k_3 k_i k_j (3×3), the k_3 part of the velocity-gradient integral (3.32).

    k_3 = (k_3²)^{1/2} from the monomials: every accessible direction has k_3 >= 0."""
    r = _arrays(rule)
    b6 = ca.vertcat(*[beta[i, j] * (1.0 if i == j else 2.0) for i, j in PAIRS])
    s = ca.sqrt(T + ca.mtimes(r.monomials, b6))
    return symmetric_from_pairs(ca.mtimes(r.monomials.T, r.weights * s * ca.sqrt(r.monomials[:, 2])))


def momentum_rate(rule, nu_chi, T, beta, Khat, slip, du_dz, contact_distance, e_w):
    """M_i (3.29)–(3.32) to first order in K̂, the slip v and σ̄∇u (1-D flow: ∇u = ∂u/∂x_3 only)."""
    beta, Khat, v, g = _casadi(beta), _casadi(Khat), _casadi(slip), _casadi(du_dz)
    S, _ = field_moments(rule, T, beta)
    drive = geometric_drive(rule, T, beta) + ca.mtimes(_arrays(rule).I3, ca.vec(Khat))
    gradient = ca.mtimes(normal_weighted_moment(rule, T, beta) - S, g)  # Σ W s (k_3 − 1) k_i k_j ∂u_j/∂z
    return (1 + e_w) / sqrt(pi) * nu_chi * (sqrt(pi) / 2 * drive + sqrt(2.0) * ca.mtimes(S, v)
                                            - sqrt(2.0) * contact_distance * gradient)


def transfer_rates(rule, nu_chi, T, beta, slip, e_w, Khat=None, velocity_gradient=None,
                   contact_distance=1.0) -> TransferRates:
    """M_i, F_ij, D_ij of (3.29), (3.33), (3.34) at the wall (see module docstring); with ``Khat`` or
    ``velocity_gradient`` given, M keeps its first-order K̂ and gradient terms (:func:`momentum_rate`)."""
    beta, v = _casadi(beta), _casadi(slip)
    S, S3 = field_moments(rule, T, beta)
    if Khat is None and velocity_gradient is None:
        M = (1 + e_w) / sqrt(pi) * nu_chi * (sqrt(pi) / 2 * geometric_drive(rule, T, beta) + sqrt(2.0) * ca.mtimes(S, v))
    else:
        M = momentum_rate(rule, nu_chi, T, beta, ca.DM.zeros(3, 3) if Khat is None else Khat, v,
                          ca.DM.zeros(3) if velocity_gradient is None else velocity_gradient, contact_distance, e_w)
    bS = ca.mtimes(beta, S)
    F = (1 + e_w) / sqrt(2 * pi) * nu_chi * (bS + bS.T)
    D = (1 + e_w) / sqrt(2 * pi) * nu_chi * (-(1 + e_w) * S3 + 2 * T * S + bS + bS.T)
    return TransferRates(M, F, D)
