"""Physics anchors: closed forms, identities, limits and printed relations that pin the physics.

Written against the survivors of the mutation benchmark (benchmarks/mutations.py, docs/testing.md):
each check here is independent of the line it guards — an identity between two relations of the
thesis, a limit known from outside the code, a definition evaluated another way, or a balance that
a solved bed must obey at its floor.  No number here is copied from the code's output.
"""
from __future__ import annotations

import copy
from math import pi, sqrt

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel import registry, solve
from granmodel.boundaries import transfer
from granmodel.closures import tensor
from granmodel.closures.radial import LunSavage
from granmodel.parameters.problem import Problem
from granmodel.parameters.vibration import HarmonicVibration, StatisticalVibration
from granmodel.testing import strategies as gst
from tests.conftest import FIG51

radial = LunSavage(0.65)


# --- Chapter 2 coefficients ------------------------------------------------------------------
def printed_alpha(G, e):  # (2.35) as printed, valid for e > 1/2
    return 1 + 3 * pi * (1 + e) * (2 * e - 1) / (2 * (49 - 33 * e)) * (1 + 5 / (3 * (1 + e) ** 2 * (2 * e - 1) * G)) \
        * (1 + 5 / (4 * (1 + e) * G))


def printed_beta(G, e):  # (2.36)
    return 1 + 27 * pi * (1 + e) * (2 * e - 1) / (8 * (49 - 33 * e)) * (1 + 5 / (3 * (1 + e) ** 2 * (2 * e - 1) * G)) \
        * (1 + 5 / (9 * (1 + e) * G))


@given(G=st.floats(1e-3, 1e3), e=st.floats(0.55, 1.0))
def test_flux_coefficients_are_the_printed_2_35_2_36_and_satisfy_3a_2b_5M(G, e):
    """α, β of the core are (2.35), (2.36) for every e (not only e = 1), and contracting (2.34)
    gives (2.47): 3α + 2β = 5M with M of (2.48)."""
    a, b, M = tensor.alpha_coefficient(G, e), tensor.beta_coefficient(G, e), tensor.M_coefficient(G, e)
    assert a == pytest.approx(printed_alpha(G, e), rel=1e-12)
    assert b == pytest.approx(printed_beta(G, e), rel=1e-12)
    assert 3 * a + 2 * b == pytest.approx(5 * M, rel=1e-12)


@given(gst.local_states())
def test_pressure_is_kinetic_plus_collisional_2_29_2_30(s):
    """(2.30) is P_ij = ρ(Tδ_ij + K̂_ij) + θ_i(mC_j) with θ of (2.29), for any D (tr D ≠ 0 included)."""
    nu, T, Khat, L, _, _, e = s
    G = radial.G(nu)
    D = 0.5 * (L + L.T)
    P = tensor.pressure_tensor(nu, G, T, Khat, D, e)
    theta = tensor.collisional_pressure(nu, G, T, Khat, D, e)
    np.testing.assert_allclose(P, nu * (T * np.eye(3) + Khat) + theta, rtol=1e-10, atol=1e-12)


@given(st.floats(0.01, 0.6), st.floats(0.1, 5.0), st.floats(0.3, 1.0), st.floats(-1.0, 1.0))
def test_pure_dilatation_gives_the_bulk_viscosity_of_2_30(nu, T, e, rate):
    """Uniform expansion D = (ε/3)δ: P = [p − λ_b tr D]δ with the bulk viscosity
    λ_b = 2(1+e)ρGT · 2σ/(3(πT)^{1/2}) of (2.30), and no deviatoric part."""
    G = radial.G(nu)
    D = rate / 3.0 * np.eye(3)
    P = tensor.pressure_tensor(nu, G, T, np.zeros((3, 3)), D, e)
    bulk = 2 * (1 + e) * nu * G * T * 2 / (3 * sqrt(pi * T))
    p = nu * T * (1 + 2 * (1 + e) * G)  # (2.41) / (4.6) with K̂ = 0
    np.testing.assert_allclose(P, (p - bulk * rate) * np.eye(3), rtol=1e-12, atol=1e-14)


# --- radial distribution -----------------------------------------------------------------------
@pytest.mark.parametrize("packing_limit", [0.58, 0.65, 0.74])
def test_radial_distribution_has_the_hard_sphere_dilute_limit(packing_limit):
    """g_0 = 1 + (5/2)ν + O(ν²) for any ν_m: the second virial coefficient of hard spheres (the
    Carnahan–Starling g_0 = (1 − ν/2)/(1 − ν)³ has the same slope), hence the exponent 5ν_m/2."""
    g = LunSavage(packing_limit)

    def slope(g0, nu=1e-4):  # (g_0 − 1)/ν at ν and ν/2, Richardson-extrapolated to ν → 0
        return 2 * (g0(nu / 2) - 1) / (nu / 2) - (g0(nu) - 1) / nu

    def carnahan_starling(nu):
        return (1 - nu / 2) / (1 - nu) ** 3

    assert slope(carnahan_starling) == pytest.approx(2.5, abs=1e-6)
    assert slope(lambda nu: float(g.g0(nu))) == pytest.approx(2.5, abs=1e-6)


@given(st.floats(1e-4, 0.64))
def test_radial_distribution_is_the_thesis_form(nu):
    """G(ν) = ν/(1 − ν/ν_m)^{5ν_m/2}, ν_m = .65 (stated in Chapters 5 and 6)."""
    assert float(radial.G(nu)) == pytest.approx(nu / (1 - nu / 0.65) ** (5 * 0.65 / 2), rel=1e-12)


# --- vibrations --------------------------------------------------------------------------------
def time_average_B(amplitudes, multipliers, phases_deg, omega, samples=4096):
    """B_ij = time average of ẋ_i ẋ_j over the longest period, ẋ_i = A_i d_i ω sin(d_i ω t + ξ_i) (4.51)."""
    t = np.arange(samples) * (2 * pi / omega) / samples
    xdot = np.array([A * d * omega * np.sin(d * omega * t + np.radians(x))
                     for A, d, x in zip(amplitudes, multipliers, phases_deg)])
    return xdot @ xdot.T / samples


@given(st.floats(0.0, 3e-3), st.floats(0.0, 3e-3), st.floats(0.0, 3e-3), st.integers(1, 3), st.integers(1, 3),
       st.floats(-180, 180), st.floats(-180, 180), st.floats(-180, 180))
def test_harmonic_B_is_the_time_average_of_the_floor_velocities(a_t, a_tau, a_n, d_t, d_tau, x_t, x_tau, x_n):
    """(4.52) is the definition stated with it: B_ij = ⟨ẋ_i ẋ_j⟩ over the longest period (4.51)."""
    h = HarmonicVibration(frequency_hz=40.0, amplitude_t_m=a_t, amplitude_tau_m=a_tau, amplitude_n_m=a_n,
                          multiplier_t=d_t, multiplier_tau=d_tau, phase_t_deg=x_t, phase_tau_deg=x_tau,
                          phase_n_deg=x_n)
    omega = 2 * pi * 40.0
    ref = time_average_B([a_t, a_tau, a_n], [d_t, d_tau, 1], [x_t, x_tau, x_n], omega)
    np.testing.assert_allclose(h.dimensional_B(), ref, rtol=1e-9, atol=1e-12 * (np.abs(ref).max() + 1e-30))


@given(st.floats(0.1, 10.0), st.floats(0.0, 90.0), st.floats(0.0, 90.0), st.floats(-180, 180), st.floats(-180, 180))
def test_statistical_vibration_is_one_harmonic_motion(energy, theta, phi, xi_nt, xi_ntau):
    """(4.53)–(4.55), (5.8): β for (E, θ, φ, ξ_nt, ξ_nτ) is the time-averaged second moment of one
    sinusoidal floor motion with V_n² = 3E cos²θ, V_t² = 3E sin²θ cos²φ, V_τ² = 3E sin²θ sin²φ and
    phases ξ_n − ξ_t = ξ_nt, ξ_n − ξ_τ = ξ_nτ.  Hence tr β = 3E and det β = 0 (a single-frequency
    motion spans at most a plane)."""
    b = StatisticalVibration(energy=energy, theta_deg=theta, phi_deg=phi, phase_nt_deg=xi_nt,
                             phase_ntau_deg=xi_ntau).beta()
    V = np.sqrt(3 * energy) * np.array([np.sin(np.radians(theta)) * np.cos(np.radians(phi)),
                                        np.sin(np.radians(theta)) * np.sin(np.radians(phi)), np.cos(np.radians(theta))])
    omega = 1.0
    amplitudes = V * sqrt(2.0) / omega  # V_i² = A_i² ω²/2 (5.8)
    ref = time_average_B(amplitudes, [1, 1, 1], [-xi_nt, -xi_ntau, 0.0], omega)
    np.testing.assert_allclose(b, ref, rtol=1e-9, atol=1e-9 * energy)
    assert np.trace(b) == pytest.approx(3 * energy, rel=1e-12)
    assert abs(np.linalg.det(b)) <= 1e-9 * energy**3


# --- walls -------------------------------------------------------------------------------------
@pytest.mark.parametrize("r", [0.5, 1.0, 2.0])
def test_lever_arm_is_the_centre_distance_at_contact(r):
    """σ̄ = (d + σ)/2 in flow diameters σ, with r = σ/d: d/σ = 1/r."""
    cls = registry.boundaries["square"]
    b = cls(cls.Parameters(kind="square", spacing_t=-0.2, restitution=0.9, size_ratio=r))
    assert b.contact_distance() == pytest.approx((1.0 / r + 1.0) / 2.0, rel=1e-14)


@pytest.mark.parametrize("r", [0.25, 0.5, 1.0, 2.0, 4.0])
def test_no_touch_radius_is_where_a_touching_particle_reaches_the_base(r):
    """(3.59): a flow particle (diameter r = σ/d) touching a hemisphere (diameter 1, centre on the flat
    base) with its centre at horizontal distance l sits at height ((1 + r)²/4 − l²)^{1/2}; at l = l_max it
    just touches the base plane, height r/2."""
    from granmodel.geometry.lattice import no_touch_radius

    l_max = no_touch_radius(r)
    assert sqrt((1 + r) ** 2 / 4 - l_max**2) == pytest.approx(r / 2, rel=1e-12)


SYMMETRIC_ARRAYS = [
    {"kind": "square", "spacing_t": 0.2, "size_ratio": 1.0, "restitution": 0.9},
    {"kind": "skew", "spacing_t": 0.1, "spacing_alpha": 0.1, "angle_deg": 70.0, "size_ratio": 1.0,
     "restitution": 0.9},  # rhombic, not hexagonal: mirrors at 35° and 125°, no rotation but 180°
    {"kind": "skew", "spacing_t": 0.1, "spacing_alpha": 0.3, "angle_deg": 90.0, "size_ratio": 1.0,
     "restitution": 0.9},  # rectangular
    {"kind": "skew", "spacing_t": 0.4, "spacing_alpha": -1.0, "angle_deg": 50.0, "size_ratio": 1.0,
     "restitution": 0.9},  # ridges along the α direction
]


@pytest.mark.parametrize("params", SYMMETRIC_ARRAYS, ids=lambda d: f"{d['kind']}-{d.get('angle_deg', 90)}")
def test_claimed_array_symmetries_leave_the_collision_measure_invariant(params):
    """A map S in a boundary's symmetries carries the accessible directions onto themselves, so every
    moment Σ W k_i k_j … of the collision measure is S-invariant (orders 1–4), and a rhombic, rectangular
    or ridged array is mirror symmetric (an improper S is among the claims)."""
    cls = registry.boundaries[params["kind"]]
    b = cls(cls.Parameters(**params))
    rule = _rule_of(b)
    claims = b.symmetries()
    for S in claims:
        for order in (1, 2, 3, 4):
            m = rule.moment(order)
            t = m
            for axis in range(order):
                t = np.moveaxis(np.tensordot(S, t, axes=(1, axis)), 0, axis)
            np.testing.assert_allclose(t, m, atol=1e-7 * np.abs(m).max())
    assert any(np.linalg.det(S) < 0 for S in claims)


def _rule_of(boundary):
    from granmodel.boundaries.base import QuadratureOptions

    return boundary.collision_rule(QuadratureOptions())


# --- solved beds: the floor conditions of Chapter 3 --------------------------------------------
def _rule(problem):
    cls = registry.boundaries[problem.boundary.kind]
    return cls(problem.boundary).collision_rule(problem.solver.quadrature)


ISO_CASES = {
    # t–n vibration in phase on the square array: slip along t
    "square_driven": {"vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0,
                                    "phase_ntau_deg": 90}},
    # skew array, oblique vibration with t–τ phase: slip in both directions
    "skew_oblique": {"boundary": {"kind": "skew", "spacing_t": 0.3, "spacing_alpha": -0.5, "angle_deg": 60,
                                  "size_ratio": 1.2, "restitution": 0.85},
                     "vibration": {"energy": 4, "theta_deg": 60, "phi_deg": 30, "phase_nt_deg": 20,
                                   "phase_ntau_deg": 70}},
}


def _iso_problem(name):
    cfg = copy.deepcopy(FIG51)
    cfg.update(copy.deepcopy(ISO_CASES[name]))
    return Problem.model_validate(cfg)


@pytest.fixture(scope="module", params=sorted(ISO_CASES))
def iso_bed(request):
    p = _iso_problem(request.param)
    sol = solve(p)
    assert sol.converged
    return p, sol


def test_isotropic_floor_slip_is_shear_free_5_11_5_12(iso_bed):
    """At the reported slip u the wall transmits no tangential momentum, M_t = M_τ = 0 (5.11)–(5.12):
    Σ W k_a [√π/2 (T + k·β·k) − √2 s u·k] = 0 (a = t, τ), s = (T + k·β·k)^{1/2}, at T = T(0)."""
    p, sol = iso_bed
    rule, beta, s = _rule(p), p.beta(), sol.summary
    k, W = rule.directions, rule.weights
    c = np.einsum("qi,ij,qj->q", k, beta, k)
    T0 = s["T_base"]
    sq = np.sqrt(T0 + c)
    u = np.array([s["u_t"], s["u_tau"], 0.0])
    assert np.hypot(u[0], u[1]) > 0.1  # a driven case
    bracket = sqrt(pi) / 2 * (T0 + c) - sqrt(2) * sq * (k @ u)
    tangential = (W * bracket) @ k[:, :2]
    scale = (W * sqrt(pi) / 2 * (T0 + c)) @ np.abs(k[:, :2])
    np.testing.assert_allclose(tangential / scale, 0.0, atol=1e-9)


def test_isotropic_floor_energy_balance_3_3(iso_bed):
    """½q(0) = M·v + F_ii − D_ii (3.3) with νχ from M_n = P_nn(0) = m_t (5.13); since M_t = M_τ = 0
    this is the corrected (5.14): q(0) = √2 m_t [f − (1 − e_w) d] / B_n, with f = 2ΣW s k·β·k,
    d = ΣW s³, B_n = ΣW k_n [√π/2 (T + k·β·k) − √2 s u·k] (docs/reconstructions.md §2)."""
    p, sol = iso_bed
    rule, beta, s = _rule(p), p.beta(), sol.summary
    k, W = rule.directions, rule.weights
    c = np.einsum("qi,ij,qj->q", k, beta, k)
    T0, e_w, m_t = s["T_base"], p.boundary.restitution, p.bed.mass_holdup
    sq = np.sqrt(T0 + c)
    u = np.array([s["u_t"], s["u_tau"], 0.0])
    f, d = 2 * W @ (sq * c), W @ sq**3
    B_n = W @ (k[:, 2] * (sqrt(pi) / 2 * (T0 + c) - sqrt(2) * sq * (k @ u)))
    assert s["q_base"] == pytest.approx(sqrt(2) * m_t * (f - (1 - e_w) * d) / B_n, rel=1e-8)


ANISO_CASES = {
    "driven": {},
    "inclined": {"bed": {"mass_holdup": 5, "inclination_deg": 5.0}},
}


@pytest.fixture(scope="module", params=sorted(ANISO_CASES))
def aniso_bed(request):
    from tests.pins.cases import _example, _with

    cfg = _example("fig6_driven.yaml")
    cfg.update(copy.deepcopy(ANISO_CASES[request.param]))
    p = Problem.model_validate(_with(cfg))
    sol = solve(p)
    assert sol.converged
    return p, sol


def _floor_fields(sol):
    prof = sol.profiles
    assert prof["z"][0] == 0.0
    names = ("q_tt", "q_tautau", "q_nn", "q_ttau", "q_taun", "q_tn")
    q = {n: float(prof[n][0]) for n in names}
    Q = np.array([[q["q_tt"], q["q_ttau"], q["q_tn"]], [q["q_ttau"], q["q_tautau"], q["q_taun"]],
                  [q["q_tn"], q["q_taun"], q["q_nn"]]])
    return prof, Q


def test_anisotropic_floor_second_moment_balance_3_2(aniso_bed):
    """At the floor ½Q_3ij = ½(M_i v_j + M_j v_i) + F_ij − D_ij (3.2), v = −u(0), with the wall momentum
    M = P·n = (S_nt, S_nτ, P_nn)(0) = m_t(−sin Φ, 0, cos Φ) by (3.1) and the free-surface integrals
    (4.41)–(4.43), and F, D ∝ νχ of (3.33), (3.34) at T(0): ½Q − ½(Mv + vM) must be a positive
    multiple of (F − D)/νχ in all six components, the multiple being νχ."""
    p, sol = aniso_bed
    prof, Q = _floor_fields(sol)
    phi = np.radians(p.bed.inclination_deg)
    m_t = p.bed.mass_holdup
    M = m_t * np.array([-np.sin(phi), 0.0, np.cos(phi)])
    v = -np.array([prof["u_t"][0], prof["u_tau"][0], 0.0])
    assert abs(v[0]) > 0.1  # a driven case: the slip work matters
    R = 0.5 * Q - 0.5 * (np.outer(M, v) + np.outer(v, M))
    unit = transfer.transfer_rates(_rule(p), 1.0, float(prof["T"][0]), p.beta(), v, p.boundary.restitution)
    C = np.asarray(unit.F) - np.asarray(unit.D)
    nu_chi = np.sum(R * C) / np.sum(C * C)
    assert nu_chi > 0
    np.testing.assert_allclose(R, nu_chi * C, rtol=0, atol=1e-7 * np.abs(R).max())


def test_anisotropic_floor_normal_momentum_4_30(aniso_bed):
    """M_n = P_nn(0) = m_t cos Φ (4.30) with the first-order rate (3.29)–(3.32): νχ from the energy
    balance above must give the wall's normal momentum rate m_t cos Φ, with K̂(0) from the profiles
    and du/dz(0) from S_nt(0) = P_31 = −m_t sin Φ, S_nτ(0) = P_32 = 0 (affine in du/dz)."""
    p, sol = aniso_bed
    prof, Q = _floor_fields(sol)
    phi = np.radians(p.bed.inclination_deg)
    m_t, e, e_w = p.bed.mass_holdup, p.particles.restitution, p.boundary.restitution
    closure = registry.closures[p.closure.name](registry.radial_distributions[p.closure.radial_distribution](
        p.closure.packing_limit))
    nu0, T0 = float(prof["nu"][0]), float(prof["T"][0])
    Khat = np.array([[prof["khat11"][0], prof["k12"][0], prof["k13"][0]],
                     [prof["k12"][0], prof["khat22"][0], prof["k23"][0]],
                     [prof["k13"][0], prof["k23"][0], prof["khat33"][0]]], float)

    def shear(g):
        L = np.zeros((3, 3))
        L[0, 2], L[1, 2] = g
        P = closure.pressure_tensor(nu0, T0, Khat, 0.5 * (L + L.T), e)
        return np.array([P[2, 0], P[2, 1]], float)

    s0 = shear((0.0, 0.0))
    A = np.column_stack([shear((1.0, 0.0)) - s0, shear((0.0, 1.0)) - s0])
    du = np.linalg.solve(A, np.array([-m_t * np.sin(phi), 0.0]) - s0)
    v = -np.array([prof["u_t"][0], prof["u_tau"][0], 0.0])
    rule, beta = _rule(p), p.beta()
    unit_M = np.asarray(transfer.momentum_rate(rule, 1.0, T0, beta, Khat, v, np.array([du[0], du[1], 0.0]),
                                               registry.boundaries[p.boundary.kind](p.boundary).contact_distance(),
                                               e_w)).ravel()
    M = m_t * np.array([-np.sin(phi), 0.0, np.cos(phi)])
    R = 0.5 * Q - 0.5 * (np.outer(M, v) + np.outer(v, M))
    unit = transfer.transfer_rates(rule, 1.0, T0, beta, v, e_w)
    C = np.asarray(unit.F) - np.asarray(unit.D)
    nu_chi = np.trace(R) / np.trace(C)
    assert nu_chi * unit_M[2] == pytest.approx(m_t * np.cos(phi), rel=1e-7)
    assert nu_chi * unit_M[0] == pytest.approx(-m_t * np.sin(phi), abs=1e-7 * m_t)


def test_anisotropic_floor_heats_the_direction_it_vibrates_in(aniso_bed):
    """Vibration in the t–n plane (φ = 0, β_ττ = 0) of a square array (t ↔ τ symmetric): the floor
    supplies fluctuation energy along t, not τ, so T_t > T_τ at the floor; T_t + T_τ + T_n = 3T."""
    _, sol = aniso_bed
    prof = sol.profiles
    assert prof["T_t"][0] > prof["T_tau"][0]
    assert sol.summary["T_t_base"] > sol.summary["T_tau_base"]
    np.testing.assert_allclose(prof["T_t"] + prof["T_tau"] + prof["T_n"], 3 * prof["T"], rtol=1e-12)
    np.testing.assert_allclose(prof["q_tt"] + prof["q_tautau"] + prof["q_nn"], prof["q"], rtol=1e-10,
                               atol=1e-12 * np.abs(prof["q"]).max())


def test_bed_height_beta_holds_99_percent_of_the_mass(iso_bed):
    """β is the height below which 99 % of m_t lies (Fig 5.1): ∫_0^β ν dz = 0.99 m_t on the profiles."""
    p, sol = iso_bed
    prof = sol.profiles
    m_t = p.bed.mass_holdup
    z, nu = prof["z"], prof["nu"]
    beta = sol.summary["beta"]
    keep = z <= beta
    zz = np.append(z[keep], beta)
    nn = np.append(nu[keep], np.interp(beta, z, nu))
    mass = np.sum(0.5 * (nn[1:] + nn[:-1]) * np.diff(zz))
    assert mass == pytest.approx(0.99 * m_t, rel=2e-3)
