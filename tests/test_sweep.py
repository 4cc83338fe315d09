"""Sweeps and the one-field maximiser (granmodel.sweep) on the isotropic model."""
import numpy as np

from granmodel import maximise, sweep
from granmodel.parameters.problem import Problem
from tests.conftest import FIG51


def _driven() -> Problem:
    return Problem.model_validate(FIG51).replace("vibration.phase_nt_deg", 0.0)


def test_maximise_beats_every_grid_point_and_brackets_the_optimum():
    problem = _driven()
    best = maximise(problem, "vibration.theta_deg", "slip", 5.0, 85.0, grid=9, xtol=0.01)
    assert best.converged and best.solution.converged
    grid = sweep(problem, "vibration.theta_deg", list(np.linspace(5.0, 85.0, 9)), progress=False)
    values = np.array([s.summary["slip"] for s in grid.solutions])
    assert best.objective >= values.max()
    k = int(np.argmax(values))
    assert 5.0 + 10.0 * (k - 1) <= best.value <= 5.0 + 10.0 * (k + 1)
    for side in (best.value - 0.5, best.value + 0.5):  # a local maximum to within xtol
        assert sweep(problem, "vibration.theta_deg", [side], progress=False).solutions[0].summary["slip"] < best.objective


def test_maximise_reports_a_constant_objective():
    still = Problem.model_validate(FIG51)  # ξ = 90°: no slip at any θ
    best = maximise(still, "vibration.theta_deg", "slip", 5.0, 85.0, grid=5)
    assert best.converged and np.isnan(best.value) and "constant" in best.message


def test_sweep_carries_a_refined_mesh_to_the_next_point():
    problem = Problem.model_validate({**FIG51, "closure": "anisotropic"})
    result = sweep(problem, "vibration.theta_deg", [5.0, 6.0], progress=False)
    first, second = result.solutions
    assert first.converged and second.converged and first.solver.mesh_intervals > 32
    assert second.solver.mesh_intervals == first.solver.mesh_intervals
    assert "refined" not in second.solver.message  # started there, not refined again
