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


def _oblique() -> Problem:
    return _driven().replace("vibration.theta_deg", 54.74)


def test_the_predictor_saves_iterations_and_changes_no_result(monkeypatch):
    import granmodel.studies.sweep as sweeps

    thetas = list(np.linspace(10.0, 80.0, 12))
    with_prediction = sweep(_oblique(), "vibration.theta_deg", thetas, progress=False)
    monkeypatch.setattr(sweeps, "prediction", lambda *args: None)
    without = sweep(_oblique(), "vibration.theta_deg", thetas, progress=False)
    assert with_prediction.complete and without.complete
    for a, b in zip(with_prediction.solutions, without.solutions):
        for key in ("T_sqrt_base", "nu_max", "beta_d", "beta", "u_t"):
            assert abs(a.summary[key] - b.summary[key]) <= 1e-8 * max(abs(b.summary[key]), 1.0), key
    iterations = [sum(s.solver.iterations for s in r.solutions) for r in (with_prediction, without)]
    assert iterations[0] < iterations[1], iterations


def test_the_predictor_extrapolates_the_last_points_on_the_same_discretisation():
    """prediction(): exact for unknowns quadratic in the swept value through three points, linear through two,
    quintic through six (the last PREDICTOR_POINTS kept);
    a point on another mesh ends the run it extrapolates from; repeated values or one point give None."""
    from types import SimpleNamespace

    from granmodel.solution import Discrete
    from granmodel.studies.sweep import Chain, prediction

    mesh, other = np.linspace(0.0, 1.0, 5), np.linspace(0.0, 1.0, 9)
    a, b, c = np.arange(4.0), np.linspace(1.0, 2.0, 4), np.array([0.5, -1.0, 2.0, 0.0])

    def point(v, on=mesh):
        return SimpleNamespace(discrete=Discrete("isotropic", on, a + b * v + c * v * v, {}))

    chain = Chain()
    assert prediction(2.0, chain) is None
    chain.add(0.0, point(0.0))
    assert prediction(2.0, chain) is None  # one point: nothing to extrapolate
    chain.add(0.5, point(0.5))
    linear = a + b * 2.0 + c * (0.5 * 2.0)  # the secant through v = 0 and 0.5 of the quadratic
    np.testing.assert_allclose(prediction(2.0, chain).unknowns, linear, rtol=1e-13)
    chain.add(1.25, point(1.25))
    np.testing.assert_allclose(prediction(2.0, chain).unknowns, a + b * 2.0 + c * 4.0, rtol=1e-12)
    chain.add(1.5, point(1.5, other))  # a refined mesh: only it is on its mesh
    assert prediction(2.0, chain) is None
    repeated = Chain(point(1.0), 1.0)
    repeated.add(1.0, point(1.0))
    assert prediction(2.0, repeated) is None
    assert len(chain.points) == 4 and chain.points[-1].value == 1.5

    from granmodel.studies.sweep import PREDICTOR_POINTS  # a quintic through the last six, kept six

    def quintic(v):
        return a + b * v + c * v * v - 0.25 * v ** 3 + 0.125 * np.ones(4) * v ** 4 - 0.0625 * v ** 5

    assert PREDICTOR_POINTS == 6
    longer = Chain()
    for v in (-1.5, -1.0, 0.0, 0.5, 1.25, 1.5, 1.75):
        longer.add(v, SimpleNamespace(discrete=Discrete("isotropic", mesh, quintic(v), {})))
    assert [pt.value for pt in longer.points] == [-1.0, 0.0, 0.5, 1.25, 1.5, 1.75]
    np.testing.assert_allclose(prediction(2.0, longer).unknowns, quintic(2.0), rtol=1e-11)

    from granmodel.solution import HalfMesh  # the half-mesh offsets are extrapolated with the unknowns

    def with_half(v, half=True):
        d = point(v).discrete
        offset = HalfMesh(mesh[::2], np.array([1.0, -2.0]) * v * v + 3.0) if half else None
        return SimpleNamespace(discrete=Discrete(d.model, d.mesh, d.unknowns, {}, offset))

    halves = Chain()
    for v in (0.0, 0.5, 1.25):
        halves.add(v, with_half(v))
    guess = prediction(2.0, halves)
    np.testing.assert_array_equal(guess.half.mesh, mesh[::2])
    np.testing.assert_allclose(guess.half.offset, [7.0, -5.0], rtol=1e-12)
    halves.add(1.5, with_half(1.5, half=False))  # a point without an estimate: no offset predicted
    assert prediction(2.0, halves).half is None


def test_a_bad_prediction_falls_back_to_the_warm_start_and_one_on_another_mesh_is_ignored():
    from granmodel import Simulation
    from granmodel.solution import Discrete

    first = Simulation(_oblique()).solve()
    target = _oblique().replace("vibration.theta_deg", 56.0)
    d = first.discrete
    reference = Simulation(target).solve(warm_start=first)
    garbage = Discrete(d.model, d.mesh, d.unknowns + 50.0, dict(d.structure))  # no Newton converges from it
    recovered = Simulation(target).solve(warm_start=first, predicted=garbage)
    assert recovered.converged
    assert abs(recovered.summary["T_sqrt_base"] - reference.summary["T_sqrt_base"]) < 1e-9
    other_mesh = Discrete(d.model, d.mesh[::2], d.unknowns[: len(d.unknowns) // 2], dict(d.structure))
    other_model = Discrete("anisotropic", d.mesh, d.unknowns + 50.0, dict(d.structure))
    for ignored in (other_mesh, other_model):  # not tried at all: the same path as no prediction
        sol = Simulation(target).solve(warm_start=first, predicted=ignored)
        assert sol.solver.iterations == reference.solver.iterations
        assert sol.summary == reference.summary
