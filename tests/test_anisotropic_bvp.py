"""Anisotropic free-surface problem (Chapters 4, 6): physics checks of solved cases.

One compiled problem (square array, 32 intervals) serves every case through warm
starts; the cases are those of Figs 6.5–6.8 (non-driven) and 6.36–6.40 (driven).
"""
import numpy as np
import pytest
from scipy.integrate import simpson

from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from tests.conftest import FIG51
from tests.helpers import least_second_moment


def _problem(closure="anisotropic", **changes) -> Problem:
    p = Problem.model_validate({**FIG51, "closure": closure, "solver": {"error_estimate": False}})
    for path, value in changes.items():
        p = p.replace(path.replace("__", "."), value)
    return p


@pytest.fixture(scope="module")
def normal():
    return Simulation(_problem(vibration__theta_deg=0.0)).solve()


@pytest.fixture(scope="module")
def driven(normal):
    return Simulation(_problem(vibration__phase_nt_deg=0.0)).solve(warm_start=normal)


def test_converged_with_report(normal, driven):
    for sol in (normal, driven):
        assert sol.converged and sol.solver.residual < 1e-9
        assert sol.solver.mesh_intervals == 32 and sol.flags == []
        assert max(sol.solver.boundary_residuals.values()) < 1e-9


def test_conservation_identities(normal, driven):
    for sol in (normal, driven):
        ident = sol.identities
        assert ident["base_normal_stress"] < 10 * sol.problem.solver.tolerance  # P_nn(0) = m_t (algebraic, to tol)
        assert ident["mass_integral"] < 1e-5  # ∫ν dz = m_t (Simpson on the profile grid)
        assert ident["energy_balance"] < 1e-8  # q_ii(0) = ∫ −dq_ii/dz dz
        assert ident["shear_stress"] < 1e-12  # S_nt = S_nτ = 0 everywhere


def test_no_motion_when_tangential_vibration_is_out_of_phase(normal):
    pr = normal.profiles
    assert np.max(np.abs(pr["u_t"])) < 1e-10 and np.max(np.abs(pr["u_tau"])) < 1e-10
    assert abs(normal.summary["mass_flow_t"]) < 1e-10


def test_normal_vibration_heats_normal_direction_most_and_tangential_hook(normal):
    s, pr = normal.summary, normal.profiles
    assert s["T_n_base"] > s["T_t_base"] and s["T_n_base"] > s["T_tau_base"]
    assert s["T_t_base"] == pytest.approx(s["T_tau_base"], rel=1e-9)  # no tangential vibration at θ = 0
    near = pr["z"] < 1.0
    i = int(np.argmax(pr["T_t"][near]))
    assert 0 < i and pr["T_t"][near][i] > 1.2 * pr["T_t"][0]  # T_t rises off the floor, then falls (Fig 6.7)
    assert s["T_n_top"] > s["T_t_top"]  # anisotropy persists to the free surface (Fig 6.10)


def test_driven_flow_in_plane_of_vibration(driven):
    s, pr = driven.summary, driven.profiles
    assert s["u_t_base"] > 0.1 and abs(s["u_tau_base"]) < 1e-10 and abs(s["mass_flow_tau"]) < 1e-10
    assert s["u_t_top"] != pytest.approx(s["u_t_base"], rel=1e-3)  # non-uniform velocity (Chapter 6)
    flow = simpson(pr["nu"] * pr["u_t"], x=pr["z"])
    assert flow == pytest.approx(s["mass_flow_t"], rel=1e-4)  # ∫ν u dz, up to the profiles' 1e-6 top


def test_square_array_swapping_t_and_tau_swaps_results(driven):
    swapped = Simulation(_problem(vibration__phi_deg=90.0, vibration__phase_nt_deg=90.0,
                                  vibration__phase_ntau_deg=0.0)).solve(warm_start=driven)
    a, b = driven.summary, swapped.summary
    for x, y in (("T_t_base", "T_tau_base"), ("T_tau_base", "T_t_base"), ("u_t_top", "u_tau_top"),
                 ("mass_flow_t", "mass_flow_tau"), ("T_n_base", "T_n_base")):
        assert b[y] == pytest.approx(a[x], rel=1e-7)


@pytest.mark.parametrize("angle", [60.0, 90.0])
def test_arrays_symmetric_about_t_give_no_motion_in_tau(driven, angle):
    sol = Simulation(_problem(boundary__kind="skew", boundary__angle_deg=angle,
                              vibration__phase_nt_deg=0.0)).solve(warm_start=driven)
    assert sol.converged
    assert abs(sol.summary["u_tau_base"]) < 1e-9 and abs(sol.summary["mass_flow_tau"]) < 1e-9
    assert abs(sol.summary["u_t_base"]) > 0.05


def test_mesh_and_truncation_convergence(driven):
    keys = ("T_sqrt_base", "T_n_base", "T_t_base", "nu_max", "beta", "u_t_base", "u_t_top", "mass_flow_t")
    fine = Simulation(driven.problem.replace("solver.mesh_intervals", 64)).solve(warm_start=driven)
    deep = Simulation(driven.problem.replace("solver.truncation_depth", 32.0)).solve(warm_start=driven)
    for k in keys:
        assert fine.summary[k] == pytest.approx(driven.summary[k], rel=1e-5)
        assert deep.summary[k] == pytest.approx(driven.summary[k], rel=1e-7)


def test_dense_closure_solves_and_differs(driven):
    dense = Simulation(_problem("dense", vibration__phase_nt_deg=0.0)).solve(warm_start=driven)
    assert dense.converged and dense.identities["energy_balance"] < 1e-8
    assert dense.summary["T_sqrt_base"] != pytest.approx(driven.summary["T_sqrt_base"], rel=1e-3)


def test_anisotropic_close_to_isotropic_far_from_floor(normal):
    iso = Simulation(normal.problem.replace("closure", "isotropic")).solve()
    assert normal.summary["beta"] == pytest.approx(iso.summary["beta"], rel=0.1)
    assert normal.summary["T_sqrt_base"] == pytest.approx(iso.summary["T_sqrt_base"], rel=0.1)


def test_local_state_feeds_velocity_distribution(normal):
    """The local state handed to the velocity distributions (Figs 6.9-6.11) is the solved bed's at that height:
    its T, K̂, ∇T, ν match the profiles, and the marginals' second moments are the profiles' T_n, T_t, T_τ."""
    from scipy.interpolate import CubicSpline

    from granmodel.closures.radial import LunSavage
    from granmodel.closures.velocity_distribution import marginal_distribution

    z0 = 3.0
    ls = normal.local_state(z0)
    prof = {k: float(CubicSpline(normal.profiles["z"], normal.profiles[k])(z0))
            for k in ("T", "T_t", "T_tau", "T_n", "k12", "k13", "k23", "dT_dz", "nu")}
    assert ls["T"] == pytest.approx(prof["T"], rel=1e-5)
    assert ls["nu"] == pytest.approx(prof["nu"], rel=1e-5)
    assert ls["gradT"][2] == pytest.approx(prof["dT_dz"], rel=1e-4)
    assert ls["e"] == normal.problem.particles.restitution
    assert ls["G"] == pytest.approx(float(LunSavage(normal.problem.closure.packing_limit).G(ls["nu"])), rel=1e-12)
    np.testing.assert_allclose(ls["Khat"], ls["Khat"].T)
    assert np.trace(ls["Khat"]) == pytest.approx(0.0, abs=1e-12 * ls["T"])
    for (i, j), key in (((0, 1), "k12"), ((0, 2), "k13"), ((1, 2), "k23")):
        assert ls["Khat"][i, j] == pytest.approx(prof[key], abs=1e-5 * ls["T"])
    assert prof["T_n"] > 1.1 * prof["T_t"]  # normal vibration: the components differ, so an index slip shows
    for i, key in enumerate(("T_t", "T_tau", "T_n")):
        C = np.linspace(-8, 8, 4001) * np.sqrt(ls["T"])
        P = marginal_distribution(C, i, ls["T"], ls["Khat"], ls["gradT"], ls["G"], ls["e"])
        assert simpson(P, x=C) == pytest.approx(1.0, rel=1e-6)
        assert simpson(C**2 * P, x=C) == pytest.approx(prof[key], rel=1e-5)  # ⟨C_i²⟩ = T + K̂_ii = T_i(z)


@pytest.fixture(scope="module")
def inclined():
    """Φ = 1°, no vibrational drive (ξ = 90°): gravity alone drives the flow down the slope."""
    return Simulation(_problem(bed__inclination_deg=1.0)).solve()


def test_inclined_bed_converges_with_its_shear_stress(inclined):
    sol = inclined
    assert sol.converged and sol.solver.residual < 1e-9
    assert [f.split(":")[0] for f in sol.flags] == ["inclined_truncated_top"]  # solved on ζ <= 10
    ids = sol.identities
    assert ids["shear_stress"] < 1e-12  # S_nt = −m_t sinΦ (1 − x), S_nτ = 0 at every height
    assert ids["base_normal_stress"] < 10 * sol.problem.solver.tolerance  # P_nn(0) = m_t cos Φ
    assert ids["energy_balance"] < 1e-8 and ids["mass_integral"] < 1e-5
    s, u = sol.summary, sol.profiles["u_t"]
    assert 0.0 < s["u_t_base"] < u[len(u) // 2] < s["u_t_top"]  # sheared downhill, faster on top
    assert abs(s["u_tau_top"]) < 1e-9 and s["mass_flow_t"] > 0.0


def test_inclined_bed_does_not_depend_on_the_truncation(inclined):
    shallow = Simulation(inclined.problem.replace("solver.truncation_depth", 8.0)).solve(warm_start=inclined)
    assert shallow.converged
    for key in ("T_sqrt_base", "T_n_base", "u_t_base", "nu_base", "beta", "mass_flow_t"):
        assert shallow.summary[key] == pytest.approx(inclined.summary[key], rel=1e-6)
    assert shallow.summary["u_t_top"] == pytest.approx(inclined.summary["u_t_top"], rel=1e-2)  # at ζ = 8 vs 10


def test_steep_inclined_bed_is_reported_not_faked():
    sol = Simulation(_problem(bed__inclination_deg=15.0)).solve()
    assert not sol.converged and "Φ continuation from the flat bed stopped" in sol.solver.message
    assert any("not converged" in f for f in sol.flags)


def test_non_realisable_second_moment_is_flagged(driven):
    """E = 36 drives T_τ(0) = T + k̂22 below zero (the closure is linear in K̂): flagged, not hidden."""
    strong = Simulation(driven.problem.replace("vibration.energy", 36.0)).solve()
    assert strong.converged and strong.summary["T_tau_base"] < 0.0
    assert any(f.startswith("non_realisable_second_moment") for f in strong.flags)
    assert least_second_moment(driven) > 0.0


def test_a_failed_inclined_solve_reports_the_residual_of_its_unknowns():
    """The inclined-bed cold start hands back the Φ continuation's unknowns, not those of the Newton whose
    residual it keeps: the reported residual and boundary residuals are still R at the reported unknowns
    (found by review: they were the other Newton's, 2 015 897 against 2 031 654)."""
    from tests.conftest import DRIVEN

    problem = Problem.model_validate({**DRIVEN, "closure": "anisotropic"}).replace("bed.inclination_deg", 45)
    sol = Simulation(problem.replace("solver.error_estimate", False)).solve()
    sim = Simulation(sol.problem)
    r = sim.compiled.residual_values(sol.discrete.unknowns, sim.p)
    assert sol.solver.residual == float(np.max(np.abs(r)))
    fresh = sim.compiled.boundary_residuals(r)
    assert {name: sol.solver.boundary_residuals[name] for name in fresh} == fresh
