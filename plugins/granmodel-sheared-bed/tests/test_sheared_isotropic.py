"""The sheared isotropic model plugin: registration, Φ = 0 = granmodel's isotropic model, identities,
an inclined bed, symmetries, and the 1-D components against the tensor core."""
from pathlib import Path

import numpy as np
import pytest
from granmodel_sheared_bed import ShearedIsotropic
from granmodel_sheared_bed.components import shear_components

from granmodel import Problem, registry, solve
from granmodel.closures import tensor
from granmodel.closures.isotropic import IsotropicJR85
from granmodel.closures.radial import LunSavage
from granmodel.models.base import ModelMismatchError

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
INCLINATION = 5.0


def isotropic_problem(name: str, **updates) -> Problem:
    p = Problem.from_file(EXAMPLES / name)
    return p.model_copy(update={"closure": p.closure.model_copy(update={"name": "isotropic"}), **updates})


def sheared(problem: Problem) -> Problem:
    return problem.model_copy(update={"model": "sheared_isotropic"})


@pytest.fixture(scope="module")
def inclined():
    return solve(sheared(isotropic_problem("fig6_driven.yaml")).replace("bed.inclination_deg", INCLINATION))


def test_registered():
    assert registry.models["sheared_isotropic"] is ShearedIsotropic
    p = Problem.model_validate({**isotropic_problem("fig5_1.yaml").model_dump(), "model": "sheared_isotropic"})
    assert registry.model_name(p) == "sheared_isotropic"
    names = {o.name for o in ShearedIsotropic.summary_outputs}
    assert {"u_t_base", "u_t_top", "u_tau_base", "u_tau_top", "mass_flow_t", "mass_flow_tau"} <= names
    assert {o.name for o in registry.models["anisotropic"].summary_outputs} >= {
        "u_t_base", "u_t_top", "mass_flow_t"}  # the same keys as the anisotropic model


def test_rejects_what_it_cannot_solve():
    with pytest.raises(ModelMismatchError, match="isotropic"):
        solve(Problem.from_file(EXAMPLES / "fig6_driven.yaml").model_copy(update={"model": "sheared_isotropic"}))
    flat = sheared(isotropic_problem("fig5_1.yaml")).replace("boundary", {"kind": "flat", "restitution": 0.9})
    with pytest.raises(ModelMismatchError, match="tangential momentum"):
        solve(flat.replace("bed.inclination_deg", 2.0))


@pytest.mark.parametrize("config", ["fig5_1.yaml", "fig6_driven.yaml"])
def test_horizontal_bed_is_the_isotropic_model(config):
    """Φ = 0: no shear stress anywhere, so the model is granmodel's isotropic model with its uniform slip."""
    problem = isotropic_problem(config)
    iso, sh = solve(problem), solve(sheared(problem))
    assert iso.converged and sh.converged
    assert sh.solver.mesh_intervals == iso.solver.mesh_intervals
    scale = max(iso.summary["T_sqrt_base"], 1.0)
    for key, value in iso.summary.items():
        if isinstance(value, float):
            err = abs(sh.summary[key] - value) / (scale if key.startswith(("u_", "slip")) else max(abs(value), 1e-12))
            assert err < 1e-8, (key, value, sh.summary[key])
    assert sh.summary["u_t_base"] == pytest.approx(iso.summary["u_t"], abs=1e-8 * scale)
    assert sh.summary["u_t_top"] == pytest.approx(iso.summary["u_t"], abs=1e-8 * scale)
    assert sh.summary["mass_flow_t"] == pytest.approx(problem.bed.mass_holdup * iso.summary["u_t"], abs=1e-8 * scale)
    z = np.array([0.0, 0.5, 2.0, 6.0, 10.0])
    for name in ("nu", "T", "q", "u_t", "u_tau"):
        np.testing.assert_allclose(sh.evaluate(name, z), iso.evaluate(name, z), rtol=1e-8, atol=1e-10 * scale)
    assert np.max(np.abs(sh.profiles["du_t_dz"])) < 1e-12


def test_identities_with_viscous_work(inclined):
    """P_nn(0) = m_t cos Φ, ∫ν dz = m_t, q(0) = ∫(−Γ_ii − 2 P_i3 du_i/dz) dz, M_t = S_nt(0), and gravity's
    power = viscous heating + slip work."""
    assert inclined.converged
    ids = inclined.identities
    assert set(ids) >= {"base_normal_stress", "mass_integral", "energy_balance", "base_shear_stress",
                        "mechanical_power"}
    assert ids["base_normal_stress"] < 1e-10 and ids["base_shear_stress"] < 1e-10
    assert ids["energy_balance"] < 1e-9 and ids["mechanical_power"] < 1e-9
    assert ids["mass_integral"] < 1e-6  # Simpson on the profile grid
    m_t, phi = inclined.problem.bed.mass_holdup, np.radians(INCLINATION)
    state = inclined.local_state(0.0)
    p0 = IsotropicJR85(LunSavage(0.65)).pressure(state["nu"], state["T"], state["e"])
    assert p0 == pytest.approx(m_t * np.cos(phi), rel=1e-10)
    np.testing.assert_allclose(inclined.profiles["S_nt"][0], -m_t * np.sin(phi), rtol=1e-12)
    boundary = inclined.solver.boundary_residuals
    assert max(boundary.values()) < 1e-9 and {"energy_base", "momentum_base", "flux_top"} <= set(boundary)


def test_inclined_bed_shears(inclined):
    """Φ = 5°: converged to the target error, the bed slides down the slope faster with height."""
    s = inclined.summary
    assert inclined.converged and inclined.solver.error_estimate <= inclined.problem.solver.target_error
    assert not inclined.flags
    u = inclined.profiles["u_t"]
    assert np.all(np.diff(u) > -1e-12) and np.all(inclined.profiles["du_t_dz"] >= 0.0)
    assert s["u_t_top"] > 1.5 * s["u_t_base"] > 0.0
    assert s["u_t"] == s["u_t_base"] == pytest.approx(u[0])
    assert s["u_t_base"] * 5.0 < s["mass_flow_t"] < s["u_t_top"] * 5.0  # mass-weighted mean between floor and top
    assert abs(s["u_tau_base"]) < 1e-9 and abs(s["mass_flow_tau"]) < 1e-9  # no drive or weight along τ
    flat = solve(isotropic_problem("fig6_driven.yaml"))
    assert s["u_t_base"] > flat.summary["u_t"]  # the weight adds to the vibrational drive (ξ_nt = 0)
    assert s["T_sqrt_base"] > flat.summary["T_sqrt_base"]  # viscous and slip heating


def test_mirror_tau(inclined):
    """τ → −τ (the square array's mirror across t): ξ_nτ → ξ_nτ + 180° reverses u_τ, keeps u_t and T."""
    p = inclined.problem.replace("vibration.phi_deg", 45.0).replace("vibration.phase_ntau_deg", 0.0)
    a, b = solve(p), solve(p.replace("vibration.phase_ntau_deg", 180.0))
    assert a.converged and b.converged and abs(a.summary["u_tau_base"]) > 1e-2
    for key in ("u_tau_base", "u_tau_top", "mass_flow_tau"):
        assert b.summary[key] == pytest.approx(-a.summary[key], rel=1e-8)
    for key in ("u_t_base", "u_t_top", "mass_flow_t", "T_sqrt_base", "beta"):
        assert b.summary[key] == pytest.approx(a.summary[key], rel=1e-8)


def test_phase_reversal_on_a_horizontal_bed():
    """Φ = 0, ξ_nt → ξ_nt + 180°: the slip reverses (the array's half turn)."""
    p = sheared(isotropic_problem("fig6_driven.yaml"))
    a, b = solve(p), solve(p.replace("vibration.phase_nt_deg", 180.0))
    assert a.summary["u_t_top"] == pytest.approx(-b.summary["u_t_top"], rel=1e-8)
    assert a.summary["mass_flow_t"] == pytest.approx(-b.summary["mass_flow_t"], rel=1e-8)


@pytest.mark.parametrize("nu", [1e-5, 0.1, 0.3, 0.55])
def test_components_are_the_nearly_elastic_closure(nu):
    """From the tensor core: P_31 = −μE du_t/dz (2.44)–(2.46), P_33 = the closure's p (2.41), the viscous
    work 2μE|du/dz|², and the shear factor of the dissipation (2.38) — 1 without shear."""
    closure = IsotropicJR85(LunSavage(0.65))
    T, dut, dutau = 1.7, 0.4, -0.25
    c = shear_components(closure, nu, T, dut, dutau)
    mu, E = tensor.nearly_elastic_viscosity(nu, closure.radial.G(nu), T, 1.0)
    assert c["S_nt"] == pytest.approx(-mu * E * dut, rel=1e-12)
    assert c["S_ntau"] == pytest.approx(-mu * E * dutau, rel=1e-12)
    assert c["P_nn"] == pytest.approx(closure.pressure(nu, T, 0.9), rel=1e-12)
    assert c["work"] == pytest.approx(2.0 * mu * E * (dut**2 + dutau**2), rel=1e-12)
    assert c["dissipation_factor"] > 1.0
    assert shear_components(closure, nu, T, 0.0, 0.0)["dissipation_factor"] == pytest.approx(1.0, abs=1e-15)
    # the ratio tr γ(K̂, D)/tr γ(0, 0) is independent of the e at which (2.38) is evaluated
    K, L = c["Khat"], np.array([[0, 0, dut], [0, 0, dutau], [0, 0, 0]], float)
    G = closure.radial.G(nu)
    for e in (0.3, 0.9):
        ratio = np.trace(tensor.gamma_source(nu, G, T, np.asarray(K, float), 0.5 * (L + L.T), e)) / np.trace(
            tensor.gamma_source(nu, G, T, np.zeros((3, 3)), np.zeros((3, 3)), e))
        assert ratio == pytest.approx(c["dissipation_factor"], rel=1e-12)


def test_steep_bed_is_never_reported_converged_unless_it_is():
    """Beyond Φ ≈ 18° the Φ continuation stalls (the bed heats up and dilates without bound on this
    branch): the result must say so, never pass as converged."""
    s = solve(sheared(isotropic_problem("fig6_driven.yaml")).replace("bed.inclination_deg", 25.0))
    if s.converged:
        assert s.solver.residual <= s.problem.solver.tolerance and s.identities["energy_balance"] < 1e-8
    else:
        assert s.summary["converged"] is False and any("not converged" in f for f in s.flags)
        assert "Φ continuation" in s.solver.message


def test_generic_model_validation():
    """granmodel's generic model checks (declaration, closure contract, solved problems, A-B-A, warm start)."""
    from granmodel.testing import check_model

    report = check_model("sheared_isotropic", examples=3)
    assert report.passed, str(report)
