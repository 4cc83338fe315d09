"""LU factors of Newton's sparse Jacobians: LAPACK's banded LU where the pattern is a narrow band, the static
condensation of a collocation Jacobian's interval blocks where that saves enough of a solve's work, else SuperLU.

A collocation Jacobian in the order of its unknowns (interval by interval, :class:`CollocationProblem`) is banded:
each interval's rows touch only its own unknowns and the next node's, the ends' rows only the first and last
node's.  For such a matrix LAPACK's partial-pivoting band LU (``dgbtrf``/``dgbtrs``) does dense work inside
the band with no symbolic phase, which at these sizes beats SuperLU's supernodal sparse LU: on the 32×5
meshes of the benchmarks, factor / solve, isotropic (546 unknowns, lower/upper bandwidth 16/13) 99 / 26 µs
against SuperLU's 273 / 31; anisotropic (2 864, 84/66) 4.5 / 0.25 ms against 11.9 / 0.33.  A matrix whose band
is not narrow (:data:`BAND_FRACTION`) gets SuperLU in the column ordering of least fill.

The band holds each interval's whole block, so a band solve touches (2·kl + ku)·n entries: for the anisotropic
model 5.4 MB, more than the cache.  The static condensation (:class:`Condensation`, as in COLNEW's
almost-block-diagonal solver) eliminates each interval's collocation-point unknowns through its own collocation
rows — B_i, the (m × m) block of those rows on those unknowns, inverted for all intervals in one LAPACK call —
and leaves the continuity rows as a system in the mesh nodes alone (band about two nodes wide), factored by
the band LU; a solve is three batched block products and that small band solve.  Anisotropic 32×5 (m = 75
unknowns an interval, 14 node states): solve 82–101 µs against the band LU's 166–213 (same window), factor
3.6–4.6 ms against 3.4–3.7 ms.  Its backward error is larger (the explicit inverses: ‖J x − b‖ 4–11× the band
LU's, measured with random right-hand sides; Newton's next residual is evaluated, not inferred, so this only
moves where the steps end inside the tolerance: the anisotropic θ sweep's summaries agree within 1.4e-12).  It
is chosen by flop counts (:attr:`Condensation.worthwhile`), never by timing, so the round-off of a result does
not depend on the machine's load: the anisotropic Jacobians are condensed, the isotropic ones (a solve of 49 k
flops, mostly call overhead) are not.  A Jacobian with a singular interval block gets the band LU.

:func:`band_of` finds the band once per pattern; :class:`BandedLU` factors a matrix of that pattern (its
nonzeros scattered into LAPACK's band storage by precomputed positions) and solves with it;
:func:`condensation_of` and :class:`CondensedLU` likewise for the condensation.  A singular matrix raises
:class:`SingularMatrixError` (a RuntimeError, as SuperLU raises).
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


def _csc_columns(J: sp.csc_matrix) -> np.ndarray:
    """The column of each stored entry of ``J`` (CSC order), beside ``J.indices``, their rows."""
    return np.repeat(np.arange(J.shape[1]), np.diff(J.indptr))


def _band_positions(kl: int, ku: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Flat positions of the entries (rows, cols) in LAPACK's column-major band storage of 2·kl + ku + 1 rows:
    A[i, j] at ab[kl + ku + i − j, j]."""
    return (kl + ku + rows - cols + cols * (2 * kl + ku + 1)).astype(np.intp)


def band_of(J: sp.spmatrix) -> Band:
    """The band of ``J``'s pattern (square; its stored entries, in CSC order)."""
    J = sp.csc_matrix(J)
    n = J.shape[0]
    if J.shape != (n, n):
        raise ValueError(f"a square matrix is needed, got {J.shape}")
    cols, rows = _csc_columns(J), J.indices
    kl = int(max(0, np.max(rows - cols, initial=0)))
    ku = int(max(0, np.max(cols - rows, initial=0)))
    return Band(n, kl, ku, _band_positions(kl, ku, rows, cols), J.indptr, J.indices)


class BandedLU:
    """LAPACK's band LU with partial pivoting of the square sparse matrix whose nonzeros, in the CSC order of the
    pattern ``band`` was found from (:meth:`Band.fits`), are ``values``; ``solve(b)`` as SuperLU's factors offer
    it.  :class:`SingularMatrixError` if the matrix is singular."""

    def __init__(self, values: np.ndarray | None, band: Band, storage: np.ndarray | None = None):
        """``storage``: instead of ``values``, the matrix already in LAPACK's band storage of ``band`` (flat,
        column-major; overwritten by the factors)."""
        if storage is None:
            if len(values) != len(band.positions):
                raise ValueError(f"BandedLU: {len(values)} nonzeros for a pattern of {len(band.positions)}")
            storage = np.zeros(band.rows * band.n)
            storage[band.positions] = values  # the CSC nonzeros, in the pattern the band was found from
        elif storage.size != band.rows * band.n:
            raise ValueError(f"BandedLU: band storage of {storage.size} entries for {band.rows}×{band.n}")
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


# --- static condensation of the collocation Jacobian ------------------------------------------------------------
CONDENSE_MIN_FLOPS = 200_000  # below this a band solve is call overhead (isotropic 32×5: 49 k flops, 19 µs)
CONDENSE_GAIN = 2.0  # condense where the band solve does at least this many times the condensed solve's flops


@dataclass(frozen=True)
class IntervalBlocks:
    """Where a collocation Jacobian's interval blocks are (indices into the unknowns and rows, by interval i):
    ``interior`` (N, m) the unknowns inside interval i (its collocation-point states and algebraics),
    ``local_rows`` (N, m) its collocation rows (they touch its interior and its two mesh nodes),
    ``link_rows`` (N, k) its continuity rows (the same unknowns), ``nodes`` (N + 1, k) the node unknowns.
    Every other row (the ends') touches no interior unknown."""

    interior: np.ndarray
    local_rows: np.ndarray
    link_rows: np.ndarray
    nodes: np.ndarray


@dataclass(frozen=True)
class Condensation:
    """A pattern's static condensation (COLNEW's): each interval's interior unknowns eliminated through its
    collocation rows, z_i = B_i⁻¹(b_L − A_i y_i), leaving its continuity rows S_i y_i = b_K − Q_i B_i⁻¹ b_L in the
    node unknowns y_i = (node i, node i + 1), S_i = P_i − Q_i B_i⁻¹ A_i: a system of the nodes and the ends' own
    unknowns only, with a band of about two nodes (:func:`condensation_of`).  The collocation rows touch the
    interval's first node only (A_i is (m, k)); the continuity rows both nodes (P_i is (k, 2k)).

    ``positions``: for each stored nonzero (CSC order) its flat position in one buffer holding, in turn, A
    (N, m, k), B (N, m, m), P (N, k, 2k), Q (N, k, m) and the condensed matrix's entries that are the ends'
    rows' own (``direct``); ``kept`` the unknowns kept (X order), ``kept_rows`` the rows kept (row order);
    ``band`` the condensed pattern's band, ``s_positions`` the flat band-storage positions of S (N, k, 2k) and
    ``direct_positions`` those of the direct entries; ``link_in_kept`` (N, k) where the continuity rows sit among
    the kept rows and ``first_in_kept`` (N, k) where each interval's first node sits among the kept unknowns;
    ``full_band`` the whole pattern's band (its pattern is the one this condensation was made for)."""

    n: int
    blocks: IntervalBlocks
    positions: np.ndarray
    kept: np.ndarray
    kept_rows: np.ndarray
    band: Band
    s_positions: np.ndarray
    direct_positions: np.ndarray
    link_in_kept: np.ndarray
    first_in_kept: np.ndarray
    full_band: Band  # the band of the whole pattern: the band LU's, for a Jacobian whose blocks are singular

    @property
    def shape(self) -> tuple:
        """(N, m, k): intervals, interior unknowns per interval, node unknowns."""
        N, m = self.blocks.interior.shape
        return N, m, self.blocks.nodes.shape[1]

    def fits(self, J: sp.csc_matrix) -> bool:
        """Whether ``J`` has the pattern this condensation was made for (that of :attr:`full_band`)."""
        return self.full_band.fits(J)

    @property
    def offsets(self) -> np.ndarray:
        """Where A, B, P, Q and the direct entries start in the buffer of :attr:`positions` (:func:`_block_offsets`)."""
        return _block_offsets(*self.shape)

    def solve_flops(self) -> int:
        """Multiply–adds ×2 of one condensed solve: the interval blocks' products and the condensed band's solve."""
        N, m, k = self.shape
        return 2 * N * (m * m + 2 * m * k) + 2 * self.band.n * (2 * self.band.kl + self.band.ku)

    @property
    def worthwhile(self) -> bool:
        """Whether to solve condensed rather than by the whole pattern's band LU: by flop counts, fixed per
        pattern (so the choice, and the round-off, never depends on the machine's load)."""
        band = self.full_band
        full = 2 * band.n * (2 * band.kl + band.ku)
        return full >= CONDENSE_MIN_FLOPS and full >= CONDENSE_GAIN * self.solve_flops()


def _block_offsets(N: int, m: int, k: int) -> np.ndarray:
    """The starts of A (N, m, k), B (N, m, m), P (N, k, 2k), Q (N, k, m) and the direct entries in one buffer."""
    return np.cumsum([0, N * m * k, N * m * m, N * k * 2 * k, N * k * m])


def condensation_of(J: sp.spmatrix, blocks: IntervalBlocks, band: Band | None = None) -> Condensation | None:
    """The static condensation of ``J``'s pattern (CSC, canonical) with interval blocks ``blocks``, or None if the
    pattern does not have that structure (a collocation row touching an unknown other than its interval's
    interior and first node, a continuity row one other than those and the next node, or an interior unknown
    in another interval's or an end's row).  ``band``: ``band_of(J)`` if the caller has it."""
    J = sp.csc_matrix(J)
    n = J.shape[0]
    interior, local_rows, link_rows, nodes = (np.asarray(a, np.intp) for a in (
        blocks.interior, blocks.local_rows, blocks.link_rows, blocks.nodes))
    N, m = interior.shape
    k = nodes.shape[1]
    if local_rows.shape != (N, m) or link_rows.shape != (N, k) or nodes.shape != (N + 1, k) or N == 0:
        return None
    cols, rows = _csc_columns(J), J.indices
    # per unknown: its interval and place if interior, else its place among the kept unknowns; per row likewise
    interval_of_col = np.full(n, -1)
    interval_of_col[interior] = np.arange(N)[:, None]
    place_in_interior = np.full(n, -1)
    place_in_interior[interior] = np.arange(m)[None, :]
    kept = np.setdiff1d(np.arange(n), interior.ravel())
    kept_place = np.full(n, -1)
    kept_place[kept] = np.arange(len(kept))
    row_interval, row_kind, row_place = np.full(n, -1), np.zeros(n, int), np.full(n, -1)  # kind 0 end, 1 local, 2 link
    row_interval[local_rows], row_kind[local_rows], row_place[local_rows] = np.arange(N)[:, None], 1, np.arange(m)
    row_interval[link_rows], row_kind[link_rows], row_place[link_rows] = np.arange(N)[:, None], 2, np.arange(k)
    kept_rows = np.sort(np.concatenate([np.nonzero(row_kind == 0)[0], link_rows.ravel()]))
    if len(kept_rows) != len(kept) or len(np.unique(np.concatenate([interior.ravel(), kept]))) != n:
        return None
    kept_row_place = np.full(n, -1)
    kept_row_place[kept_rows] = np.arange(len(kept_rows))
    # a node unknown's place in an interval's pair (node i, node i + 1): 0..2k−1, or −1
    pair_start = np.full(n, -1)  # the interval whose first node it is
    pair_start[nodes[:-1]] = np.arange(N)[:, None]
    pair_end = np.full(n, -1)
    pair_end[nodes[1:]] = np.arange(N)[:, None]
    node_place = np.full(n, -1)
    node_place[nodes] = np.arange(k)[None, :]
    offsets = dict(zip(("A", "B", "P", "Q", "direct"), _block_offsets(N, m, k)))
    positions = np.full(len(rows), -1, np.intp)
    ri, rk, rp = row_interval[rows], row_kind[rows], row_place[rows]
    ci = interval_of_col[cols]
    in_block = rk > 0
    if np.any(ci[~in_block] >= 0):
        return None  # an end's row touches an interior unknown
    inner = in_block & (ci >= 0)
    if np.any(ci[inner] != ri[inner]):
        return None  # an interval's row touches another interval's interior
    # the node columns of a block row: the interval's first node (place j) or its second (place k + j)
    first, second = pair_start[cols] == ri, pair_end[cols] == ri
    on_node = in_block & (ci < 0)
    if np.any(on_node & ~(first | second)):
        return None  # a block row touches an unknown outside its interval's two nodes
    pair_place = np.where(first, node_place[cols], node_place[cols] + k)
    local, link = in_block & (rk == 1), in_block & (rk == 2)
    sel = local & on_node
    if np.any(~first[sel]):
        return None  # a collocation row touches the interval's next node
    positions[sel] = offsets["A"] + (ri[sel] * m + rp[sel]) * k + pair_place[sel]
    sel = local & inner
    positions[sel] = offsets["B"] + (ri[sel] * m + rp[sel]) * m + place_in_interior[cols[sel]]
    sel = link & on_node
    positions[sel] = offsets["P"] + (ri[sel] * k + rp[sel]) * 2 * k + pair_place[sel]
    sel = link & inner
    positions[sel] = offsets["Q"] + (ri[sel] * k + rp[sel]) * m + place_in_interior[cols[sel]]
    direct = ~in_block
    positions[direct] = offsets["direct"] + np.arange(int(np.sum(direct)))
    # the condensed pattern: the ends' rows as they are, each continuity row dense on its interval's two nodes
    pair_in_kept = kept_place[np.hstack([nodes[:-1], nodes[1:]])]  # (N, 2k)
    link_in_kept = kept_row_place[link_rows]  # (N, k)
    s_rows = np.broadcast_to(link_in_kept[:, :, None], (N, k, 2 * k)).ravel()
    s_cols = np.broadcast_to(pair_in_kept[:, None, :], (N, k, 2 * k)).ravel()
    d_rows, d_cols = kept_row_place[rows[direct]], kept_place[cols[direct]]
    nc = len(kept)
    pattern = sp.csc_matrix((np.ones(len(s_rows) + len(d_rows)), (np.concatenate([s_rows, d_rows]),
                                                                  np.concatenate([s_cols, d_cols]))), shape=(nc, nc))
    kept_band = band_of(pattern)
    kl, ku = kept_band.kl, kept_band.ku
    return Condensation(n, IntervalBlocks(interior, local_rows, link_rows, nodes), positions, kept, kept_rows,
                        kept_band, _band_positions(kl, ku, s_rows, s_cols), _band_positions(kl, ku, d_rows, d_cols),
                        link_in_kept,
                        np.ascontiguousarray(pair_in_kept[:, :k]), band_of(J) if band is None else band)


class CondensedLU:
    """LU factors of a collocation Jacobian by static condensation (:class:`Condensation`): the interval blocks
    B_i inverted (LAPACK's partial-pivoting LU, all intervals in one call), the condensed node system by the band
    LU; ``solve(b)`` as :class:`BandedLU`'s.  :class:`SingularMatrixError` if a block B_i or the condensed matrix
    is singular (a Jacobian whose interior cannot be eliminated is left to the band LU by the caller)."""

    def __init__(self, values: np.ndarray, condensation: Condensation):
        c = condensation
        if len(values) != len(c.positions):
            raise ValueError(f"CondensedLU: {len(values)} nonzeros for a pattern of {len(c.positions)}")
        N, m, k = c.shape
        sizes = c.offsets
        buffer = np.zeros(sizes[-1] + len(c.direct_positions))
        buffer[c.positions] = values
        A, B, P, Q = (buffer[sizes[j]:sizes[j + 1]] for j in range(4))
        A, B = A.reshape(N, m, k), B.reshape(N, m, m)
        P, Q = P.reshape(N, k, 2 * k), Q.reshape(N, k, m)
        try:
            self._b_inverse = np.linalg.inv(B)
        except np.linalg.LinAlgError as exc:
            raise SingularMatrixError(f"singular interval block in the condensation: {exc}") from exc
        self._w = self._b_inverse @ A  # B⁻¹ A (N, m, k)
        self._q = Q
        P[:, :, :k] -= Q @ self._w  # S: the first node's columns change, the next node's are P's
        storage = np.zeros(c.band.rows * c.band.n)
        storage[c.direct_positions] = buffer[sizes[-1]:]
        storage[c.s_positions] = P.ravel()
        self.condensation = c
        self._kept = BandedLU(None, c.band, storage=storage)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with J x = b (b a vector)."""
        c = self.condensation
        blocks = c.blocks
        u = (self._b_inverse @ b[blocks.local_rows][:, :, None])[:, :, 0]  # B⁻¹ b_L (N, m)
        rhs = b[c.kept_rows]
        rhs[c.link_in_kept] -= (self._q @ u[:, :, None])[:, :, 0]  # b_K − Q B⁻¹ b_L
        y = self._kept.solve(rhs)
        x = np.empty(c.n)
        x[c.kept] = y
        x[blocks.interior] = u - (self._w @ y[c.first_in_kept][:, :, None])[:, :, 0]
        return x
