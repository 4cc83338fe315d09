"""Exact sensitivities (granmodel.sensitivity, Solution.sensitivity) against central differences."""
import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from granmodel import InputError, registry
from granmodel.parameters.problem import Problem
from granmodel.sensitivity import ParameterMap, finite_difference
from granmodel.simulation import Simulation, solve
from tests.conftest import FIG51, budget

INPUTS = ("vibration.theta_deg", "vibration.phi_deg", "vibration.phase_nt_deg", "vibration.phase_ntau_deg",
          "vibration.energy", "bed.mass_holdup", "particles.restitution", "boundary.restitution",
          "boundary.spacing_t", "boundary.spacing_alpha", "boundary.angle_deg", "boundary.size_ratio")
OUTPUTS = ["T_sqrt_base", "T_top", "nu_base", "nu_max", "beta", "beta_d", "u_t", "u_tau", "mass_flow_t", "q_base"]
RELATIVE = 1e-5


def skew(theta, phi, xi_nt, xi_nta, energy, m_t, e, alpha=70.0, spacing=0.1, closure="isotropic", spacing_alpha=0.05):
    cfg = {**FIG51, "closure": closure, "particles": {"restitution": e}, "bed": {"mass_holdup": m_t},
           "boundary": {"kind": "skew", "spacing_t": spacing, "spacing_alpha": spacing_alpha, "angle_deg": alpha,
                        "size_ratio": 1.0, "restitution": 0.9},
           "vibration": {"energy": energy, "theta_deg": theta, "phi_deg": phi,
                         "phase_nt_deg": xi_nt, "phase_ntau_deg": xi_nta}}
    return Problem.model_validate(cfg)


def agree(exact, fd):
    scale = np.maximum(np.abs(fd), 1e-6)  # derivatives below 1e-6 are compared absolutely
    return np.abs(np.asarray(exact) - np.asarray(fd)) / scale


@settings(max_examples=budget("cold"), deadline=None,  # two solved problems by default, 30 under "deep"
          phases=[Phase.explicit, Phase.reuse, Phase.generate])  # solved problems: no shrinking
@given(theta=st.floats(20.0, 80.0), phi=st.floats(10.0, 80.0), xi_nt=st.floats(10.0, 170.0),
       xi_nta=st.floats(10.0, 170.0), energy=st.floats(1.0, 8.0), m_t=st.floats(2.0, 8.0), e=st.floats(0.7, 0.95),
       path=st.sampled_from(INPUTS))
def test_sensitivities_agree_with_central_differences(theta, phi, xi_nt, xi_nta, energy, m_t, e, path):
    sol = solve(skew(theta, phi, xi_nt, xi_nta, energy, m_t, e).replace("solver.tolerance", 1e-12))
    assert sol.converged
    s = sol.sensitivity(OUTPUTS, path)
    value = ParameterMap(sol.problem, Simulation(sol.problem).model, [path]).values0[0]
    fd = finite_difference(sol, OUTPUTS, path, 1e-3 * (1.0 + abs(value)))
    err = agree(s.matrix[:, 0], fd)
    assert np.all(err < RELATIVE), dict(zip(OUTPUTS, err))


def test_anisotropic_sensitivities_of_the_fig638_case():
    """The driven anisotropic case: mass flow, floor and top values, heights in θ, ξ_nt, E, e_w, Δ_t."""
    sol = solve(skew(61.0, 0.0, 20.0, 90.0, 4.0, 5.0, 0.9, alpha=90.0, spacing=0.22, closure="anisotropic", spacing_alpha=0.22)
                .replace("solver.tolerance", 1e-12))
    outputs = ["mass_flow_t", "T_n_base", "T_t_top", "nu_base", "nu_max", "beta", "u_t_top"]
    inputs = ["vibration.theta_deg", "vibration.phase_nt_deg", "boundary.restitution", "boundary.spacing_t"]
    s = sol.sensitivity(outputs, inputs)
    assert "difference" in s.methods["boundary.spacing_t"] and "exact" in s.methods["vibration.theta_deg"]
    for j, path in enumerate(inputs):
        fd = finite_difference(sol, outputs, path, 2e-3 if path.startswith("vibration") else 1e-3)
        err = agree(s.matrix[:, j], fd)
        assert np.all(err < RELATIVE), (path, dict(zip(outputs, err)))


def test_sensitivity_needs_a_symbolic_output_and_a_numeric_input():
    sol = solve(skew(50.0, 20.0, 30.0, 60.0, 4.0, 5.0, 0.9))
    with pytest.raises(InputError, match="not summary outputs"):
        sol.sensitivity("no_such_output", "vibration.theta_deg")
    with pytest.raises(InputError, match="not a numeric input"):
        sol.sensitivity("T_base", "boundary.kind")


def test_an_inherited_symbolic_summary_is_refused():
    """A model that evaluates its outputs itself but inherits another model's symbolic summary (the sheared-bed
    plugin subclasses the isotropic model) must not be differentiated through the wrong formulas."""
    if "sheared_isotropic" not in registry.models:
        pytest.skip("the sheared-bed plugin is not installed")
    sol = solve(skew(50.0, 20.0, 30.0, 60.0, 4.0, 5.0, 0.9).replace("model", "sheared_isotropic"))
    with pytest.raises(InputError, match="inherits symbolic_summary"):
        sol.sensitivity("mass_flow_t", "vibration.theta_deg")


def test_an_undefined_output_is_not_differentiated():
    """ξ_nt = ξ_nτ = 90° on a symmetric drive: no slip; its direction is 0 by convention, not a smooth function."""
    sol = solve(Problem.model_validate(FIG51))
    with pytest.raises(InputError, match="not differentiable"):
        sol.sensitivity("slip_direction_deg", "vibration.theta_deg")


def test_parameter_map_expression_matches_the_models_vector():
    """The CasADi map input → p (used by optimise) reproduces the model's own parameter vector away from the
    base point, for β and affine inputs together; a rule-dependent input is refused as a design variable."""
    problem = skew(50.0, 20.0, 30.0, 60.0, 4.0, 5.0, 0.9)
    sim = Simulation(problem)
    paths = ["vibration.theta_deg", "vibration.phase_ntau_deg", "vibration.energy", "boundary.restitution"]
    pmap = ParameterMap(problem, sim.model, paths)
    assert pmap.check_expression([57.0, 75.0, 5.5, 0.8]) < 1e-12  # round-off of the affine slopes
    assert np.allclose(pmap.numeric(pmap.values0), pmap.p0, rtol=0, atol=0)
    with pytest.raises(InputError, match="cannot be a design variable"):
        ParameterMap(problem, sim.model, ["boundary.size_ratio"]).check_expression([1.1])
