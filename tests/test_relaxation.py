"""Relaxation (Section 2.4): derived right-hand sides vs printed (2.50)–(2.56); conservation; closed forms."""
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.homogeneous.relaxation import closed_form, relax, rhs


def printed_rhs(y, e):
    """(2.50)–(2.56) as printed."""
    t, a, b, c12, c13, c23 = y
    d = -a - b
    sq = a * a + b * b + d * d + 2 * (c12**2 + c13**2 + c23**2)
    k = -24 * (1 + e) * (3 - e) * t**1.5 / 5
    return np.array([
        -8 * (1 - e**2) * (1 + sq / (20 * t**2)) * t**1.5,
        k * (a / t + (2 * a * a - b * b - d * d + c12**2 + c13**2 - 2 * c23**2) / (21 * t**2)),
        k * (b / t + (2 * b * b - d * d - a * a + c12**2 + c23**2 - 2 * c13**2) / (21 * t**2)),
        k * (c12 / t + (a * c12 + c12 * b + c13 * c23) / (7 * t**2)),
        k * (c13 / t + (a * c13 + c12 * c23 + c13 * d) / (7 * t**2)),
        k * (c23 / t + (c12 * c13 + b * c23 + c23 * d) / (7 * t**2)),
    ])


@given(st.floats(0.2, 3.0), st.lists(st.floats(-0.3, 0.3), min_size=5, max_size=5), st.floats(0.0, 1.0))
def test_derived_rhs_equals_printed_2_50_to_2_56(t, k, e):
    y = np.array([t] + [x * t for x in k])
    np.testing.assert_allclose(rhs(0.0, y, e), printed_rhs(y, e), rtol=1e-11, atol=1e-12)


def test_elastic_temperature_is_conserved_and_trace_stays_zero():
    r = relax(1.0, np.diag([3.0, 0.0, 0.0]))
    np.testing.assert_allclose(r.tau, 1.0, atol=1e-12)
    np.testing.assert_allclose(np.trace(r.kappa, axis1=1, axis2=2) / 3, r.tau, atol=1e-12)
    assert abs(r.kappa[-1, 0, 0] - 1.0) < 1e-2  # equipartition reached


@pytest.mark.parametrize("e", [1.0, 0.8, 0.5, 0.0])
def test_diagonal_anisotropy_creates_no_off_diagonal_components(e):
    r = relax(e, np.diag([3.0, 0.0, 0.0]))
    assert np.abs(r.kappa[:, 0, 1]).max() == 0.0 and np.abs(r.kappa[:, 1, 2]).max() == 0.0


def test_off_diagonal_induces_diagonal_anisotropy_but_not_other_shears():
    k0 = np.eye(3) + np.array([[0, 1.0, 0], [1.0, 0, 0], [0, 0, 0]]) * 0.9
    r = relax(0.8, k0)
    assert np.abs(r.kappa[:, 0, 2]).max() == 0.0 and np.abs(r.kappa[:, 1, 2]).max() == 0.0
    kh33 = r.kappa[:, 2, 2] - r.tau
    assert np.abs(kh33).max() > 1e-3  # (2.53): κ̂33 driven by κ̂12²


@pytest.mark.parametrize("e", [1.0, 0.8, 0.5, 0.0])
def test_closed_forms_are_the_linearisation(e):
    """Small initial anisotropy ε: exact − closed form = O(ε²) for κ̂ and for τ."""
    errs = []
    for eps in (0.1, 0.05, 0.025):
        r = relax(e, np.eye(3) + eps * np.diag([2.0, -1.0, -1.0]))
        errs.append((np.abs(r.tau - r.tau_closed).max(), np.abs(r.kappa - r.kappa_closed).max()))
    errs = np.array(errs)
    assert np.all(np.log2(errs[:-1, 1] / errs[1:, 1]) > 1.8)  # κ̂: second order in ε
    if e < 1:
        assert np.all(np.log2(errs[:-1, 0] / errs[1:, 0]) > 1.8)
    else:
        assert errs[:, 0].max() < 1e-12  # elastic: τ ≡ 1 exactly


def test_closed_form_2_58_matches_linearised_ode():
    """d ln κ̂/ds = −(24(1+e)(3−e)/5) τ^{1/2} with τ from (2.57) gives exponent −6(3−e)/(5(1−e))."""
    e, s = 0.7, np.linspace(0, 0.2, 201)
    tau, kappa = closed_form(e, np.diag([3.0, 0, 0]), s)
    kh = kappa[:, 0, 0] - tau
    slope = np.gradient(np.log(kh), s)
    np.testing.assert_allclose(slope[5:-5], -24 * (1 + e) * (3 - e) / 5 * np.sqrt(tau[5:-5]), rtol=1e-4)


def test_invalid_initial_state_is_rejected():
    with pytest.raises(ValueError, match="τ\\(0\\) = tr/3 = 1"):
        relax(0.9, np.diag([1.0, 1.0, 2.0]))
    with pytest.raises(ValueError, match="positive semi-definite"):
        relax(0.9, np.array([[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]]))
