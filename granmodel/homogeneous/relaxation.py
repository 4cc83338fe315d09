"""Relaxation of a homogeneous, anisotropic assembly toward equipartition (Section 2.4).

With u = 0 and uniform ν, (2.18) reduces to ρ dK/dt = Γ = γ(K̂, D = 0) (2.37)–(2.38).
In s = G T_0^{1/2} t/(σ√π), τ = T/T_0, κ = K/T_0 this is dκ/ds = √π γ/(νG) (γ ∝ νG), from
which the energy equation and the deviatoric equations follow; the printed (2.50)–(2.56)
are checked against these right-hand sides in the tests.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import pi, sqrt

import numpy as np
from scipy.integrate import solve_ivp

from granmodel.closures import tensor
from granmodel.homogeneous import restitution

_IDX = [(0, 0), (1, 1), (0, 1), (0, 2), (1, 2)]  # independent entries of κ̂ (κ̂33 = −κ̂11 − κ̂22)


def _khat(y5) -> np.ndarray:
    k11, k22, k12, k13, k23 = y5
    return np.array([[k11, k12, k13], [k12, k22, k23], [k13, k23, -k11 - k22]])


def second_moment_rate(kappa: np.ndarray, e: float) -> np.ndarray:
    """dκ_ij/ds from the tensor source γ (2.38) with D = 0."""
    tau = np.trace(kappa) / 3.0
    gamma = tensor.gamma_source(1.0, 1.0, tau, tensor.deviatoric_part(kappa), np.zeros((3, 3)), e)
    return sqrt(pi) * gamma


def rhs(s, y, e):
    """y = (τ, κ̂11, κ̂22, κ̂12, κ̂13, κ̂23)."""
    tau, kh = y[0], _khat(y[1:])
    rate = second_moment_rate(tau * np.eye(3) + kh, e)
    dev = tensor.deviatoric_part(rate)
    return np.concatenate([[np.trace(rate) / 3.0], [dev[i, j] for i, j in _IDX]])


@dataclass
class Relaxation:
    """Exact (numerical) and closed-form relaxation histories."""

    e: float
    s: np.ndarray
    tau: np.ndarray
    kappa: np.ndarray  # (n, 3, 3)
    tau_closed: np.ndarray
    kappa_closed: np.ndarray

    def to_dict(self) -> dict:
        """Every field as JSON-ready numbers and lists."""
        return {"e": self.e, "s": self.s.tolist(), "tau": self.tau.tolist(), "kappa": self.kappa.tolist(),
                "tau_closed": self.tau_closed.tolist(), "kappa_closed": self.kappa_closed.tolist()}


def closed_form(e: float, kappa0: np.ndarray, s: np.ndarray):
    """Linearised solutions: τ (2.57), κ̂ (2.58) for e < 1 and (2.59) for e = 1 (τ(0) = 1)."""
    s = np.asarray(s, float)
    base = 1.0 + 4.0 * (1.0 - e**2) * s
    tau = base**-2.0
    if e < 1.0:
        decay = base ** (-6.0 * (3.0 - e) / (5.0 * (1.0 - e)))
    else:
        decay = np.exp(-96.0 * s / 5.0)
    khat0 = tensor.deviatoric_part(np.asarray(kappa0, float))
    kappa = tau[:, None, None] * np.eye(3) + decay[:, None, None] * khat0
    return tau, kappa


def relax(particles, kappa0, s_end: float = 0.3, n: int = 121) -> Relaxation:
    """Integrate the full nonlinear equations from κ(0) (normalised so that τ(0) = 1).

    ``particles`` is a :class:`~granmodel.parameters.particles.Particles` or the restitution e.
    """
    e = restitution(particles)
    kappa0 = np.asarray(kappa0, float)
    if not np.allclose(kappa0, kappa0.T):
        raise ValueError("kappa0 must be symmetric")
    if abs(np.trace(kappa0) / 3.0 - 1.0) > 1e-12:
        raise ValueError(f"kappa0 must have τ(0) = tr/3 = 1 (got {np.trace(kappa0) / 3.0})")
    if np.linalg.eigvalsh(kappa0).min() < -1e-12:
        raise ValueError("kappa0 must be positive semi-definite (a second moment)")
    kh = tensor.deviatoric_part(kappa0)
    y0 = np.concatenate([[1.0], [kh[i, j] for i, j in _IDX]])
    s = np.linspace(0.0, s_end, n)
    sol = solve_ivp(rhs, (0.0, s_end), y0, t_eval=s, args=(e,), method="DOP853", rtol=1e-11, atol=1e-13)
    if not sol.success:
        raise RuntimeError(f"relaxation integration failed: {sol.message}")
    kappa = np.array([y[0] * np.eye(3) + _khat(y[1:]) for y in sol.y.T])
    tau_c, kappa_c = closed_form(e, kappa0, s)
    return Relaxation(e, s, sol.y[0], kappa, tau_c, kappa_c)
