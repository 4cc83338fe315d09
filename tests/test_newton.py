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
