"""Chapters 4 and 6: anisotropic bed (full second moment) over a vibrating bumpy floor.

Independent variable ζ = −ln(1 − x), x = m/m_t the mass fraction below (so
d/dζ = h d/dz with h = dz/dζ = m_t(1 − x)/ν, which tends to the top temperature
in the dilute region).  Normal momentum (4.5) and tangential momentum (4.1), (4.3)
integrate exactly in the mass coordinate with the free-surface conditions (4.41)–(4.43):

    P_nn = m_t cos Φ (1 − x),   S_nt = −m_t sin Φ (1 − x),   S_nτ = 0.

Per collocation point the unknowns are 14 states and λ = logit(ν/ν_m):

    y = [ln w, a_22, a_33, a_12, a_23, a_13, u_t, u_τ, f_ii, f̂_22, f̂_33, f_12, f_23, f_13]

with K̂ = T a (T = w²) and the fluxes q = Q_3·· (4.19)–(4.24) scaled as q = w (1 − x)² f:
in the dilute top every flux vanishes like (1 − x)² (it is a mass integral of
collisional sources ∝ νG ~ ν²), so f stays O(1) and the K̂ fluxes — collisional
only, ∝ νG — are inverted without cancellation.  Everything is taken from the
tensor closure: du/dz from P_31, P_32 = S (4.2), (4.4) (affine in du/dz), the six
gradients dw/dz, dK̂/dz from q = Q_3·· (a linear system), and dq/dz from the steady
second-moment balance (2.18) = (4.7)–(4.12), 0 = −dq_ij/dz − (P Lᵀ + L Pᵀ)_ij + Γ_ij.

Base (ζ = 0), with νχ eliminated by M_n = P_nn(0) (4.30):
    M_t = S_nt(0), M_τ = S_nτ(0)                                   (4.25), (4.29) via (3.29)–(3.32)
    ½ q_ij = ½(M_i v_j + M_j v_i) + F_ij − D_ij,  v = −u(0)         (3.2) = (4.35)–(4.40) corrected
Top (ζ = ζ_top): the free-surface conditions q = 0 at x = 1 (4.44)–(4.49) are imposed in
their asymptotic form df/dζ = 0 (no (1 − x)^{−2} mode in f, i.e. q → 0 at the surface);
the mass above ζ_top, a fraction e^{−ζ_top}, carries the same constant fields.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from granmodel.boundaries import transfer
from granmodel.closures.base import SecondMomentClosure
from granmodel.closures.tensor import as_sx
from granmodel.models import anisotropic_components as comp
from granmodel.models.isotropic_free_surface import (
    IsotropicFreeSurface,
    ParameterLayout,
)


def tensor_to_vector(A):
    """[tr A, Â_22, Â_33, A_12, A_23, A_13] of a symmetric 3×3 (numpy object array or SX)."""
    tr = A[0, 0] + A[1, 1] + A[2, 2]
    return [tr, A[1, 1] - tr / 3.0, A[2, 2] - tr / 3.0, A[0, 1], A[1, 2], A[0, 2]]


def khat_matrix(a22, a33, a12, a23, a13):
    """Traceless symmetric matrix from its five independent components (t, τ, n)."""
    return np.array([[-a22 - a33, a12, a13], [a12, a22, a23], [a13, a23, a33]], dtype=object)


@dataclass(frozen=True)
class AnisotropicLayout(ParameterLayout):
    """:class:`ParameterLayout` followed by [cos Φ, sin Φ, σ̄] (inclination, contact distance)."""

    @property
    def size(self) -> int:
        return super().size + 3

    def pack(self, mass_holdup, e, e_w, beta, rule, projector, inclination_rad=0.0, contact_distance=1.0):
        head = super().pack(mass_holdup, e, e_w, beta, rule, projector)
        return np.concatenate([head, [np.cos(inclination_rad), np.sin(inclination_rad), contact_distance]])

    def unpack(self, p):
        o = super().size
        return super().unpack(p) + (p[o], p[o + 1], p[o + 2])


class AnisotropicFreeSurface:
    """Equations of the Chapter 4/6 problem for a second-moment closure and a boundary class."""

    n_states = 14
    n_algebraic = 1  # λ = logit(ν/ν_m)
    n_end_algebraic = 1  # λ at the base (ν(0) enters du/dz in M) and at the top (df/dζ = 0 needs ν)

    def __init__(self, closure: SecondMomentClosure, boundary_cls, layout: AnisotropicLayout, zeta_top: float):
        self.closure, self.boundary_cls, self.layout, self.zeta_top = closure, boundary_cls, layout, zeta_top
        self._local, self.normal_stress, refine = self._local_function()
        self._functions, self._mapped = {"local": self._local, "refine_logit": refine}, {}

    # --- fields -------------------------------------------------------------------------
    packing = IsotropicFreeSurface.packing  # ν(λ) and 1 − ν/ν_m, the same logit map

    def local_parameters(self, p):
        """[m_t, e, cos Φ, sin Φ]: the only parameters the field equations need (the rule enters at the wall)."""
        o = self.layout.size - 3
        return ca.vertcat(p[0], p[1], p[o], p[o + 1])

    def mapped(self, name: str, n: int) -> ca.Function:
        """The local function ('local') or two Newton steps for λ on P_33 ('refine_logit') mapped over
        n points, built once per n."""
        if (name, n) not in self._mapped:
            self._mapped[name, n] = self._functions[name].map(n)
        return self._mapped[name, n]

    def _local_function(self):
        """(ζ, y, λ, [m_t, e, cos Φ, sin Φ]) ↦ (du/dz (2), d(w, K̂)/dz (6), dq/dz (6), h): built once;
        (y, λ, ·) ↦ P_33 (4.6); and (ζ, y, λ, ·) ↦ λ after two Newton steps on P_33 = m_t cos Φ e^{−ζ}.  du/dz solves S = P_31, P_32 (4.2), (4.4); the gradients solve q = Q_3··
        (4.19)–(4.24); dq/dz is the steady balance (2.18) = (4.7)–(4.12)."""
        zeta, lam = ca.SX.sym("zeta"), ca.SX.sym("lam")
        y, p = ca.SX.sym("y", self.n_states), ca.SX.sym("local_p", 4)
        m_t, e, sin_phi = p[0], p[1], p[3]  # p[2] = cos Φ enters only through P_nn
        eps = ca.exp(-zeta)
        w = ca.exp(y[0])
        T = w * w
        a = [y[k] for k in range(1, 6)]
        nu, free = self.packing(lam)
        dU, grads = ca.SX.sym("dU", 2), ca.SX.sym("g", 6)
        state = {"nu": nu, "w": w, "khat22": T * a[0], "khat33": T * a[1], "k12": T * a[2], "k23": T * a[3],
                 "k13": T * a[4], "dut": dU[0], "dutau": dU[1], "dw": grads[0], "dkhat22": grads[1],
                 "dkhat33": grads[2], "dk12": grads[3], "dk23": grads[4], "dk13": grads[5]}
        c = comp.components(self.closure, state, e, free)
        shear = ca.vertcat(c["S_nt"], c["S_ntau"])
        target = ca.vertcat(-sin_phi * m_t * eps, 0.0)  # (4.1), (4.3) integrated from the top
        A_u = ca.jacobian(shear, dU)
        du = ca.solve(A_u, target - ca.substitute(shear, dU, ca.DM.zeros(2)))
        q_vec = ca.vertcat(*tensor_to_vector(c["q"]))
        A_q = ca.jacobian(q_vec, grads) / (eps * eps)  # affine in the gradients; scaled as f
        g = ca.solve(A_q, w * y[8:14])  # (q/ε²) = w f
        rate = ca.vertcat(*tensor_to_vector(c["production"]))  # dq/dz from (2.18)
        rate = ca.substitute(rate, ca.vertcat(dU, grads), ca.vertcat(du, g))
        h = m_t * eps / nu
        p_nn = ca.substitute(c["P_nn"], dU, ca.DM.zeros(2))  # P_33 does not depend on du/dz (D_33 = tr D = 0)
        log_p = ca.Function("log_p", [y, lam, p], [ca.log(p_nn), ca.jacobian(ca.log(p_nn), lam)])
        refined = lam
        for _ in range(2):  # Newton on ln P_33 = ln(m_t cos Φ) − ζ (4.5), (4.6)
            value, slope = log_p(y, refined, p)
            refined = refined - (value - ca.log(m_t * p[2]) + zeta) / slope
        return (ca.Function("local", [zeta, y, lam, p], [du, g, rate, h]),
                ca.Function("normal_stress", [y, lam, p], [p_nn]),
                ca.Function("refine_logit", [zeta, y, lam, p], [refined]))

    def rhs(self, zeta, y, lam, p):
        """d y/dζ = h d y/dz: dw/dz and dK̂/dz from (4.19)–(4.24), du/dz from (4.2), (4.4), dq/dz from
        (4.7)–(4.12) (via (2.18)), with the scalings a = K̂/T and f = q/(w(1 − x)²)."""
        du, g, rate, h = self._local(zeta, y, lam, self.local_parameters(p))
        w = ca.exp(y[0])
        T = w * w
        eps = ca.exp(-zeta)
        dlnw = h * g[0] / w
        da = ca.vertcat(*[h * (g[k] / T - 2.0 * y[k] * g[0] / w) for k in range(1, 6)])
        f = y[8:14]
        df = h * rate / (w * eps * eps) - f * dlnw + 2.0 * f
        return ca.vertcat(dlnw, da, h * du, df)

    def algebraic(self, zeta, y, lam, p):
        """log P_33(ν, T, K̂) = log(m_t cos Φ (1 − x))  (4.5), (4.6)."""
        m_t = p[0]
        cos_phi = self.layout.unpack(p)[6]
        return ca.log(self.normal_stress(y, lam, self.local_parameters(p))) - ca.log(m_t * cos_phi) + zeta

    # --- boundary -----------------------------------------------------------------------
    def base_rates(self, y0, lam0, p):
        """Wall rates M, F, D at ζ = 0 with νχ from (4.30), and the required fluxes (3.2)."""
        m_t, _, e_w, beta, rule, proj, cos_phi, sin_phi, sigma_bar = self.layout.unpack(p)
        w0 = ca.exp(y0[0])
        T0 = w0 * w0
        Khat = as_sx(khat_matrix(*[T0 * y0[k] for k in range(1, 6)]))
        v = -ca.vertcat(y0[6], y0[7], 0.0)  # slip U − u(0)
        du = ca.vertcat(self._local(0.0, y0, lam0, self.local_parameters(p))[0], 0.0)
        unit_M = transfer.momentum_rate(rule, 1.0, T0, beta, Khat, v, du, sigma_bar, e_w)
        nu_chi = m_t * cos_phi / unit_M[2]  # (4.30)
        M = nu_chi * unit_M
        lowest = self.boundary_cls.transfer_rates(rule, nu_chi, T0, beta, v, e_w)
        half_q = 0.5 * (ca.mtimes(M, v.T) + ca.mtimes(v, M.T)) + lowest.F - lowest.D  # (3.2)
        return {"M": M, "q": ca.vertcat(*tensor_to_vector(2.0 * half_q)), "proj": proj,
                "S": ca.vertcat(-sin_phi * m_t, 0.0)}

    def boundary_residual(self, y0, y1, p, lam0, lam1):
        """Base: tangential momentum (Π-projected; slip 0 along directions the wall cannot push)
        and the six flux conditions (3.2); top: df/dζ = 0 (4.44)–(4.49)."""
        b = self.base_rates(y0, lam0, p)
        proj = b["proj"]
        slip = ca.mtimes(proj, b["M"][0:2] - b["S"]) / p[0] + ca.mtimes(ca.DM.eye(2) - proj, y0[6:8])
        flux = y0[8:14] - b["q"] / ca.exp(y0[0])
        top = self.rhs(self.zeta_top, y1, lam1, p)[8:14]
        return ca.vertcat(slip, flux), top
