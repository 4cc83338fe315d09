"""Marginal velocity distributions of the perturbed Maxwellian (2.24), Section 2.6.

Integrating (2.24) over the two other components (Gaussian moments ⟨C_j²⟩ = T) gives

    P(C_i) = (2πT)^{−1/2} e^{−C²/2T} [1 + K̂_ii (C² − T)/(2T²) + K_iii (C³ − 3TC)/(6T³)],

with K_iii from (2.33); terms with mixed indices integrate to zero.  Written out this
is (2.88)–(2.90); the tests compare with the printed forms.
"""
from __future__ import annotations

import numpy as np

from granmodel.closures import tensor


def marginal_distribution(C, direction: int, T: float, Khat: np.ndarray, gradT: np.ndarray, G: float, e: float):
    """P(C_direction) at local ν (through G), T, K̂ and ∇T (σ = 1 units; C in the same units as T^{1/2})."""
    C = np.asarray(C, float)
    i = int(direction)
    K3 = tensor.third_moment(G, T, np.asarray(gradT, float), e)[i, i, i]
    gauss = np.exp(-C**2 / (2.0 * T)) / np.sqrt(2.0 * np.pi * T)
    return gauss * (1.0 + Khat[i, i] * (C**2 - T) / (2.0 * T**2) + K3 * (C**3 - 3.0 * T * C) / (6.0 * T**3))
