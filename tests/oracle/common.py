"""Ingredients shared by the oracles, each re-derived from the thesis (numpy/scipy only).

Conventions: components in the order (t, τ, n) = (x1, x2, x3), n pointing into the flow;
lengths in flow-particle diameters σ for the flow, in bump diameters d for the array
geometry (Section 3.1); velocities in a = (σg)^{1/2}, so β = B/(σg) and T = w².
"""
from __future__ import annotations

from dataclasses import dataclass
from math import cos, radians, sin, sqrt

import numpy as np

NU_M = 0.65  # random close packing, Chapter 5, Section 5.1 ("v_m = .65")


# --------------------------------------------------------------------------------------------
# Radial distribution at contact (Chapter 5, Section 5.1: G(ν) = ν/(1 − ν/ν_m)^{5ν_m/2})
# --------------------------------------------------------------------------------------------
def g0_from_free(free, nu_m: float = NU_M):
    """g_0 = (1 − ν/ν_m)^{−5ν_m/2} written in the free fraction 1 − ν/ν_m."""
    return np.asarray(free, float) ** (-2.5 * nu_m)


def G_of(nu, nu_m: float = NU_M):
    """G = ν g_0(ν)."""
    nu = np.asarray(nu, float)
    return nu * g0_from_free(1.0 - nu / nu_m, nu_m)


# --------------------------------------------------------------------------------------------
# Vibration second moment (4.52)–(4.55) with the energy normalisation V_n² + V_t² + V_τ² = 3E
# (the printed "= 3" is the E = 1 case: E = V²/(σg), V² = tr B/3 defined before (4.53)).
# --------------------------------------------------------------------------------------------
def _cos_deg(angle: float) -> float:
    """cos of an angle in degrees, exactly 0 at odd multiples of 90° (ξ = 90° means no coupling)."""
    q = angle / 90.0
    if abs(q - round(q)) < 1e-12:
        return (1.0, 0.0, -1.0, 0.0)[int(round(q)) % 4]
    return cos(radians(angle))


def vibration_beta(E: float, theta_deg: float, phi_deg: float = 0.0,
                   xi_nt_deg: float = 90.0, xi_ntau_deg: float = 90.0) -> np.ndarray:
    """β = B/(σg) in (t, τ, n) from E, θ (4.53), φ (4.54) and the phases ξ_nt, ξ_nτ (5.8).

    tan θ = (V_t² + V_τ²)^{1/2}/V_n, tan φ = V_τ/V_t and V_t² + V_τ² + V_n² = 3E give
    V_n = √(3E) cos θ, V_t = √(3E) sin θ cos φ, V_τ = √(3E) sin θ sin φ; (5.8) then gives
    β_ij = V_i V_j cos ξ_ij with ξ_ij = ξ_i − ξ_j, so ξ_tτ = ξ_t − ξ_τ = ξ_nτ − ξ_nt.
    """
    amp = sqrt(3.0 * E)
    s_th, c_th = _cos_deg(90.0 - theta_deg), _cos_deg(theta_deg)
    s_ph, c_ph = _cos_deg(90.0 - phi_deg), _cos_deg(phi_deg)
    V = amp * np.array([s_th * c_ph, s_th * s_ph, c_th])
    c = np.ones((3, 3))
    c[0, 2] = c[2, 0] = _cos_deg(xi_nt_deg)
    c[1, 2] = c[2, 1] = _cos_deg(xi_ntau_deg)
    c[0, 1] = c[1, 0] = _cos_deg(xi_ntau_deg - xi_nt_deg)
    return np.outer(V, V) * c


# --------------------------------------------------------------------------------------------
# Accessible collision directions (Sections 3.1–3.3)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DirectionRule:
    """Nodes k (unit vectors, shape (N, 3)) and weights W with Σ W g(k) ≈ ∫ g(k) dΩ over the
    accessible part of one bump (dΩ = sin ξ dξ dη, (4.26)), and the lever arm σ̄/σ.

    The common factor (1 + e_w)(d + σ)²/(4A) of (3.29), (3.33), (3.34) is not included: it
    multiplies every rate and cancels once νχ is eliminated through M_n = P_nn(0) (4.30).
    """

    k: np.ndarray
    W: np.ndarray
    lever: float  # σ̄/σ = (d + σ)/(2σ): centre distance at contact, in flow diameters


def flat_rule() -> DirectionRule:
    """A flat wall: every collision has k = n (the limit of a bump array with no gaps)."""
    return DirectionRule(k=np.array([[0.0, 0.0, 1.0]]), W=np.array([1.0]), lever=1.0)


def lattice_cell(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Vertices (counter-clockwise) of the Voronoi cell of the origin in the lattice {ia + jb}.

    A flow sphere touching bump A (centre distance R = (d + σ)/2) meets no other bump first
    exactly when its centre lies horizontally closer to A's centre than to any other (all bump
    centres lie in one plane): l(η) of (3.38) is the distance from A's centre to the boundary
    of this cell along η, and the pieces (3.51)–(3.54) are its edges.
    """
    pts = [i * a + j * b for i in range(-3, 4) for j in range(-3, 4) if (i, j) != (0, 0)]
    # half-planes x·p ≤ |p|²/2; vertices = pairwise intersections satisfying all of them
    verts = []
    for i, p in enumerate(pts):
        for q in pts[i + 1:]:
            M = np.array([p, q])
            if abs(np.linalg.det(M)) < 1e-12:
                continue
            x = np.linalg.solve(M, 0.5 * np.array([p @ p, q @ q]))
            if all(x @ s <= 0.5 * (s @ s) + 1e-12 for s in pts):
                verts.append(x)
    verts = np.unique(np.round(np.array(verts), 13), axis=0)
    ang = np.arctan2(verts[:, 1], verts[:, 0])
    return verts[np.argsort(ang)]


def array_rule(delta_t: float, delta_alpha: float, alpha_deg: float, r: float = 1.0,
               n_eta: int = 24, n_xi: int = 24) -> DirectionRule:
    """Gauss–Legendre rule over the accessible cap of a bump of a regular array.

    Bumps of diameter d; centres on the lattice a = (1 + Δ_t) t, b = (1 + Δ_α)(cos α t + sin α τ)
    (spacings s = Δ d between bump edges, Section 3.1); r = σ/d.  With R = (d + σ)/(2d) the
    accessible directions are k = (sin ξ cos η, sin ξ sin η, cos ξ) with sin ξ ≤ l(η)/R,
    i.e. ξ ≤ θ(η) = asin[2l(η)/(d + σ)] (3.38).  On each cell edge (distance h_e from the
    centre, outward normal at angle η_e) l(η) = h_e/cos(η − η_e), smooth between vertices, so
    a tensor Gauss rule per edge converges spectrally.  Requires the no-touch condition
    (3.59)–(3.61): vertex radius < ½((1 + r)² − r²)^{1/2}.
    """
    a = np.array([1.0 + delta_t, 0.0])
    al = radians(alpha_deg)
    b = (1.0 + delta_alpha) * np.array([cos(al), sin(al)])
    V = lattice_cell(a, b)
    R = 0.5 * (1.0 + r)
    if np.max(np.hypot(V[:, 0], V[:, 1])) >= 0.5 * sqrt((1.0 + r) ** 2 - r**2):
        raise ValueError("array too open: flow particles reach the flat floor (3.61)")
    ge, we = np.polynomial.legendre.leggauss(n_eta)
    gx, wx = np.polynomial.legendre.leggauss(n_xi)
    ks, Ws = [], []
    nv = len(V)
    for i in range(nv):
        p, q = V[i], V[(i + 1) % nv]
        e0 = np.arctan2(p[1], p[0])
        e1 = np.arctan2(q[1], q[0])
        if e1 <= e0:
            e1 += 2.0 * np.pi
        edge = q - p
        normal = np.array([edge[1], -edge[0]]) / np.hypot(*edge)  # outward for a CCW polygon
        h = float(normal @ p)
        eta_e = np.arctan2(normal[1], normal[0])
        eta = 0.5 * (e1 - e0) * (ge + 1.0) + e0
        weta = 0.5 * (e1 - e0) * we
        l_eta = h / np.cos(eta - eta_e)
        theta = np.arcsin(l_eta / R)
        for et, wet, th in zip(eta, weta, theta):
            xi = 0.5 * th * (gx + 1.0)
            wxi = 0.5 * th * wx * np.sin(xi)
            ks.append(np.stack([np.sin(xi) * np.cos(et), np.sin(xi) * np.sin(et), np.cos(xi)], axis=1))
            Ws.append(wet * wxi)
    return DirectionRule(k=np.concatenate(ks), W=np.concatenate(Ws), lever=(1.0 + r) / (2.0 * r))


def projected_area_identity(rule: DirectionRule, delta_t: float, delta_alpha: float, alpha_deg: float,
                            r: float = 1.0) -> float:
    """Relative error of Σ W k_n = (cell area)/R²: the horizontal projection of the accessible
    cap (radius R) is exactly the Voronoi cell (an independent check of the rule)."""
    area = (1.0 + delta_t) * (1.0 + delta_alpha) * sin(radians(alpha_deg))
    R = 0.5 * (1.0 + r)
    return float(abs(rule.W @ rule.k[:, 2] - area / R**2) / (area / R**2))
