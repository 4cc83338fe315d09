"""Homogeneous shear (Section 2.5) from the tensor relations vs printed (2.62)–(2.79)."""
from math import pi, sqrt

import numpy as np
import pytest

from granmodel.closures.radial import LunSavage
from granmodel.homogeneous.shear import series_coefficients, series_state, shear_curve, solve_shear

radial = LunSavage()
SQ = sqrt(pi)


def printed_residuals(s, G):
    """(2.62)–(2.65) as printed, LHS − RHS."""
    R, k, xi, eta, e = s.R, s.k12, s.xi, s.eta, s.e
    F, H = 1 + 1 / (2 * (1 + e) * G), 0.4 * (1 + 5 / (4 * (1 + e) * G))
    return np.array([
        -4 * R**2 + 10 * SQ * H * k * R - 3 * (1 - e) * (-20 - R**2 + 2 * SQ * k * R - 2 * (3 * xi**2 + eta**2 + k**2)),
        -35 * SQ * R * eta / G + 70 * SQ * (1 + e) * (F + H * xi) * R
        - 6 * (1 + e) * (7 * SQ * (2 - e) * R - 28 * (3 - e) * k + 2 * SQ * (5 - 2 * e) * R * xi
                         - 8 * (3 - e) * k * xi),
        -14 * R**2 + 35 * SQ * H * k * R
        - (-252 * (3 - e) * xi - 6 * (2 - e) * R**2 + 6 * SQ * (5 - 2 * e) * k * R
           + 12 * (3 - e) * (3 * xi**2 - eta**2 - 2 * k**2)),
        35 * SQ * k * R / G + 24 * (1 + e) * (3 - e) * (7 + 2 * xi) * eta,
    ])


@pytest.mark.parametrize("nu", [0.1, 0.3, 0.5])
@pytest.mark.parametrize("e", [0.95, 0.6])
def test_exact_solution_satisfies_printed_2_62_2_63_2_65_but_not_2_64(nu, e):
    s = solve_shear(nu, e)
    assert s.converged and s.residual < 1e-12
    r = printed_residuals(s, float(radial.G(nu)))
    np.testing.assert_allclose(r[[0, 1, 3]], 0.0, atol=1e-9)
    # (2.64) prints −2k12² in the last bracket; b̂11 + b̂22 = −b̂33 weighs η² and k12² equally (−k12²)
    assert r[2] == pytest.approx(12 * (3 - e) * s.k12**2, rel=1e-9)


def test_shear_correlation_is_negative_and_printed_2_72_has_the_wrong_sign():
    G = float(radial.G(0.3))
    c = series_coefficients(G)
    F0 = 1 + 1 / (4 * G)
    assert c["k121"] < 0  # K_12 < 0 under u1 = u' x2, as −p12 > 0 requires
    assert c["k121"] == pytest.approx(+SQ / 8 * (1 - 5 * F0 / 3) * c["R1"], rel=1e-12)  # (2.63) at O(ε)
    assert c["R1"] == pytest.approx(sqrt(15) / sqrt(1 + pi / 12 * (1 + 5 / (8 * G)) ** 2), rel=1e-12)  # (2.73)


@pytest.mark.parametrize("nu", [0.1, 0.3, 0.5])
def test_series_coefficients_against_printed_2_74_to_2_79(nu):
    G = float(radial.G(nu))
    c = series_coefficients(G)
    R1, k1, xi2, eta2 = c["R1"], c["k121"], c["xi2"], c["eta2"]
    F0, H0 = 1 + 1 / (4 * G), 0.4 * (1 + 5 / (8 * G))
    assert eta2 == pytest.approx(-5 * SQ / (96 * G) * k1 * R1, rel=1e-10)  # (2.75)
    # (2.74) with the −k1²/21 that the corrected (2.64) gives (printed: −2k1²/21)
    assert xi2 == pytest.approx(R1**2 / 63 + SQ / 504 * (18 - 35 * H0) * k1 * R1 - k1**2 / 21, rel=1e-10)
    A = np.array([[2 * (5 * SQ * H0 * k1 - 4 * R1), 10 * SQ * H0 * R1], [28 * SQ * (5 * F0 - 3), 672]])
    b = np.array([-3 * R1**2 + SQ * (6 - 5 / (4 * G)) * k1 * R1 - 6 * k1**2,
                  SQ * (42 + 70 * F0 - 35 / (2 * G) + 4 * (18 - 35 * H0) * xi2 + 35 / G * eta2) * R1 - 192 * k1 * xi2])
    R3, k3 = np.linalg.solve(A, b)  # (2.76)–(2.77)
    assert c["R3"] == pytest.approx(R3, rel=1e-9) and c["k123"] == pytest.approx(k3, rel=1e-9)
    eta4 = -5 * SQ / (96 * G) * (k1 * R3 + k3 * R1) - 2 / 7 * xi2 * eta2  # (2.79)
    assert c["eta4"] == pytest.approx(eta4, rel=1e-9)


def test_series_error_shrinks_at_the_truncation_rate():
    """Truncation after ε³ (R, k12) and ε⁴ (ξ, η): errors O(ε⁵) and O(ε⁶)."""
    nu = 0.3
    G = float(radial.G(nu))
    c = series_coefficients(G)
    eps = np.array([0.2, 0.1, 0.05])
    err = []
    for x in eps:
        e = 1 - x**2
        s = solve_shear(nu, e)
        R, k, xi, eta = series_state(G, e, c)
        err.append([abs(s.R - R), abs(s.k12 - k), abs(s.xi - xi), abs(s.eta - eta)])
    rates = np.log(np.array(err[0]) / np.array(err[-1])) / np.log(eps[0] / eps[-1])
    assert rates[0] > 4.7 and rates[1] > 4.7  # measured ≈ 5
    assert rates[2] > 5.7 and rates[3] > 5.7  # measured ≈ 6


def test_section_2_5_qualitative_claims():
    nus = np.linspace(0.02, 0.62, 31)
    curves = {e: shear_curve(e, nus) for e in (0.95, 0.8, 0.6, 0.4)}
    for e, states in curves.items():
        assert all(s.converged for s in states)
        R = np.array([s.R for s in states])
        assert np.all(np.diff(R) > 0)  # R grows with ν
        p = [s.pressures(float(radial.G(s.nu))) for s in states]
        r12 = np.array([q["p11"] / q["p22"] for q in p])
        r32 = np.array([q["p33"] / q["p22"] for q in p])
        assert abs(r12[-1] - 1) < 0.01 < r12[0] - 1  # p11/p22 → 1 at high ν
        cross = nus[np.nonzero(np.diff(np.sign(r32 - 1)))[0]]
        assert len(cross) == 1 and 0.15 < cross[0] < 0.33  # p33/p22 crosses 1 near ν ≈ 0.25
    for i in range(len(nus)):  # R grows with inelasticity
        assert curves[0.95][i].R < curves[0.8][i].R < curves[0.6][i].R < curves[0.4][i].R


def test_elastic_shear_is_rejected():
    with pytest.raises(ValueError, match="e < 1"):
        solve_shear(0.3, 1.0)


def test_particles_model_is_accepted():
    from granmodel.parameters.particles import Particles

    assert solve_shear(0.3, Particles(restitution=0.8)).R == pytest.approx(solve_shear(0.3, 0.8).R)
