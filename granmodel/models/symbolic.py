"""Symbolic (CasADi) views of a collocation solution, for the models' symbolic summaries.

A model's ``symbolic_summary`` (:meth:`granmodel.models.base.Model.symbolic_summary`) writes each summary
output as a CasADi expression of the unknowns X and the parameters p, so that sensitivities
(:mod:`granmodel.sensitivity`) and optimal design (:mod:`granmodel.studies.design`) differentiate it
exactly.  The helpers here are model-independent: the fields at any coordinate from the collocation
polynomials (the same polynomials as ``CollocationProblem.interpolant``), Gauss–Legendre sums, and the
one-Newton-step linearisation of a coordinate defined by a search (docs/design.md, "Outputs defined by a
search"): if c* solves g(c*, X, p) = 0 at the solved point, c*(X, p) = c0 − g(c0, X, p)/g_c(c0, X, p) has
the value c0 there and the exact first derivatives −g_X/g_c, −g_p/g_c of the implicit function theorem.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from granmodel.discretisation.meshes import interval_index


def lagrange_basis(points: np.ndarray, s) -> list:
    """ℓ_k(s) = Π_{r≠k} (s − x_r)/(x_k − x_r) for a float or a CasADi scalar s."""
    out = []
    for k, xk in enumerate(points):
        term = 1.0
        for r, xr in enumerate(points):
            if r != k:
                term = term * (s - xr) / (xk - xr)
        out.append(term)
    return out


class SymbolicCollocation:
    """The unknowns X (CasADi SX of ``compiled.n_unknowns``) of a compiled collocation problem, by position."""

    def __init__(self, compiled, X):
        self.compiled, self.X = compiled, X
        self._index = compiled.positions
        self.mesh, self.tau = np.asarray(compiled.mesh, float), np.asarray(compiled.tau, float)

    def _pick(self, idx) -> ca.SX:
        return ca.vertcat(*[self.X[int(i)] for i in np.ravel(idx)])

    def node(self, i: int) -> ca.SX:
        """States at mesh node i."""
        return self._pick(self._index["nodes"][i])

    def end_algebraic(self, which: int) -> ca.SX:
        """End algebraic unknowns at the base (0) or the top (1)."""
        return self._pick(self._index["end_algebraic"][which])

    def interval_of(self, c_value: float) -> int:
        """The mesh interval holding the coordinate value c_value (as ``CollocationProblem.interpolant``)."""
        return int(interval_index(self.mesh, float(c_value)))  # below / beyond the mesh: its first / last interval

    def at(self, c, c_value: float | None = None):
        """(states, algebraics) at coordinate c (a float, or a CasADi expression whose value is c_value),
        from the collocation polynomials of the interval holding c's value."""
        value = float(c) if c_value is None else float(c_value)
        i = self.interval_of(value)
        a, b = self.mesh[i], self.mesh[i + 1]
        s = (c - a) / (b - a)
        if c_value is None:
            s = float(np.clip(s, 0.0, 1.0))
        states, algebraic = self.compiled.interval_positions
        ys = [self._pick(row) for row in states[i]]
        al = [self._pick(row) for row in algebraic[i]]
        y = sum(w * v for w, v in zip(lagrange_basis(self.tau, s), ys))
        alg = sum(w * v for w, v in zip(lagrange_basis(self.tau[1:], s), al))
        return y, alg


def newton_linearised(g, c0: float):
    """c*(·) = c0 − g(c0)/g'(c0) for a root c0 of g (``g``: CasADi expression builder of a scalar SX c)."""
    c = ca.SX.sym("c")
    value = g(c)
    slope = ca.jacobian(value, c)
    return c0 - ca.substitute(value, c, ca.DM(c0)) / ca.substitute(slope, c, ca.DM(c0))


def gauss_sum(f, a, b, nodes: np.ndarray, weights: np.ndarray, b_value: float | None = None):
    """∫_a^b f dc by the Gauss–Legendre rule (nodes, weights on [−1, 1]); ``f(c, c_value)`` builds the
    integrand at c; b may be a CasADi expression whose value is b_value."""
    bv = float(b) if b_value is None else float(b_value)
    total = 0.0
    for g, w in zip(nodes, weights):
        c = 0.5 * (b - a) * (g + 1.0) + a
        cv = 0.5 * (bv - a) * (g + 1.0) + a
        total = total + w * f(c, cv)
    return 0.5 * (b - a) * total
