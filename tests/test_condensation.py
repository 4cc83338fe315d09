"""Static condensation of collocation Jacobians (granmodel.solvers.linear.condensation_of, CondensedLU): on
matrices with the interval-block layout of CollocationProblem (X = node 0, base unknowns, interval 0's interior,
node 1, ..., node N, top unknowns; rows = the base's, each interval's collocation then continuity rows, the
top's), the condensed solve is a dense solve; a pattern without that structure is refused; a singular interval
block falls back to the band LU of the whole matrix."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st

from granmodel import NewtonSolver
from granmodel.solvers.linear import BandedLU, CondensedLU, IntervalBlocks, SingularMatrixError, condensation_of


def layout(N: int, m: int, k: int, nb: int, n_base: int):
    """(IntervalBlocks, n, base rows, top rows, base columns, top columns) of a collocation-like layout."""
    n = N * (m + k) + k + 2 * nb
    # X: node 0 (k), base (nb), then per interval its interior (m) and the next node (k), then top (nb)
    interior = np.array([k + nb + i * (m + k) + np.arange(m) for i in range(N)])
    nodes = np.array([np.arange(k)] + [k + nb + i * (m + k) + m + np.arange(k) for i in range(N)])
    rows_per = m + k
    local = np.array([n_base + i * rows_per + np.arange(m) for i in range(N)])
    link = np.array([n_base + i * rows_per + m + np.arange(k) for i in range(N)])
    base_rows = np.arange(n_base)
    top_rows = n_base + N * rows_per + np.arange(n - n_base - N * rows_per)
    base_cols = np.concatenate([nodes[0], k + np.arange(nb)])
    top_cols = np.concatenate([nodes[-1], n - nb + np.arange(nb)])
    return IntervalBlocks(interior, local, link, nodes), n, base_rows, top_rows, base_cols, top_cols


def collocation_like(N, m, k, nb, n_base, seed, density=0.6):
    blocks, n, base_rows, top_rows, base_cols, top_cols = layout(N, m, k, nb, n_base)
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))

    def fill(rows, cols):
        block = rng.standard_normal((len(rows), len(cols))) * (rng.random((len(rows), len(cols))) < density)
        A[np.ix_(rows, cols)] = block

    for i in range(N):
        fill(blocks.local_rows[i], np.concatenate([blocks.nodes[i], blocks.interior[i]]))
        A[blocks.local_rows[i], blocks.interior[i]] += 3.0 * np.sqrt(m) + 1.0  # B_i's diagonal: well conditioned
        fill(blocks.link_rows[i], np.concatenate([blocks.nodes[i], blocks.interior[i]]))
        A[blocks.link_rows[i], blocks.nodes[i + 1]] = 1.0  # continuity: y_{i+1} − Σ D y_ij
    fill(base_rows, base_cols)
    fill(top_rows, top_cols)
    A[base_rows, base_cols[:len(base_rows)]] += 2.0
    A[top_rows, top_cols[len(top_cols) - len(top_rows):]] += 2.0
    return sp.csc_matrix(A), blocks


@given(N=st.integers(1, 6), m=st.integers(1, 8), k=st.integers(1, 4), nb=st.integers(0, 2),
       seed=st.integers(0, 2**31 - 1), base_share=st.floats(0.0, 1.0))
def test_the_condensed_solve_is_a_dense_solve(N, m, k, nb, seed, base_share):
    n_base = nb + int(round(base_share * k))  # each end's rows at most its own unknowns
    J, blocks = collocation_like(N, m, k, nb, n_base, seed)
    dense = J.toarray()
    cond = np.linalg.cond(dense)
    if not np.isfinite(cond) or cond > 1e8:
        return  # numerically singular draws say nothing about the factors
    condensation = condensation_of(J, blocks)
    assert condensation is not None and condensation.shape == (N, m, k)
    b = np.random.default_rng(seed + 1).standard_normal(J.shape[0])
    try:
        lu = CondensedLU(J.data, condensation)
    except SingularMatrixError:
        return  # an interval block singular by the draw (the solver then uses the band LU: tested below)
    x = lu.solve(b)
    np.testing.assert_allclose(x, np.linalg.solve(dense, b), rtol=0, atol=1e-10 * cond * max(1.0, np.max(np.abs(b))))


def test_a_pattern_without_the_interval_structure_is_refused():
    J, blocks = collocation_like(4, 5, 2, 1, 2, 3)
    assert condensation_of(J, blocks) is not None
    for row, col in ((blocks.local_rows[1, 0], blocks.nodes[2, 0]),  # a collocation row on the next node
                     (blocks.local_rows[1, 0], blocks.interior[2, 0]),  # on another interval's interior
                     (blocks.link_rows[0, 0], blocks.nodes[3, 1]),  # a continuity row on a far node
                     (0, blocks.interior[0, 0])):  # an end's row on an interior unknown
        A = J.tolil(copy=True)
        A[row, col] = 1.5
        assert condensation_of(sp.csc_matrix(A), blocks) is None
    wrong = IntervalBlocks(blocks.interior[:, :-1], blocks.local_rows, blocks.link_rows, blocks.nodes)
    assert condensation_of(J, wrong) is None


class Collocation:
    """A discretisation stand-in declaring its interval blocks (as CollocationProblem.interval_blocks)."""

    def __init__(self, blocks):
        self.interval_blocks = blocks


def test_the_solver_condenses_large_blocks_and_falls_back_to_the_band_lu_on_a_singular_block():
    J, blocks = collocation_like(12, 60, 10, 1, 6, 5, density=0.9)
    solver, owner = NewtonSolver(1e-10, 5), Collocation(blocks)
    b = np.linspace(-1.0, 1.0, J.shape[0])
    lu = solver.factor(owner, J)
    assert isinstance(lu, CondensedLU)  # 12 blocks of 60: the band solve does > 2× the condensed flops
    scale = 1e-13 * np.linalg.cond(J.toarray())
    np.testing.assert_allclose(lu.solve(b), np.linalg.solve(J.toarray(), b), rtol=0, atol=scale)
    singular = J.tolil(copy=True)
    singular[blocks.local_rows[3], blocks.interior[3, 7]] = 0.0  # a zero column of B_3; Q_3 keeps J regular
    singular = sp.csc_matrix(singular)
    singular.eliminate_zeros()
    assert np.linalg.cond(singular.toarray()) < 1e10
    with pytest.raises(SingularMatrixError):
        CondensedLU(singular.data, condensation_of(singular, blocks))
    fallback = NewtonSolver(1e-10, 5).factor(Collocation(blocks), singular)
    assert isinstance(fallback, BandedLU)
    np.testing.assert_allclose(fallback.solve(b), np.linalg.solve(singular.toarray(), b), rtol=0,
                               atol=1e-13 * np.linalg.cond(singular.toarray()))
    small, small_blocks = collocation_like(10, 3, 2, 1, 2, 9, density=1.0)  # a few flops: the band LU
    assert isinstance(NewtonSolver(1e-10, 5).factor(Collocation(small_blocks), small), BandedLU)


def test_the_band_lu_takes_band_storage_of_its_size_only():
    J, blocks = collocation_like(10, 3, 2, 1, 2, 9, density=1.0)
    band = condensation_of(J, blocks).band
    with pytest.raises(ValueError, match="band storage"):
        BandedLU(None, band, storage=np.zeros(band.rows * band.n - 1))


def test_the_choice_for_a_discretisations_own_pattern_is_made_once_for_every_solver(monkeypatch):
    """A sweep makes a solver per run: the condensation of a pattern (a function of the pattern alone) is found
    at the first factorisation of a discretisation that declares its pattern, and every later solver reuses it."""
    import granmodel.solvers.newton as newton

    J, blocks = collocation_like(12, 60, 10, 1, 6, 5, density=0.9)

    class Declared(Collocation):
        jacobian_structure = (J.indices, J.indptr, J.shape)

    owner, calls = Declared(blocks), []
    real = newton.condensation_of
    monkeypatch.setattr(newton, "condensation_of", lambda *a: calls.append(1) or real(*a))
    b = np.linspace(-1.0, 1.0, J.shape[0])
    first = NewtonSolver(1e-10, 5).factor(owner, J).solve(b)
    second = NewtonSolver(1e-10, 5).factor(owner, J).solve(b)
    assert len(calls) == 1
    np.testing.assert_array_equal(first, second)
    NewtonSolver(1e-10, 5).factor(Collocation(blocks), J)  # no declared pattern: found again
    assert len(calls) == 2
