"""Exact wall transfer rates (3.26)–(3.28) for a Gaussian flow, at any slip, and the harmonic wall.

Derivation: docs/walls.md.  Per collision direction k of a rule (k_q, W_q) the flow particle's
velocity is c = u + C, C ~ N(0, K), K = T I + K̂ (the Maxwellian of Chapter 5 when K̂ = 0, the
second-moment Gaussian of Chapters 4/6 otherwise), and the wall's velocity ψ = U + W + Ψ,
Ψ ~ N(0, β_w).  The approach speed Y = (ψ − c)·k is Gaussian with mean μ = (v + W)·k − σ̄(k_3 − 1)
k·∂u/∂x_3 (v = U − u the slip; the last term is the mean velocity at the contact, as in (3.32)) and
variance s² = k·(K + β_w)·k, so with a = μ/s, φ, Φ the standard normal pdf and cdf:

    E1 = E[Y_+]   = μ Φ(a) + s φ(a)
    E2 = E[Y_+²]  = (μ² + s²) Φ(a) + μ s φ(a)
    E3 = E[Y_+³]  = (μ³ + 3 μ s²) Φ(a) + (μ² s + 2 s³) φ(a)

and, summed over the nodes j with weights ω_j (Stein's lemma for the Ψ and C correlations):

    M  = (1+e_w) Σ ω E2 k                                                          (3.26)
    F  = (1+e_w) [β_w S1 + S1 β_w + ½ Σ ω E2 (k Wᵀ + W kᵀ)],  S1 = Σ ω E1 k kᵀ      (3.27)
    D  = (1+e_w)/2 [−(1+e_w) Σ ω E3 k kᵀ + 2 ((K + β_w) S1 + S1 (K + β_w))
                    + Σ ω E2 (v_j kᵀ + k v_jᵀ)],   v_j = v + W_j − σ̄(k_3 − 1) ∂u/∂x_3   (3.28)

so that ½(M vᵀ + v Mᵀ) + F − D is, node by node, the exact mean of (g·k)_+ ½Δ((c − u)(c − u)):
−(1+e_w) E1 (K k kᵀ + k kᵀ K) + ½(1+e_w)² E3 k kᵀ + ½(1+e_w) E2 (δk kᵀ + k δkᵀ), δk the contact
term.  At μ = 0, K̂ = 0 these are the thesis's (3.29), (3.33), (3.34) exactly; the thesis keeps M
to first order in μ and F, D at μ = 0 (:mod:`granmodel.boundaries.transfer`).

Two walls (:class:`WallSpec`):

* ``gaussian`` (``rates: exact``): the nodes are the rule's, W = 0, β_w = β (the statistical wall of
  (3.24));
* ``harmonic``: the floor moves on its deterministic orbit W(φ) = a cos φ + b sin φ with
  ½(a aᵀ + b bᵀ) = β (:func:`harmonic_orbit`), β_w = 0, and the nodes are the rule × P phases
  φ_p = 2πp/P with ω = W_q/P: the rates and the slip work are averaged over the phase (F then holds
  the phase average of ½(M(φ)W(φ)ᵀ + W(φ)M(φ)ᵀ), the work of the moving floor).  The periodic
  trapezoidal rule is the Gauss rule of the circle (exact for trigonometric polynomials of degree
  < P), and converges exponentially for these analytic integrands.

A harmonic wall with ``displacement`` (``boundary.amplitude: leading``, docs/walls.md §3) adds the leading
finite-amplitude correction: the floor's displacement X(φ) = c cos φ + d sin φ (X' = W/ω) carries the contact
point x(φ) + σ̄k with it, so the mean fields of (3.26)–(3.28) are taken at a height shifted by X_n(φ):
ρχ → ρχ(1 + κ X_n), K → K(1 + λ X_n), and the mean velocity at the contact δ → δ + X_n ∂u/∂x_3 (κ = ∂ln(ρχ)/∂x_3,
λ = ∂ln T/∂x_3 at the floor, ``gradients``).  Each node's moments are expanded to first order in X_n with
∂E_n/∂μ = n E_{n−1} (E_0 = Φ(a)) and ∂E_n/∂s = n(n−1) s E_{n−2} (E_{−1} = φ(a)/s) (Stein's lemma), so the
correction is exactly linear in the amplitude at fixed velocity orbit.

Everything is CasADi (``erf``), so Jacobians stay exact.  Φ(a) = ½(1 + erf(a/√2)) loses relative
accuracy only for a ≪ −5 (about 1e-8 at a = −5), far below the slips met in practice.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import pi, sqrt

import casadi as ca
import numpy as np

from granmodel.boundaries.transfer import TransferRates, _arrays, _casadi
from granmodel.geometry.quadrature import PAIRS

_I13, _I23, _I33 = PAIRS.index((0, 2)), PAIRS.index((1, 2)), PAIRS.index((2, 2))
ORBIT_RANK_TOL = 1e-12  # relative eigenvalue of β below which a direction carries no motion


@dataclass(frozen=True)
class WallSpec:
    """Which wall the exact rates describe: ``motion`` 'gaussian' (statistical, (3.24)) or 'harmonic'
    (the deterministic orbit ``orbit`` = (a, b), 3-vectors, numeric or symbolic), averaged over
    ``phase_points`` phases (``orbit_rank`` 1: a straight line, b = 0)."""

    motion: str = "gaussian"
    orbit: tuple | None = None
    phase_points: int = 16
    orbit_rank: int = 2  # 1: a straight-line orbit (b = 0), averaged on half the phases (W(φ) = W(2π − φ))
    # the finite-amplitude correction (docs/walls.md §3): the floor's displacement X(φ) = c cos φ + d sin φ
    # in σ, (c, d), and the floor's gradients (κ, λ) = (∂ln(ρχ)/∂x_3, ∂ln T/∂x_3) in 1/σ; None: no correction
    displacement: tuple | None = None
    gradients: tuple | None = None


def gaussian_positive_moments(mu, s):
    """(E[Y_+], E[Y_+²], E[Y_+³]) for Y ~ N(μ, s²), elementwise (CasADi)."""
    a = mu / s
    cdf = 0.5 * (1.0 + ca.erf(a / sqrt(2.0)))
    pdf = ca.exp(-0.5 * a * a) / sqrt(2.0 * pi)
    e1 = mu * cdf + s * pdf
    e2 = (mu * mu + s * s) * cdf + mu * s * pdf
    e3 = (mu**3 + 3.0 * mu * s * s) * cdf + (mu * mu * s + 2.0 * s**3) * pdf
    return e1, e2, e3


def rule_directions(rule):
    """Directions k (N × 3, CasADi) from the rule's monomials: k_3 = (k_3²)^½ (every accessible direction
    has k_3 > 0), k_i = (k_i k_3)/k_3."""
    r = _arrays(rule)
    k3 = ca.sqrt(r.monomials[:, _I33])
    return ca.horzcat(r.monomials[:, _I13] / k3, r.monomials[:, _I23] / k3, k3)


def orbit_rank(beta: np.ndarray) -> int:
    """Rank of β (0–3) at the relative tolerance ORBIT_RANK_TOL: 1 for a straight-line orbit, 2 for an ellipse."""
    lam = np.linalg.eigvalsh(0.5 * (np.asarray(beta, float) + np.asarray(beta, float).T))
    return int(np.sum(lam > ORBIT_RANK_TOL * max(float(lam[-1]), 1e-300)))


def harmonic_orbit(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) with W(φ) = a cos φ + b sin φ and ⟨W Wᵀ⟩_φ = ½(a aᵀ + b bᵀ) = β: the single-frequency
    orbit of covariance β, an ellipse (a ⊥ b along β's eigenvectors, |a|² = 2λ_1, |b|² = 2λ_2).

    It is the orbit the DEM drives ((4.51) with A_i = (2β_ii)^½/ω, docs/dem.md) up to the origin
    and the sense of the phase, which the phase-averaged rates do not see.  β of rank 3 is no single
    orbit: ValueError."""
    beta = 0.5 * (np.asarray(beta, float) + np.asarray(beta, float).T)
    lam, vec = np.linalg.eigh(beta)
    scale = max(float(lam[-1]), 1e-300)
    if lam[0] > ORBIT_RANK_TOL * scale:
        raise ValueError(f"β has rank 3 (eigenvalues {lam[0]:.3g}, {lam[1]:.3g}, {lam[2]:.3g}): no single-frequency "
                         "harmonic orbit has this covariance (unequal frequency multipliers, or a tensor β); use "
                         "boundary.wall_motion 'gaussian'")
    lam = np.clip(lam, 0.0, None)
    return np.sqrt(2.0 * lam[2]) * vec[:, 2], np.sqrt(2.0 * lam[1]) * vec[:, 1]


def _nodes(rule, spec: WallSpec):
    """(k (n × 3), ω (n), W (n × 3) or None, X_n (n) or None) of the stacked nodes."""
    r = _arrays(rule)
    k = rule_directions(rule)
    if spec.motion == "gaussian":
        if spec.displacement is not None:
            raise ValueError("the finite-amplitude correction needs the harmonic wall (a Gaussian wall has no orbit)")
        return k, r.weights, None, None
    if spec.motion != "harmonic":
        raise ValueError(f"unknown wall motion {spec.motion!r} (gaussian or harmonic)")
    a, b = (_casadi(x) for x in spec.orbit)
    P = int(spec.phase_points)
    moving = spec.displacement is not None
    # W = a cos φ is even in φ: the shifted P-point trapezoid on [0, 2π) folds onto the P/2 points
    # φ_p = π(p + ½)/(P/2) of [0, π] (Gauss–Chebyshev in cos φ); not with a displacement (X is odd there)
    fold = spec.orbit_rank <= 1 and not moving
    if fold:
        P //= 2
        phases = [pi * (p + 0.5) / P for p in range(P)]
    else:
        phases = [2.0 * pi * p / P for p in range(P)]
    if moving:
        c, d = (_casadi(x) for x in spec.displacement)
    ks, ws, Ws, Xs = [], [], [], []
    for phase in phases:
        Wp = ca.cos(phase) * ca.vec(a) + (0.0 if fold else ca.sin(phase)) * ca.vec(b)
        ks.append(k)
        ws.append(r.weights / P)
        Ws.append(ca.repmat(Wp.T, k.shape[0], 1))
        if moving:
            Xs.append(ca.repmat(ca.cos(phase) * c[2] + ca.sin(phase) * d[2], k.shape[0], 1))
    return ca.vertcat(*ks), ca.vertcat(*ws), ca.vertcat(*Ws), (ca.vertcat(*Xs) if moving else None)


def _outer_sum(w, X, Y):
    """Σ_j w_j X_j Y_jᵀ (3 × 3) for node rows X, Y (n × 3)."""
    return ca.mtimes((X * ca.repmat(w, 1, 3)).T, Y)


def _state(rule, T, beta, slip, Khat, velocity_gradient, contact_distance, spec):
    beta, v = _casadi(beta), ca.vec(_casadi(slip))
    K = T * ca.DM.eye(3) + (ca.DM.zeros(3, 3) if Khat is None else _casadi(Khat))
    du = ca.DM.zeros(3) if velocity_gradient is None else ca.vec(_casadi(velocity_gradient))
    k, w, W, Xn = _nodes(rule, spec)
    n = k.shape[0]
    beta_w = beta if spec.motion == "gaussian" else ca.DM.zeros(3, 3)
    G = K + beta_w
    s = ca.sqrt(ca.sum2(ca.mtimes(k, G) * k))
    vj = ca.repmat(v.T, n, 1) - contact_distance * ca.mtimes(k[:, 2] - 1.0, du.T)  # slip at the contact, (3.32)
    if W is not None:
        vj = vj + W
    mu = ca.sum2(vj * k)
    return k, w, W, Xn, du, K, G, beta_w, vj, mu, s


def amplitude_moments(Xn, k, du, mu, s, e1, e2, e3, gradients):
    """First-order changes (ΔE1 in the Stein term, ΔE2, ΔE3) of each node's moments when the contact point rides
    with the floor's displacement X_n (docs/walls.md §3): ρχ(1 + κ X_n), K(1 + λ X_n) (so δs = ½ λ X_n s) and
    δ + X_n ∂u/∂x_3 (so δμ = −X_n k·∂u/∂x_3), with ∂E_n/∂μ = n E_{n−1}, ∂E_n/∂s = n(n−1) s E_{n−2}
    (E_0 = Φ(a), E_{−1} = φ(a)/s).  The Stein term −(1+e_w) E1 (K k kᵀ + k kᵀ K) carries K itself, hence the
    extra λ X_n E1 in ΔE1."""
    kappa, lam = gradients[0], gradients[1]
    a = mu / s
    cdf = 0.5 * (1.0 + ca.erf(a / sqrt(2.0)))
    pdf = ca.exp(-0.5 * a * a) / sqrt(2.0 * pi)
    ds = 0.5 * lam * Xn * s
    dmu = -Xn * ca.mtimes(k, du)
    de1 = kappa * Xn * e1 + pdf * ds + cdf * dmu + lam * Xn * e1
    de2 = kappa * Xn * e2 + 2.0 * s * cdf * ds + 2.0 * e1 * dmu
    de3 = kappa * Xn * e3 + 6.0 * s * e1 * ds + 3.0 * e2 * dmu
    return de1, de2, de3


def exact_transfer_rates(rule, nu_chi, T, beta, slip, e_w, Khat=None, velocity_gradient=None,
                         contact_distance=1.0, spec: WallSpec = WallSpec()) -> TransferRates:
    """M, F, D of (3.26)–(3.28) exactly for a Gaussian flow at any slip (module docstring; docs/walls.md).

    Same arguments as :func:`granmodel.boundaries.transfer.transfer_rates`; ``spec`` selects the
    Gaussian or the harmonic wall."""
    k, w, W, Xn, du, K, G, beta_w, vj, mu, s = _state(rule, T, beta, slip, Khat, velocity_gradient,
                                                      contact_distance, spec)
    e1, e2, e3 = gaussian_positive_moments(mu, s)
    c = 1.0 + e_w
    e1s = e1  # the Stein term's weight
    if Xn is not None:  # finite amplitude, first order in X_n (docs/walls.md §3)
        de1, de2, de3 = amplitude_moments(Xn, k, du, mu, s, e1, e2, e3, spec.gradients)
        e1s, e2, e3 = e1 + de1, e2 + de2, e3 + de3
        vj = vj - ca.mtimes(Xn, du.T)  # v_j − X_n ∂u/∂x_3: the contact's mean velocity at the displaced height
    M = c * ca.mtimes(k.T, w * e2)
    S1 = _outer_sum(w * e1s, k, k)
    F = c * (ca.mtimes(beta_w, S1) + ca.mtimes(S1, beta_w))
    if W is not None:
        MW = _outer_sum(w * e2, k, W)
        F = F + 0.5 * c * (MW + MW.T)
    Vk = _outer_sum(w * e2, vj, k)
    if Xn is not None:  # Σ ω (E2 + ΔE2)(v_j − X_n ∂u/∂x_3) kᵀ to first order: add back ΔE2 X_n ∂u/∂x_3
        Vk = Vk + _outer_sum(w * de2 * Xn, ca.repmat(du.T, k.shape[0], 1), k)
    GS = ca.mtimes(G, S1)
    D = 0.5 * c * (-c * _outer_sum(w * e3, k, k) + 2.0 * (GS + GS.T) + Vk + Vk.T)
    return TransferRates(nu_chi * M, nu_chi * F, nu_chi * D)


def tangential_momentum(rule, T, beta, u_tan, e_w, spec: WallSpec):
    """(M_t, M_τ) and their Jacobian with respect to (u_t, u_τ) for the slip v = −u of a bed at rest in n
    (Chapter 5: no K̂, no velocity gradient): dE2/dμ = 2 E1, dμ/du = −k."""
    u = ca.vertcat(u_tan, 0.0)
    k, w, W, Xn, du, K, G, beta_w, vj, mu, s = _state(rule, T, beta, -u, None, None, 1.0, spec)
    e1, e2, e3 = gaussian_positive_moments(mu, s)
    c = 1.0 + e_w
    slope = 2.0 * e1  # dE2/dμ
    if Xn is not None:  # + X_n(κ E2 + λ s² Φ(a)) (amplitude_moments without ∂u/∂x_3); d/dμ: X_n(2κ E1 + λ s φ(a))
        kappa, lam = spec.gradients[0], spec.gradients[1]
        a = mu / s
        pdf = ca.exp(-0.5 * a * a) / sqrt(2.0 * pi)
        e2 = e2 + amplitude_moments(Xn, k, du, mu, s, e1, e2, e3, spec.gradients)[1]
        slope = slope + Xn * (2.0 * kappa * e1 + lam * s * pdf)
    M = c * ca.mtimes(k.T, w * e2)
    J = -c * _outer_sum(w * slope, k, k)
    return M[0:2], J[0:2, 0:2]


def solve_shear_free_slip(rule, T, beta, e_w, proj, u_start, spec: WallSpec, iterations: int = 6):
    """(u_t, u_τ) with M_t = M_τ = 0 (5.11)–(5.12) for the exact rates: Newton from ``u_start`` (the thesis's
    linear solution), in the range of the projector Π (slip 0 where the wall cannot push).

    M_tan(u) is the gradient of a convex function of u (Σ ω G(μ), G' = E2 increasing), so Newton from
    the first-order solution converges quadratically; the residual is reported by the model
    (``boundary_residuals`` slip_t, slip_tau) and flagged if not at round-off."""
    u = u_start
    for _ in range(iterations):
        M, J = tangential_momentum(rule, T, beta, u, e_w, spec)
        J_reg = ca.mtimes(proj, ca.mtimes(J, proj)) + (ca.DM.eye(2) - proj)
        u = u - ca.solve(J_reg, ca.mtimes(proj, M))
    return u
