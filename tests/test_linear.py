"""LU factors for Newton (granmodel.solvers.linear, NewtonSolver.factor): the band LU where the pattern is a
narrow band, SuperLU in the ordering of least fill otherwise; both solve the system, singular ones raise."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from hypothesis import given
from hypothesis import strategies as st

from granmodel import NewtonSolver
from granmodel.solvers.linear import BandedLU, band_of
from granmodel.solvers.newton import ORDERINGS


class Key:
    """A discretisation stand-in: NewtonSolver keeps its choice of method per object."""


def banded(n: int, kl: int, ku: int, seed: int, density: float = 0.7) -> sp.csc_matrix:
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    for i in range(n):
        for j in range(max(0, i - kl), min(n, i + ku + 1)):
            if i == j or rng.random() < density:
                A[i, j] = rng.standard_normal()
    A[np.arange(n), np.arange(n)] += 0.1 * np.sign(A[np.arange(n), np.arange(n)] + 1e-300)  # no exact zero pivot
    return sp.csc_matrix(A)


@given(n=st.integers(8, 60), kl=st.integers(0, 3), ku=st.integers(0, 3), seed=st.integers(0, 2**31 - 1))
def test_the_band_lu_solves_like_a_dense_solve(n, kl, ku, seed):
    """Random banded matrices (structural zeros inside the band, pivoting needed: the entries are not
    diagonally dominant): the band LU's solution is numpy's dense one to the matrix's conditioning."""
    A = banded(n, kl, ku, seed)
    band = band_of(A)
    assert band.kl <= kl and band.ku <= ku
    b = np.random.default_rng(seed + 1).standard_normal(n)
    dense = A.toarray()
    cond = np.linalg.cond(dense)
    if not np.isfinite(cond) or cond > 1e10:
        return  # numerically singular draws say nothing about the factors
    x = BandedLU(A.data, band).solve(b)
    assert np.max(np.abs(dense @ x - b)) <= 1e-12 * cond * max(1.0, np.max(np.abs(b)))
    np.testing.assert_allclose(x, np.linalg.solve(dense, b), rtol=0, atol=1e-11 * cond * max(1.0, np.max(np.abs(b))))


def test_a_singular_band_matrix_raises_and_a_wrong_size_is_refused():
    A = banded(10, 1, 1, 3).toarray()
    A[:, 4] = 0.0  # a zero column: exactly singular
    A = sp.csc_matrix(A)
    with pytest.raises(RuntimeError, match="singular"):
        BandedLU(A.data, band_of(A))
    with pytest.raises(ValueError, match="nonzeros"):
        BandedLU(A.data[:-1], band_of(A))
    with pytest.raises(ValueError, match="square"):
        band_of(sp.csc_matrix(np.ones((3, 4))))


def test_the_solver_picks_the_band_lu_for_a_narrow_band_and_superlu_with_least_fill_otherwise():
    solver = NewtonSolver(1e-10, 20)
    narrow = banded(200, 3, 2, 11)
    assert isinstance(solver.factor(Key(), narrow), BandedLU)
    # a wide pattern (an arrow: a full first row and column on a diagonal): SuperLU in the ordering of least fill
    n = 200
    rng = np.random.default_rng(5)
    A = sp.lil_matrix((n, n))
    A.setdiag(2.0 + rng.random(n))
    A[0, :] = rng.random(n)
    A[:, 0] = rng.random((n, 1))
    A = sp.csc_matrix(A)
    assert not band_of(A).narrow
    key = Key()
    lu = solver.factor(key, A)
    fills = {name: (lambda f: f.L.nnz + f.U.nnz)(spla.splu(A, permc_spec=name)) for name in ORDERINGS}
    assert lu.L.nnz + lu.U.nnz == min(fills.values())
    assert lu.L.nnz + lu.U.nnz < max(fills.values())  # the orderings differ here: the choice matters
    again = solver.factor(key, A)  # the kept ordering: the same factors
    assert again.L.nnz + again.U.nnz == min(fills.values())
    b = np.linspace(1.0, 2.0, n)
    assert np.max(np.abs(A @ lu.solve(b) - b)) <= 1e-10 * np.max(np.abs(b))


def test_any_sparse_format_is_factored_and_a_foreign_pattern_does_not_replace_the_problems():
    """factor takes CSR or COO as well as CSC (converted, duplicates summed); a matrix whose pattern is not the
    problem's own gets its own factors without changing the method kept for the problem."""
    A = banded(60, 2, 1, 21)
    b = np.linspace(-1.0, 1.0, 60)
    dense = np.linalg.solve(A.toarray(), b)
    solver = NewtonSolver(1e-10, 20)
    for form in (A.tocsr(), A.tocoo(), A):
        np.testing.assert_allclose(solver.factor(Key(), form).solve(b), dense, rtol=1e-10, atol=1e-12)

    class Problem:
        jacobian_structure = (A.indices, A.indptr, A.shape)

    owner = Problem()
    assert isinstance(solver.factor(owner, A), BandedLU)
    other = banded(60, 3, 3, 22)  # another pattern under the same problem: factored, not kept
    np.testing.assert_allclose(solver.factor(owner, other).solve(b), np.linalg.solve(other.toarray(), b),
                               rtol=1e-9, atol=1e-11)
    assert solver.factor(owner, A).band.kl == band_of(A).kl


def test_a_singular_jacobian_is_a_failed_newton_step_and_an_evaluation_error_propagates():
    """Newton treats an exactly singular Jacobian as a failed step (damped Newton reports it); an error while
    evaluating the Jacobian is not swallowed as one."""
    from granmodel.solvers.newton import damped_newton

    class Singular:
        fast_method = "chord"

        def residual_values(self, x, p):
            return np.array([x[0] - 1.0, 0.0 * x[1] + 1.0])

        def residual_and_jacobian(self, x, p):
            return self.residual_values(x, p), sp.csc_matrix(np.array([[1.0, 0.0], [0.0, 0.0]]))

    solver = NewtonSolver(1e-10, 5)
    res = damped_newton(Singular(), np.zeros(2), np.zeros(0), 1e-10, 5,
                        linearise=lambda x, q: solver.linearise(Singular(), x, q))
    assert not res.converged and "singular" in res.message

    class Broken(Singular):
        def residual_and_jacobian(self, x, p):
            raise RuntimeError("CasADi evaluation failed")

    with pytest.raises(RuntimeError, match="CasADi evaluation failed"):
        solver.solve(Broken(), np.zeros(2), np.zeros(0), fast=False)
