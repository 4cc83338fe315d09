"""Constitutive relations of Chapter 2 in tensor form, written once (Sections 2.2–2.3).

Dimensionless with σ = 1 and ρ = ν (ρ_p = 1).  Every function accepts numpy arrays
of floats or numpy *object* arrays whose entries are CasADi SX scalars, so the same
code serves numeric checks, the homogeneous flows and symbolic boundary-value
problems.  Index conventions:

* ``Khat`` K̂_ij, deviatoric second moment; ``D`` strain rate; ``L`` velocity gradient
  L_ij = ∂u_i/∂x_j, W_ij = ½(L_ij − L_ji) (the spin of (2.39));
* ``gradT`` ∂T/∂x_i; ``gradKhat[i, j, k]`` = ∂K̂_jk/∂x_i;
* ``Q[i, j, k]`` = Q_ijk, the flux in direction i of K_jk.
"""
from __future__ import annotations

from math import pi, sqrt

import casadi as ca
import numpy as np

I3 = np.eye(3)


def as_symbolic(A):
    """A 2-index result (a CasADi matrix or an object array of entries) as one CasADi matrix of its entries'
    kind: MX if any entry is MX (a graph of whole-vector operations, such as the wall's quadrature sums),
    else SX."""
    if isinstance(A, (ca.SX, ca.MX)):
        return A
    A = np.asarray(A, dtype=object)
    kind = ca.MX if any(isinstance(a, ca.MX) for a in A.ravel()) else ca.SX
    return ca.vertcat(*[ca.horzcat(*[kind(a) for a in row]) for row in A])


as_sx = as_symbolic  # the name plugins written before MX ends graphs import


def _dev(A):
    return A - np.trace(A) / 3.0 * I3


def _sym(A):
    return 0.5 * (A + A.T)


def deviatoric_part(A):
    """A − (tr A/3) I."""
    return _dev(A)


def symmetric_part(A):
    """(A + Aᵀ)/2."""
    return _sym(A)


# --- coefficient functions ---------------------------------------------------------------
def F_coefficient(G, e):
    """F(ν, e) = 1 + 1/(2(1+e)G)  (2.31)."""
    return 1.0 + 1.0 / (2.0 * (1.0 + e) * G)


def H_coefficient(G, e):
    """H(ν, e) = (2/5)[1 + 5/(4(1+e)G)]  (2.32)."""
    return 0.4 * (1.0 + 5.0 / (4.0 * (1.0 + e) * G))


def _jr_factor(G, e):
    """The common factor 3π^{1/2}(1+e)(2e−1)/(2(49−33e)) [1 + 5/(3(1+e)²(2e−1)G)] of (2.33)–(2.36),
    written without dividing by (2e − 1)."""
    return 3.0 * sqrt(pi) * (1.0 + e) / (2.0 * (49.0 - 33.0 * e)) * ((2.0 * e - 1.0) + 5.0 / (3.0 * (1.0 + e) ** 2 * G))


def alpha_coefficient(G, e):
    """α(ν, e) of (2.35)."""
    return 1.0 + sqrt(pi) * _jr_factor(G, e) * (1.0 + 5.0 / (4.0 * (1.0 + e) * G))


def beta_coefficient(G, e):
    """β(ν, e) of (2.36)."""
    return 1.0 + 9.0 * sqrt(pi) / 4.0 * _jr_factor(G, e) * (1.0 + 5.0 / (9.0 * (1.0 + e) * G))


def M_coefficient(G, e):
    """M(ν, e) of (2.48); equals (3α + 2β)/5."""
    return 1.0 + 3.0 * sqrt(pi) / 2.0 * _jr_factor(G, e) * (1.0 + 5.0 / (6.0 * (1.0 + e) * G))


# --- pressure ---------------------------------------------------------------------------
def collisional_pressure(nu, G, T, Khat, D, e):
    """θ_i(mC_j), the collisional pressure (2.29)."""
    sT = T**0.5
    return 2.0 * (1.0 + e) * nu * G * T * (
        (1.0 - 2.0 / (3.0 * sqrt(pi) * sT) * np.trace(D)) * I3
        - 4.0 / (5.0 * sqrt(pi) * sT) * _dev(D)
        + 2.0 / (5.0 * T) * Khat
    )


def pressure_tensor(nu, G, T, Khat, D, e):
    """P_ij (2.30) = ρ(Tδ_ij + K̂_ij) + θ_i(mC_j)."""
    sT = T**0.5
    return 2.0 * (1.0 + e) * nu * G * T * (
        (F_coefficient(G, e) - 2.0 / (3.0 * sqrt(pi) * sT) * np.trace(D)) * I3
        - 4.0 / (5.0 * sqrt(pi) * sT) * _dev(D)
        + H_coefficient(G, e) / T * Khat
    )


# --- flux of second moment --------------------------------------------------------------
def third_moment(G, T, gradT, e):
    """K_ijk (2.33) (products of density gradients and (1 − e) neglected)."""
    c = -_jr_factor(G, e) * T**0.5
    out = np.empty((3, 3, 3), dtype=np.result_type(np.asarray(gradT), float))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                out[i, j, k] = c * (gradT[i] * I3[j, k] + gradT[j] * I3[k, i] + gradT[k] * I3[i, j])
    return out


def flux_of_second_moment(nu, G, T, gradT, gradKhat, e, alpha, beta):
    """Q_ijk (2.34) with given α, β ((2.35)–(2.36), or α = β = 1 in the dense limit)."""
    c = -4.0 * (1.0 + e) * nu * G * T**0.5 / (5.0 * sqrt(pi))
    r = (1.0 + 3.0 * e) / 7.0
    div = [sum(gradKhat[m, i, m] for m in range(3)) for i in range(3)]  # ∂K̂_im/∂x_m
    out = np.empty((3, 3, 3), dtype=np.result_type(np.asarray(gradT), np.asarray(gradKhat), float))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                out[i, j, k] = c * (
                    alpha * gradT[i] * I3[j, k] + beta * (gradT[j] * I3[k, i] + gradT[k] * I3[i, j])
                    + r * (gradKhat[i, j, k] + gradKhat[j, k, i] + gradKhat[k, i, j])
                    + r * (div[i] * I3[j, k] + div[j] * I3[k, i] + div[k] * I3[i, j])
                )
    return out


# --- source of second moment -----------------------------------------------------------
def gamma_source(nu, G, T, Khat, D, e):
    """γ_ij (2.38): the part of Γ without the spin."""
    sT = T**0.5
    d = D @ D
    A = 0.5 * (Khat @ D + D @ Khat)
    b = Khat @ Khat
    trD = np.trace(D)
    iso = (1.0 - e) / 3.0 * (
        -4.0 + sqrt(pi) / sT * trD - trD**2 / (5.0 * T) - 2.0 / (5.0 * T) * np.trace(d)
        + 2.0 * sqrt(pi) / (5.0 * T * sT) * np.trace(A) - np.trace(b) / (5.0 * T**2)
    )
    return 6.0 * (1.0 + e) * nu * G * T * sT / sqrt(pi) * (
        iso * I3
        + 2.0 * (2.0 - e) / (5.0 * sT) * (sqrt(pi) - 2.0 / (7.0 * sT) * trD) * _dev(D)
        + 2.0 * (3.0 - e) / (5.0 * T) * (-2.0 + sqrt(pi) / (3.0 * sT) * trD) * Khat
        - 8.0 * (2.0 - e) / (35.0 * T) * _dev(d)
        + 4.0 * sqrt(pi) * (5.0 - 2.0 * e) / (35.0 * T * sT) * _dev(A)
        - 4.0 * (3.0 - e) / (35.0 * T**2) * _dev(b)
    )


def source_of_second_moment(nu, G, T, Khat, L, e):
    """Γ_ij (2.37) = γ_ij + θ_i(mC_k) W_jk + θ_j(mC_k) W_ik, W = ½(L − Lᵀ)."""
    D, W = _sym(L), 0.5 * (L - L.T)
    theta = collisional_pressure(nu, G, T, Khat, D, e)
    spin = theta @ W.T
    return gamma_source(nu, G, T, Khat, D, e) + spin + spin.T


# --- balances for homogeneous states ------------------------------------------------------
def second_moment_rate(nu, G, T, Khat, L, e):
    """ρ dK_ij/dt of (2.18) in a homogeneous state (no flux divergence): −P·Lᵀ − L·Pᵀ + Γ."""
    P = pressure_tensor(nu, G, T, Khat, _sym(L), e)
    return -(P @ L.T) - (L @ P.T) + source_of_second_moment(nu, G, T, Khat, L, e)


# --- isotropic parts (K̂ = 0, D = 0), vectorised over points ----------------------------------
def isotropic_pressure(nu, G, T, e):
    """p with P_ij = p δ_ij when K̂ = D = 0: 2(1+e)νGFT = νT(1 + 2(1+e)G)  ((2.30), (2.41))."""
    return 2.0 * (1.0 + e) * nu * G * F_coefficient(G, e) * T


def isotropic_conductivity(nu, G, T, e, alpha=None, beta=None):
    """κ with Q_kii = −κ ∂T/∂x_k when K̂ = 0: μ(3α + 2β) = 5μM  ((2.34) contracted, (2.47))."""
    a = alpha_coefficient(G, e) if alpha is None else alpha
    b = beta_coefficient(G, e) if beta is None else beta
    return 4.0 * (1.0 + e) * nu * G * T**0.5 / (5.0 * sqrt(pi)) * (3.0 * a + 2.0 * b)


def dissipation_per_inelasticity(nu, G, T, e):
    """Γ_ii/(1 − e) when K̂ = D = 0: −24(1+e)νG T^{3/2}/√π  ((2.38) traced, (2.49))."""
    return -24.0 * (1.0 + e) * nu * G * T**1.5 / sqrt(pi)


# --- nearly elastic reductions (Section 2.3) -----------------------------------------------
def nearly_elastic_khat(G, T, D, e):
    """K̂_ij from \\hat D_ij to lowest order (2.43), replacing the deviatoric balance."""
    return -sqrt(pi) / (6.0 * (3.0 - e)) * (
        (3.0 * e - 1.0) + 5.0 / (2.0 * (1.0 + e) * G)) * T**0.5 * _dev(D)  # (3e−1) multiplied through


def nearly_elastic_viscosity(nu, G, T, e):
    """μ (2.45) and E (2.46): the shear viscosity is μE."""
    mu = 4.0 * (1.0 + e) * nu * G * T**0.5 / (5.0 * sqrt(pi))
    E = 1.0 + pi / (12.0 * (3.0 - e)) * (1.0 + 5.0 / (4.0 * (1.0 + e) * G)) * (
        (3.0 * e - 1.0) + 5.0 / (2.0 * (1.0 + e) * G))
    return mu, E
