"""1-D shear components of the isotropic nearly elastic closure, from the tensor core.

Steady parallel flow (fields of z only, u = (u_t(z), u_τ(z), 0)): L_13 = du_t/dz, L_23 = du_τ/dz,
D = ½(L + Lᵀ), D_kk = 0.  Nothing is retyped; every component is read off the tensor forms of
granmodel.closures.tensor, as granmodel/models/anisotropic/components.py does for the full
second-moment theory:

* K̂_ij from D̂_ij by the nearly elastic reduction (2.43) (it replaces the deviatoric balance (2.20));
* P_ij = (2.30) with that K̂, i.e. (2.44): S_nt = P_31 = −μE du_t/dz, S_nτ = P_32, P_nn = P_33
  (μ, E of (2.45)–(2.46); the tests compare with tensor.nearly_elastic_viscosity);
* the viscous work of the energy balance (2.19), −2 P_ik ∂u_i/∂x_k = tr(−P Lᵀ − L Pᵀ) of (2.18);
* the shear factor of the dissipation: Γ_ii = γ_ii (2.37) (the spin terms are traceless), and the
  trace of (2.38) with K̂ and D is (1 − e)(1 + e) × (a bracket independent of e) — so
  tr γ(K̂, D)/tr γ(0, 0) is the same at every e < 1 and is evaluated at e = 0 (exact).  The model
  multiplies the closure's own dissipation (2.49) by it.

"Nearly elastic" (text after (2.49)): e = 1 everywhere except in the factor (1 − e) of Γ_ii, and
no D_kk terms (here D_kk = 0 identically).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from granmodel.closures import tensor

ELASTIC = 1.0  # e in (2.43)–(2.46): the nearly elastic closure sets e = 1 outside (1 − e)
RATIO_RESTITUTION = 0.0  # any e < 1 gives the same ratio tr γ(K̂, D)/tr γ(0, 0) (see module docstring)


def entries(A):
    """A 3×3 result as a numpy array (object array of CasADi scalars when symbolic): products of a CasADi
    scalar and a numpy array come back as CasADi matrices, which the tensor core must not receive."""
    if isinstance(A, (ca.SX, ca.MX, ca.DM)):
        return np.array([[A[i, j] for j in range(3)] for i in range(3)], dtype=object)
    return np.asarray(A)


def velocity_gradient(dut, dutau):
    """L_ij = ∂u_i/∂x_j of a parallel flow (object array: numpy floats or CasADi scalars)."""
    zero = 0.0 * dut
    return np.array([[zero, zero, dut], [zero, zero, dutau], [zero, zero, zero]], dtype=object)


def shear_components(closure, nu, T, dut, dutau, free=None) -> dict:
    """Stresses, K̂, viscous work and the shear factor of the dissipation at one height.

    ``closure`` is any closure with a radial distribution (``closure.radial.G``); ``dut``, ``dutau``
    are du_t/dz, du_τ/dz.  Works on floats and CasADi SX scalars."""
    G = closure.radial.G(nu, free)
    L = velocity_gradient(dut, dutau)
    D = 0.5 * (L + L.T)
    Khat = entries(tensor.nearly_elastic_khat(G, T, D, ELASTIC))  # (2.43)
    P = entries(tensor.pressure_tensor(nu, G, T, Khat, D, ELASTIC))  # (2.30) with (2.43) = (2.44)
    production = -(P @ L.T) - (L @ P.T)  # the velocity-gradient terms of (2.18)
    work = production[0, 0] + production[1, 1] + production[2, 2]  # −2 P_ik ∂u_i/∂x_k of (2.19)
    sheared = entries(tensor.gamma_source(nu, G, T, Khat, D, RATIO_RESTITUTION))  # (2.38)
    still = entries(tensor.gamma_source(nu, G, T, np.zeros((3, 3)), np.zeros((3, 3)), RATIO_RESTITUTION))
    factor = (sheared[0, 0] + sheared[1, 1] + sheared[2, 2]) / (still[0, 0] + still[1, 1] + still[2, 2])
    return {"P": P, "Khat": Khat, "S_nt": P[2, 0], "S_ntau": P[2, 1], "P_nn": P[2, 2], "work": work,
            "dissipation_factor": factor}
