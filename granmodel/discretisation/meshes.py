"""Mesh nodes of the models' coordinates (graded toward where the fields vary fastest)."""
from __future__ import annotations

import math

import numpy as np

MESH_STEP = 8  # a mesh chosen from an error estimate has a multiple of this many intervals (few distinct builds)
AIM = 0.5  # a refinement is predicted to bring the estimate to this fraction of the target (a coarsening, with
#            the faster order, to the target itself: the two aims are the hysteresis between them)


def interval_index(mesh: np.ndarray, x):
    """The index i of the mesh interval [mesh[i], mesh[i+1]) holding x — the first interval below the mesh, the
    last at or beyond its end — for a number or an array (np.minimum/np.maximum: np.clip's wrapper costs ~10 µs a
    call on the evaluators' small arrays)."""
    i = np.searchsorted(mesh, x, side="right") - 1
    return np.minimum(np.maximum(i, 0), len(mesh) - 2)


def same_mesh(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two meshes are the same: one build's (read-only, shared) array, or equal node for node."""
    return a is b or np.array_equal(a, b)


def intervals_for(n_intervals: int, estimate: float, target: float, order: int) -> int:
    """The intervals at which the error estimate is predicted to be ``target``, from its value
    ``estimate`` on ``n_intervals`` and the estimate taken ∝ N^−order, rounded up to a multiple of MESH_STEP
    (docs/solver.md, "Mesh adaptation").  Only a choice: the estimate on the chosen mesh is computed and
    checked as on any other.  For degree-d Gauss–Legendre collocation the summary's quantities converge
    between O(N^−(d+1)) (the uniform order: heights by quadrature of the collocation polynomials) and
    O(N^−2d) (values at the mesh nodes): refining, :func:`refinement` takes the slower order (more intervals);
    coarsening, :func:`coarsening` the faster one (fewer removed)."""
    if not (estimate > 0.0 and math.isfinite(estimate)):
        return n_intervals
    n = n_intervals * (estimate / target) ** (1.0 / order)
    return int(MESH_STEP * math.ceil(n / MESH_STEP - 1e-9))


def refinement(n_intervals: int, estimate: float, target: float, degree: int) -> int:
    """The intervals to re-solve on after an estimate above the target (more than ``n_intervals``).  An
    unavailable estimate (infinite: the half-mesh solve did not converge) predicts nothing, so the mesh is
    doubled (to a multiple of MESH_STEP): one more interval a time took a deep bed whose half-mesh solve
    always failed through 224 builds and solves on its way to 256 intervals (94 s), doubling through three."""
    if not math.isfinite(estimate):
        return int(MESH_STEP * math.ceil(2 * n_intervals / MESH_STEP))
    return max(intervals_for(n_intervals, estimate, AIM * target, degree + 1), n_intervals + 1)


def coarsening(n_intervals: int, estimate: float, target: float, degree: int) -> int:
    """The intervals to start the next point of a sweep on after an estimate below the target (at most
    ``n_intervals``)."""
    return min(intervals_for(n_intervals, estimate, target, 2 * degree), n_intervals)


def mass_mesh(n_intervals: int, grading: float = 2.0) -> np.ndarray:
    """Nodes x = 1 − (1 − s)^g on [0, 1], s uniform: geometric-like refinement toward the free surface.

    The dense-to-dilute transition of a cold top occupies a mass fraction of order
    T_top ν_m / m_t, so the last intervals must be small (width N^(−g)).
    """
    s = np.linspace(0.0, 1.0, n_intervals + 1)
    return 1.0 - (1.0 - s) ** grading


def zeta_mesh(n_intervals: int, grading: float, zeta_top: float) -> np.ndarray:
    """Mesh in ζ = −ln(1 − x) in three parts (a quarter, a half, a quarter of the intervals):

    * x ∈ [0, 0.1], x = 0.1 s^{g+1}: the thin anisotropic layer at the floor (the "hooks");
    * x ∈ [0.1, 0.99], x = 0.1 + 0.89(1 − (1 − s)^g): the dense bed and its transition to the
      dilute top, refined upward as in the isotropic mass mesh;
    * ζ ∈ [ln 100, ζ_top] uniform: the dilute top, where the fields relax slowly in ζ.
    """
    n_a = max(n_intervals // 4, 1)
    n_c = max(n_intervals // 4, 1)
    n_b = n_intervals - n_a - n_c
    s_a, s_b = np.linspace(0.0, 1.0, n_a + 1), np.linspace(0.0, 1.0, n_b + 1)[1:]
    x = np.concatenate([0.1 * s_a ** (grading + 1.0), 0.1 + 0.89 * (1.0 - (1.0 - s_b) ** grading)])
    zeta = -np.log1p(-x)
    return np.concatenate([zeta, np.linspace(zeta[-1], zeta_top, n_c + 1)[1:]])
