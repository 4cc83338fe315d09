"""1-D components of the second-moment theory for steady parallel flows (Section 4.1).

Fields depend on z = x_3/σ only; u = (u_t(z), u_τ(z), 0), so L_13 = du_t/dz,
L_23 = du_τ/dz; ∇T = (0, 0, 2w dw/dz) with w = T^{1/2}; ∂K̂_jk/∂x_i = δ_i3 dK̂_jk/dz.
Everything is taken from the tensor closure (no component is retyped): the stresses
S_nt = P_31, S_nτ = P_32, P_nn = P_33 (4.2), (4.4), (4.6); the fluxes q_ij = Q_3ij
(4.19)–(4.24); the sources Υ_ij = γ_ij (4.13)–(4.18); and the steady balance (2.18),
0 = −dq_ij/dz − (P Lᵀ + L P)_ij + Γ_ij, whose trace and deviatoric parts are
(4.7)–(4.12).  The tests compare these with the printed component forms.
"""
from __future__ import annotations

import numpy as np

from granmodel.closures import tensor
from granmodel.closures.base import SecondMomentClosure
from granmodel.layout import deviator_from_pairs

FIELDS = ("nu", "w", "khat22", "khat33", "k12", "k13", "k23", "dut", "dutau",
          "dw", "dkhat22", "dkhat33", "dk12", "dk13", "dk23")


def _khat(khat22, khat33, k12, k13, k23):
    return deviator_from_pairs(khat22, khat33, k12, k13, k23)


def components(closure: SecondMomentClosure, state: dict, e, free=None) -> dict:
    """Stresses, fluxes, sources and the balance operator at one height (numpy or CasADi)."""
    s = state
    nu, w = s["nu"], s["w"]
    T = w * w
    zero = 0.0 * w
    Khat = _khat(s["khat22"], s["khat33"], s["k12"], s["k13"], s["k23"])
    L = np.array([[zero, zero, s["dut"]], [zero, zero, s["dutau"]], [zero, zero, zero]], dtype=object)
    D = 0.5 * (L + L.T)
    gradT = np.array([zero, zero, 2.0 * w * s["dw"]], dtype=object)
    dK = _khat(s["dkhat22"], s["dkhat33"], s["dk12"], s["dk13"], s["dk23"])
    gradKhat = np.empty((3, 3, 3), dtype=object)
    gradKhat[:] = zero
    gradKhat[2] = dK
    G = closure.radial.G(nu, free)
    P = closure.pressure_tensor(nu, T, Khat, D, e, free)
    Q = closure.flux_of_second_moment(nu, T, gradT, gradKhat, e, free)
    gamma = tensor.gamma_source(nu, G, T, Khat, D, e)
    Gamma = closure.source_of_second_moment(nu, T, Khat, L, e, free)
    q = Q[2]
    return {"P": P, "q": q, "gamma": gamma, "production": -(P @ L.T) - (L @ P.T) + Gamma,
            "S_nt": P[2, 0], "S_ntau": P[2, 1], "P_nn": P[2, 2]}


def balance(closure: SecondMomentClosure, state: dict, dqdz: np.ndarray, e, free=None) -> np.ndarray:
    """Residual of the steady second-moment balance (2.18): −dq_ij/dz + production_ij."""
    return -np.asarray(dqdz) + components(closure, state, e, free)["production"]
