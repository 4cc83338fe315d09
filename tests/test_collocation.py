"""The collocation build: R and its Jacobian assembled interval by interval (granmodel.discretisation.collocation).

The Jacobian is differentiated on one interval's graph and on the two ends' and scattered into the global
pattern; these tests hold it to CasADi's AD of the whole residual graph (same pattern, same values), to
central differences of R, and the named boundary rows to the model's own boundary expressions."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from granmodel import Problem, Simulation
from granmodel.discretisation.collocation import CollocationProblem
from granmodel.models.isotropic.model import BASE_OUTPUTS

BASE = {
    "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0},
    "solver": {"mesh_intervals": 8},
}
CLOSURES = ["isotropic", "anisotropic"]


@pytest.fixture(scope="module", params=CLOSURES)
def solved(request):
    sol = Simulation(Problem.model_validate({**BASE, "closure": request.param})).solve()
    assert sol.converged
    sim = Simulation(sol.problem)  # on the mesh it ended on (it may have been refined)
    X = np.asarray(sol.discrete.unknowns, float)
    rng = np.random.default_rng(7)
    return sim, X, X + 1e-3 * rng.standard_normal(X.size) * (1.0 + np.abs(X)), np.asarray(sim.p, float).ravel()


def test_the_assembled_jacobian_is_the_whole_graphs_ad(solved):
    """Pattern identical and values equal to round-off to ca.jacobian of the whole residual graph, at the
    solution and off it."""
    sim, X, Y, p = solved
    c = sim.compiled
    Xs, ps = ca.SX.sym("X", c.n_unknowns), ca.SX.sym("p", len(p))
    J_ad = ca.jacobian(c.residual(Xs, ps), Xs)
    pattern = J_ad.sparsity()
    reference = ca.Function("J", [Xs, ps], [J_ad])
    for point in (X, Y):
        r, J = c.residual_and_jacobian(point, p)
        assert J.shape == (c.n_unknowns, c.n_unknowns) and J.nnz == c.jacobian_nnz == pattern.nnz()
        np.testing.assert_array_equal(J.indptr, pattern.colind())
        np.testing.assert_array_equal(J.indices, pattern.row())
        ref = reference(point, p).sparse()
        assert abs(J - ref).max() <= 1e-12 * max(1.0, abs(ref).max())
        np.testing.assert_array_equal(r, c.residual_values(point, p))


def test_the_evaluated_residual_is_the_symbolic_graphs(solved):
    """Newton's R (the intervals' rows and the ends': MX, native code where it is compiled, for a model with
    vectorised ends as both built-in ones declare; SX in the VM for one without) equals the one SX graph that
    design and sensitivities embed, at the solution and off it."""
    sim, X, Y, p = solved
    assert sim.model.vectorised_ends
    scalar = type(sim.model)(sim.model.closure, sim.model.boundary_cls, sim.model.n_nodes, tuple(sim.model.structure.items()))
    scalar.vectorised_ends = False  # this instance only: the scalar SX ends
    c = sim.compiled
    for problem in (c, CollocationProblem(scalar, c.n_intervals, c.degree, c.mesh)):
        assert problem.model.vectorised_ends == (problem is c)
        for point in (X, Y):
            expected = np.asarray(c.residual(point, p)).ravel()
            for got in (problem.residual_values(point, p), problem.residual_and_jacobian(point, p)[0]):
                assert np.max(np.abs(got - expected)) <= 1e-13 * max(1.0, np.max(np.abs(expected)))


def test_the_base_values_are_the_symbolic_base_function():
    """The isotropic base state evaluated through its MX build (summaries, outputs, the cold guess) equals the
    SX base function (the symbolic summary's) on and off the solution's base temperature."""
    sim = Simulation(Problem.model_validate({**BASE, "closure": "isotropic"}))
    for w0 in (0.3, 1.7, 6.0):
        values = sim.model.base_values(w0, sim.p)
        for name, expected in zip(BASE_OUTPUTS, sim.model.base_function()(w0, sim.p)):
            expected = np.asarray(expected)
            got = np.asarray(values[name]).reshape(expected.shape)
            np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15 * max(1.0, np.abs(expected).max()))


def test_the_jacobian_matches_central_differences_of_the_residual(solved):
    """Column by column against (R(X + h e_k) − R(X − h e_k)) / 2h on every column of the base, an interior
    interval and the top (independent of CasADi's AD), at the solution (off it, the anisotropic residual's
    entries near the top reach 5e5 and a difference quotient there is round-off, not a check)."""
    sim, Y, _, p = solved
    c = sim.compiled
    _, J = c.residual_and_jacobian(Y, p)
    J = J.toarray()
    stride = c.n_unknowns // c.n_intervals
    columns = list(range(0, stride)) + list(range(c.n_unknowns // 2, c.n_unknowns // 2 + stride)) \
        + list(range(c.n_unknowns - stride, c.n_unknowns))
    for k in columns:
        h = 1e-6 * (1.0 + abs(Y[k]))
        up, down = Y.copy(), Y.copy()
        up[k] += h
        down[k] -= h
        fd = (c.residual_values(up, p) - c.residual_values(down, p)) / (2 * h)
        scale = max(1.0, np.max(np.abs(J[:, k])))
        assert np.max(np.abs(fd - J[:, k])) <= 1e-6 * scale, k


def test_named_boundary_rows_are_the_models_boundary_blocks(solved):
    """R's rows named in residual_rows equal the model's boundary_residual evaluated at the end nodes."""
    sim, _, Y, p = solved
    c, model = sim.compiled, sim.model
    u = c.unpack(Y)
    ns, nb = c.n_states, c.n_end_algebraic
    y0, y1, ps = ca.SX.sym("y0", ns), ca.SX.sym("y1", ns), ca.SX.sym("p", len(p))
    a0, a1 = (ca.SX.sym("a0", nb), ca.SX.sym("a1", nb)) if nb else (None, None)
    base, top = model.boundary_residual(y0, y1, ps, a0, a1)
    inputs = [y0, y1, ps] + ([a0, a1] if nb else [])
    blocks = {**base, **top}
    f = ca.Function("ends", inputs, list(blocks.values()))
    args = [u["nodes"][0], u["nodes"][-1], p] + ([u["end_algebraic"][0], u["end_algebraic"][1]] if nb else [])
    values = dict(zip(blocks, (np.asarray(v).ravel() for v in f(*args))))
    r = c.residual_values(Y, p)
    assert set(c.residual_rows) == set(blocks)
    for name, rows in c.residual_rows.items():
        np.testing.assert_allclose(r[rows], values[name], rtol=1e-13, atol=1e-13)
    covered = np.concatenate([np.arange(c.n_unknowns)[rows] for rows in c.residual_rows.values()])
    assert len(np.unique(covered)) == len(covered)  # no row named twice


def test_a_mesh_that_is_not_increasing_is_refused():
    sim = Simulation(Problem.model_validate({**BASE, "closure": "isotropic"}))
    with pytest.raises(ValueError, match="increasing"):
        CollocationProblem(sim.model, 3, 5, [0.0, 0.5, 0.4, 1.0])


def test_the_chord_factors_of_the_collocation_jacobian(solved):
    """NewtonSolver.factor picks LAPACK's band LU for the isotropic collocation Jacobian (a narrow band in the order
    of the unknowns) and the static condensation of its interval blocks for the anisotropic one (fewer flops a
    solve by :attr:`Condensation.worthwhile`); linearise gives the same factors from the nonzeros alone, and
    they solve the Jacobian's systems (the condensation to within 10× the band LU's backward error)."""
    from granmodel import NewtonSolver
    from granmodel.solvers.linear import BandedLU, CondensedLU, band_of, condensation_of

    sim, X, Y, p = solved
    r, J = sim.compiled.residual_and_jacobian(Y, p)
    band = band_of(J)
    assert band.narrow and band.kl < J.shape[0] // 4 and band.ku < J.shape[0] // 4
    condensation = condensation_of(J, sim.compiled.interval_blocks)
    assert condensation is not None and condensation.worthwhile == (sim.model_cls.name == "anisotropic")
    solver = NewtonSolver(1e-10, 20)
    lu = solver.factor(sim.compiled, J)
    assert isinstance(lu, CondensedLU if condensation.worthwhile else BandedLU)
    r2, again = solver.linearise(sim.compiled, Y, p)
    np.testing.assert_array_equal(r2, r)
    b = np.linspace(1.0, 2.0, J.shape[0])
    np.testing.assert_array_equal(again.solve(b), lu.solve(b))
    banded = BandedLU(J.data, band).solve(b)
    backward = np.max(np.abs(J @ banded - b))
    assert backward <= 1e-9 * np.max(np.abs(b)) * max(1.0, abs(J).max())
    assert np.max(np.abs(J @ lu.solve(b) - b)) <= max(10.0 * backward, 1e-14 * np.max(np.abs(b)))


def test_refinement_and_coarsening_follow_the_error_model():
    """The mesh chosen from an estimate: refining assumes the slow order d + 1 and aims at half the target,
    coarsening assumes the fast order 2d and aims at the target; multiples of MESH_STEP; never the wrong
    way."""
    from granmodel.discretisation.meshes import MESH_STEP, coarsening, refinement

    d = 5
    for n, est in ((32, 1.6e-6), (32, 1.01e-6), (40, 3e-5), (13, 2e-6)):
        m = refinement(n, est, 1e-6, d)
        assert m > n and m % MESH_STEP == 0
        assert est * (n / m) ** (d + 1) <= 0.5e-6 * (1 + 1e-12)  # predicted at or below half the target
        assert est * (n / (m - MESH_STEP)) ** (d + 1) > 0.5e-6 or m - MESH_STEP <= n  # the least such multiple
    assert refinement(32, 1.6e-6, 1e-6, d) == 40
    for n, est in ((40, 1e-7), (40, 5e-7), (64, 1e-8), (32, 1e-12)):
        m = coarsening(n, est, 1e-6, d)
        assert m <= n and (m == n or m % MESH_STEP == 0)
        assert est * (n / m) ** (2 * d) <= 1e-6 * (1 + 1e-12)  # predicted to meet the target
    assert coarsening(40, 5e-7, 1e-6, d) == 40 and coarsening(40, 1e-7, 1e-6, d) == 32
    # an unavailable estimate predicts nothing: the mesh is doubled (to a multiple of MESH_STEP), not grown by one
    assert refinement(32, float("inf"), 1e-6, d) == 64 and refinement(13, float("inf"), 1e-6, d) == 32
    assert coarsening(32, float("nan"), 1e-6, d) == 32


def test_an_under_resolved_mesh_is_refined_until_the_estimate_meets_the_target():
    """Started on 8 intervals (estimate far above 1e-6), the solve refines, and what it reports is the
    estimate on the mesh it ended on, at or below the target; its β agrees with a 64-interval solve."""
    problem = Problem.model_validate({**BASE, "closure": "isotropic", "solver": {"mesh_intervals": 8}})
    sol = Simulation(problem).solve()
    assert sol.converged and "mesh refined from 8" in sol.solver.message
    assert sol.solver.mesh_intervals > 8 and sol.solver.error_estimate <= problem.solver.target_error
    first = Simulation(problem.replace("solver.max_mesh_intervals", 8)).solve()  # no refinement allowed
    assert first.solver.error_estimate > problem.solver.target_error  # the coarse mesh's estimate says so
    fine = Simulation(problem.replace("solver.mesh_intervals", 64)).solve()
    assert abs(sol.summary["beta"] - fine.summary["beta"]) <= 1e-6 * fine.summary["beta"]


def test_the_half_mesh_start_from_a_neighbour_gives_the_same_estimate():
    """The error estimate's half-mesh Newton started from the neighbour's half-mesh offset converges to the
    same half-mesh solution as from the packed solution: the estimates agree to 1e-3 relative (they are
    differences of order 1e-7 between summaries solved to the Newton tolerance); the solution keeps its own
    half-mesh offset, and a neighbour on another mesh is ignored."""
    problem = Problem.model_validate({**BASE, "closure": "isotropic", "solver": {"mesh_intervals": 32}})
    first = Simulation(problem).solve()
    assert first.discrete.half is not None and len(first.discrete.half.mesh) == 17  # 16 intervals
    moved = problem.replace("vibration.theta_deg", 56.0)
    from_neighbour = Simulation(moved).solve(warm_start=first)
    alone = Simulation(moved).solve()
    a, b = from_neighbour.solver.error_estimate, alone.solver.error_estimate
    assert 0 < a and abs(a - b) <= 1e-3 * b
    other = Simulation(problem.replace("solver.mesh_intervals", 48)).solve()  # its half mesh has 24 intervals
    crossed = Simulation(moved).solve(warm_start=other)
    assert abs(crossed.solver.error_estimate - b) <= 1e-3 * b
