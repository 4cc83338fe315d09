"""Chapter 5 free-surface problem: convergence, trends of Section 5.2, identities, slip, degenerate beds."""
import json
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.parameters.problem import Problem
from granmodel.simulation import NoSteadyStateError, Simulation, solve
from tests.conftest import FIG51, unit_settings

THETAS = [0.0, 35.26, 54.74, 90.0]


def problem_with(**changes) -> Problem:
    p = Problem.model_validate(FIG51)
    for path, value in changes.items():
        p = p.replace(path.replace("__", "."), value)
    return p


@lru_cache(maxsize=None)
def solved(theta=54.74, phase_nt=90.0, energy=4.0, intervals=32):
    p = problem_with(vibration__theta_deg=theta, vibration__phase_nt_deg=phase_nt, vibration__energy=energy,
                     solver__mesh_intervals=intervals)
    return solve(p)


@pytest.mark.parametrize("theta", THETAS)
def test_fig51_cases_converge_with_small_residual_and_error(theta):
    sol = solved(theta)
    assert sol.converged and sol.summary["converged"]
    assert sol.solver.residual < 1e-10
    assert sol.solver.error_estimate < 1e-5
    assert all(v < 1e-10 for v in sol.solver.boundary_residuals.values())


def test_section_5_2_trends_with_theta():
    s = [solved(t).summary for t in THETAS]
    T0 = [x["T_sqrt_base"] for x in s]
    beta = [x["beta"] for x in s]
    nu_max = [x["nu_max"] for x in s]
    assert np.all(np.diff(T0) < 0), "temperature falls as θ grows"
    assert np.all(np.diff(beta) < 0), "the bed gets shallower"
    assert np.all(np.diff(nu_max) > 0), "and denser"
    for x in s:
        assert x["nu_base"] < 0.8 * x["nu_max"] and x["beta_d"] > 0, "ν low at the base, peaks inside"
        assert x["T_sqrt_top"] < x["T_sqrt_base"]


def test_profiles_monotone_temperature_and_vanishing_density_at_top():
    sol = solved(0.0)
    prof = sol.profiles
    assert np.all(np.diff(prof["z"]) > 0)
    assert np.all(np.diff(prof["T"]) < 0), "temperature decreases monotonically from the floor"
    top = sol.evaluate_mass(("nu", "q"), np.array([1.0 - 1e-12]))  # just below the free surface x = 1
    assert top["nu"][0] < 1e-9 and top["q"][0] == pytest.approx(0.0, abs=1e-10)
    assert prof["nu"][-1] < 0.05 * sol.summary["nu_max"]


@pytest.mark.parametrize("theta", [0.0, 54.74])
def test_conservation_identities(theta):
    ids = solved(theta).identities
    assert ids["base_normal_stress"] < 1e-12  # P_nn(0) = m_t
    assert ids["mass_integral"] < 1e-6  # ∫ν dz = m (Simpson on the output grid)
    assert ids["energy_balance"] < 1e-9  # q(0) = ∫ −Γ_ii dz


def test_mesh_refinement_changes_summary_below_1e6():
    coarse, fine = solved(54.74, intervals=32).summary, solved(54.74, intervals=64).summary
    for key in ["T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta"]:
        assert abs(coarse[key] - fine[key]) <= 1e-6 * abs(fine[key]), key


@pytest.mark.parametrize("theta", [0.0, 90.0])
def test_no_slip_for_purely_normal_or_tangential_vibration(theta):
    sol = solved(theta, phase_nt=0.0)
    assert sol.summary["slip"] < 1e-12


def test_no_slip_when_tangential_vibration_is_out_of_phase():
    assert solved(45.0, phase_nt=90.0).summary["slip"] < 1e-12


def test_slip_has_interior_optimum_in_theta():
    thetas = [0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0]
    u = [solved(t, phase_nt=0.0).summary["u_t"] for t in thetas]
    assert all(x > 1e-3 for x in u[1:-1])
    k = int(np.argmax(u))
    assert 0 < k < len(u) - 1


def test_phase_shift_by_180_reverses_slip():
    a, b = solved(45.0, phase_nt=0.0).summary, solved(45.0, phase_nt=180.0).summary
    assert a["u_t"] == pytest.approx(-b["u_t"], rel=1e-9)
    assert a["T_sqrt_base"] == pytest.approx(b["T_sqrt_base"], rel=1e-12)
    assert abs(a["u_tau"]) < 1e-12


def test_warm_start_reproduces_cold_solution():
    cold = solved(54.74)
    sim = Simulation(problem_with(vibration__theta_deg=60.0))
    warm = sim.solve(warm_start=cold)
    fresh = Simulation(problem_with(vibration__theta_deg=60.0)).solve()
    assert warm.converged and warm.solver.method.startswith("chord-newton")  # the warm fast path, not damped Newton
    for key in ["T_sqrt_base", "beta", "nu_max"]:
        assert warm.summary[key] == pytest.approx(fresh.summary[key], rel=1e-9)


def test_no_energy_gives_flagged_compact_bed():
    sol = solve(problem_with(vibration__energy=0.0))
    s = sol.summary
    assert s["state"] == "compact" and "compact_unthermalized" in sol.flags
    assert s["T_sqrt_base"] == 0.0 and s["nu_base"] == 0.65 and s["beta"] == pytest.approx(0.99 * 5 / 0.65)
    assert all(np.isfinite(v) for v in s.values() if isinstance(v, float))


def test_vibration_along_smooth_direction_gives_compact_bed():
    cfg = dict(FIG51)
    cfg["boundary"] = {"kind": "skew", "spacing_t": 0.22, "spacing_alpha": -1.0, "angle_deg": 90,
                       "size_ratio": 1, "restitution": 0.9}
    cfg["vibration"] = {"energy": 4, "theta_deg": 90, "phi_deg": 90}
    assert solve(Problem.model_validate(cfg)).summary["state"] == "compact"
    cfg["vibration"] = {"energy": 4, "theta_deg": 90, "phi_deg": 0}  # across the ridges: thermalised
    sol = solve(Problem.model_validate(cfg))
    assert sol.converged and sol.summary["state"] == "thermalized" and sol.summary["T_sqrt_base"] > 0.5


def test_flat_boundary_solves_and_flags_indeterminate_slip():
    cfg = dict(FIG51)
    cfg["boundary"] = {"kind": "flat", "restitution": 0.9}
    cfg["vibration"] = {"energy": 4, "theta_deg": 54.74, "phi_deg": 45, "phase_nt_deg": 0}
    sol = solve(Problem.model_validate(cfg))
    assert sol.converged
    assert sol.summary["u_t"] == 0.0 and sol.summary["u_tau"] == 0.0
    assert any(f.startswith("slip_partly_indeterminate") for f in sol.flags)


def test_perfectly_elastic_everything_has_no_steady_state():
    with pytest.raises(NoSteadyStateError, match="no steady state"):
        solve(problem_with(particles__restitution=1.0, boundary__restitution=1.0))


def test_elastic_particles_with_dissipative_wall_give_isothermal_bed():
    sol = solve(problem_with(particles__restitution=1.0))
    assert sol.converged
    assert sol.summary["T_sqrt_top"] == pytest.approx(sol.summary["T_sqrt_base"], rel=1e-9)
    assert sol.summary["q_base"] == pytest.approx(0.0, abs=1e-9)


def test_solution_json_has_the_documented_keys(tmp_path):
    sol = solved(54.74)
    out = tmp_path / "s.json"
    sol.to_json(out)
    data = json.loads(out.read_text())
    assert set(data) >= {"summary", "profiles", "problem", "solver"}
    assert set(data["summary"]) >= {"T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta",
                                    "u_t", "u_tau", "converged"}
    assert set(data["profiles"]) >= {"z", "nu", "T", "u_t", "u_tau"}
    assert set(data["solver"]) >= {"converged", "iterations", "residual", "mesh_points", "wall_time_s"}
    assert Problem.model_validate(data["problem"]) == sol.problem


@given(log_pressure=st.floats(-40.0, 8.0), log_T=st.floats(-12.0, 8.0), e=st.floats(0.3, 1.0))
@unit_settings()
def test_density_from_pressure_meets_the_pressure_equation(log_pressure, log_T, e):
    """IsotropicFreeSurface.logit_from_pressure (the table of log p(λ, 1), then Newton; bisection where the
    table does not bracket the value, e.g. λ < −60) solves p(ν(λ), T) = pressure to round-off and agrees with
    the bisection everywhere."""
    model = Simulation(problem_with()).model
    P = np.array([np.exp(log_pressure), 1e-30, 1e-3])
    T = np.array([np.exp(log_T), 1.0, 1e3])  # the last two: λ ≈ −69 and −16 (below and inside the table)
    lam = model.logit_from_pressure(P, T, e)
    assert np.all(np.abs(model.log_pressure(lam, T, e) - np.log(P)) <= 1e-11 * np.maximum(1.0, np.abs(np.log(P))))
    assert np.allclose(lam, model.logit_by_bisection(P, T, e), rtol=1e-12, atol=1e-12)


def test_the_reported_residuals_are_those_of_the_reported_unknowns():
    """The pipeline reports R at the returned unknowns as Newton evaluated it there (NewtonResult.residual_at),
    cold (damped Newton) and warm (chord Newton): equal to a fresh evaluation, row block by row block."""
    cold = solve(problem_with(vibration__theta_deg=40.0))
    warm = Simulation(problem_with(vibration__theta_deg=41.0)).solve(warm_start=cold)
    assert "damped" in cold.solver.method and "chord" in warm.solver.method
    for sol in (cold, warm):
        sim = Simulation(sol.problem)
        r = sim.compiled.residual_values(sol.discrete.unknowns, sim.p)
        assert sol.solver.residual == float(np.max(np.abs(r)))
        fresh = sim.compiled.boundary_residuals(r)
        assert {name: sol.solver.boundary_residuals[name] for name in fresh} == fresh


def test_a_residual_is_reused_only_for_the_unknowns_it_was_evaluated_at():
    """NewtonResult.residual_at: None once x is replaced (a model's cold start may hand back other unknowns
    than the Newton that evaluated r), for another discretisation or other parameters."""
    sim = Simulation(problem_with())
    sol = sim.solve()
    res = sim.newton(sol.discrete.unknowns)
    assert res.converged and res.residual_at(sim.compiled, sim.p) is not None
    assert res.residual_at(sim.compiled, sim.p + 1e-3) is None
    assert res.residual_at(sim.coarse()[1], sim.p) is None
    res.x = res.x + 1e-6
    assert res.residual_at(sim.compiled, sim.p) is None


def test_density_from_pressure_uses_its_table_inside_it():
    """Values the table of log p(λ, 1) brackets (λ ∈ [−60, 60]) are solved from it; only the others reach the
    bisection (a broken table would pass the agreement property above through the fallback)."""
    model = Simulation(problem_with()).model
    rng = np.random.default_rng(0)
    P, T = 10.0 ** rng.uniform(-6, 2, 500), 10.0 ** rng.uniform(-3, 3, 500)
    reached = []
    model.logit_by_bisection = lambda p, t, e: reached.append(len(p)) or type(model).logit_by_bisection(model, p, t, e)
    try:
        lam = model.logit_from_pressure(P, T, 0.9)
        assert reached == [] and np.all(np.abs(lam) < 60.0)
        model.logit_from_pressure(np.array([1.0, 1e-30]), np.array([1.0, 1.0]), 0.9)  # λ ≈ −69: outside
        assert reached == [1]
    finally:
        del model.logit_by_bisection


@pytest.mark.parametrize("holdup,e", [(5.0, 0.9), (0.5, 0.6), (20.0, 0.99)])
def test_the_cold_guess_table_of_isothermal_dissipation_matches_the_direct_rates(holdup, e):
    """The cold guess tabulates the isothermal dissipation rate once as w³ψ(m_t(1 − x)/w²) (the closure is
    homogeneous in T: p ∝ T, Γ ∝ T^{3/2} at fixed ν); at every grid temperature it matches the rate computed
    directly to 1e-4 relative, and a closure without that scaling gets the direct rates."""
    model = Simulation(problem_with(bed__mass_holdup=holdup, particles__restitution=e)).model
    assert model.homogeneous_in_temperature(e)
    xs = (1.0 - np.linspace(0.0, 1.0, 101) ** 2)[::-1]
    ws = np.exp(np.linspace(np.log(1e-3), np.log(1e3), 25))
    table = model.isothermal_rates(xs, holdup, e, (1e-3, 1e3))(ws)
    model.homogeneous_in_temperature = lambda e: False  # as for a closure without the scaling: direct rates
    try:
        direct = model.isothermal_rates(xs, holdup, e, (1e-3, 1e3))(ws)
    finally:
        del model.homogeneous_in_temperature
    P = holdup * (1.0 - xs[:-1])  # the direct rates are −m_t Γ/ν with ν from p(ν, w²) = m_t(1 − x)
    nu, free = model.packing(model.logit_from_pressure(P, ws[3] ** 2, e))
    expected = -holdup * model.closure.dissipation(nu, ws[3] ** 2, e, free) / nu
    np.testing.assert_allclose(direct[3, :-1], expected, rtol=1e-13)
    assert np.all(table[:, -1] == 0.0) and np.all(direct[:, -1] == 0.0) and np.all(table[:, :-1] > 0.0)
    assert np.max(np.abs(table - direct) / np.maximum(np.abs(direct), 1e-300)) < 1e-4
