"""Mesh nodes of the models' coordinates (graded toward where the fields vary fastest)."""
from __future__ import annotations

import numpy as np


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
