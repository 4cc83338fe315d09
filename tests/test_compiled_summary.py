"""The compiled summaries (Model.compiled_summary) give the evaluator's summary: same keys, same values.

The pipeline reports the compiled summary (granmodel.simulation); the evaluator's summary
(``outputs.summary()``) is the reference both were written from.  Problems: a driven bed (interior
density peak), a shallow bed (peak at the floor), a deep bed, θ = 0 (no slip), the exact wall rates.
"""
from __future__ import annotations

import numpy as np
import pytest

from granmodel import Problem, Simulation
from granmodel.models.isotropic import compiled_summary as iso_compiled
from tests.conftest import DRIVEN

CASES = {
    "driven": {},
    "shallow": {"bed.mass_holdup": 0.5},
    "deep": {"bed.mass_holdup": 20},
    "vertical": {"vibration.theta_deg": 0.0},
    "exact_rates": {"boundary.rates": "exact"},
    "dissipative": {"particles.restitution": 0.7, "vibration.energy": 9},
}


def _solved(changes: dict):
    problem = Problem.model_validate(DRIVEN)
    for path, value in changes.items():
        problem = problem.replace(path, value)
    sol = Simulation(problem).solve()
    assert sol.converged, sol.solver.message
    sim = Simulation(sol.problem)  # the mesh the solution ended on
    return sim, np.asarray(sol.discrete.unknowns, float)


def _relative(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-12)


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_isotropic_summary_is_the_evaluators(case):
    sim, X = _solved(CASES[case])
    reference = sim.model.outputs(sim.compiled, X, sim.p, sim.setup).summary()

    def no_fallback():
        raise AssertionError("the compiled summary fell back to the evaluator")

    fast = sim.model.compiled_summary(sim.compiled)(X, sim.p, no_fallback)
    assert set(fast) == set(reference)
    worst = {k: _relative(fast[k], reference[k]) for k in reference}
    assert max(worst.values()) < 1e-10, worst


def test_the_cases_cover_an_interior_and_a_floor_density_peak():
    peaks = []
    for case in ("driven", "shallow"):
        sim, X = _solved(CASES[case])
        peaks.append(sim.model.outputs(sim.compiled, X, sim.p, sim.setup).density_peak())
    assert peaks[0] > 0.0 and peaks[1] == 0.0


def test_a_peak_iteration_that_cannot_vouch_for_its_root_returns_the_evaluators_summary(monkeypatch):
    sim, X = _solved(CASES["driven"])
    called = []

    def fallback():
        called.append(True)
        return {"from": "evaluator"}

    monkeypatch.setattr(iso_compiled, "PEAK_STEP_TOLERANCE", -1.0)  # no last step is small enough
    assert sim.model.compiled_summary(sim.compiled)(X, sim.p, fallback) == {"from": "evaluator"}
    assert called


def test_a_solution_reports_the_compiled_summary():
    problem = Problem.model_validate(DRIVEN)
    sol = Simulation(problem).solve()
    sim = Simulation(sol.problem)
    X = np.asarray(sol.discrete.unknowns, float)
    fast = sim.model.compiled_summary(sim.compiled)(X, sim.p, lambda: None)
    for key, value in fast.items():
        assert sol.summary[key] == value, key


ANISOTROPIC_CASES = {
    "driven": {},
    "shallow": {"bed.mass_holdup": 0.5},
    "deep": {"bed.mass_holdup": 20},
    "vertical": {"vibration.theta_deg": 0.0},
}


@pytest.mark.parametrize("case", list(ANISOTROPIC_CASES))
def test_the_batched_anisotropic_summary_is_the_point_by_point_one(case):
    """AnisotropicOutputs.summary evaluates its scans, Gauss nodes and Chebyshev fits in batches; the
    point-by-point methods (top_zeta, density_peak, fields, height, mass_flow on a fresh evaluator) are
    the reference."""
    problem = Problem.model_validate({**DRIVEN, "closure": "anisotropic"})
    for path, value in ANISOTROPIC_CASES[case].items():
        problem = problem.replace(path, value)
    sol = Simulation(problem).solve()
    assert sol.converged, sol.solver.message
    sim = Simulation(sol.problem)
    X = np.asarray(sol.discrete.unknowns, float)
    batched = sim.model.outputs(sim.compiled, X, sim.p, sim.setup).summary()
    ref = sim.model.outputs(sim.compiled, X, sim.p, sim.setup)
    z_top, z_peak = ref.top_zeta(), ref.density_peak()
    f = ref.fields(np.array([0.0, z_top, z_peak]))
    heights = ref.height(np.array([z_peak, -np.log(0.01)]))
    flow = ref.mass_flow()
    expected = {"T_sqrt_base": f["w"][0], "T_sqrt_top": f["w"][1], "nu_base": f["nu"][0], "nu_max": f["nu"][2],
                "beta_d": heights[0], "beta": heights[1], "q_base": f["q"][0], "mass_flow_t": flow[0],
                "mass_flow_tau": flow[1], "T_n_top": f["T_n"][1], "T_t_top": f["T_t"][1], "T_tau_top": f["T_tau"][1],
                "T_n_base": f["T_n"][0], "T_t_base": f["T_t"][0], "u_t_top": f["u_t"][1]}
    worst = {k: _relative(batched[k], float(v)) for k, v in expected.items()}
    assert max(worst.values()) < 1e-12, worst


def test_numeric_functions_match_casadi_and_survive_copies():
    """NumericFunction (numpy in/out through CasADi's buffers) gives the Function's values, a sparse output
    scattered into its dense vector, a repeated mapped input tiled; a solution holding one deep-copies."""
    import copy
    import pickle

    import casadi as ca

    from granmodel.discretisation.collocation import NumericFunction

    x, c = ca.SX.sym("x", 3), ca.SX.sym("c", 2)
    sparse = ca.vertcat(x[0] * c[0], ca.SX(1, 1), x[2] + c[1])  # a structural zero in the middle
    f = ca.Function("f", [x, c], [sparse, ca.sumsqr(x)])
    num = NumericFunction(f)
    got = num([1.0, 2.0, 3.0], [4.0, 5.0])
    assert np.array_equal(got[0], [4.0, 0.0, 8.0]) and got[1][0] == 14.0
    mapped = NumericFunction(f.map(4))
    xs = np.arange(12.0)
    out = mapped(xs, [4.0, 5.0])[0].reshape(3, 4, order="F")
    ref = np.asarray(f.map(4)(xs.reshape(4, 3).T, ca.DM([4.0, 5.0]))[0])
    assert np.array_equal(out, ref)
    for clone in (copy.deepcopy(num), pickle.loads(pickle.dumps(num))):
        assert np.array_equal(clone([1.0, 2.0, 3.0], [4.0, 5.0])[0], got[0])
    sol = Simulation(Problem.model_validate(DRIVEN)).solve()
    assert copy.deepcopy(sol).summary == sol.summary


@pytest.mark.parametrize("degree,holdup", [(3, 5), (3, 20), (5, 5), (5, 20)])
def test_the_height_rule_is_well_inside_the_error_estimate(degree, holdup):
    """β's whole mesh intervals are integrated by outputs.interval_rule (from degree 5 at their d collocation
    points, below by the 8-point rule): against the 16-point Gauss rule on every interval its error, and the
    jump of z(x) at the mesh nodes (the part of an interval keeps the 8-point rule), must be a small part of
    the reported error estimate (measured: 2e-10 against 1e-6 at degree 5 and m_t = 20)."""
    from granmodel.models.isotropic.outputs import MASS_FRACTION_HEIGHT

    problem = Problem.model_validate(DRIVEN).replace("bed.mass_holdup", holdup).replace("solver.degree", degree)
    sol = Simulation(problem).solve()
    assert sol.converged and sol.solver.degree == degree
    sim = Simulation(sol.problem)
    out = sim.model.outputs(sim.compiled, sol.discrete.unknowns, sim.p, sim.setup)
    beta = float(out.height(np.array([MASS_FRACTION_HEIGHT]))[0])
    g, w = np.polynomial.legendre.leggauss(16)
    mesh, h_top, m_t = sim.compiled.mesh, sol.summary["T_top"], holdup  # dz/dx = h/(1 − x), h(1) = T(1)
    edges = np.append(mesh[mesh < MASS_FRACTION_HEIGHT], MASS_FRACTION_HEIGHT)
    reference = -h_top * np.log1p(-MASS_FRACTION_HEIGHT)
    for a, b in zip(edges[:-1], edges[1:]):
        c = 0.5 * (b - a) * (g + 1.0) + a
        h = m_t * (1.0 - c) / out.fields(c)[2]  # h = m_t(1 − x)/ν (p(ν, T) = m_t(1 − x))
        reference += 0.5 * (b - a) * float(w @ ((h - h_top) / (1.0 - c)))
    assert abs(beta - reference) / reference < 0.1 * sol.solver.error_estimate
    inner = mesh[1:-1][mesh[1:-1] < MASS_FRACTION_HEIGHT]
    jump = np.abs(out.height(inner * (1.0 + 1e-14)) - out.height(inner * (1.0 - 1e-14)))
    assert np.max(jump) / beta < 0.1 * sol.solver.error_estimate
    assert beta == pytest.approx(sol.summary["beta"], rel=1e-10)  # the reported β is the evaluator's
