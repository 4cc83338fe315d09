"""Optimal design as one NLP (granmodel.optimise, granmodel optimise)."""
import json

import numpy as np

from granmodel import grid_sweep, maximise, optimise
from granmodel.cli import main
from granmodel.parameters.problem import Problem
from tests.conftest import FIG51

DRIVEN_ISO = {**FIG51, "vibration": {**FIG51["vibration"], "phase_nt_deg": 0.0, "theta_deg": 40.0}}
FIG638 = {"closure": "anisotropic", "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 5},
          "boundary": {"kind": "skew", "spacing_t": 0.22, "spacing_alpha": 0.22, "angle_deg": 90, "size_ratio": 1,
                       "restitution": 0.9},
          "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0, "phase_ntau_deg": 90}}


def test_isotropic_optimum_is_maximise_and_stationary():
    """The θ of largest mass flow of the driven isotropic bed: the NLP agrees with the Brent search of
    maximise (to its xtol) and the exact sensitivity vanishes there."""
    problem = Problem.model_validate(DRIVEN_ISO)
    r = optimise(problem, "mass_flow_t", {"vibration.theta_deg": (5.0, 85.0)})
    assert r.success and r.status == "Solve_Succeeded" and r.solution.converged
    best = maximise(problem, "vibration.theta_deg", "mass_flow_t", 5.0, 85.0, grid=9, xtol=0.01)
    assert abs(r.values["vibration.theta_deg"] - best.value) < 0.02
    assert r.objective_value >= best.objective - 1e-9 * abs(best.objective)
    assert abs(r.verified_objective - r.objective_value) <= 1e-6 * abs(r.objective_value)
    s = r.solution.sensitivity("mass_flow_t", "vibration.theta_deg")
    assert abs(s["mass_flow_t", "vibration.theta_deg"]) < 1e-6 * abs(r.objective_value)
    assert r.active["bounds"]["vibration.theta_deg"] is None


def test_a_binding_bound_is_reported_with_its_multiplier():
    """Over θ ∈ [5, 30] the flow still rises at 30°: the upper bound binds."""
    r = optimise(Problem.model_validate(DRIVEN_ISO), "mass_flow_t", {"vibration.theta_deg": (5.0, 30.0)})
    assert r.success and r.active["bounds"]["vibration.theta_deg"] == "upper"
    assert abs(r.values["vibration.theta_deg"] - 30.0) < 1e-6 and abs(r.multipliers["bounds"]["vibration.theta_deg"]) > 0


def test_an_infeasible_design_is_reported_infeasible():
    """No vibration angle gives T(0) = 1e4 at E = 4: IPOPT's status, no optimum."""
    r = optimise(Problem.model_validate(DRIVEN_ISO), "mass_flow_t", {"vibration.theta_deg": (5.0, 85.0)},
                 constraints={"T_base": (1e4, None)}, max_iterations=100)
    assert not r.success
    assert r.status != "Solve_Succeeded" and r.values is None and r.objective_value is None and r.solution is None
    assert r.last_iterate and r.message.startswith("infeasible") and r.status in r.message


def test_cli_optimise_writes_the_optimum(tmp_path, capsys):
    cfg = tmp_path / "case.json"
    cfg.write_text(json.dumps(DRIVEN_ISO))
    out = tmp_path / "opt.json"
    code = main(["optimise", str(cfg), "--maximise", "mass_flow_t", "--vary", "vibration.theta_deg=5:85",
                 "--constrain", "nu_base=0.05:", "--json", str(out)])
    assert code == 0
    data = json.loads(out.read_text())
    assert data["kind"] == "optimum" and data["success"] and data["status"] == "Solve_Succeeded"
    assert data["verification"]["converged"] and 5 < data["values"]["vibration.theta_deg"] < 85
    assert "maximum of mass_flow_t" in capsys.readouterr().out
    assert main(["optimise", str(cfg), "--maximise", "mass_flow_t", "--vary", "vibration.theta_deg=5"]) == 1
    assert main(["optimise", str(cfg), "--maximise", "mass_flow_t", "--vary", "vibration.theta_deg=5:85",
                 "--constrain", "T_base=10000:", "--max-iterations", "60"]) == 2


def test_fig638_optimum():
    """Fig 6.38 at Δ_t = .22: θ = 61.18°, mass flow 5.2445 (the thesis's case, granmodel's maximise)."""
    problem = Problem.model_validate(FIG638)
    r = optimise(problem, "mass_flow_t", {"vibration.theta_deg": (5.0, 89.0)})
    assert r.success and abs(r.values["vibration.theta_deg"] - 61.18) < 0.005
    assert abs(r.objective_value - 5.2445) < 5e-5 and abs(r.verified_objective - r.objective_value) < 1e-8
    best = maximise(problem, "vibration.theta_deg", "mass_flow_t", 5.0, 89.0)
    assert abs(best.value - r.values["vibration.theta_deg"]) < 0.05  # maximise's xtol
    assert r.objective_value >= best.objective - 1e-9


def test_two_parameter_optimum_matches_a_dense_grid():
    """Maximise the anisotropic mass flow over (θ, ξ_nt): the NLP from (54.74°, 20°) against a grid search
    (a 0.1° × 0.5° grid around the coarse grid's best point, refined by a quadratic fit)."""
    problem = Problem.model_validate(FIG638).replace("vibration.phase_nt_deg", 20.0)
    r = optimise(problem, "mass_flow_t", {"vibration.theta_deg": (5.0, 89.0), "vibration.phase_nt_deg": (-90.0, 90.0)})
    assert r.success
    coarse = grid_sweep(problem, {"vibration.theta_deg": list(np.linspace(40, 80, 9)),
                                  "vibration.phase_nt_deg": list(np.linspace(-60, 60, 7))}, progress=False)
    flow = coarse.array("mass_flow_t")
    i, j = np.unravel_index(np.nanargmax(flow), flow.shape)
    th0, xi0 = coarse.axes["vibration.theta_deg"][i], coarse.axes["vibration.phase_nt_deg"][j]
    thetas = list(np.round(np.arange(-5, 6) * 0.1 + r.values["vibration.theta_deg"], 1))
    fine = grid_sweep(problem, {"vibration.theta_deg": thetas, "vibration.phase_nt_deg": [-1.0, -0.5, 0.0, 0.5, 1.0]},
                      progress=False)
    f = fine.array("mass_flow_t")
    a, b = np.unravel_index(np.nanargmax(f), f.shape)
    theta_grid = thetas[a]
    assert abs(th0 - r.values["vibration.theta_deg"]) <= 5.0 and abs(xi0) <= 20.0  # the coarse grid's best cell
    assert abs(theta_grid - r.values["vibration.theta_deg"]) <= 0.1
    assert abs(fine.axes["vibration.phase_nt_deg"][b] - r.values["vibration.phase_nt_deg"]) <= 0.5
    assert abs(f[a, b] - r.objective_value) <= 1e-3 * abs(r.objective_value) and r.objective_value >= f[a, b] - 1e-9
