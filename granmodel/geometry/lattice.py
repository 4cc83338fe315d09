"""Regular arrays of hemispherical bumps (thesis Section 3.1 and 3.3).

Lengths are in units of the bump diameter d.  The array is the 2-D Bravais
lattice spanned by ``a = (1 + Δ_t) t`` and ``b = (1 + Δ_α)(cos α t + sin α τ)``
(Fig 3.3).  Instead of the printed transform (3.12)–(3.15) and the lengths
y1…y6 (3.39)–(3.46), the accessible area is built from the Voronoi cell of the
lattice: a flow particle touching bump A at polar angle ξ has its centre above
A's Voronoi cell exactly when it touches no neighbour first, so the length
l(η) of (3.38) is the distance from A's centre to the cell boundary in the
direction η.  ``docs/reconstructions.md`` compares the two constructions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granmodel.errors import InputError

_TOL = 1e-12
MAX_LENGTH = 1e150  # lattice vectors longer than this would overflow |v|² in the reduction
MIN_LENGTH = 1e-150  # ... and shorter ones underflow |u|² to zero
MAX_REDUCTION_STEPS = 10_000  # Lagrange–Gauss needs O(log(|b|/|a|)) steps: a few hundred at most in floats


def gauss_reduce(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange–Gauss reduction: a shortest basis (u, v), |u| <= |v|, |u·v| <= |u|²/2.

    This is the role of the transform (3.12)–(3.15) (β, δ_min, δ_max).  Non-finite vectors, lengths
    outside [MIN_LENGTH, MAX_LENGTH] and collinear vectors raise :class:`~granmodel.errors.InputError`
    (the reduction would not terminate); so does a reduction that fails to finish in
    MAX_REDUCTION_STEPS steps.
    """
    u, v = np.asarray(a, float), np.asarray(b, float)
    if u.shape != (2,) or v.shape != (2,):
        raise InputError(f"lattice vectors must be 2-vectors, got shapes {u.shape} and {v.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        raise InputError(f"lattice vectors must be finite, got a = {u.tolist()}, b = {v.tolist()}")
    for name, x in (("a", u), ("b", v)):
        length = float(np.hypot(*x))
        if not MIN_LENGTH <= length <= MAX_LENGTH:
            raise InputError(f"lattice vector {name} has length {length:g}; admissible lengths lie in "
                             f"[{MIN_LENGTH:g}, {MAX_LENGTH:g}] (in bump diameters)")
    if u @ u > v @ v:
        u, v = v, u
    for _ in range(MAX_REDUCTION_STEPS):
        uu = u @ u
        n = np.round((u @ v) / uu)
        v = v - n * u
        vv = v @ v
        if not (np.isfinite(n) and np.isfinite(vv)) or uu <= 0.0:
            break
        if vv >= uu - _TOL:
            return u, v
        if vv <= 0.0:  # v reduced to zero: a and b are collinear (no 2-D lattice)
            raise InputError(f"lattice vectors a = {np.asarray(a, float).tolist()} and "
                             f"b = {np.asarray(b, float).tolist()} are collinear: no two-dimensional lattice")
        u, v = v, u
    raise InputError(f"lattice reduction of a = {np.asarray(a, float).tolist()}, b = {np.asarray(b, float).tolist()} "
                     f"did not terminate (nearly collinear or extreme vectors)")


def _clip(poly: list, p: np.ndarray) -> list:
    """Clip a convex polygon by the half-plane x·p <= |p|²/2 (Sutherland–Hodgman).

    ``poly`` is a list of (vertex, label) where label is the lattice vector whose
    bisector carries the edge starting at that vertex; new edges get the label p.
    """
    c = 0.5 * (p @ p)
    out = []
    for i, (cur, label) in enumerate(poly):
        nxt = poly[(i + 1) % len(poly)][0]
        fc, fn = cur @ p - c, nxt @ p - c
        if fc <= 0:
            out.append((cur, label))
            if fn > 0:
                out.append((cur + (nxt - cur) * fc / (fc - fn), p))
        elif fn <= 0:
            out.append((cur + (nxt - cur) * fc / (fc - fn), label))
    return out


@dataclass(frozen=True)
class VoronoiCell:
    """Voronoi cell of a lattice point: vertices (ccw) and the neighbour of each edge.

    Edge k joins ``vertices[k]`` to ``vertices[k+1]`` and lies on the bisector of
    the origin and ``neighbours[k]``; on it l(η) = |p|/(2 cos(η − η_p)) as in
    (3.51)–(3.54).
    """

    vertices: np.ndarray
    neighbours: np.ndarray

    @property
    def area(self) -> float:
        """Shoelace area; equals the unit-cell area A* of (3.47)."""
        x, y = self.vertices.T
        return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    @property
    def vertex_radius(self) -> float:
        """max l(η) of (3.60): the distance to the farthest vertex."""
        return float(np.max(np.hypot(*self.vertices.T)))

    def distance_to_boundary(self, eta: np.ndarray) -> np.ndarray:
        """l(η): distance from the centre to the cell boundary along direction η."""
        eta = np.asarray(eta, float)
        d = np.stack([np.cos(eta), np.sin(eta)], axis=-1)
        proj = d @ self.neighbours.T
        half = 0.5 * np.sum(self.neighbours**2, axis=1)
        with np.errstate(divide="ignore"):
            cand = np.where(proj > _TOL, half / np.where(proj > _TOL, proj, 1.0), np.inf)
        return cand.min(axis=-1)


@dataclass(frozen=True)
class BumpLattice:
    """Lattice of bump centres in units of d, with ``a`` along t."""

    a: np.ndarray
    b: np.ndarray

    @classmethod
    def from_spacings(cls, spacing_t: float, spacing_alpha: float, angle_rad: float) -> "BumpLattice":
        """Lattice of Fig 3.3 from Δ_t, Δ_α and α."""
        a = np.array([1.0 + spacing_t, 0.0])
        b = (1.0 + spacing_alpha) * np.array([np.cos(angle_rad), np.sin(angle_rad)])
        return cls(a, b)

    @property
    def cell_area(self) -> float:
        """|a × b|: flat area per bump, A* of (3.47)."""
        return abs(float(self.a[0] * self.b[1] - self.a[1] * self.b[0]))

    @property
    def is_degenerate(self) -> bool:
        """True when the bumps merge into ridges (zero cell area)."""
        return self.cell_area < 1e-12

    def voronoi_cell(self) -> VoronoiCell:
        """Nearest-neighbour construction of the cell of the bump at the origin."""
        if self.is_degenerate:
            raise InputError(f"degenerate lattice: cell area |a × b| = {self.cell_area:.3g} is below 1e-12 (the "
                             "bumps merge into ridges), so there is no bounded Voronoi cell")
        u, v = gauss_reduce(self.a, self.b)
        big = 4.0 * (np.linalg.norm(u) + np.linalg.norm(v))
        poly = [(big * np.array(c, float), None) for c in ([1, 1], [-1, 1], [-1, -1], [1, -1])]
        pts = [i * u + j * v for i in range(-2, 3) for j in range(-2, 3) if (i, j) != (0, 0)]
        for p in sorted(pts, key=lambda p: p @ p):
            poly = _clip(poly, p)
        tiny = 1e-12 * np.linalg.norm(v)
        # drop zero-length edges (a bisector through a vertex): the next edge keeps its label
        keep = [(x, lab) for k, (x, lab) in enumerate(poly)
                if np.linalg.norm(poly[(k + 1) % len(poly)][0] - x) > tiny]
        verts = np.array([x for x, _ in keep])
        neigh = [lab for _, lab in keep]
        if any(lab is None for lab in neigh):
            raise RuntimeError("Voronoi construction failed: an edge of the bounding box survived")
        return VoronoiCell(verts, np.array(neigh))


def no_touch_radius(size_ratio: float) -> float:
    """l_max of (3.59) in units of d: a flow particle centred farther out reaches the flat base."""
    return 0.5 * np.sqrt((1.0 + size_ratio) ** 2 - size_ratio**2)


def ridge_geometry(spacing_t: float, spacing_alpha: float, angle_rad: float) -> tuple[np.ndarray, float]:
    """Ridge direction (unit, in the t–τ plane) and perpendicular ridge spacing (units of d).

    Arises when Δ_α = −1 (ridges along the α direction, spaced (1+Δ_t) sin α),
    when Δ_t = −1 (ridges along t, spaced (1+Δ_α) sin α), or in the limit α → 0 with
    Δ_t = Δ_α (ridges along τ spaced 1+Δ_t, the "humps parallel to τ" of Section 5.2).
    """
    if spacing_alpha <= -1.0 + _TOL and spacing_t <= -1.0 + _TOL:
        raise ValueError("both spacings are -1: the bumps fill the plane; use kind 'flat'")
    if spacing_alpha <= -1.0 + _TOL or spacing_t <= -1.0 + _TOL:
        direction = np.array([np.cos(angle_rad), np.sin(angle_rad)]) if spacing_alpha <= -1.0 + _TOL \
            else np.array([1.0, 0.0])
        spacing = (1.0 + (spacing_t if spacing_alpha <= -1.0 + _TOL else spacing_alpha)) * np.sin(angle_rad)
        # α = 0: all ridges fall on one line, the gaps beside it are unbounded
        return direction, spacing if spacing > _TOL else np.inf
    if angle_rad < _TOL and abs(spacing_t - spacing_alpha) < _TOL:
        return np.array([0.0, 1.0]), 1.0 + spacing_t
    raise ValueError("lattice is not degenerate")
