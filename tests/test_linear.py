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
