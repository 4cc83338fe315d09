"""LU factors of Newton's sparse Jacobians: LAPACK's banded LU where the pattern is a narrow band, else SuperLU.

A collocation Jacobian in the order of its unknowns (interval by interval, :class:`CollocationProblem`) is banded:
each interval's rows touch only its own unknowns and the next node's, the ends' rows only the first and last
node's.  For such a matrix LAPACK's partial-pivoting band LU (``dgbtrf``/``dgbtrs``) does dense work inside
the band with no symbolic phase, which at these sizes beats SuperLU's supernodal sparse LU: on the 32×5
meshes of the benchmarks, factor / solve, isotropic (546 unknowns, lower/upper bandwidth 16/13) 99 / 26 µs
against SuperLU's 273 / 31; anisotropic (2 864, 84/66) 4.5 / 0.25 ms against 11.9 / 0.33.  A matrix whose band
is not narrow (:data:`BAND_FRACTION`) gets SuperLU in the column ordering of least fill.

:func:`band_of` finds the band once per pattern; :class:`BandedLU` factors a matrix of that pattern (its
nonzeros scattered into LAPACK's band storage by precomputed positions) and solves with it.  A singular
matrix raises :class:`SingularMatrixError` (a RuntimeError, as SuperLU raises).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

BAND_FRACTION = 0.5  # the band LU is used while LAPACK's band storage, 2·kl + ku + 1 rows, is at most this × n


class SingularMatrixError(RuntimeError):
    """An LU factorisation met an exactly singular matrix (what Newton treats as a failed step, unlike an
    error in evaluating the Jacobian, which propagates)."""


@dataclass(frozen=True)
class Band:
    """The band of a sparse pattern: lower and upper bandwidths kl, ku, and for each stored nonzero (CSC
    order) its flat position in LAPACK's band storage of 2·kl + ku + 1 rows (column-major)."""

    n: int
    kl: int
    ku: int
    positions: np.ndarray
    indptr: np.ndarray  # the pattern (CSC) the positions are of
    indices: np.ndarray

    def fits(self, J: sp.csc_matrix) -> bool:
        """Whether ``J`` has this pattern, nonzero for nonzero in the same CSC order."""
        return J.shape == (self.n, self.n) and (J.indices is self.indices or (
            np.array_equal(J.indptr, self.indptr) and np.array_equal(J.indices, self.indices)))

    @property
    def rows(self) -> int:
        """Rows of the band storage: kl for the fill of the row interchanges, ku + 1 for U's band, kl for L's."""
        return 2 * self.kl + self.ku + 1

    @property
    def narrow(self) -> bool:
        """Whether the band LU is the one to use (:data:`BAND_FRACTION`)."""
        return self.rows <= BAND_FRACTION * self.n


def band_of(J: sp.spmatrix) -> Band:
    """The band of ``J``'s pattern (square; its stored entries, in CSC order)."""
    J = sp.csc_matrix(J)
    n = J.shape[0]
    if J.shape != (n, n):
        raise ValueError(f"a square matrix is needed, got {J.shape}")
    cols = np.repeat(np.arange(n), np.diff(J.indptr))
    rows = J.indices
    kl = int(max(0, np.max(rows - cols, initial=0)))
    ku = int(max(0, np.max(cols - rows, initial=0)))
    band_row = kl + ku + rows - cols  # LAPACK: A[i, j] at ab[kl + ku + i − j, j]
    return Band(n, kl, ku, (band_row + cols * (2 * kl + ku + 1)).astype(np.intp), J.indptr, J.indices)


class BandedLU:
    """LAPACK's band LU with partial pivoting of the square sparse matrix whose nonzeros, in the CSC order of the
    pattern ``band`` was found from (:meth:`Band.fits`), are ``values``; ``solve(b)`` as SuperLU's factors offer
    it.  :class:`SingularMatrixError` if the matrix is singular."""

    def __init__(self, values: np.ndarray, band: Band):
        if len(values) != len(band.positions):
            raise ValueError(f"BandedLU: {len(values)} nonzeros for a pattern of {len(band.positions)}")
        storage = np.zeros(band.rows * band.n)
        storage[band.positions] = values  # the CSC nonzeros, in the pattern the band was found from
        self.band = band
        self._lu, self._pivots, info = lapack.dgbtrf(storage.reshape((band.rows, band.n), order="F"), band.kl,
                                                     band.ku, overwrite_ab=1)
        if info > 0:
            raise SingularMatrixError(f"singular matrix: U[{info - 1}, {info - 1}] = 0 in the band LU")
        if info < 0:
            raise RuntimeError(f"dgbtrf: argument {-info} is invalid")

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with J x = b (b a vector)."""
        x, info = lapack.dgbtrs(self._lu, self.band.kl, self.band.ku, b, self._pivots)
        if info != 0:
            raise RuntimeError(f"dgbtrs: argument {-info} is invalid")
        return x
