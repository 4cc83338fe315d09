"""Oracle for the anisotropic floor conditions (3.1), (3.2), from their tensor form.

Given the floor state of a solved anisotropic bed (T, K̂, u(0), ν(0)), the vibration β and the
accessible collision directions, compute the transfer rates of Section 3.2 (dimensionless,
ρ_p = σ = 1, velocities in (σg)^{1/2}; every rate carries the common factor
C νχ = (1 + e_w)(d + σ)²νχ/(4A), which is eliminated through M_n = P_nn(0) = m_t (4.30)):

* momentum (3.29), first order in the slip v = U − u = −u(0), in K̂ and in the velocity
  gradient:  M_i = (Cνχ/√π) [√π/2 (Tδ + β + K̂)_lm 𝓘_ilm + √2 𝓘_i − √2 σ̄ I_i],
  𝓘_ilm = ∫ k_i k_l k_m dΩ (3.30), 𝓘_i = v_j ∫ s k_i k_j dΩ (3.31),
  I_i = (du_j/dz) ∫ (k_n − 1) k_j k_i s dΩ (3.32), s = (k·(Tδ + β)·k)^{1/2}.
  The minus sign of the gradient term (printed + in (3.29)) and the lever arm
  σ̄ = (d + σ)/2 (printed σ) follow from expanding u(x + σ̄k) = u(x + σ̄n) + σ̄(k − n)·∇u in the
  slip of (3.25); the printed (4.25) (−√2(𝓘 − I) with (4.27), (4.28)) has the same sign.
* supply and removal at lowest order (Φ = 0, no K̂), (3.33)–(3.37):
  F_ij = (Cνχ/√(2π)) f_ij,  D_ij = (Cνχ/√(2π)) [((1 − e_w) − 2) d^(1)_ij + d^(2)_ij].
* balance (3.2): ½(M_i v_j + M_j v_i) + F_ij − D_ij = ½ Q_kij n_k = ½ q_ij, q_ij = Q_3ij
  (the ½ that the printed (4.35)–(4.40) drop).
* the tangential momentum conditions (3.1): M_t = S_nt(0) = 0, M_τ = S_nτ(0) = 0.

The velocity gradient at the floor is not an output of the solver; it follows from the
shear stresses, which vanish throughout the bed (Section 4.2 with (4.42), (4.43)):
S_nt = ν(1 + 4(1 + e)G/5) κ_13 − 4(1 + e)νGw/(5√π) du_t/dz = 0 (4.2), and likewise (4.4) for τ.
"""
from __future__ import annotations

from math import pi, sqrt

import numpy as np

from tests.oracle.common import NU_M, DirectionRule, G_of


def floor_velocity_gradient(nu: float, w: float, k13: float, k23: float, e: float,
                            nu_m: float = NU_M) -> np.ndarray:
    """(du_t/dz, du_τ/dz, 0) from S_nt = S_nτ = 0 with (4.2), (4.4)."""
    G = float(G_of(nu, nu_m))
    factor = (1.0 + 4.0 * (1.0 + e) * G / 5.0) * 5.0 * sqrt(pi) / (4.0 * (1.0 + e) * G * w)
    return np.array([factor * k13, factor * k23, 0.0])


def floor_rates(T: float, Khat: np.ndarray, u: np.ndarray, du_dz: np.ndarray, beta: np.ndarray,
                e_w: float, m_t: float, rule: DirectionRule) -> dict:
    """M_i, F_ij, D_ij at the floor (dimensionless), with νχ fixed by M_n = m_t.

    Returns a dict with the vectors/tensors ``M``, ``F``, ``D``, the slip ``v`` and the
    right-hand side ``rhs`` = ½(M v + v M) + F − D of (3.2), to compare with ½ q_ij.
    """
    k, W = rule.k, rule.W
    beta = np.asarray(beta, float)
    Khat = np.asarray(Khat, float)
    v = -np.asarray(u, float)
    TB = T * np.eye(3) + beta
    s = np.sqrt(np.einsum("qi,ij,qj->q", k, TB, k))
    kKBk = np.einsum("qi,ij,qj->q", k, TB + Khat, k)
    vk = k @ v
    gk = k @ np.asarray(du_dz, float)  # (du/dz)·k
    lever_term = (k[:, 2] - 1.0) * gk  # (k_n − 1)(du_j/dz) k_j of (3.32)
    bracket = 0.5 * sqrt(pi) * kKBk + sqrt(2.0) * s * vk - sqrt(2.0) * rule.lever * s * lever_term
    M_unit = (W * bracket) @ k / sqrt(pi)  # M_i / (Cνχ)
    kB = k @ beta
    kTB = k @ TB
    f = np.einsum("q,qi,qj->ij", W * s, kB, k)
    f = f + f.T
    d1 = np.einsum("q,qi,qj->ij", W * s**3, k, k)
    d2 = np.einsum("q,qi,qj->ij", W * s, kTB, k)
    d2 = d2 + d2.T
    F_unit = f / sqrt(2.0 * pi)
    D_unit = (((1.0 - e_w) - 2.0) * d1 + d2) / sqrt(2.0 * pi)
    c_nu_chi = m_t / M_unit[2]  # (4.30): M_n = P_nn(0) = m_t
    M, F, D = c_nu_chi * M_unit, c_nu_chi * F_unit, c_nu_chi * D_unit
    rhs = 0.5 * (np.outer(M, v) + np.outer(v, M)) + F - D
    return {"M": M, "F": F, "D": D, "v": v, "rhs": rhs, "c_nu_chi": c_nu_chi}


def floor_state_from_profiles(profiles: dict, e: float) -> dict:
    """T, K̂, u, du/dz and ½ q_ij at the floor (index 0 of the profile arrays, (t, τ, n) order)."""
    p = {key: float(np.asarray(val)[0]) for key, val in profiles.items()}
    Khat = np.array([[p["khat11"], p["k12"], p["k13"]],
                     [p["k12"], p["khat22"], p["k23"]],
                     [p["k13"], p["k23"], p["khat33"]]])
    q = np.array([[p["q_tt"], p["q_ttau"], p["q_tn"]],
                  [p["q_ttau"], p["q_tautau"], p["q_taun"]],
                  [p["q_tn"], p["q_taun"], p["q_nn"]]])
    w = sqrt(p["T"])
    du = floor_velocity_gradient(p["nu"], w, p["k13"], p["k23"], e)
    return {"T": p["T"], "Khat": Khat, "u": np.array([p["u_t"], p["u_tau"], 0.0]), "du_dz": du,
            "q": q, "nu": p["nu"], "z": p["z"]}
