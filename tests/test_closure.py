"""Isotropic JR85 closure against the printed Chapter 2 relations and Chapter 5 forms."""
from math import pi, sqrt

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.closures import tensor
from granmodel.closures.isotropic import IsotropicJR85
from granmodel.closures.radial import LunSavage

closure = IsotropicJR85(LunSavage(0.65))
nus = st.floats(1e-4, 0.64)
temps = st.floats(1e-3, 50.0)
es = st.floats(0.3, 0.999)


def printed_alpha(G, e):  # (2.35)
    return 1 + 3 * pi * (1 + e) * (2 * e - 1) / (2 * (49 - 33 * e)) * (1 + 5 / (3 * (1 + e) ** 2 * (2 * e - 1) * G)) \
        * (1 + 5 / (4 * (1 + e) * G))


def printed_beta(G, e):  # (2.36)
    return 1 + 27 * pi * (1 + e) * (2 * e - 1) / (8 * (49 - 33 * e)) * (1 + 5 / (3 * (1 + e) ** 2 * (2 * e - 1) * G)) \
        * (1 + 5 / (9 * (1 + e) * G))


def printed_M(G, e):  # (2.48)
    return 1 + 9 * pi * (1 + e) * (2 * e - 1) / (4 * (49 - 33 * e)) * (1 + 5 / (3 * (1 + e) ** 2 * (2 * e - 1) * G)) \
        * (1 + 5 / (6 * (1 + e) * G))


@given(G=st.floats(1e-3, 1e3), e=st.floats(0.55, 1.0))
def test_flux_coefficients_are_the_printed_2_35_2_36_2_48(G, e):
    """granmodel's α, β, M (written without dividing by 2e − 1) equal the printed (2.35), (2.36), (2.48)."""
    assert tensor.alpha_coefficient(G, e) == pytest.approx(printed_alpha(G, e), rel=1e-12)
    assert tensor.beta_coefficient(G, e) == pytest.approx(printed_beta(G, e), rel=1e-12)
    assert tensor.M_coefficient(G, e) == pytest.approx(printed_M(G, e), rel=1e-12)


@given(nu=nus, T=temps, e=st.floats(0.3, 1.0), grad=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_energy_flux_coefficient_is_trace_of_Q(nu, T, e, grad):
    """Contracting granmodel's Q_ijk (2.34) over j = k at K̂ = 0 gives −μ(3α + 2β)∂T/∂x_i, and (2.47)
    says 5μM: the code's conductivity, its Q and its M must agree (3α + 2β = 5M)."""
    G, gradT = float(closure.radial.G(nu)), np.array(grad)
    mu = 4 * (1 + e) * nu * G * sqrt(T) / (5 * sqrt(pi))
    a, b = tensor.alpha_coefficient(G, e), tensor.beta_coefficient(G, e)
    assert 3 * a + 2 * b == pytest.approx(5 * tensor.M_coefficient(G, e), rel=1e-12)
    Q = tensor.flux_of_second_moment(nu, G, T, gradT, np.zeros((3, 3, 3)), e, a, b)
    np.testing.assert_allclose(np.einsum("ikk->i", Q), -5 * mu * tensor.M_coefficient(G, e) * gradT,
                               rtol=1e-10, atol=1e-12 * mu * (1 + np.abs(gradT).max()))
    assert tensor.isotropic_conductivity(nu, G, T, e) == pytest.approx(5 * mu * tensor.M_coefficient(G, e), rel=1e-12)


@given(nu=nus)
def test_printed_chapter5_coefficients_are_the_e1_limits(nu):
    G = float(closure.radial.G(nu))
    assert closure.F(nu) == pytest.approx(1 + 1 / (2 * 2 * G))  # (2.31) at e = 1 → (5.3)
    assert closure.M(nu) == pytest.approx(printed_M(G, 1.0), rel=1e-12)  # (2.48) → (5.7)


@given(nu=nus, T=temps, e=es, dTdz=st.floats(-5, 5))
def test_chapter5_forms_5_2_5_5_5_6(nu, T, e, dTdz):
    w = sqrt(T)
    P = float(closure.pressure(nu, T, e))
    G, F, M = float(closure.radial.G(nu)), float(closure.F(nu)), float(closure.M(nu))
    assert P == pytest.approx(4 * nu * G * F * T, rel=1e-12)  # (5.2), reconstructed
    assert float(closure.dissipation(nu, T, e)) == pytest.approx(-12 * (1 - e) * w * P / (sqrt(pi) * F), rel=1e-12)
    dwdz = dTdz / (2 * w)
    q = -float(closure.conductivity(nu, T, e)) * dTdz
    assert q == pytest.approx(-4 * M * P / (sqrt(pi) * F) * dwdz, rel=1e-10, abs=1e-300)  # (5.6)


@given(nu=nus, T=temps)
def test_closure_is_the_e1_limit_of_the_general_chapter2_relations(nu, T):
    """(2.30) with D = K̂ = 0 and (2.45)–(2.49) at e → 1 (keeping 1 − e only in Γ_ii)."""
    e = 1.0
    G = float(closure.radial.G(nu))
    F = 1 + 1 / (2 * (1 + e) * G)
    mu = 4 * (1 + e) * nu * G * sqrt(T) / (5 * sqrt(pi))
    assert float(closure.pressure(nu, T, 0.9)) == pytest.approx(2 * (1 + e) * nu * G * F * T, rel=1e-12)
    assert float(closure.conductivity(nu, T, 0.9)) == pytest.approx(5 * mu * printed_M(G, e), rel=1e-12)
    e_diss = 0.8
    assert float(closure.dissipation(nu, T, e_diss)) == pytest.approx(-30 * (1 - e_diss) * mu * T, rel=1e-12)


def test_conductivity_is_regular_in_the_dilute_limit():
    k = [float(closure.conductivity(nu, 1.0, 0.9)) for nu in (1e-8, 1e-6, 1e-4)]
    assert k[0] == pytest.approx(225 * sqrt(pi) / 576, rel=1e-6)
    assert np.all(np.isfinite(k))


@given(nu=st.floats(1e-3, 0.6))
def test_radial_distribution_derivative_matches_finite_differences(nu):
    x = ca.SX.sym("x")
    dG = ca.Function("dG", [x], [ca.jacobian(closure.radial.G(x), x)])
    h = 1e-6 * nu
    fd = (float(closure.radial.G(nu + h)) - float(closure.radial.G(nu - h))) / (2 * h)
    assert float(dG(nu)) == pytest.approx(fd, rel=1e-6)


def test_packing_limit_is_validated():
    with pytest.raises(ValueError, match="packing_limit"):
        LunSavage(1.2)
