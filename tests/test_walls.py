"""Wall physics beyond the thesis (docs/walls.md): exact Gaussian wall rates and the harmonic wall.

* the exact rates reduce to the thesis's (3.29), (3.33), (3.34) at zero slip and agree with its M to
  first order in the slip, K̂ and the contact term (the remainder is second order);
* a Monte Carlo of wall collisions for an anisotropic flow (covariance T I + K̂) with slip and a velocity
  gradient at the contact checks M and the balance (3.2) of the exact rates;
* the harmonic wall is the phase average of the exact rates of a deterministic floor velocity (checked
  against a fine direct average, for a line and an ellipse) and tends to the Gaussian wall as the
  amplitude vanishes at fixed shape (difference O(amplitude⁴));
* CasADi derivatives of the exact rates are exact (against central differences);
* the option through the models: the isotropic slip solves M_t = M_τ = 0 to round-off; with no slip
  (θ = 0) the isotropic exact solution is the thesis's; invalid combinations are refused.
"""
from __future__ import annotations

from math import sqrt

import casadi as ca
import numpy as np
import pytest

import granmodel
from granmodel import Problem
from granmodel.boundaries.exact import WallSpec, exact_transfer_rates, harmonic_orbit, orbit_rank, tangential_momentum
from granmodel.boundaries.transfer import transfer_rates
from granmodel.errors import InputError, ModelMismatchError
from granmodel.geometry.quadrature import CollisionRule
from granmodel.models.base import ProblemSetup

E_W = 0.8
T = 1.7
ROOT_EXAMPLE = "examples/fig5_1.yaml"


def _lattice_setup(theta=54.74, nt=0.0):
    p = Problem.from_file(ROOT_EXAMPLE).replace("vibration.theta_deg", theta).replace("vibration.phase_nt_deg", nt)
    return ProblemSetup.from_problem(p)


def _np(r):
    return tuple(np.asarray(x, float) for x in (r.M, r.F, r.D))


def _khat():
    return np.array([[0.3, 0.1, -0.2], [0.1, -0.5, 0.15], [-0.2, 0.15, 0.2]])


def test_exact_equals_thesis_at_zero_slip():
    st = _lattice_setup()
    for a, b in zip(_np(exact_transfer_rates(st.rule, 1.0, T, st.beta, np.zeros(3), E_W)),
                    _np(transfer_rates(st.rule, 1.0, T, st.beta, np.zeros(3), E_W))):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


def test_exact_agrees_with_thesis_to_first_order():
    """M(ε v, ε K̂, ε ∂u/∂z): exact − thesis = O(ε²) (halving ε quarters it); F, D: the thesis's are the
    ε = 0 values, so their difference is O(ε) (halving ε halves it)."""
    st = _lattice_setup()
    v, du, Kh = np.array([0.4, -0.25, 0.0]), np.array([0.3, 0.2, 0.0]), _khat()
    diffs = []
    for eps in (0.02, 0.01):
        ex = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, eps * v, E_W, eps * Kh, eps * du, 1.3))
        th = _np(transfer_rates(st.rule, 1.0, T, st.beta, eps * v, E_W, eps * Kh, eps * du, 1.3))
        diffs.append([np.abs(a - b).max() for a, b in zip(ex, th)])
    (m1, f1, d1), (m2, f2, d2) = diffs
    assert m1 / m2 == pytest.approx(4.0, rel=0.05)
    assert f1 / f2 == pytest.approx(2.0, rel=0.05) and d1 / d2 == pytest.approx(2.0, rel=0.05)


def test_exact_anisotropic_montecarlo():
    """One direction, C ~ N(0, T I + K̂), wall Ψ ~ N(0, B), slip v and the mean velocity at the contact
    u + σ̄(k_3 − 1) ∂u/∂z (3.32): M and ½(M v + v M) + F − D against sampled collisions (3.16)."""
    k = np.array([0.45, -0.30, 0.84])
    k /= np.linalg.norm(k)
    B = np.array([[0.6, 0.0, 0.5], [0.0, 0.1, 0.0], [0.5, 0.0, 0.9]])
    Kh, v, du, sig = _khat(), np.array([0.9, -0.4, 0.2]), np.array([0.5, -0.3, 0.0]), 1.2
    K = T * np.eye(3) + Kh
    rng = np.random.default_rng(1515)
    n = 1_000_000
    C = rng.standard_normal((n, 3)) @ np.linalg.cholesky(K).T
    Psi = rng.standard_normal((n, 3)) @ np.linalg.cholesky(B).T
    delta = sig * (k[2] - 1.0) * du
    c_rel = delta + C  # c − u
    g = (v + Psi) - c_rel
    y = np.clip(g @ k, 0.0, None)
    cs = c_rel + (1 + E_W) * y[:, None] * k
    X = np.concatenate([(y * y)[:, None] * (1 + E_W) * k,
                        (0.5 * y[:, None, None] * (cs[:, :, None] * cs[:, None, :]
                                                   - c_rel[:, :, None] * c_rel[:, None, :])).reshape(n, 9)], axis=1)
    mean, se = X.mean(axis=0), X.std(axis=0) / sqrt(n)
    M, F, D = _np(exact_transfer_rates(CollisionRule(k[None, :], np.array([1.0])), 1.0, T, B, v, E_W, Kh, du, sig))
    M = M.ravel()
    bal = 0.5 * (np.outer(M, v) + np.outer(v, M)) + F - D
    code = np.concatenate([M, bal.ravel()])
    assert np.all(np.abs(mean - code) <= 5 * se + 1e-12), (mean - code) / se
    # the thesis's balance misses by many standard errors at this slip (the O(v) error of docs/reconstructions.md)
    Mt, Ft, Dt = _np(transfer_rates(CollisionRule(k[None, :], np.array([1.0])), 1.0, T, B, v, E_W, Kh, du, sig))
    Mt = Mt.ravel()
    bal_t = 0.5 * (np.outer(Mt, v) + np.outer(v, Mt)) + Ft - Dt
    assert np.max(np.abs(mean[3:] - bal_t.ravel()) / se[3:]) > 20


def _direct_phase_average(rule, T0, beta, slip, orbit, n=400):
    """Average of the exact rates at each phase of W(φ) = a cos φ + b sin φ (no Gaussian spread), F holding
    ⟨½(M Wᵀ + W Mᵀ)⟩ (the work of the moving floor), by an n-point rule evaluated phase by phase."""
    a, b = orbit
    M, F, D = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))
    for p in range(n):
        W = a * np.cos(2 * np.pi * p / n) + b * np.sin(2 * np.pi * p / n)
        Mp, Fp, Dp = _np(exact_transfer_rates(rule, 1.0, T0, np.zeros((3, 3)), slip + W, E_W))
        Mp = Mp.ravel()
        M += Mp / n
        F += (Fp + 0.5 * (np.outer(Mp, W) + np.outer(W, Mp))) / n
        D += Dp / n
    return M, F, D


@pytest.mark.parametrize("nt", [0.0, 90.0])
def test_harmonic_is_the_phase_average(nt):
    st = _lattice_setup(nt=nt)
    rank = orbit_rank(st.beta)
    assert rank == (1 if nt == 0.0 else 2)
    orbit = harmonic_orbit(st.beta)
    a, b = orbit
    np.testing.assert_allclose(0.5 * (np.outer(a, a) + np.outer(b, b)), st.beta, atol=1e-12)
    slip = np.array([-1.2, 0.1, 0.0])
    ref = _direct_phase_average(st.rule, 5.0, st.beta, slip, orbit)
    got = _np(exact_transfer_rates(st.rule, 1.0, 5.0, st.beta, slip, E_W,
                                   spec=WallSpec("harmonic", orbit, 24, rank)))
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g.ravel(), r.ravel(), rtol=0, atol=1e-9 * np.abs(r).max())


def test_harmonic_tends_to_gaussian_at_small_amplitude():
    """Same covariance, both walls: the difference is O(A⁴) (the fourth moments differ): halving the
    amplitude divides it by 16."""
    st = _lattice_setup(nt=60.0)
    slip = np.array([-0.7, 0.2, 0.0])
    diffs = []
    for scale in (0.2, 0.1):
        beta = scale**2 * st.beta
        g = _np(exact_transfer_rates(st.rule, 1.0, T, beta, slip, E_W))
        h = _np(exact_transfer_rates(st.rule, 1.0, T, beta, slip, E_W,
                                     spec=WallSpec("harmonic", harmonic_orbit(beta), 16, orbit_rank(beta))))
        diffs.append(max(np.abs(x - y).max() for x, y in zip(g, h)))
    assert diffs[0] / diffs[1] == pytest.approx(16.0, rel=0.05)


@pytest.mark.parametrize("motion", ["gaussian", "harmonic"])
def test_exact_derivatives(motion):
    """CasADi's Jacobian of the exact M, F, D in the slip and T against central differences, and the
    slip Jacobian of :func:`tangential_momentum` against that of M."""
    st = _lattice_setup(nt=30.0)
    spec = WallSpec(motion, harmonic_orbit(st.beta), 16, orbit_rank(st.beta)) if motion == "harmonic" else WallSpec()
    x = ca.SX.sym("x", 4)  # slip (3), T
    r = exact_transfer_rates(st.rule, 1.0, x[3], st.beta, x[0:3], E_W, spec=spec)
    out = ca.vertcat(r.M, ca.vec(r.F), ca.vec(r.D))
    f = ca.Function("f", [x], [out, ca.jacobian(out, x)])
    x0 = np.array([-0.8, 0.3, 0.1, 2.2])
    jac = np.asarray(f(x0)[1])
    h = 1e-5
    fd = np.column_stack([(np.asarray(f(x0 + h * e)[0]) - np.asarray(f(x0 - h * e)[0])).ravel() / (2 * h)
                          for e in np.eye(4)])
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-7 * np.abs(jac).max())
    u = ca.SX.sym("u", 2)
    Mt, J = tangential_momentum(st.rule, 2.2, st.beta, u, E_W, spec)
    g = ca.Function("g", [u], [J, ca.jacobian(Mt, u)])
    Jn, Jad = (np.asarray(v) for v in g(np.array([0.8, -0.3])))
    np.testing.assert_allclose(Jn, Jad, rtol=1e-12, atol=1e-14)


# --- through the models ---------------------------------------------------------------------------------

def _problem(rates, motion="gaussian", theta=54.74, nt=0.0, closure="isotropic"):
    p = Problem.from_file(ROOT_EXAMPLE).replace("vibration.theta_deg", theta).replace("vibration.phase_nt_deg", nt)
    p = p.model_copy(update={"closure": p.closure.model_copy(update={"name": closure})})
    return p.replace("boundary.rates", rates).replace("boundary.wall_motion", motion)


@pytest.mark.parametrize("motion", ["gaussian", "harmonic"])
def test_isotropic_exact_slip_is_shear_free(motion):
    thesis = granmodel.solve(_problem("thesis"))
    sol = granmodel.solve(_problem("exact", motion))
    assert sol.converged and not sol.flags
    res = sol.solver.boundary_residuals
    assert max(res["slip_t"], res["slip_tau"]) < 1e-13
    # the exact rates lower the driven floor temperature below the thesis's and raise the slip
    assert sol.summary["T_sqrt_base"] < 0.93 * thesis.summary["T_sqrt_base"]
    assert sol.summary["u_t"] > 1.05 * thesis.summary["u_t"]


def test_isotropic_exact_without_slip_is_the_thesis():
    """θ = 0: no slip, so the isotropic exact rates are the thesis's (to the solver's tolerance)."""
    a = granmodel.solve(_problem("thesis", theta=0.0))
    b = granmodel.solve(_problem("exact", theta=0.0))
    for key in ("T_sqrt_base", "beta", "nu_max"):
        assert b.summary[key] == pytest.approx(a.summary[key], rel=1e-9)


def test_anisotropic_exact_converges_and_conserves():
    sol = granmodel.solve(_problem("exact", closure="anisotropic"))
    assert sol.converged, sol.solver.message
    assert all(abs(v) < 1e-8 for v in sol.solver.boundary_residuals.values())
    assert sol.summary["mass_flow_t"] > 0


def test_invalid_wall_options():
    with pytest.raises((InputError, ValueError)):
        _problem("thesis", "harmonic")
    p = _problem("exact", "harmonic", nt=60.0)
    p = p.replace("vibration.phase_ntau_deg", 20.0).replace("vibration.phi_deg", 40.0)
    assert orbit_rank(p.beta()) == 2  # one frequency, any phases: an ellipse
    p = p.replace("vibration", {"kind": "tensor", "beta": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]})
    assert orbit_rank(p.beta()) == 3  # no single-frequency orbit
    with pytest.raises(ModelMismatchError, match="rank 3"):
        granmodel.solve(p)
