"""Hypothesis properties of solved anisotropic (Chapters 4/6) problems: identities and symmetries.

Each example is warm-started from one base solution (square array Δ = .22, m_t = 5).
"""
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from tests.conftest import FIG51, solved_settings
from tests.helpers import least_second_moment

BASE = Problem.model_validate({**FIG51, "closure": "anisotropic"})
angles = st.floats(5.0, 85.0)
phases = st.floats(0.0, 360.0)


@pytest.fixture(scope="module")
def base():
    return Simulation(BASE).solve()


def _solve(base, theta, phi, xi_nt, xi_nta, energy=4.0, e=0.9):
    p = BASE
    for path, value in (("vibration.theta_deg", theta), ("vibration.phi_deg", phi), ("vibration.energy", energy),
                        ("vibration.phase_nt_deg", xi_nt), ("vibration.phase_ntau_deg", xi_nta),
                        ("particles.restitution,boundary.restitution", e)):
        p = p.replace(path, value)
    return Simulation(p).solve(warm_start=base)


@solved_settings()
@given(theta=angles, phi=st.floats(0, 90), xi_nt=phases, xi_nta=phases, energy=st.floats(1.0, 9.0),
       e=st.floats(0.7, 0.95))
def test_identities_hold_for_random_problems(base, theta, phi, xi_nt, xi_nta, energy, e):
    sol = _solve(base, theta, phi, xi_nt, xi_nta, energy, e)
    assert sol.converged and sol.solver.residual < 1e-9 and sol.solver.error_estimate <= 1e-6
    ids = sol.identities
    assert ids["base_normal_stress"] < 10 * BASE.solver.tolerance  # P_nn(0) = m_t, to the Newton tolerance
    assert ids["shear_stress"] < 1e-12  # S_nt = S_nτ = 0 at every height (Φ = 0)
    assert ids["energy_balance"] < 1e-7
    assert ids["mass_integral"] < 1e-5
    assert least_second_moment(sol) > 0.0 and sol.flags == []  # T I + K̂ positive definite
    s = sol.summary
    assert 0 < s["nu_base"] <= s["nu_max"] < 0.65 and s["T_top"] < s["T_base"]


def _scale(s):
    return max(abs(s["u_t_base"]), abs(s["u_tau_base"]), 1e-6)


@solved_settings()
@given(theta=angles, phi=st.floats(0, 90), xi_nt=phases, xi_nta=phases)
def test_phase_shift_by_180_reverses_all_motion(base, theta, phi, xi_nt, xi_nta):
    """ξ → ξ + 180° in both directions flips β_nt, β_nτ: every velocity reverses, temperatures stay."""
    a = _solve(base, theta, phi, xi_nt, xi_nta).summary
    b = _solve(base, theta, phi, xi_nt + 180.0, xi_nta + 180.0).summary
    for key in ("u_t_base", "u_t_top", "u_tau_base", "u_tau_top", "mass_flow_t", "mass_flow_tau"):
        assert b[key] == pytest.approx(-a[key], abs=1e-7 * _scale(a) * (5.0 if "mass" in key else 1.0))
    for key in ("T_n_base", "T_t_base", "T_tau_base", "beta"):
        assert b[key] == pytest.approx(a[key], rel=1e-8)


@solved_settings()
@given(theta=angles, phi=st.floats(0, 90), xi_nt=phases, xi_nta=phases)
def test_swapping_t_and_tau_on_a_square_array_swaps_temperatures_and_motion(base, theta, phi, xi_nt, xi_nta):
    a = _solve(base, theta, phi, xi_nt, xi_nta).summary
    b = _solve(base, theta, 90.0 - phi, xi_nta, xi_nt).summary
    for k1, k2 in (("T_t_base", "T_tau_base"), ("T_t_top", "T_tau_top")):
        assert b[k1] == pytest.approx(a[k2], rel=1e-7) and b[k2] == pytest.approx(a[k1], rel=1e-7)
    assert b["T_n_base"] == pytest.approx(a["T_n_base"], rel=1e-7)
    for k1, k2 in (("u_t_base", "u_tau_base"), ("u_t_top", "u_tau_top"), ("mass_flow_t", "mass_flow_tau")):
        tol = 1e-6 * _scale(a) * (5.0 if "mass" in k1 else 1.0)
        assert b[k1] == pytest.approx(a[k2], abs=tol) and b[k2] == pytest.approx(a[k1], abs=tol)
