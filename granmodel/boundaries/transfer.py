"""Transfer rates of momentum and second moment at a bumpy vibrating wall (Section 3.2).

All rates are dimensionless (ρ_p = σ = 1, velocities in a = (σg)^{1/2}) and are
written once in tensor form as sums over a collision rule (k_q, W_q), with
W_q = (d+σ)²/(4A) dk_q, so that they serve flat, bumpy and ridged walls alike
and accept numpy arrays or CasADi symbols.  Mean fields are evaluated at the
wall; the flow is an isotropic Maxwellian (K = T δ, K̂ = 0) without velocity
gradient at the wall, the case of Chapter 5.  Φ = 0 in (3.26)–(3.28), i.e. the
lowest order in the slip as in (3.29), (3.33), (3.34).
"""
from __future__ import annotations

from dataclasses import dataclass
from math import pi, sqrt

import casadi as ca


@dataclass
class TransferRates:
    """M (3,), F (3, 3), D (3, 3) in (t, τ, n) components."""

    M: object
    F: object
    D: object


def _as(x):
    return x if isinstance(x, (ca.SX, ca.MX)) else ca.DM(x)


def rule_sums(rule, T, beta):
    """Per-node c_q = k·β·k, s_q = (k·(Tδ+β)·k)^{1/2} and (k·β)_q, shape (N,), (N,), (N, 3)."""
    K = _as(rule[0])
    kb = ca.mtimes(K, _as(beta))
    c = ca.sum2(kb * K)
    s = ca.sqrt(T + c)
    return K, c, s, kb


def transfer_rates(rule, nu_chi, T, beta, slip, e_w) -> TransferRates:
    """M_i, F_ij, D_ij of (3.29), (3.33)–(3.37); ``slip`` is v = U − u (3.2).

    M_i = (1+e_w)/√π νχ Σ W k_i [√π/2 (T + k·β·k) + √2 s (v·k)]            (3.29)–(3.31)
    F_ij = (1+e_w)/√(2π) νχ Σ W s [(k·β)_i k_j + (k·β)_j k_i]              (3.33), (3.35)
    D_ij = (1+e_w)/√(2π) νχ Σ W [−(1+e_w) s³ k_i k_j
                                 + s ((k·(Tδ+β))_i k_j + (k·(Tδ+β))_j k_i)]  (3.34), (3.36), (3.37)
    so that tr D = (1+e_w)(1−e_w)/√(2π) νχ Σ W s³: only inelastic wall collisions dissipate.
    """
    K, c, s, kb = rule_sums(rule, T, beta)
    W = _as(rule[1])
    v = _as(slip)
    vk = ca.mtimes(K, v)
    m_node = W * (sqrt(pi) / 2 * (T + c) + sqrt(2.0) * s * vk)
    M = (1 + e_w) / sqrt(pi) * nu_chi * ca.mtimes(K.T, m_node)
    ws = W * s
    sym = ca.mtimes(kb.T, K * ws)  # Σ W s (k·β)_i k_j
    F = (1 + e_w) / sqrt(2 * pi) * nu_chi * (sym + sym.T)
    kk = ca.mtimes(K.T, K * (W * s**3))
    grad = T * ca.mtimes(K.T, K * ws) + sym  # Σ W s (k·(Tδ+β))_i k_j
    D = (1 + e_w) / sqrt(2 * pi) * nu_chi * (-(1 + e_w) * kk + grad + grad.T)
    return TransferRates(M, F, D)
