"""Hypothesis properties of solved problems: identities, phase and mirror symmetry, robustness."""
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation, solve
from tests.conftest import FIG51, solved_settings


def make(theta, phi, xi_nt, xi_nta, energy, m_t, e, alpha=90.0, kind="square"):
    cfg = {**FIG51, "particles": {"restitution": e}, "bed": {"mass_holdup": m_t},
           "vibration": {"energy": energy, "theta_deg": theta, "phi_deg": phi,
                         "phase_nt_deg": xi_nt, "phase_ntau_deg": xi_nta}}
    if kind == "skew":
        cfg["boundary"] = {**FIG51["boundary"], "kind": "skew", "angle_deg": alpha}
    return Problem.model_validate(cfg)


angles = st.floats(5.0, 85.0)
phases = st.floats(0.0, 360.0)


@solved_settings()
@given(theta=angles, phi=st.floats(0, 90), xi_nt=phases, xi_nta=phases, energy=st.floats(0.5, 12.0),
       m_t=st.floats(1.0, 12.0), e=st.floats(0.6, 0.98))
def test_identities_hold_for_random_problems(theta, phi, xi_nt, xi_nta, energy, m_t, e):
    sol = solve(make(theta, phi, xi_nt, xi_nta, energy, m_t, e))
    assert sol.converged and sol.solver.residual < 1e-9
    ids = sol.identities
    assert ids["base_normal_stress"] < 1e-12
    assert ids["energy_balance"] < 1e-7
    assert ids["mass_integral"] < 1e-5
    assert sol.solver.error_estimate <= 1e-6  # refined automatically if needed
    s = sol.summary
    assert 0 < s["nu_base"] <= s["nu_max"] < 0.65 and s["T_sqrt_top"] <= s["T_sqrt_base"]


@solved_settings()
@given(theta=angles, phi=st.floats(0, 90), xi_nt=phases, xi_nta=phases)
def test_phase_shift_by_180_in_both_directions_reverses_the_slip(theta, phi, xi_nt, xi_nta):
    """ξ → ξ + 180° flips β_nt, β_nτ (keeps β_tτ): the slip reverses, temperatures stay."""
    a = solve(make(theta, phi, xi_nt, xi_nta, 4.0, 5.0, 0.9)).summary
    b = solve(make(theta, phi, xi_nt + 180.0, xi_nta + 180.0, 4.0, 5.0, 0.9)).summary
    scale = max(abs(a["u_t"]), abs(a["u_tau"]), 1e-9)
    assert b["u_t"] == pytest.approx(-a["u_t"], abs=1e-8 * scale)
    assert b["u_tau"] == pytest.approx(-a["u_tau"], abs=1e-8 * scale)
    assert b["T_sqrt_base"] == pytest.approx(a["T_sqrt_base"], rel=1e-10)


@solved_settings()
@given(theta=angles, phi=st.floats(0, 90), xi_nt=phases, xi_nta=phases)
def test_swapping_t_and_tau_on_a_square_array_swaps_the_slip(theta, phi, xi_nt, xi_nta):
    a = solve(make(theta, phi, xi_nt, xi_nta, 4.0, 5.0, 0.9)).summary
    b = solve(make(theta, 90.0 - phi, xi_nta, xi_nt, 4.0, 5.0, 0.9)).summary
    scale = max(abs(a["u_t"]), abs(a["u_tau"]), 1e-9)
    assert b["u_t"] == pytest.approx(a["u_tau"], abs=1e-7 * scale)
    assert b["u_tau"] == pytest.approx(a["u_t"], abs=1e-7 * scale)
    assert b["T_sqrt_base"] == pytest.approx(a["T_sqrt_base"], rel=1e-8)


@pytest.mark.parametrize("alpha", [60.0, 90.0])
def test_arrays_symmetric_about_t_give_no_tau_motion(alpha):
    """Equal spacings at α = 60°, 90° are symmetric under τ → −τ: vibration in n–t drives only t."""
    s = solve(make(45.0, 0.0, 0.0, 90.0, 4.0, 5.0, 0.9, alpha=alpha, kind="skew")).summary
    assert s["u_t"] > 0.1 and abs(s["u_tau"]) < 1e-10 * s["u_t"]


def test_skew_array_induces_transverse_motion():
    s = solve(make(45.0, 0.0, 0.0, 90.0, 4.0, 5.0, 0.9, alpha=40.0, kind="skew")).summary
    assert abs(s["u_tau"]) > 1e-4 * s["u_t"]


def test_deep_dissipative_bed_converges_via_continuation_and_refinement():
    sim = Simulation(make(0.0, 0.0, 90.0, 90.0, 4.0, 25.0, 0.6))
    sol = sim.solve()
    assert sol.converged and "continuation" in sol.solver.method
    assert sol.solver.error_estimate <= 1e-6 and sol.solver.mesh_intervals > 32  # refined to the target
    assert "mesh refined from 32" in sol.solver.message
    assert sol.summary["T_sqrt_top"] < 1e-9 and sol.summary["nu_max"] == pytest.approx(0.65, abs=1e-9)
    assert sol.identities["energy_balance"] < 1e-8
