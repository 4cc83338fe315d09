"""Tensor constitutive core (Chapter 2): symmetries, traces, frame indifference, limits, printed forms."""
from math import pi, sqrt

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.closures import tensor
from granmodel.closures.anisotropic import AnisotropicKhat, DenseLimit
from granmodel.closures.isotropic import IsotropicJR85
from granmodel.closures.radial import LunSavage
from granmodel.testing import strategies as gst

floats = st.floats(-1.0, 1.0)
radial = LunSavage(0.65)
rotations = gst.rotations


@st.composite
def states(draw):
    """local_states() with G = G(ν) inserted, in the argument order of the tensor core."""
    nu, T, Khat, L, gradT, gradKhat, e = draw(gst.local_states())
    return nu, radial.G(nu), T, Khat, L, gradT, gradKhat, e


def all_parts(s):
    nu, G, T, Khat, L, gradT, gradKhat, e = s
    D = tensor._sym(L)
    return {
        "P": tensor.pressure_tensor(nu, G, T, Khat, D, e),
        "gamma": tensor.gamma_source(nu, G, T, Khat, D, e),
        "Gamma": tensor.source_of_second_moment(nu, G, T, Khat, L, e),
        "Q": tensor.flux_of_second_moment(nu, G, T, gradT, gradKhat, e,
                                          tensor.alpha_coefficient(G, e), tensor.beta_coefficient(G, e)),
        "K3": tensor.third_moment(G, T, gradT, e),
    }


@given(states())
def test_symmetries_and_traces(s):
    out = all_parts(s)
    for key in ("P", "gamma", "Gamma"):
        np.testing.assert_allclose(out[key], out[key].T, atol=1e-12)
    np.testing.assert_allclose(out["Q"], out["Q"].transpose(0, 2, 1), atol=1e-12)  # Q_ijk = Q_ikj
    K3 = out["K3"]
    for perm in [(1, 0, 2), (0, 2, 1), (2, 1, 0)]:
        np.testing.assert_allclose(K3, K3.transpose(perm), atol=1e-12)  # fully symmetric
    nu, G, T, Khat, L, gradT, gradKhat, e = s
    D = tensor._sym(L)
    # traces: K̂ (traceless) and the deviatoric rate do not enter the mean pressure, only the bulk term
    scale = float(np.abs(out["P"]).max())
    bulk = 4 * (1 + e) * nu * G * sqrt(T) * np.trace(D) / sqrt(pi)
    assert np.trace(out["P"]) == pytest.approx(3 * tensor.isotropic_pressure(nu, G, T, e) - bulk,
                                               rel=1e-12, abs=1e-12 * scale)
    # elastic collisions conserve energy in any state: tr Γ = 0 at e = 1 (γ_ii ∝ 1 − e, the spin is traceless)
    elastic = tensor.source_of_second_moment(nu, G, T, Khat, L, 1.0)
    assert abs(np.trace(elastic)) <= 1e-12 * float(np.abs(elastic).max())


@given(states(), rotations())
def test_frame_indifference(s, R):
    nu, G, T, Khat, L, gradT, gradKhat, e = s
    rotated = (nu, G, T, R @ Khat @ R.T, R @ L @ R.T, R @ gradT,
               np.einsum("ia,jb,kc,abc->ijk", R, R, R, gradKhat), e)
    a, b = all_parts(s), all_parts(rotated)
    for key in ("P", "gamma", "Gamma"):
        np.testing.assert_allclose(b[key], R @ a[key] @ R.T, atol=1e-9)
    for key in ("Q", "K3"):
        np.testing.assert_allclose(b[key], np.einsum("ia,jb,kc,abc->ijk", R, R, R, a[key]), atol=1e-9)


@given(st.floats(0.01, 0.6), st.floats(0.1, 5.0), st.floats(0.3, 1.0),
       st.lists(floats, min_size=3, max_size=3))
def test_isotropic_limit(nu, T, e, grad):
    G, gradT, Z = radial.G(nu), np.array(grad), np.zeros((3, 3))
    P = tensor.pressure_tensor(nu, G, T, Z, Z, e)
    np.testing.assert_allclose(P, tensor.isotropic_pressure(nu, G, T, e) * np.eye(3), rtol=1e-12)
    assert P[0, 0] == pytest.approx(nu * T * (1 + 2 * (1 + e) * G), rel=1e-12)
    Q = tensor.flux_of_second_moment(nu, G, T, gradT, np.zeros((3, 3, 3)), e,
                                     tensor.alpha_coefficient(G, e), tensor.beta_coefficient(G, e))
    np.testing.assert_allclose(np.einsum("kii->k", Q), -tensor.isotropic_conductivity(nu, G, T, e) * gradT,
                               rtol=1e-10, atol=1e-14)
    gam = tensor.gamma_source(nu, G, T, Z, Z, e)
    np.testing.assert_allclose(gam, gam[0, 0] * np.eye(3), atol=1e-14)
    assert np.trace(gam) == pytest.approx((1 - e) * tensor.dissipation_per_inelasticity(nu, G, T, e),
                                          rel=1e-12, abs=1e-15)


@given(st.floats(0.01, 0.6), st.floats(0.1, 5.0))
def test_elastic_dissipation_vanishes_when_isotropic(nu, T):
    Z = np.zeros((3, 3))
    assert np.trace(tensor.gamma_source(nu, radial.G(nu), T, Z, Z, 1.0)) == 0.0


@given(st.floats(0.01, 0.6), st.floats(0.1, 5.0))
def test_isotropic_closure_consumes_the_core(nu, T):
    iso = IsotropicJR85(radial)
    G = radial.G(nu)
    assert iso.pressure(nu, T, 0.8) == pytest.approx(tensor.pressure_tensor(nu, G, T, np.zeros((3, 3)),
                                                                            np.zeros((3, 3)), 1.0)[2, 2])


@given(states())
def test_nearly_elastic_khat_balances_2_40(s):
    """(2.43) solves (2.40) with P from (2.41) and the linear part of Γ̂ (2.42)."""
    nu, G, T, _, L, _, _, e = s
    D = tensor._sym(L)
    Dh = tensor._dev(D)
    Khat = tensor.nearly_elastic_khat(G, T, D, e)
    p = 2 * (1 + e) * nu * G * tensor.F_coefficient(G, e) * T
    gamma_hat = 12 * (1 + e) * nu * G * T**1.5 / 5 * ((2 - e) / sqrt(T) * Dh - 2 * (3 - e) / (sqrt(pi) * T) * Khat)
    np.testing.assert_allclose(-2 * p * Dh + gamma_hat, 0.0, atol=1e-10)
    # (2.44)–(2.46): with that K̂ the deviatoric pressure is −2μE D̂
    mu, E = tensor.nearly_elastic_viscosity(nu, G, T, e)
    Ptr = tensor.pressure_tensor(nu, G, T, Khat, Dh, e)
    np.testing.assert_allclose(tensor._dev(Ptr), -2 * mu * E * Dh, rtol=1e-9, atol=1e-12)


def test_core_accepts_casadi_symbols():
    x = ca.SX.sym("x", 6)
    Khat = np.array([[x[0], x[3], 0], [x[3], x[1], 0], [0, 0, -x[0] - x[1]]], dtype=object)
    L = np.array([[0, x[2], 0], [0, 0, 0], [0, 0, 0]], dtype=object)
    T = x[4]
    G = radial.G(x[5])
    Gam = tensor.source_of_second_moment(x[5], G, T, Khat, L, 0.8)
    f = ca.Function("f", [x], [ca.vec(tensor.as_sx(Gam))])
    vals = np.array([0.1, -0.05, 0.3, 0.02, 1.2, 0.4])
    Kh = np.array([[0.1, 0.02, 0], [0.02, -0.05, 0], [0, 0, -0.05]])
    Ln = np.array([[0, 0.3, 0], [0, 0, 0], [0, 0, 0]])
    ref = tensor.source_of_second_moment(0.4, radial.G(0.4), 1.2, Kh, Ln, 0.8)
    np.testing.assert_allclose(np.asarray(f(vals)).reshape(3, 3), ref, rtol=1e-12)


@given(gst.local_states())
def test_dense_and_anisotropic_closures_differ_only_in_alpha_beta(s):
    nu, T, Khat, L, gradT, gradKhat, e = s
    a, d = AnisotropicKhat(radial), DenseLimit(radial)
    G, D = radial.G(nu), tensor._sym(L)
    Qa = a.flux_of_second_moment(nu, T, gradT, gradKhat, e)
    Qd = d.flux_of_second_moment(nu, T, gradT, gradKhat, e)
    alpha, beta = tensor.alpha_coefficient(G, e), tensor.beta_coefficient(G, e)
    np.testing.assert_allclose(Qa, tensor.flux_of_second_moment(nu, G, T, gradT, gradKhat, e, alpha, beta),
                               rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Qd, tensor.flux_of_second_moment(nu, G, T, gradT, gradKhat, e, 1.0, 1.0),
                               rtol=1e-12, atol=1e-14)
    # the same pressure (2.30) and source (2.37) in any state, not only the isotropic one
    for c in (a, d):
        np.testing.assert_allclose(c.pressure_tensor(nu, T, Khat, D, e), tensor.pressure_tensor(nu, G, T, Khat, D, e),
                                   rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(c.source_of_second_moment(nu, T, Khat, L, e),
                                   tensor.source_of_second_moment(nu, G, T, Khat, L, e), rtol=1e-12, atol=1e-14)
    # along a pure temperature gradient Q_nnn is in the ratio (α + 2β)/3
    gz = np.array([0.0, 0.0, 1.0])
    Qa = a.flux_of_second_moment(nu, T, gz, np.zeros((3, 3, 3)), e)
    Qd = d.flux_of_second_moment(nu, T, gz, np.zeros((3, 3, 3)), e)
    assert Qa[2, 2, 2] / Qd[2, 2, 2] == pytest.approx((alpha + 2 * beta) / 3, rel=1e-12)
