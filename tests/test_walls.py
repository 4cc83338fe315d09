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


def _assert_rates_jacobian(st, x0, spec_of):
    """CasADi's Jacobian of the exact M, F, D in x = (slip (3), T, …) against central differences (step 1e-5) at
    x0; ``spec_of(x)``: the wall, which may depend on the further entries of x."""
    x = ca.SX.sym("x", len(x0))
    r = exact_transfer_rates(st.rule, 1.0, x[3], st.beta, x[0:3], E_W, spec=spec_of(x))
    out = ca.vertcat(r.M, ca.vec(r.F), ca.vec(r.D))
    f = ca.Function("f", [x], [out, ca.jacobian(out, x)])
    jac = np.asarray(f(x0)[1])
    h = 1e-5
    fd = np.column_stack([(np.asarray(f(x0 + h * e)[0]) - np.asarray(f(x0 - h * e)[0])).ravel() / (2 * h)
                          for e in np.eye(len(x0))])
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-7 * np.abs(jac).max())


@pytest.mark.parametrize("motion", ["gaussian", "harmonic"])
def test_exact_derivatives(motion):
    """CasADi's Jacobian of the exact M, F, D in the slip and T against central differences, and the
    slip Jacobian of :func:`tangential_momentum` against that of M."""
    st = _lattice_setup(nt=30.0)
    spec = WallSpec(motion, harmonic_orbit(st.beta), 16, orbit_rank(st.beta)) if motion == "harmonic" else WallSpec()
    _assert_rates_jacobian(st, np.array([-0.8, 0.3, 0.1, 2.2]), lambda x: spec)  # slip (3), T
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


# --- finite amplitude (boundary.amplitude 'leading', docs/walls.md §3) -------------------------------------------

KAPPA, LAMBDA = 0.4, -0.5  # ∂ln(νχ)/∂z, ∂ln T/∂z at the floor: the isotropic elliptical case's, rounded


def _orbit(nt, frequency=5.0):
    """(setup, (a, b, c, d)) of the DEM's floor for θ = 54.74°, ξ_nt at ``frequency`` (same β at every frequency)."""
    from granmodel.boundaries.options import displaced_orbit, harmonic_equivalent

    st = _lattice_setup(nt=nt)
    return st, displaced_orbit(harmonic_equivalent(st.problem, frequency))


def _leading(orbit, grads=(KAPPA, LAMBDA), phases=16, scale=1.0):
    a, b, c, d = orbit
    return WallSpec("harmonic", (a, b), phases, 2, displacement=(scale * c, scale * d), gradients=grads)


def _unfolded(orbit, phases=16):
    """The harmonic wall on the same P phases without the correction (no fold: the reference of _leading)."""
    a, b, c, d = orbit
    return WallSpec("harmonic", (a, b), phases, 2)


def test_amplitude_default_is_the_build_of_today():
    """amplitude 'none' (the default) adds no structure entry and no parameter: the build, hence every result,
    is the one without the option; the orbit is harmonic_orbit(β) as before."""
    from granmodel.boundaries import options

    base = _problem("exact", "harmonic", nt=90.0)
    assert base.boundary.amplitude == "none" and base.boundary.density_gradient is None
    s = dict(options.wall_structure(base))
    assert s == {"wall_rates": "exact", "wall_motion": "harmonic", "phase_points": 16, "orbit_rank": 2}
    assert options.wall_option_parameters(s) == [("orbit", 6)]
    vals = options.wall_option_values(ProblemSetup.from_problem(base), s)
    assert list(vals) == ["orbit"]
    np.testing.assert_array_equal(vals["orbit"], np.concatenate(harmonic_orbit(base.beta())))
    assert options.wall_structure(_problem("thesis")) == ()
    spec = options.wall_spec(s, {"orbit": ca.DM(vals["orbit"])})
    assert spec.displacement is None and spec.gradients is None
    # the rates of such a spec are those of a spec built without the new fields (same expression)
    st = _lattice_setup(nt=90.0)
    r1 = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, np.array([-0.5, 0.1, 0.0]), E_W, spec=spec))
    r2 = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, np.array([-0.5, 0.1, 0.0]), E_W,
                                  spec=WallSpec("harmonic", harmonic_orbit(st.beta), 16, 2)))
    for x, y in zip(r1, r2):
        np.testing.assert_array_equal(x, y)


def test_amplitude_orbit_sense_reverses_the_push():
    """ξ_nt = ±90°: same β, opposite orbits.  The leading correction to M_t (and F_nt) changes sign with the
    sense; the phase-averaged wall without it cannot tell them apart."""
    slip = np.zeros(3)
    out = {}
    for nt in (90.0, -90.0):
        st, orbit = _orbit(nt)
        ref = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, spec=_unfolded(orbit)))
        got = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, spec=_leading(orbit)))
        out[nt] = (ref, got)
    (r_p, g_p), (r_m, g_m) = out[90.0], out[-90.0]
    np.testing.assert_allclose(r_p[0], r_m[0], atol=1e-12)  # the harmonic wall: one answer for both senses
    dp, dm = g_p[0].ravel() - r_p[0].ravel(), g_m[0].ravel() - r_m[0].ravel()
    assert abs(dp[0]) > 1e-3 * abs(r_p[0].ravel()[2])  # a tangential push of a size that matters
    assert dp[0] == pytest.approx(-dm[0], rel=1e-9)  # opposite senses, opposite pushes
    assert dp[2] == pytest.approx(dm[2], rel=1e-9, abs=1e-12)  # the normal part does not see the sense
    # with κ > 0 (denser above) the push follows the orbit: +t for ξ_nt = +90° (the floor is up while moving +t)
    assert g_p[0].ravel()[0] > 0 > g_m[0].ravel()[0]


def test_amplitude_correction_linear_in_amplitude_at_fixed_beta():
    """Frequency f → 2f at the same β halves the displacement: the correction halves exactly (it is first order),
    so it vanishes as the amplitude → 0 at fixed β."""
    slip = np.array([-0.6, 0.05, 0.0])
    st, _ = _orbit(90.0)
    diffs, scale = [], 0.0
    for f in (5.0, 10.0, 20.0):
        _, orbit = _orbit(90.0, f)
        ref = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, spec=_unfolded(orbit)))
        got = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, spec=_leading(orbit)))
        diffs.append(np.concatenate([(g - r).ravel() for g, r in zip(got, ref)]))
        scale = max(scale, max(np.abs(r).max() for r in ref))
    assert np.abs(diffs[0]).max() > 1e-3 * scale
    tol = 1e-12 * scale  # round-off of the rates themselves (the differences cancel)
    np.testing.assert_allclose(diffs[0], 2.0 * diffs[1], rtol=0, atol=tol)
    np.testing.assert_allclose(diffs[1], 2.0 * diffs[2], rtol=0, atol=tol)


def test_amplitude_straight_line_orbit_has_no_leading_correction():
    """ξ_nt = 0: W(φ) = W(2π − φ) while X(2π − φ) = −X(φ), so every term linear in X averages to zero."""
    st, orbit = _orbit(0.0)
    slip = np.array([-0.9, 0.0, 0.0])
    ref = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, spec=_unfolded(orbit)))
    got = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, spec=_leading(orbit)))
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-12 * np.abs(r).max())


def _displaced_direct(rule, T0, Khat, slip, orbit, eps, grads, du=None, sigma=1.0, P=16):
    """Phase average of the exact rates with the mean fields taken at the displaced contact (no linearisation):
    at phase φ_p, ρχ(1 + κ ε X_n), K(1 + λ ε X_n), the contact's mean velocity shifted by ε X_n ∂u/∂z (put into
    the slip: for M only, which is what it is used for)."""
    a, b, c, d = orbit
    kap, lam = grads
    M, F, D = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))
    for p in range(P):
        ph = 2 * np.pi * p / P
        W, X = a * np.cos(ph) + b * np.sin(ph), eps * (c[2] * np.cos(ph) + d[2] * np.sin(ph))
        s = slip + W - (0.0 if du is None else X * du)
        Mp, Fp, Dp = _np(exact_transfer_rates(rule, 1.0 + kap * X, T0 * (1.0 + lam * X), np.zeros((3, 3)), s, E_W,
                                              None if Khat is None else (1.0 + lam * X) * Khat, du, sigma))
        Mp = Mp.ravel()
        M += Mp / P
        F += (Fp + 0.5 * (np.outer(Mp, W) + np.outer(W, Mp))) / P
        D += Dp / P
    return M, F, D


def test_amplitude_correction_is_the_derivative_of_the_displaced_rates():
    """The implemented correction against a central difference in the displacement of the rates evaluated
    directly at the displaced fields: (R(ε) − R(−ε))/(2ε) → ΔR as ε → 0, with error O(ε²) (halving ε quarters
    it); an anisotropic flow (K̂ ≠ 0) for M, F, D, and a velocity gradient at the contact for M."""
    st, orbit = _orbit(90.0)
    slip, Kh = np.array([-0.7, 0.15, 0.0]), 0.3 * _khat()
    ref = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, Kh, spec=_unfolded(orbit)))
    got = _np(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, Kh, spec=_leading(orbit)))
    dR = [g - r for g, r in zip(got, ref)]
    errs = []
    for eps in (0.02, 0.01):
        plus = _displaced_direct(st.rule, T, Kh, slip, orbit, eps, (KAPPA, LAMBDA))
        minus = _displaced_direct(st.rule, T, Kh, slip, orbit, -eps, (KAPPA, LAMBDA))
        fd = [(x - y).reshape(np.shape(g)) / (2 * eps) for x, y, g in zip(plus, minus, dR)]
        errs.append(max(np.abs(f - g).max() / np.abs(g).max() for f, g in zip(fd, dR)))
    assert errs[0] < 1e-3 and errs[0] / errs[1] == pytest.approx(4.0, rel=0.1)
    # the velocity gradient at the contact (κ = λ = 0 isolates it): M only
    du, sig = np.array([0.8, -0.3, 0.0]), 1.3
    spec0, spec1 = _unfolded(orbit), _leading(orbit, grads=(0.0, 0.0))
    dM = (np.asarray(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, None, du, sig, spec1).M, float)
          - np.asarray(exact_transfer_rates(st.rule, 1.0, T, st.beta, slip, E_W, None, du, sig, spec0).M, float))
    eps = 0.01
    fd = (_displaced_direct(st.rule, T, None, slip, orbit, eps, (0.0, 0.0), du, sig)[0]
          - _displaced_direct(st.rule, T, None, slip, orbit, -eps, (0.0, 0.0), du, sig)[0]) / (2 * eps)
    assert np.abs(dM).max() > 1e-4
    np.testing.assert_allclose(fd, dM.ravel(), rtol=0, atol=1e-5 * np.abs(dM).max())


def test_amplitude_derivatives():
    """CasADi's Jacobian of the corrected M, F, D in the slip, T and the gradients against central differences,
    and the closed-form slip Jacobian of :func:`tangential_momentum` (with the correction) against CasADi's."""
    st, orbit = _orbit(90.0)
    a, b, c, d = orbit
    _assert_rates_jacobian(st, np.array([-0.8, 0.3, 0.1, 2.2, KAPPA, LAMBDA]),  # slip (3), T, κ, λ; 6 phases: fast
                           lambda x: WallSpec("harmonic", (a, b), 6, 2, displacement=(c, d), gradients=(x[4], x[5])))
    u = ca.SX.sym("u", 2)
    Mt, J = tangential_momentum(st.rule, 2.2, st.beta, u, E_W, _leading(orbit, phases=6))
    g = ca.Function("g", [u], [J, ca.jacobian(Mt, u), Mt])
    Jn, Jad, Mv = (np.asarray(v) for v in g(np.array([0.8, -0.3])))
    np.testing.assert_allclose(Jn, Jad, rtol=1e-12, atol=1e-14)
    # and M_t is that of the full rates at the slip −u
    full = exact_transfer_rates(st.rule, 1.0, 2.2, st.beta, np.array([-0.8, 0.3, 0.0]), E_W,
                                spec=_leading(orbit, phases=6))
    np.testing.assert_allclose(Mv.ravel(), np.asarray(full.M, float).ravel()[0:2], rtol=1e-12, atol=1e-14)


def _amplitude_boundary(problem, **changes):
    b = problem.boundary.model_dump()
    b.update({"rates": "exact", "wall_motion": "harmonic", "amplitude": "leading", "density_gradient": KAPPA,
              "temperature_gradient": LAMBDA, **changes})
    return b


def test_amplitude_needs_a_harmonic_vibration():
    """The option needs the floor's displacement, which a statistical vibration (β only) does not define: an
    input error naming boundary.amplitude; the option's own fields are checked with their names too."""
    from pydantic import BaseModel, ValidationError

    from granmodel.boundaries.options import check_wall_option, harmonic_equivalent

    stat = _problem("thesis", nt=90.0)
    with pytest.raises((InputError, ValidationError), match="boundary.amplitude 'leading' needs the floor's "
                                                            "displacement.*statistical vibration"):
        stat.replace("boundary", _amplitude_boundary(stat))
    # a problem assembled without validation is refused by the models' check (an InputError)
    unchecked = BaseModel.model_copy(stat, update={"boundary": stat.boundary.model_copy(update=dict(
        rates="exact", wall_motion="harmonic", amplitude="leading", density_gradient=KAPPA,
        temperature_gradient=LAMBDA))})
    with pytest.raises(InputError, match="boundary.amplitude 'leading' needs a single-frequency harmonic vibration"):
        check_wall_option(unchecked)
    harm = harmonic_equivalent(stat, 5.0)
    ok = harm.replace("boundary", _amplitude_boundary(harm))
    check_wall_option(ok)
    assert ok.boundary.amplitude == "leading"
    with pytest.raises((InputError, ValidationError), match="boundary.temperature_gradient"):
        harm.replace("boundary", _amplitude_boundary(harm, temperature_gradient=None))
    with pytest.raises((InputError, ValidationError), match="needs wall_motion 'harmonic'"):
        harm.replace("boundary", _amplitude_boundary(harm, wall_motion="gaussian"))
    with pytest.raises((InputError, ValidationError), match="boundary.density_gradient is used only with"):
        harm.replace("boundary.density_gradient", 0.3)
    with pytest.raises((InputError, ValidationError), match="multiplier"):
        ok.replace("vibration.multiplier_t", 2)


@pytest.mark.slow
@pytest.mark.parametrize("closure", ["isotropic", "anisotropic"])
def test_amplitude_through_the_models_follows_the_orbit(closure):
    """Elliptical orbit, both models: the mass flow follows the orbit's sense (+ for ξ_nt = +90°) and reverses
    with it (the harmonic wall alone gives zero, test_walls' section 2); the isotropic slip solves M_t = 0 to
    round-off, the anisotropic base residuals vanish (~1 min each: one harmonic build)."""
    from granmodel.boundaries.options import harmonic_equivalent

    flows = {}
    for nt in (90.0, -90.0):
        harm = harmonic_equivalent(_problem("thesis", nt=nt, closure=closure), 5.0)
        sol = granmodel.solve(harm.replace("boundary", _amplitude_boundary(harm)))
        assert sol.converged and not sol.flags, sol.solver.message
        res = sol.solver.boundary_residuals
        if closure == "isotropic":
            assert max(res["slip_t"], res["slip_tau"]) < 1e-13
        else:
            assert all(abs(v) < 1e-8 for v in res.values())
        flows[nt] = sol.summary["mass_flow_t"]
    assert flows[90.0] > 0.05
    assert flows[-90.0] == pytest.approx(-flows[90.0], rel=1e-6)
