"""Steady homogeneous simple shear (Section 2.5), from the tensor relations.

x1 is the flow direction, x2 the gradient direction: L_12 = u'.  With T = σ = 1
(ρ = ν) the unknowns are R = σu'/T^{1/2}, k_12 = K_12/T and ξ, η with
k̂_11 = ξ + η, k̂_22 = ξ − η, k̂_33 = −2ξ (K_13 = K_23 = 0).  The balance is the
homogeneous second-moment equation (2.18) with P (2.30) and Γ (2.37)–(2.38): its
trace is (2.60), its deviatoric part (2.61).  The printed scalar forms (2.62)–(2.65)
are compared with these in the tests; the ε = (1 − e)^{1/2} series (2.66)–(2.79) is
re-derived from the same equations with sympy in :func:`series_coefficients`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import pi, sqrt

import numpy as np
import sympy as sp
from scipy.optimize import fsolve

from granmodel.closures import tensor
from granmodel.closures.radial import LunSavage, RadialDistribution
from granmodel.homogeneous import restitution


def _state(R, k12, xi, eta):
    Khat = np.array([[xi + eta, k12, 0.0 * R], [k12, xi - eta, 0.0 * R], [0.0 * R, 0.0 * R, -2.0 * xi]])
    L = np.array([[0.0 * R, R, 0.0 * R], [0.0 * R, 0.0 * R, 0.0 * R], [0.0 * R, 0.0 * R, 0.0 * R]])
    return Khat, L


def residuals(unknowns, G, e, nu=1.0):
    """(11, 22, 33, 12) components of the homogeneous balance divided by νG (zero at a solution)."""
    R, k12, xi, eta = unknowns
    Khat, L = _state(R, k12, xi, eta)
    rate = tensor.second_moment_rate(nu, G, 1.0, Khat, L, e) / (nu * G)
    return [rate[0, 0], rate[1, 1], rate[2, 2], rate[0, 1]]


@dataclass
class ShearState:
    """Exact (numerical) homogeneous shear state and its pressures (2.80)–(2.84)."""

    nu: float
    e: float
    R: float
    k12: float
    xi: float
    eta: float
    converged: bool
    residual: float

    def pressures(self, G: float) -> dict:
        """p_ij = P_ij/(ρ_p (σu')²) (2.81)–(2.84) from the tensor P (2.30)."""
        Khat, L = _state(self.R, self.k12, self.xi, self.eta)
        P = tensor.pressure_tensor(self.nu, G, 1.0, Khat, 0.5 * (L + L.T), self.e) / self.R**2
        return {"p11": P[0, 0], "p22": P[1, 1], "p33": P[2, 2], "p12": P[0, 1]}


def leading_order_guess(G: float, e: float):
    """R1 ε, k1 ε, ξ2 ε², η2 ε² with the printed (2.72)–(2.75): a starting point only."""
    eps = sqrt(1.0 - e)
    F0 = 1.0 + 1.0 / (4.0 * G)
    H0 = 0.4 * (1.0 + 5.0 / (8.0 * G))
    R1 = sqrt(15.0) / sqrt(1.0 + pi / 12.0 * (1.0 + 5.0 / (8.0 * G)) ** 2)
    k1 = -sqrt(pi) / 8.0 * (1.0 - 5.0 * F0 / 3.0) * R1
    xi2 = R1**2 / 63.0 + sqrt(pi) / 504.0 * (18.0 - 35.0 * H0) * k1 * R1 - 2.0 / 21.0 * k1**2
    eta2 = -5.0 * sqrt(pi) / (96.0 * G) * k1 * R1
    return np.array([R1 * eps, k1 * eps, xi2 * eps**2, eta2 * eps**2])


def solve_shear(nu: float, particles, radial: RadialDistribution | None = None, guess=None) -> ShearState:
    """Solve the four balances for (R, k12, ξ, η) at given ν and e < 1 (``particles``: Particles or e)."""
    e = restitution(particles)
    if not 0.0 <= e < 1.0:
        raise ValueError(f"homogeneous shear needs 0 <= e < 1 (no steady state for e = 1), got {e}")
    radial = radial or LunSavage()
    G = float(radial.G(nu))
    x0 = leading_order_guess(G, e) if guess is None else np.asarray(guess, float)

    def eqs(x):  # 33 is implied by the trace; use trace, 11 − 22, 11 + 22, 12
        r = residuals(x, G, e)
        return [r[0] + r[1] + r[2], r[0] - r[1], r[0] + r[1] - 2 * r[2], r[3]]

    x = fsolve(eqs, x0, xtol=1e-13)
    res = float(np.max(np.abs(residuals(x, G, e))))
    if x[0] < 0:  # the balances are invariant under (R, k12) → (−R, −k12)
        x[0], x[1] = -x[0], -x[1]
    return ShearState(nu, e, *map(float, x), converged=bool(res < 1e-10), residual=res)


def shear_curve(particles, nus, radial: RadialDistribution | None = None) -> list:
    """Exact states along ν, each started from the previous one (continuation)."""
    out, guess = [], None
    for nu in nus:
        state = solve_shear(float(nu), particles, radial, guess)
        out.append(state)
        if state.converged:
            guess = [state.R, state.k12, state.xi, state.eta]
    return out


# --- the ε = (1 − e)^{1/2} series, re-derived with sympy -----------------------------------
ORDERS = {"R": (1, 3), "k12": (1, 3), "xi": (2, 4), "eta": (2, 4)}


@lru_cache(maxsize=1)
def _series_equations():
    """Order-by-order equations of the series, derived once with G symbolic and lambdified.

    The series are substituted into the four balances with e = 1 − ε²; denominators
    (powers of 1 + e, nonzero at ε = 0) are cleared and the coefficients of ε^n kept:
    energy and normal-stress balances at ε², ε⁴, the 12-balance at ε, ε³.
    """
    eps, G = sp.Symbol("epsilon"), sp.Symbol("G", positive=True)
    c = {name: [sp.Symbol(f"{name}{o}") for o in orders] for name, orders in ORDERS.items()}
    series = {name: sum(sym * eps**o for sym, o in zip(c[name], ORDERS[name])) for name in ORDERS}
    Khat, L = _state(series["R"], series["k12"], series["xi"], series["eta"])
    rate = tensor.second_moment_rate(1, G, 1, np.array(Khat, dtype=object), np.array(L, dtype=object), 1 - eps**2)
    eqs = [rate[0, 0] + rate[1, 1] + rate[2, 2], rate[0, 0] - rate[1, 1],
           rate[0, 0] + rate[1, 1] - 2 * rate[2, 2], rate[0, 1]]
    polys = [sp.Poly(sp.fraction(sp.together(sp.expand(eq)))[0], eps) for eq in eqs]
    low = [polys[0].coeff_monomial(eps**2), polys[3].coeff_monomial(eps), polys[2].coeff_monomial(eps**2),
           polys[1].coeff_monomial(eps**2)]
    high = [polys[0].coeff_monomial(eps**4), polys[3].coeff_monomial(eps**3), polys[2].coeff_monomial(eps**4),
            polys[1].coeff_monomial(eps**4)]
    lo_vars = [c["R"][0], c["k12"][0], c["xi"][0], c["eta"][0]]
    hi_vars = [c["R"][1], c["k12"][1], c["xi"][1], c["eta"][1]]
    low_fn = sp.lambdify([G, lo_vars], low, "numpy")
    # high orders are linear in hi_vars: A(G, lo) hi = b(G, lo)
    A = sp.Matrix([[sp.diff(h, v) for v in hi_vars] for h in high])
    b = sp.Matrix([-h.subs({v: 0 for v in hi_vars}) for h in high])
    lin_fn = sp.lambdify([G, lo_vars], [A, b], "numpy")
    return low_fn, lin_fn


def series_coefficients(G: float) -> dict:
    """R1, R3, k1, k3, ξ2, ξ4, η2, η4 of (2.66)–(2.69) at the value G, from our balances.

    Lowest orders: a nonlinear system for (R1, k1, ξ2, η2), solved from the printed
    leading-order values (sign of R fixed positive); next orders: a linear system.
    """
    low_fn, lin_fn = _series_equations()
    start = leading_order_guess(G, 1.0 - 1e-12) / np.array([1e-6, 1e-6, 1e-12, 1e-12])
    lo = fsolve(lambda v: low_fn(G, v), start, xtol=1e-13)
    res = float(np.max(np.abs(low_fn(G, lo))))
    if not res < 1e-9:
        raise RuntimeError(f"series leading order did not converge at G = {G} (residual {res:.2e})")
    if lo[0] < 0:
        lo[0], lo[1] = -lo[0], -lo[1]
    A, b = lin_fn(G, lo)
    hi = np.linalg.solve(np.asarray(A, float), np.asarray(b, float).ravel())
    names = ["R1", "k121", "xi2", "eta2", "R3", "k123", "xi4", "eta4"]
    return dict(zip(names, map(float, np.concatenate([lo, hi]))))


def series_state(G: float, e: float, coefficients: dict | None = None) -> tuple:
    """(R, k12, ξ, η) from the truncated series (2.66)–(2.69)."""
    c = coefficients or series_coefficients(G)
    eps = sqrt(1.0 - e)
    return (c["R1"] * eps + c["R3"] * eps**3, c["k121"] * eps + c["k123"] * eps**3,
            c["xi2"] * eps**2 + c["xi4"] * eps**4, c["eta2"] * eps**2 + c["eta4"] * eps**4)
