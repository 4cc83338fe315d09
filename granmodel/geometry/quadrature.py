"""Quadrature over the accessible collision directions k of a boundary.

A :class:`CollisionRule` holds directions k_q (components in the t, τ, n
order) and weights W_q such that, for any smooth integrand F(k),

    Σ_q W_q F(k_q)  ≈  (d + σ)² / (4 A) ∫_accessible F(k) dk,

the collision-frequency measure of (3.20)–(3.23) with dk = sin ξ dξ dη
(4.26)–(4.33), (5.9)–(5.16).  The transfer rates (3.29)–(3.37) are then sums
over the rule, and the same code serves every boundary:

* bumpy lattice: Gauss–Legendre along each smooth segment of θ(η) (two per
  Voronoi edge, (3.51)–(3.55)) and in ξ on [0, θ(η)] (3.38);
* ridges (a lattice whose bumps merge along one direction, Δ = −1): the
  accessible set collapses onto an arc k ⊥ ridge; the ratio of the vanishing
  solid angle to the vanishing cell area gives the weight R/D per unit arc angle;
* flat wall: every collision has k = n and unit weight (the exact flat limit,
  not tiny bumps).

For every rule Σ W_q k_qn = 1 exactly: the accessible cap projects onto the
cell (a bumpy wall, like a flat one, receives one unit of normal particle flux
per unit area).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granmodel.geometry.lattice import BumpLattice
from granmodel.layout import SYMMETRIC_PAIRS

PAIRS = list(SYMMETRIC_PAIRS)  # the one symmetric 3×3 storage order (granmodel.layout)


@dataclass(frozen=True)
class RuleArrays:
    """What the transfer rates need from a rule: per-node monomials k_i k_j (N, 6) in PAIRS
    order and weights (N,), and the geometric moments μ_i = Σ W k_i (3,) and
    I_ilm = Σ W k_i k_l k_m as a (3, 9) matrix acting on vec(β) (column-major)."""

    monomials: object
    weights: object
    mu: object
    I3: object


def _read_only(value):
    """``value`` with its numpy arrays (also inside tuples and :class:`RuleArrays`) made read-only: a memoised
    result is shared by every caller."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif isinstance(value, tuple):
        for item in value:
            _read_only(item)
    elif isinstance(value, RuleArrays):
        _read_only((value.monomials, value.weights, value.mu, value.I3))
    return value


@dataclass(frozen=True)
class CollisionRule:
    """Directions (N, 3) in (t, τ, n) components and positive weights (N,).

    A rule is immutable (its arrays are made read-only), so what is derived from it — the tangential rank and
    projector, the padded rule arrays — is computed once per rule and kept with it: a sweep over vibration or
    particle parameters re-uses one rule (:func:`granmodel.models.base.collision_rule`) at every point."""

    directions: np.ndarray
    weights: np.ndarray

    def __post_init__(self):
        for name in ("directions", "weights"):  # the rule's own read-only copies
            object.__setattr__(self, name, _read_only(np.array(getattr(self, name), float)))
        if self.directions.shape != (len(self.weights), 3):
            raise ValueError("directions must have shape (N, 3) matching weights")

    def _memo(self, key, compute):
        store = self.__dict__.setdefault("_derived", {})  # not a field: equality and repr ignore it
        if key not in store:
            store[key] = _read_only(compute())
        return store[key]

    @property
    def size(self) -> int:
        """Number of nodes N."""
        return len(self.weights)

    def integrate(self, values: np.ndarray) -> np.ndarray:
        """Σ_q W_q values[q, ...]."""
        return np.tensordot(self.weights, values, axes=(0, 0))

    def moment(self, order: int) -> np.ndarray:
        """Geometric moments ∫ k_i k_j … dk (weighted); order 3 gives I_ijk of (4.26)/(5.10)."""
        out = self.weights.copy()
        for _ in range(order):
            out = out[..., None] * self.directions.reshape((-1,) + (1,) * (out.ndim - 1) + (3,))
        return out.sum(axis=0)

    def moment_matrix(self) -> np.ndarray:
        """Σ_q W_q k_q k_qᵀ (3×3, read-only; computed once per rule)."""
        return self._memo("moment_matrix", lambda: (self.directions.T * self.weights) @ self.directions)

    def tangential_rank(self, tol: float = 1e-12) -> tuple[int, np.ndarray]:
        """Rank and projector of span{(k_t, k_τ)}: directions in which the wall can push (computed once per
        rule and ``tol``; the projector is read-only)."""
        return self._memo(("tangential_rank", tol), lambda: self._tangential_rank(tol))

    def _tangential_rank(self, tol: float) -> tuple[int, np.ndarray]:
        kt = self.directions[:, :2] * np.sqrt(self.weights)[:, None]
        m = kt.T @ kt
        vals, vecs = np.linalg.eigh(m)
        keep = vals > tol * max(1.0, float(np.max(np.abs(vals))) if vals.size else 1.0)
        proj = vecs[:, keep] @ vecs[:, keep].T
        return int(keep.sum()), proj

    def arrays(self) -> RuleArrays:
        """The rule as :class:`RuleArrays`: monomials k_i k_j, the weights, μ and I_ilm (computed once per rule;
        read-only)."""
        return self._memo("arrays", self._arrays)

    def _arrays(self) -> RuleArrays:
        K, W = self.directions, self.weights
        mono = np.stack([K[:, i] * K[:, j] for i, j in PAIRS], axis=1)
        I3 = self.moment(3)  # (i, l, m)
        return RuleArrays(mono, W.copy(), self.moment(1), I3.transpose(0, 2, 1).reshape(3, 9))

    def padded(self, n: int) -> "CollisionRule":
        """Same rule with zero-weight nodes appended up to size n (fixed-size CasADi parameters)."""
        if n < self.size:
            raise ValueError(f"rule has {self.size} nodes, cannot pad to {n}")
        return self._memo(("padded", n), lambda: self._padded(n))

    def _padded(self, n: int) -> "CollisionRule":
        extra = n - self.size
        dirs = np.vstack([self.directions, np.tile([0.0, 0.0, 1.0], (extra, 1))])
        return CollisionRule(dirs, np.concatenate([self.weights, np.zeros(extra)]))


def _unit(xi: np.ndarray, eta: np.ndarray) -> np.ndarray:
    s = np.sin(xi)
    return np.stack([s * np.cos(eta), s * np.sin(eta), np.cos(xi)], axis=-1)


def flat_rule() -> CollisionRule:
    """Flat wall: k = n for every collision."""
    return CollisionRule(np.array([[0.0, 0.0, 1.0]]), np.array([1.0]))


def lattice_rule(lattice: BumpLattice, size_ratio: float, n_edge: int = 8, n_xi: int = 6) -> CollisionRule:
    """Gauss–Legendre rule on the accessible cap of one bump, weighted by R²/A* (R = (1+r)/2).

    Each Voronoi edge is split at the foot of the perpendicular from the bump
    centre and parametrised linearly, so that η(s), l(s) and θ(s) = asin(l/R)
    (3.38), (3.51)–(3.54) are smooth on every piece; ξ runs over [0, θ].  The
    nearest singularity of θ (where l = R) then lies well outside each piece and
    the rule converges exponentially: about 1e-9 relative on I_ijk with the defaults
    for r >= 1 (1e-8 for small r; see docs/geometry-check.md for harder regimes).
    """
    cell = lattice.voronoi_cell()
    radius = 0.5 * (1.0 + size_ratio)
    gs, ws = np.polynomial.legendre.leggauss(n_edge)
    gs, ws = 0.5 * (gs + 1.0), 0.5 * ws
    gx, wx = np.polynomial.legendre.leggauss(n_xi)
    dirs, wts = [], []
    verts = cell.vertices
    for k, p in enumerate(cell.neighbours):
        start, end, foot = verts[k], verts[(k + 1) % len(verts)], 0.5 * p
        for a, b in ((start, foot), (foot, end)):
            step = b - a
            if np.linalg.norm(step) < 1e-14:
                continue
            x = a[None, :] + gs[:, None] * step[None, :]
            rho2 = np.sum(x**2, axis=1)
            weta = ws * (x[:, 0] * step[1] - x[:, 1] * step[0]) / rho2  # dη = (x × dx)/|x|²
            eta = np.arctan2(x[:, 1], x[:, 0])
            theta = np.arcsin(np.sqrt(rho2) / radius)  # (3.38)
            xi = 0.5 * theta[:, None] * (gx[None, :] + 1.0)
            wxi = 0.5 * theta[:, None] * wx[None, :] * np.sin(xi)
            dirs.append(_unit(xi, np.broadcast_to(eta[:, None], xi.shape)).reshape(-1, 3))
            wts.append((weta[:, None] * wxi).ravel())
    scale = radius**2 / cell.area
    return CollisionRule(np.vstack(dirs), scale * np.concatenate(wts))


def ridge_rule(direction: np.ndarray, spacing: float, size_ratio: float, n_psi: int = 16) -> CollisionRule:
    """Rule for parallel ridges with unit in-plane ``direction`` and perpendicular ``spacing``.

    k = sin ψ b + cos ψ n with b ⊥ ridge, |ψ| <= asin(spacing / 2R); weight R/spacing dψ.
    """
    radius = 0.5 * (1.0 + size_ratio)
    psi_max = np.arcsin(0.5 * spacing / radius)
    g, w = np.polynomial.legendre.leggauss(n_psi)
    psi = psi_max * g
    perp = np.array([-direction[1], direction[0]])
    dirs = np.stack([np.sin(psi) * perp[0], np.sin(psi) * perp[1], np.cos(psi)], axis=-1)
    return CollisionRule(dirs, (radius / spacing) * psi_max * w)
