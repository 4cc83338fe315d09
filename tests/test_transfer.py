"""Transfer rates (3.29)–(3.37): symmetry, flat-wall limit, dissipation sign, base energy condition."""
from math import pi, sqrt

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.boundaries.transfer import transfer_rates
from granmodel.geometry.lattice import BumpLattice
from granmodel.geometry.quadrature import flat_rule, lattice_rule

SQUARE = lattice_rule(BumpLattice.from_spacings(0.22, 0.22, np.pi / 2), 1.0)


@st.composite
def psd(draw, scale=5.0):
    a = np.array(draw(st.lists(st.floats(-1, 1), min_size=9, max_size=9))).reshape(3, 3)
    return scale * a @ a.T


def rates(rule, beta, T=2.0, slip=(0.0, 0.0, 0.0), e_w=0.9):
    r = transfer_rates(rule, 1.0, T, beta, np.array(slip), e_w)
    return np.asarray(r.M).ravel(), np.asarray(r.F), np.asarray(r.D)


@given(beta=psd(), T=st.floats(0.01, 10), e_w=st.floats(0.1, 1.0))
def test_F_and_D_are_symmetric_and_traces_follow_3_33_3_34(beta, T, e_w):
    M, F, D = rates(SQUARE, beta, T, e_w=e_w)
    np.testing.assert_allclose(F, F.T, atol=1e-12)
    np.testing.assert_allclose(D, D.T, atol=1e-12)
    K, W = SQUARE.directions, SQUARE.weights
    s = np.sqrt(T + np.einsum("qi,ij,qj->q", K, beta, K))
    scale = float(W @ s**3)  # −(1+e_w)s³ + 2s·s² cancels to (1−e_w)s³: round-off relative to s³
    assert np.trace(D) == pytest.approx((1 + e_w) * (1 - e_w) / sqrt(2 * pi) * scale, rel=1e-10, abs=1e-13 * scale)


@given(beta=psd(), slip=st.tuples(st.floats(-1, 1), st.floats(-1, 1)))
def test_flat_wall_transmits_no_tangential_momentum(beta, slip):
    M, _, _ = rates(flat_rule(), beta, slip=(slip[0], slip[1], 0.0))
    assert M[0] == 0.0 and M[1] == 0.0
    assert M[2] == pytest.approx((1 + 0.9) / 2 * (2.0 + beta[2, 2]))  # (1+e_w) ρ (T + B_nn)/2


@given(T=st.floats(0.01, 10), e_w=st.floats(0.1, 0.999))
def test_still_inelastic_wall_only_removes_energy(T, e_w):
    M, F, D = rates(SQUARE, np.zeros((3, 3)), T, e_w=e_w)
    assert np.all(F == 0.0)
    assert np.trace(D) > 0.0


def test_still_elastic_wall_neither_supplies_nor_removes_energy():
    _, F, D = rates(SQUARE, np.zeros((3, 3)), 1.3, e_w=1.0)
    assert np.trace(F) == 0.0 and np.trace(D) == pytest.approx(0.0, abs=1e-14)


@given(beta=psd())
def test_reflection_t_to_minus_t_of_a_square_array(beta):
    """Mirroring t → −t maps the array onto itself: β → SβS gives M → SM, F → SFS."""
    S = np.diag([-1.0, 1.0, 1.0])
    M1, F1, D1 = rates(SQUARE, beta)
    M2, F2, D2 = rates(SQUARE, S @ beta @ S)
    np.testing.assert_allclose(M2, S @ M1, atol=1e-9)
    np.testing.assert_allclose(F2, S @ F1 @ S, atol=1e-9)
    np.testing.assert_allclose(D2, S @ D1 @ S, atol=1e-9)


def test_base_energy_condition_versus_printed_5_14():
    """Derived ½q(0) = F_ii − D_ii (3.3) with νχ from M_n = m_t, against printed (5.14).

    The printed form uses q instead of ½q and d instead of (1 − e_w) d; it would give a
    different (here much smaller) base flux.  Recorded in docs/reconstructions.md.
    """
    beta = np.diag([0.0, 0.0, 12.0])
    T, m_t, e_w = 4.0, 5.0, 0.9
    M, F, D = rates(SQUARE, beta, T, e_w=e_w)
    nu_chi = m_t / M[2]
    q_derived = 2 * nu_chi * (np.trace(F) - np.trace(D))
    K, W = SQUARE.directions, SQUARE.weights
    c = np.einsum("qi,ij,qj->q", K, beta, K)
    s = np.sqrt(T + c)
    f, d = 2 * W @ (s * c), W @ s**3
    Bn = W @ (K[:, 2] * sqrt(pi) / 2 * (T + c))
    assert q_derived == pytest.approx(sqrt(2) * m_t * (f - (1 - e_w) * d) / Bn, rel=1e-12)
    q_printed = m_t * (f - d) / (sqrt(2) * Bn)  # (5.14) with χ from (5.13), as printed
    assert q_printed < 0.25 * q_derived
