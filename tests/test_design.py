"""Optimal design as one NLP (granmodel.optimise, granmodel optimise), and in the reduced space for the
floor geometry (granmodel.studies.reduced)."""
import dataclasses
import json
import logging
from pathlib import Path

import numpy as np
import pytest

from granmodel import InputError, grid_sweep, maximise, optimise
from granmodel.cli import main
from granmodel.parameters.problem import Problem
from granmodel.sensitivity import replace_all
from granmodel.simulation import solve
from tests.conftest import FIG51

DRIVEN = Path(__file__).resolve().parents[1] / "examples" / "fig6_driven.yaml"
THREE = ("vibration.theta_deg", "vibration.phase_nt_deg", "vibration.phi_deg")
# φ < 0 is outside the configuration's range but the NLP's map is smooth through φ = 0 (the mirror image);
# with φ ∈ [0, 90] the optimum sits on the bound with zero slope and IPOPT stops short (docs/design.md)
THREE_BOUNDS = {THREE[0]: (5.0, 89.0), THREE[1]: (-90.0, 90.0), THREE[2]: (-90.0, 90.0)}
GRID_DOMAIN = {**THREE_BOUNDS, THREE[2]: (0.0, 90.0)}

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


def test_progress_is_logged_per_iterate_without_changing_the_optimum(caplog):
    """At INFO, one line per IPOPT iterate (carrying the design inputs) and a summary line; the optimum is
    the one found without the progress callback."""
    problem = Problem.model_validate(DRIVEN_ISO)
    quiet = optimise(problem, "mass_flow_t", {"vibration.theta_deg": (5.0, 85.0)})
    with caplog.at_level(logging.INFO, logger="granmodel.studies.design"):
        r = optimise(problem, "mass_flow_t", {"vibration.theta_deg": (5.0, 85.0)})
    steps = [rec for rec in caplog.records if hasattr(rec, "design")]
    assert len(steps) >= r.iterations + 1 and steps[0].iteration == 0
    assert steps[0].design["vibration.theta_deg"] == 40.0  # the start: DRIVEN_ISO
    assert abs(steps[-1].design["vibration.theta_deg"] - r.values["vibration.theta_deg"]) < 1e-9
    assert abs(steps[-1].objective_value - r.objective_value) < 1e-9 * abs(r.objective_value)
    summary = caplog.records[-1].getMessage()
    assert summary.startswith("optimise mass_flow_t: success (Solve_Succeeded)") and f"{r.iterations} IPOPT" in summary
    assert r.values == quiet.values and r.iterations == quiet.iterations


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


def _three_parameter_optimum():
    start = Problem.from_file(DRIVEN).replace(THREE[1], 20.0).replace(THREE[2], 20.0)
    return optimise(start, "mass_flow_t", THREE_BOUNDS)


def test_three_parameter_optimum_is_fig638_and_beats_its_neighbours():
    """Max mass flow along t over (θ, ξ_nt, φ) at E = 4 (fig6_driven.yaml) from (54.74°, 20°, 20°): the
    Fig 6.38 optimum (θ = 61.18°, in-phase, no τ-vibration), and no point 0.1° / 0.5° away flows more."""
    r = _three_parameter_optimum()
    assert r.success and r.status == "Solve_Succeeded"
    th, xi, phi = (r.values[p] for p in THREE)
    assert abs(th - 61.18) < 0.005 and abs(xi) < 1e-6 and abs(phi) < 1e-6
    assert abs(r.objective_value - 5.2445) < 5e-5 and abs(r.verified_objective - r.objective_value) < 1e-8
    base = r.solution.problem
    for path, step in zip(THREE, (0.1, 0.5, 0.5)):
        for sign in ((1,) if path == THREE[2] else (-1, 1)):  # φ >= 0 in a configuration
            s = solve(base.replace(path, r.values[path] + sign * step))
            assert s.converged and s.summary["mass_flow_t"] < r.objective_value, (path, sign)


def _least_energy(closure):
    problem = Problem.from_file(DRIVEN).replace("closure", closure).replace("vibration.theta_deg", 61.18)
    r = optimise(problem, "mass_flow_t", {"vibration.energy": (0.25, 4.0)},
                 constraints={"mass_flow_t": (3.0, None)}, maximise=False)
    return problem, r


@pytest.mark.parametrize("closure", ["anisotropic", "isotropic"])
def test_least_energy_for_a_required_mass_flow(closure):
    """The least E with mass_flow_t >= 3 at θ = 61.18°, ξ_nt = 0 (posed as: minimise the flow over E subject
    to flow >= 3; the flow rises with E): the constraint binds, and 0.1 % less E falls short, 0.1 % more does not."""
    problem, r = _least_energy(closure)
    assert r.success and r.active["constraints"]["mass_flow_t"] == "lower"
    assert r.active["bounds"]["vibration.energy"] is None
    assert abs(r.objective_value - 3.0) < 1e-8 and abs(r.verified_objective - 3.0) < 1e-6
    E = r.values["vibration.energy"]
    below = solve(problem.replace("vibration.energy", E * (1 - 1e-3))).summary["mass_flow_t"]
    above = solve(problem.replace("vibration.energy", E * (1 + 1e-3))).summary["mass_flow_t"]
    assert below < 3.0 < above


def _refined_peak(grid, bounds):
    """The best grid point, refined by a parabola through it and its neighbours along each axis (a
    coordinate on the edge of the grid's domain stays there)."""
    f = grid.array("mass_flow_t")
    idx = np.unravel_index(np.nanargmax(f), f.shape)
    point, values = [], []
    for axis, path in enumerate(grid.paths):
        xs, i = np.asarray(grid.axes[path], float), idx[axis]
        if i in (0, len(xs) - 1):
            assert xs[i] in bounds[path], f"best point on the edge of the {path} grid"
            point.append(xs[i])
            values.append(f[idx])
            continue
        sl = list(idx)
        sl[axis] = slice(i - 1, i + 2)
        y0, y1, y2 = f[tuple(sl)]
        h = xs[i] - xs[i - 1]
        dx = 0.5 * h * (y0 - y2) / (y0 - 2 * y1 + y2)
        point.append(xs[i] + dx)
        values.append(y1 - 0.25 * (y0 - y2) * dx / h)
    return [float(x) for x in point], float(max(values)), [float(grid.axes[p][i]) for p, i in zip(grid.paths, idx)]


@pytest.mark.slow
def test_three_parameter_optimum_matches_a_dense_grid():
    """(θ, ξ_nt, φ): a 9 × 7 × 7 grid, then 11 × 5 × 5 (0.5° × 2.5° × 2.5°) around its best point, refined;
    the NLP agrees within 0.1° and 0.1 % and is no lower."""
    r = _three_parameter_optimum()
    assert r.success
    problem = Problem.from_file(DRIVEN)
    coarse = grid_sweep(problem, {THREE[0]: list(np.linspace(40, 80, 9)), THREE[1]: list(np.linspace(-60, 60, 7)),
                                  THREE[2]: list(np.linspace(0, 60, 7))}, progress=False)
    _, _, c = _refined_peak(coarse, GRID_DOMAIN)
    axes = {}
    for path, centre, step, n in zip(THREE, c, (0.5, 2.5, 2.5), (5, 2, 2)):
        xs = centre + step * np.arange(-n, n + 1)
        lo, hi = GRID_DOMAIN[path]
        axes[path] = list(xs + max(lo - xs[0], 0.0) - max(xs[-1] - hi, 0.0))
    point, value, _ = _refined_peak(grid_sweep(problem, axes, progress=False), GRID_DOMAIN)
    for path, x in zip(THREE, point):
        assert abs(x - r.values[path]) <= 0.1, path
    assert abs(value - r.objective_value) <= 1e-3 * abs(r.objective_value)
    assert r.objective_value >= value - 1e-6 * abs(value)


@pytest.mark.slow
@pytest.mark.parametrize("closure", ["anisotropic", "isotropic"])
def test_least_energy_matches_a_grid(closure):
    """The least E against a 0.05-step grid in E (interpolated between the points that bracket flow = 3):
    within 0.1 %."""
    problem, r = _least_energy(closure)
    assert r.success
    energies = list(np.round(np.arange(0.25, 4.0001, 0.05), 2))
    flow = grid_sweep(problem, {"vibration.energy": energies}, progress=False).array("mass_flow_t")
    assert np.all(np.diff(flow) > 0)  # the flow rises with E: the least E is where flow = 3
    i = int(np.argmax(flow >= 3.0))
    assert 0 < i
    E = energies[i - 1] + (3.0 - flow[i - 1]) * (energies[i] - energies[i - 1]) / (flow[i] - flow[i - 1])
    assert abs(r.values["vibration.energy"] - E) <= 1e-3 * E


# --- the floor geometry as design variables: the reduced-space method (granmodel.studies.reduced) ---------------
ISO_SQUARE = {**DRIVEN_ISO, "boundary": {"kind": "square", "spacing_t": 0.0, "size_ratio": 1.0, "restitution": 0.9}}
GEOMETRY = {"vibration.theta_deg": (20.0, 85.0), "boundary.size_ratio": (1.0, 2.0)}
NU_MAX = 0.25  # the isotropic bed's ν(0) rises with θ and r, and so does its flow: the constraint binds


def _geometry_optimum():
    return optimise(Problem.model_validate(ISO_SQUARE), "mass_flow_t", GEOMETRY, constraints={"nu_base": (None, NU_MAX)})


def test_geometry_optimum_agrees_with_a_brute_force_search():
    """Max flow over (θ, r) with ν(0) <= 0.25 (isotropic, square array Δ_t = 0): the reduced method's optimum
    is no lower than any feasible point of a 2.5° × 0.1 grid, lies in the best grid point's cell, and is the
    point of the binding constraint found by bisection in θ of plain solves on its r (the upper bound)."""
    r = _geometry_optimum()
    assert r.success and r.method == "reduced" and r.status == "Solve_Succeeded"
    assert r.active["constraints"]["nu_base"] == "upper" and abs(r.outputs["nu_base"] - NU_MAX) < 1e-8
    assert r.active["bounds"]["boundary.size_ratio"] == "upper" and r.active["geometry"]["no_touch_margin"] is None
    assert r.solution.converged and abs(r.verified_objective - r.objective_value) <= 1e-5 * r.objective_value
    problem = Problem.model_validate(ISO_SQUARE)
    thetas, ratios = list(np.linspace(20.0, 85.0, 27)), list(np.linspace(1.0, 2.0, 11))
    g = grid_sweep(problem, {"vibration.theta_deg": thetas, "boundary.size_ratio": ratios}, progress=False)
    flow = np.where(g.array("nu_base") <= NU_MAX, g.array("mass_flow_t"), np.nan)
    i, j = np.unravel_index(np.nanargmax(flow), flow.shape)
    assert np.nanmax(flow) <= r.objective_value * (1 + 1e-6)
    th, ratio = r.values["vibration.theta_deg"], r.values["boundary.size_ratio"]
    assert abs(thetas[i] - th) <= 2.5 and abs(ratios[j] - ratio) <= 0.1
    lo, hi = thetas[i], thetas[i] + 2.5  # ν(θ) rises: bisect ν(θ) = 0.25 on r = 2 from the grid's bracket
    at = problem.replace("boundary.size_ratio", ratio)
    assert solve(at.replace("vibration.theta_deg", lo)).summary["nu_base"] < NU_MAX
    assert solve(at.replace("vibration.theta_deg", hi)).summary["nu_base"] > NU_MAX
    prev = None
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        prev = solve(at.replace("vibration.theta_deg", mid), warm_start=prev)
        lo, hi = (mid, hi) if prev.summary["nu_base"] < NU_MAX else (lo, mid)
    assert abs(th - 0.5 * (lo + hi)) < 0.01
    assert abs(prev.summary["mass_flow_t"] - r.objective_value) <= 1e-5 * r.objective_value


@pytest.mark.parametrize("closure", ["isotropic", "anisotropic"])
def test_the_reduced_gradient_is_a_central_difference_of_plain_solves(closure):
    """The gradient IPOPT is given (θ, Δ_t, r at once: exact in θ, the rule's part differenced) against central
    differences (Richardson, h and h/2) of the objective and constraint at solves of the same discretisation;
    the no-touch margin's gradient against its closed form for a square array."""
    from granmodel.studies.reduced import _Evaluator

    problem = Problem.model_validate({**ISO_SQUARE, "closure": closure}).replace("solver.tolerance", 1e-12)
    paths = ["vibration.theta_deg", "boundary.spacing_t", "boundary.size_ratio"]
    v0 = np.array([50.0, 0.1, 1.4])
    start = solve(replace_all(problem, dict(zip(paths, v0))))
    ev = _Evaluator(start.problem.replace("solver.error_estimate", False), paths, ["mass_flow_t", "nu_base"], start)
    J, dm = ev.jacobian(v0)

    def value(v):
        entry = ev.at(v)
        assert entry["ok"], entry["error"]
        return entry["values"]

    for k, h in enumerate((0.02, 2e-3, 2e-3)):
        def central(step):
            e = np.zeros(3)
            e[k] = step
            return (value(v0 + e) - value(v0 - e)) / (2 * step)
        fd = (4 * central(h / 2) - central(h)) / 3
        assert np.all(np.abs(J[:, k] - fd) <= 1e-5 * np.maximum(np.abs(fd), 1e-3)), (paths[k], J[:, k], fd)
    assert abs(J[0, 1]) > 0.1 and abs(J[0, 2]) > 0.1  # the geometry does move the flow
    assert np.allclose(dm, [0.0, -1 / np.sqrt(2), 0.5 / np.sqrt(1 + 2 * 1.4)], rtol=1e-6, atol=1e-9)
    assert ev.sensitivities == 1  # one sensitivity at v0; the differences are plain solves


def test_an_infeasible_geometry_constraint_is_reported_infeasible():
    """No size ratio in [1, 2] gives ν(0) >= 0.5 here (ν(0) ≈ 0.2): IPOPT's status, no optimum."""
    r = optimise(Problem.model_validate(ISO_SQUARE), "mass_flow_t", {"boundary.size_ratio": (1.0, 2.0)},
                 constraints={"nu_base": (0.5, None)}, max_iterations=100)
    assert r.method == "reduced" and not r.success
    assert r.values is None and r.objective_value is None and r.solution is None and r.verified_objective is None
    assert r.status in ("Infeasible_Problem_Detected", "Restoration_Failed") and r.message.startswith("infeasible")
    assert r.last_iterate and r.outputs["nu_base"] < 0.5


def test_the_no_touch_limit_is_a_constraint_of_the_geometry():
    """Max flow over (Δ_t, r) at θ = 60° on the anisotropic bed, which flows faster on wider gaps: the optimum
    sits on the no-touch limit Δ_t = √(r + 1/2) − 1 (not a box bound), a valid input, the margin binding."""
    problem = Problem.from_file(DRIVEN).replace("boundary.spacing_alpha", None).replace("vibration.theta_deg", 60.0)
    r = optimise(problem, "mass_flow_t", {"boundary.spacing_t": (-0.5, 0.5), "boundary.size_ratio": (1.0, 2.0)})
    assert r.success and r.method == "reduced"
    ratio, spacing = r.values["boundary.size_ratio"], r.values["boundary.spacing_t"]
    assert r.active["geometry"]["no_touch_margin"] == "lower" and r.active["bounds"]["boundary.size_ratio"] == "lower"
    assert 0 < r.outputs["no_touch_margin"] < 1e-6 and abs(spacing - (np.sqrt(ratio + 0.5) - 1)) < 1e-6
    inside = solve(replace_all(problem, {"boundary.spacing_t": spacing - 1e-3, "boundary.size_ratio": ratio}),
                   warm_start=r.solution)
    assert inside.summary["mass_flow_t"] < r.objective_value


def test_a_refused_geometry_gradient_fails_clearly_and_a_one_sided_one_is_said():
    """At α = 90° a skew array's rule has another node count than at α < 90° (and α > 90° is not an input):
    no gradient in α there, an InputError, not a silent number.  Where the count changes on one side only
    (forced here), the one-sided difference keeps the rule of the point, agrees with the central one to
    first order, and says so; the default refuses it."""
    import granmodel.sensitivity as sens
    from granmodel.studies.reduced import _Evaluator

    skew = {**ISO_SQUARE, "boundary": {"kind": "skew", "spacing_t": 0.1, "spacing_alpha": 0.1, "angle_deg": 90.0,
                                       "size_ratio": 1.0, "restitution": 0.9}}
    start = solve(Problem.model_validate(skew))
    ev = _Evaluator(start.problem.replace("solver.error_estimate", False), ["boundary.angle_deg"], ["mass_flow_t"], start)
    with pytest.raises(InputError, match="collision rule changes structure here"):
        ev.jacobian([90.0])

    sol = solve(Problem.model_validate(ISO_SQUARE).replace("boundary.size_ratio", 1.5))
    central = sens.sensitivity(sol, "mass_flow_t", "boundary.size_ratio")["mass_flow_t", "boundary.size_ratio"]
    real = sens.ProblemSetup.from_problem

    class Rule:  # the real rule with a node count that differs above r = 1.5
        def __init__(self, rule, extra):
            self._rule, self.size = rule, rule.size + extra

        def __getattr__(self, name):
            return getattr(self._rule, name)

    def from_problem(problem):
        setup = real(problem)
        return dataclasses.replace(setup, rule=Rule(setup.rule, problem.boundary.size_ratio > 1.5 + 1e-12))

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sens.ProblemSetup, "from_problem", staticmethod(from_problem))
        with pytest.raises(InputError, match="not differentiable"):
            sens.sensitivity(sol, "mass_flow_t", "boundary.size_ratio")
        s = sens.sensitivity(sol, "mass_flow_t", "boundary.size_ratio", one_sided=True)
    assert "one-sided difference on [1.4999" in s.methods["boundary.size_ratio"]
    assert any("one-sided" in n for n in s.notes)
    assert abs(s["mass_flow_t", "boundary.size_ratio"] - central) <= 1e-4 * abs(central)


def test_the_one_nlp_refuses_the_geometry():
    with pytest.raises(InputError, match="cannot be a variable of the one NLP"):
        optimise(Problem.model_validate(ISO_SQUARE), "mass_flow_t", {"boundary.size_ratio": (1.0, 2.0)}, method="nlp")


def test_cli_optimise_takes_a_geometry_input(tmp_path, capsys):
    cfg = tmp_path / "case.json"
    cfg.write_text(json.dumps(ISO_SQUARE))
    out = tmp_path / "opt.json"
    code = main(["optimise", str(cfg), "--maximise", "mass_flow_t", "--vary", "vibration.theta_deg=20:85",
                 "--vary", "boundary.size_ratio=1:2", "--constrain", f"nu_base=:{NU_MAX}", "--json", str(out)])
    assert code == 0
    data = json.loads(out.read_text())
    assert data["kind"] == "optimum" and data["success"] and data["method"] == "reduced"
    assert data["verification"]["converged"] and data["active"]["constraints"]["nu_base"] == "upper"
    assert abs(data["values"]["boundary.size_ratio"] - 2.0) < 1e-6
    printed = capsys.readouterr().out
    assert "reduced space" in printed and "maximum of mass_flow_t" in printed and "no_touch_margin" in printed


def test_an_interior_array_angle_optimum_with_a_harmonic_drive_matches_a_grid():
    """The dimensional harmonic conveyor (examples/conveyor_harmonic.toml, skew array): max flow over
    (Δ_t, α, r) ∈ [0, 0.4] × [30°, 89°] × [1, 2] with ν(0) >= 0.2.  Δ_t and r end on their bounds, α inside,
    where a 0.5° sweep refined by a parabola puts the peak (within 0.01°); no swept angle flows more."""
    problem = Problem.from_file(Path(DRIVEN).with_name("conveyor_harmonic.toml"))
    vary = {"boundary.spacing_t": (0.0, 0.4), "boundary.angle_deg": (30.0, 89.0), "boundary.size_ratio": (1.0, 2.0)}
    r = optimise(problem, "mass_flow_t", vary, constraints={"nu_base": (0.2, None)})
    assert r.success and r.method == "reduced"
    assert r.active["bounds"] == {"boundary.spacing_t": "lower", "boundary.angle_deg": None, "boundary.size_ratio": "upper"}
    angle = r.values["boundary.angle_deg"]
    assert 40.0 < angle < 80.0
    angles = list(np.round(np.arange(-6, 7) * 0.5 + round(angle * 2) / 2, 1))
    at = replace_all(problem, {"boundary.spacing_t": 0.0, "boundary.size_ratio": 2.0, "boundary.angle_deg": angles[0]})
    prev, flow = None, []
    for a in angles:
        prev = solve(at.replace("boundary.angle_deg", a), warm_start=prev)
        flow.append(prev.summary["mass_flow_t"])
    i = int(np.argmax(flow))
    assert 0 < i < len(angles) - 1
    y0, y1, y2 = flow[i - 1:i + 2]
    peak = angles[i] + 0.25 * (y0 - y2) / (y0 - 2 * y1 + y2)
    assert abs(peak - angle) < 0.01 and max(flow) <= r.objective_value * (1 + 1e-7)


@pytest.mark.slow
def test_geometry_three_parameter_optimum_matches_a_grid_over_the_admissible_set():
    """(θ, Δ_t, r) with ν(0) >= 0.2 on the driven anisotropic bed at m_t = 4, where the constraint binds
    (examples/optimise_geometry.py): the optimum is r = 1 on the no-touch limit, θ where ν(0) = 0.2; no
    feasible point of a 9 × 5 × 6 grid over the admissible set flows more, and along θ at 0.5° on (r = 1, the
    limit) ν(0) = 0.2 interpolated lies within 0.1° of it, its flow within 0.1 %."""
    problem = Problem.from_file(DRIVEN).replace("boundary.spacing_alpha", None).replace("bed.mass_holdup", 4.0)
    vary = {"vibration.theta_deg": (5.0, 89.0), "boundary.spacing_t": (-0.5, 0.5), "boundary.size_ratio": (1.0, 2.0)}
    r = optimise(problem, "mass_flow_t", vary, constraints={"nu_base": (0.2, None)})
    assert r.success and r.active["constraints"]["nu_base"] == "lower"
    assert r.active["bounds"]["boundary.size_ratio"] == "lower" and r.active["geometry"]["no_touch_margin"] == "lower"
    theta = r.values["vibration.theta_deg"]

    def limit(ratio):
        return np.sqrt(ratio + 0.5) - 1.0 - 1e-9

    prev, best = None, -np.inf
    for ratio in np.linspace(1.0, 2.0, 5):
        for spacing in np.linspace(-0.5, min(limit(ratio), 0.5), 6):
            for th in np.linspace(40.0, 80.0, 9):
                prev = solve(replace_all(problem, {"boundary.size_ratio": ratio, "boundary.spacing_t": spacing,
                                                   "vibration.theta_deg": th}), warm_start=prev)
                if prev.summary["nu_base"] >= 0.2:
                    best = max(best, prev.summary["mass_flow_t"])
    assert best <= r.objective_value
    thetas = np.round(theta) + 0.5 * np.arange(-4, 5)
    line = [solve(replace_all(problem, {"boundary.size_ratio": 1.0, "boundary.spacing_t": limit(1.0),
                                        "vibration.theta_deg": th})) for th in thetas]
    nu = np.array([s.summary["nu_base"] for s in line])
    flow = np.array([s.summary["mass_flow_t"] for s in line])
    assert np.all(np.diff(nu) > 0) and np.all(np.diff(flow[thetas >= theta]) < 0)  # feasible θ >= θ*, flow falls
    k = int(np.argmax(nu >= 0.2))
    crossing = thetas[k - 1] + 0.5 * (0.2 - nu[k - 1]) / (nu[k] - nu[k - 1])
    assert abs(crossing - theta) <= 0.1
    assert abs(np.interp(crossing, thetas, flow) - r.objective_value) <= 1e-3 * r.objective_value
