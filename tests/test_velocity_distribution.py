"""Marginal distributions (2.85)–(2.90): moments and the printed forms."""
from math import pi, sqrt

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.closures import tensor
from granmodel.closures.velocity_distribution import marginal_distribution


@given(st.floats(0.2, 3.0), st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-0.5, 0.5),
       st.floats(0.05, 5.0), st.floats(0.55, 1.0), st.integers(0, 2))
def test_moments_and_printed_2_88(T, a, b, g, G, e, i):
    Khat = T * np.diag([a, b, -a - b])
    gradT = np.zeros(3)
    gradT[i] = g
    C = np.linspace(-12, 12, 4001) * sqrt(T)
    P = marginal_distribution(C, i, T, Khat, gradT, G, e)
    assert np.trapezoid(P, C) == pytest.approx(1.0, abs=1e-10)
    assert np.trapezoid(C * P, C) == pytest.approx(0.0, abs=1e-9)
    assert np.trapezoid(C**2 * P, C) == pytest.approx(T + Khat[i, i], rel=1e-8)
    K3 = tensor.third_moment(G, T, gradT, e)[i, i, i]
    assert np.trapezoid(C**3 * P, C) == pytest.approx(K3, abs=1e-8 * (1 + abs(K3)))
    others = [k for k in range(3) if k != i]
    printed = np.exp(-C**2 / (2 * T)) / np.sqrt(2 * pi * T) * (
        1 + C**2 / T * Khat[i, i] / (2 * T)
        + Khat[others[0], others[0]] / (2 * T) + Khat[others[1], others[1]] / (2 * T)
        + 3 * sqrt(pi) * (1 + e) * (2 * e - 1) / (4 * (49 - 33 * e)) * (1 + 5 / (3 * (1 + e) ** 2 * (2 * e - 1) * G))
        * g / T * (3 - C**2 / T) * C / sqrt(T))
    if abs(2 * e - 1) > 1e-3:
        np.testing.assert_allclose(P, printed, atol=1e-12)
