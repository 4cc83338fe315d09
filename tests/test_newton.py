"""Newton's chord steps (granmodel.solvers.newton.chord_newton): when given factors are kept, when the
Jacobian is factored at the start instead (refresh_steps), and what the solver remembers between solves."""
from __future__ import annotations

import numpy as np
import pytest

from granmodel import NewtonSolver, Problem, Simulation
from granmodel.solvers.newton import chord_newton
from tests.conftest import DRIVEN


@pytest.fixture(scope="module")
def neighbours():
    """Two converged isotropic points 2° apart in θ, the second's parameters, and a solver holding the first's factors."""
    problem = Problem.model_validate(DRIVEN)
    first = Simulation(problem).solve()
    second = Simulation(problem.replace("vibration.theta_deg", problem.vibration.theta_deg + 2.0))
    return first, second


def test_given_factors_are_kept_unless_they_are_predicted_to_need_too_many_steps(neighbours):
    first, second = neighbours
    c, p = second.compiled, second.p
    solver = NewtonSolver(1e-10, 30)
    given = solver.linearise(c, first.discrete.unknowns, Simulation(first.problem).p)[1]  # the previous point's
    target = solver.solve(c, first.discrete.unknowns, p).x
    x0 = target * (1.0 + 1e-5 * np.sin(np.arange(target.size)))  # a predictor's start: close, not exact
    linearise = lambda x, q: solver.linearise(c, x, q)  # noqa: E731
    kept, lu_kept = chord_newton(c, x0, p, 1e-10, 30, given, linearise=linearise)
    assert kept.converged and lu_kept is given and kept.method.endswith("(0 factorisations)")
    assert kept.contraction is not None and 0.0 < kept.contraction < 0.25
    # the same start, told the given factors contract by 0.5 a step: log(r0/tol)/log(2) steps > 4.5 -> fresh at x0
    fresh, lu_fresh = chord_newton(c, x0, p, 1e-10, 30, given, linearise=linearise, expected_contraction=0.5,
                                   refresh_steps=4.5)
    assert fresh.converged and lu_fresh is not given and fresh.method.endswith("(1 factorisations)")
    assert fresh.iterations < kept.iterations and fresh.contraction is None  # no step on the given factors
    # told they contract by 1e-6: a step or two, kept
    again, lu_again = chord_newton(c, x0, p, 1e-10, 30, given, linearise=linearise, expected_contraction=1e-6,
                                   refresh_steps=4.5)
    assert lu_again is given and again.iterations == kept.iterations
    np.testing.assert_allclose(fresh.x, kept.x, rtol=0, atol=1e-8 * np.max(np.abs(kept.x)))


def test_the_solver_remembers_the_contraction_of_the_factors_it_keeps(neighbours):
    first, second = neighbours
    c = second.compiled
    solver = NewtonSolver(1e-10, 30)
    solver.prime(c, first.discrete.unknowns, Simulation(first.problem).p)
    assert solver.contraction(c) is None  # fresh factors: nothing measured yet
    res = solver.solve(c, first.discrete.unknowns, second.p)
    assert res.converged and res.contraction is not None and solver.contraction(c) == res.contraction
    solver.forget()
    assert solver.contraction(c) is None


class _Linear:
    """R(x) = A x − b: a problem whose chord iteration on factors of another matrix converges linearly."""

    def __init__(self, A, b):
        self.A, self.b, self.evaluations = A, b, 0

    def residual_values(self, x, p):
        self.evaluations += 1
        return self.A @ x - self.b


class _Factors:
    def __init__(self, M):
        self.M = M

    def solve(self, rhs):
        return np.linalg.solve(self.M, rhs)


def test_chord_steps_on_the_same_factors_are_mixed_and_converge_in_fewer_steps():
    """chord_newton mixes its second and later steps on one set of factors (Anderson, depth one): on a linear
    problem with stale factors whose error contracts slowly along one direction (0.6 a step) and fast along the
    others (0.05), the chord error's usual shape, it meets the tolerance in far fewer steps than the plain chord
    iteration, counted here with the same factors."""
    rng = np.random.default_rng(1)
    n = 40
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = np.eye(n) * 4.0 + rng.standard_normal((n, n)) * 0.3
    D = Q @ np.diag([0.6] + [0.05] * (n - 1)) @ Q.T  # I − M⁻¹A: the plain chord step's error map
    M = A @ np.linalg.inv(np.eye(n) - D)
    b = rng.standard_normal(n)
    x0 = np.zeros(n)
    plain, x, steps = _Factors(M), x0.copy(), 0
    while np.abs(A @ x - b).max() > 1e-10 and steps < 100:
        x = x + plain.solve(b - A @ x)
        steps += 1
    assert 40 <= steps < 100  # a slow, linear chord iteration
    problem = _Linear(A, b)
    res, _ = chord_newton(problem, x0, None, 1e-10, 100, plain, contraction=1.0,
                          linearise=lambda x, p: pytest.fail("the given factors are kept"))
    assert res.converged and np.abs(A @ res.x - b).max() <= 1e-10
    assert res.iterations <= steps // 3, (res.iterations, steps)
    assert problem.evaluations <= res.iterations + 1 + 3  # a mixed step evaluated again only where it failed


def test_a_mixed_step_that_does_not_descend_is_replaced_by_the_plain_step():
    """_anderson's step is kept only where it lowers ‖R‖∞: given a history that makes the mixing overshoot, the
    chord iteration still takes the plain step (no refactoring) and converges."""
    from granmodel.solvers import newton

    A = np.diag([1.0, 2.0, 3.0])
    b = np.array([1.0, -1.0, 0.5])
    factors = _Factors(A * 1.1)  # contraction 0.09: two plain steps take R from 1 to ~1e-2
    real = newton._anderson
    calls = []

    def overshoot(x, step, history):
        calls.append(1)
        return x + 50.0 * step  # far past the solution: ‖R‖ grows

    newton._anderson = overshoot
    try:
        problem = _Linear(A, b)
        res, _ = chord_newton(problem, np.zeros(3), None, 1e-10, 60, factors, contraction=1.0,
                              linearise=lambda x, p: pytest.fail("a failed mixing must not refactor"))
    finally:
        newton._anderson = real
    assert res.converged and calls
    assert problem.evaluations == res.iterations + 1 + len(calls)  # each failed mixing: one more evaluation
