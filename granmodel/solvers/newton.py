"""Newton iterations on R(X; p) = 0 with the exact sparse Jacobian.

``solve_newton`` first tries a fast full-step method for warm starts — CasADi's compiled
'fast_newton' (sparse QR), or, for problems whose ``fast_method`` is "chord", a chord
Newton that factors the banded Jacobian once and reuses the factors while the residual contracts (LAPACK's
band LU, the static condensation of the interval blocks where that saves enough of a solve's work, or SuperLU
in the column ordering of least fill for a pattern that is not a narrow band, chosen per discretisation at its
first factorisation: :meth:`NewtonSolver.factor`, :mod:`granmodel.solvers.linear`) —
and if that does not converge, it falls back to a damped
Newton with backtracking on ‖R‖∞ that rejects any step producing non-finite
residuals.  Convergence means ‖R‖∞ <= tolerance, checked here, never assumed.

Solver state is owned: a :class:`NewtonSolver` holds its strategy (tolerance, iteration limit) and
the chord factorisations it computed, one per discretisation.  Two simulations share factors only if
they are handed the same solver (a sweep does this on purpose: each point starts from its
neighbour's Jacobian); a fresh solver starts from none, so a solve never depends on unrelated runs.
"""
from __future__ import annotations

import math
import warnings
import weakref
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import blas

from granmodel.solvers.linear import (
    Band,
    BandedLU,
    Condensation,
    CondensedLU,
    SingularMatrixError,
    band_of,
    condensation_of,
)

CHORD_MAX_ITERATIONS = 30  # a chord solve slower than this is handed to damped Newton
ORDERINGS = ("NATURAL", "COLAMD")  # SuperLU column orderings tried at a discretisation's first factorisation


@dataclass
class NewtonResult:
    """The outcome of a Newton solve: unknowns x (None if no guess could be built), whether ‖R‖∞ met the
    tolerance, iterations, the final ‖R‖∞, the method that produced x, a message, (damped Newton) ‖R‖∞
    at each iteration, and R at x as evaluated there with the discretisation and parameters it was
    evaluated on (:meth:`NewtonSolver.solve` records them; None where not kept)."""

    x: np.ndarray
    converged: bool
    iterations: int
    residual: float
    method: str
    message: str = ""
    history: list = field(default_factory=list)
    r: np.ndarray | None = None
    problem: object = None
    p: np.ndarray | None = None
    r_at: np.ndarray | None = None  # a copy of the x that r was evaluated at
    contraction: float | None = None  # chord Newton: the largest ‖R‖∞ ratio of a step on factors it was given

    def residual_at(self, problem, p) -> np.ndarray | None:
        """R at x if it was evaluated at this x (a caller may replace x afterwards), on ``problem`` and with
        the parameters ``p``; else None."""
        if self.r is None or self.problem is not problem or self.p is None or self.r_at is None \
                or self.x is None or not _same_values(self.r_at, self.x) \
                or not (self.p is p or np.array_equal(self.p, p)):
            return None
        return self.r


def _same_values(a: np.ndarray, b) -> bool:
    """Whether ``b`` holds exactly the values of ``a`` (byte for byte: a copy's test that nothing changed since;
    ~1 µs where numpy's array_equal takes ~5)."""
    b = np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _is_own_pattern(problem, J) -> bool:
    """Whether the CSC matrix ``J`` has ``problem``'s Jacobian pattern (True for a problem that declares none)."""
    structure = getattr(problem, "jacobian_structure", None)
    if structure is None:
        return True
    row, colind, shape = structure
    return J.shape == tuple(shape) and np.array_equal(J.indptr, colind) and np.array_equal(J.indices, row)


_CHOSEN = weakref.WeakKeyDictionary()  # discretisation -> the factorisation of its own pattern (NewtonSolver._method_for)


def _factors(values: np.ndarray, method):
    """The factors of the matrix with nonzeros ``values`` in ``method``'s pattern: the band LU of a :class:`Band`; of
    a :class:`Condensation`, the condensed LU, or the band LU of the whole pattern where an interval block is
    singular (the condensation eliminates through the blocks; the band LU pivots across them)."""
    if isinstance(method, Band):
        return BandedLU(values, method)
    try:
        return CondensedLU(values, method)
    except SingularMatrixError:
        return BandedLU(values, method.full_band)


def _superlu(J, permc_spec: str):
    """SuperLU's factors of ``J`` in the column ordering ``permc_spec``; :class:`SingularMatrixError` for its
    "Factor is exactly singular"."""
    try:
        return spla.splu(J, permc_spec=permc_spec)
    except RuntimeError as exc:
        raise SingularMatrixError(str(exc)) from exc


def _residual(problem, x, p) -> np.ndarray:
    return problem.residual_values(x, p)


def _norm(r: np.ndarray) -> float:
    """‖r‖∞, or inf if any entry is not finite.  Two BLAS calls where every entry is finite: idamax finds the largest
    |r_i| exactly, and r·r (which cannot overflow below 1e150) is finite only if no entry is a NaN or infinite —
    ~0.6 µs against ~2 µs for numpy's reduction, seven times a sweep point; else numpy's max |r|."""
    if type(r) is np.ndarray and r.dtype == np.float64 and r.ndim == 1 and r.size:
        norm = abs(float(r[blas.idamax(r)]))
        if norm < 1e150 and math.isfinite(blas.ddot(r, r)):  # (a NaN norm fails the comparison)
            return norm
    norm = float(np.abs(np.asarray(r, float)).max())
    return norm if math.isfinite(norm) else np.inf


class NewtonSolver:
    """Newton strategy and the factorisations it owns (see the module docstring)."""

    def __init__(self, tolerance: float, max_iterations: int):
        self.tolerance, self.max_iterations = tolerance, max_iterations
        self._factors = weakref.WeakKeyDictionary()  # discretisation -> LU factors of its last chord solve
        self._methods = weakref.WeakKeyDictionary()  # discretisation -> its band (Band) or SuperLU ordering
        self._contractions = weakref.WeakKeyDictionary()  # discretisation -> ‖R‖ ratio its kept factors gave

    def factor(self, problem, J):
        """LU factors of ``J``, a Jacobian of ``problem``, by the method chosen at that discretisation's first
        factorisation (:mod:`granmodel.solvers.linear`): where the pattern is a narrow band, LAPACK's band LU
        (the isotropic 32×5 collocation Jacobian, factor / solve 99 / 26 µs against SuperLU's 273 / 31), or, where
        the problem declares its interval blocks (:attr:`CollocationProblem.interval_blocks`) and condensing them
        saves enough of the solve's work (:attr:`Condensation.worthwhile`: the anisotropic Jacobians), the static
        condensation; else SuperLU in the column ordering of least fill (L + U nonzeros) of :data:`ORDERINGS`.
        ``J`` in any scipy sparse format; the choice is kept only for a matrix of the problem's own pattern
        (:attr:`CollocationProblem.jacobian_structure`).  :class:`SingularMatrixError` if ``J`` is singular."""
        if not (isinstance(J, sp.csc_matrix) and J.has_canonical_format):
            J = sp.csc_matrix(J, copy=True)  # CSC, sorted, duplicates summed: the band's positions are of that order
            J.sum_duplicates()
        method = self._methods.get(problem)
        if method is None or (isinstance(method, (Band, Condensation)) and not method.fits(J)):
            method = self._method_for(problem, J)
            if _is_own_pattern(problem, J):
                self._methods[problem] = method
        if isinstance(method, (Band, Condensation)):
            return _factors(J.data, method)
        return _superlu(J, method)

    def _method_for(self, problem, J):
        """The factorisation for ``J``'s pattern (:meth:`factor`): a :class:`Condensation`, a :class:`Band` or a
        SuperLU column ordering.  A function of the pattern alone, so for the problem's own pattern it is found
        once per discretisation and shared by every solver (a sweep makes a solver per run; finding the
        condensation of a pattern takes ~1.6 ms)."""
        own = getattr(problem, "jacobian_structure", None) is not None and _is_own_pattern(problem, J)
        found = _CHOSEN.get(problem) if own else None
        if found is not None and (not isinstance(found, (Band, Condensation)) or found.fits(J)):
            return found
        band = band_of(J)
        if not band.narrow:
            method = self._least_fill_ordering(J)
        else:
            blocks = getattr(problem, "interval_blocks", None)
            condensation = None if blocks is None else condensation_of(J, blocks, band)
            method = condensation if condensation is not None and condensation.worthwhile else band
        if own:
            _CHOSEN[problem] = method
        return method

    def linearise(self, problem, x, p) -> tuple:
        """(R, LU factors of the Jacobian) at (x, p): the Jacobian's nonzeros factored by :meth:`factor`'s
        method, without a scipy matrix where it is the band LU or the condensation (building one costs more
        than the factors' solve).  Evaluation errors propagate; a singular Jacobian raises
        :class:`SingularMatrixError`."""
        method = self._methods.get(problem)
        if isinstance(method, (Band, Condensation)) and hasattr(problem, "residual_and_jacobian_values"):
            r, values = problem.residual_and_jacobian_values(x, p)  # the pattern the method was kept for
            return r, _factors(values, method)
        r, J = problem.residual_and_jacobian(x, p)
        return r, self.factor(problem, J)

    @staticmethod
    def _least_fill_ordering(J) -> str:
        """The SuperLU column ordering of :data:`ORDERINGS` with the fewest L + U nonzeros for ``J``."""
        trials = {}
        for name in ORDERINGS:
            try:
                lu = spla.splu(J, permc_spec=name)
            except RuntimeError:  # singular in this ordering
                continue
            trials[name] = lu.L.nnz + lu.U.nnz
        if not trials:
            raise SingularMatrixError("the Jacobian is singular in every column ordering")
        return min(trials, key=trials.get)

    def prime(self, problem, x, p) -> None:
        """Factor the Jacobian of ``problem`` at (x, p) and keep it for the next chord solve on it
        (what a sweep's previous point leaves behind)."""
        self._factors[problem] = self.linearise(problem, x, np.asarray(p, float).ravel())[1]
        self._contractions.pop(problem, None)

    def contraction(self, problem) -> float | None:
        """The largest ‖R‖∞ ratio of a chord step on the factors kept for ``problem``, as measured on their last
        solve (what the next solve expects of them), or None if not measured since they were made."""
        return self._contractions.get(problem)

    def forget(self) -> None:
        """Drop every stored factorisation."""
        self._factors.clear()
        self._contractions.clear()

    def solve(self, problem, x0: np.ndarray, p, fast: bool = True, max_iterations: int | None = None) -> NewtonResult:
        """Solve the collocation system from ``x0`` (fast full-step Newton, then damped Newton)."""
        its = self.max_iterations if max_iterations is None else max_iterations
        if not (type(p) is np.ndarray and p.ndim == 1 and p.dtype == float):
            p = np.asarray(p, float).ravel()  # converted once, not at every residual evaluation
        if fast and problem.fast_method == "chord":
            given = self._factors.get(problem)
            res, lu = chord_newton(problem, x0, p, self.tolerance, its, given,
                                   linearise=lambda x, q: self.linearise(problem, x, q),
                                   expected_contraction=self.contraction(problem),
                                   refresh_steps=getattr(problem, "chord_refresh_steps", None))
            if lu is not None:
                self._factors[problem] = lu
            # what the factors the next solve is given did: measured on this solve's given factors, unknown
            # for factors made in it (the next solve measures them)
            if lu is given and res.contraction is not None:
                self._contractions[problem] = res.contraction
            else:
                self._contractions.pop(problem, None)
            if res.converged:
                return self._evaluated_on(res, problem, p)
        elif fast:
            rf = problem.rootfinder(self.tolerance, its)
            x = np.asarray(rf(x0, p)).ravel()
            stats = rf.stats()
            r = _residual(problem, x, p)
            res = _norm(r)
            if res <= self.tolerance:
                return self._evaluated_on(NewtonResult(x, True, int(stats.get("iter_count", -1)), res,
                                                       "casadi-fast-newton", r=r), problem, p)
        return self._evaluated_on(damped_newton(problem, x0, p, self.tolerance, its,
                                                linearise=lambda x, q: self.linearise(problem, x, q)), problem, p)

    @staticmethod
    def _evaluated_on(result: NewtonResult, problem, p) -> NewtonResult:
        result.problem, result.p = problem, p
        result.r_at = None if result.x is None else np.array(result.x, float)
        return result


def superlu_linearise(problem, permc_spec: str = "NATURAL"):
    """(x, p) ↦ (R, SuperLU factors of the Jacobian in the column ordering ``permc_spec``): the default
    linearisation of :func:`chord_newton` (natural order) and :func:`damped_newton` (COLAMD)."""
    def linearise(x, p):
        r, J = problem.residual_and_jacobian(x, p)
        return r, _superlu(J, permc_spec)
    return linearise


def chord_newton(problem, x0, p, tolerance, max_iterations, lu=None, contraction: float = 0.25, linearise=None,
                 expected_contraction: float | None = None, refresh_steps: float | None = None):
    """Full steps with a Jacobian refactored only when ‖R‖∞ contracts by less than ``contraction``.
    ``linearise``: (x, p) ↦ (R, LU factors of the Jacobian) (default :func:`superlu_linearise`).

    The first steps reuse ``lu`` if given (in a sweep: the factors of the neighbouring point's
    Jacobian) — unless, with ``expected_contraction`` ρ (what such factors did last time) and ``refresh_steps``,
    the steps they would need from the start's ‖R‖∞, log(‖R‖/tol)/log(1/ρ), exceed ``refresh_steps``: then the
    Jacobian is factored at the start instead (``Model.chord_refresh_steps``, docs/solver.md).  Any factors are safe: a step is
    taken only if it lowers ‖R‖∞, stale factors are replaced as soon as one does not, and convergence is judged
    on the residual alone.  Returns (result, the last factors, or None); the result's ``contraction`` is the
    largest ratio of a step on the given factors (None if none was taken on them).
    """
    x = np.asarray(x0, float).copy()
    r = _residual(problem, x, p)
    res, fresh, factorisations, last = _norm(r), False, 0, lu
    if lu is not None and expected_contraction is not None and refresh_steps is not None \
            and tolerance < res < np.inf and 0.0 < expected_contraction < 1.0 \
            and math.log(res / tolerance) / -math.log(expected_contraction) > refresh_steps:
        lu = None
    given, seen = lu, None
    max_iterations = min(max_iterations, CHORD_MAX_ITERATIONS)
    for it in range(1, max_iterations + 1):
        if res <= tolerance:
            return NewtonResult(x, True, it - 1, res, f"chord-newton ({factorisations} factorisations)", r=r,
                                contraction=seen), last
        if not math.isfinite(res):
            break
        if lu is None:
            try:
                lu = (superlu_linearise(problem) if linearise is None else linearise)(x, p)[1]
            except SingularMatrixError:
                break
            last = lu
            fresh, factorisations = True, factorisations + 1
        trial = x + lu.solve(-r)
        r_trial = _residual(problem, trial, p)
        res_trial = _norm(r_trial)
        if lu is given and math.isfinite(res_trial):
            seen = max(seen or 0.0, res_trial / res)
        if not res_trial < res:
            if fresh:
                break  # even a Newton step at this point does not descend: leave it to damped Newton
            lu = None  # stale factors: refactor at the current point
            continue
        fresh = False
        if res_trial > contraction * res:
            lu = None
        x, r, res = trial, r_trial, res_trial
    return NewtonResult(x, res <= tolerance, max_iterations, res, "chord-newton", "no fast convergence", r=r,
                        contraction=seen), last


def damped_newton(problem, x0, p, tolerance, max_iterations, linearise=None) -> NewtonResult:
    """Newton with backtracking line search on the max-norm of the residual.  ``linearise``: (x, p) ↦ (R, LU
    factors of the Jacobian) (default :func:`superlu_linearise` in COLAMD order)."""
    linearise = superlu_linearise(problem, "COLAMD") if linearise is None else linearise
    x = np.asarray(x0, float).copy()
    r = _residual(problem, x, p)
    res = _norm(r)
    history = [res]
    if not math.isfinite(res):
        return NewtonResult(x, False, 0, res, "damped-newton", "initial guess gives a non-finite residual", history, r=r)
    for it in range(1, max_iterations + 1):
        if res <= tolerance:
            return NewtonResult(x, True, it - 1, res, "damped-newton", history=history, r=r)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", spla.MatrixRankWarning)  # exactly singular: a failed step
                r_now, lu = linearise(x, p)
                step = lu.solve(-r_now)
        except (SingularMatrixError, spla.MatrixRankWarning) as exc:  # singular factorisation
            return NewtonResult(x, False, it, res, "damped-newton", f"singular Jacobian: {exc}", history, r=r)
        if not np.all(np.isfinite(step)):
            return NewtonResult(x, False, it, res, "damped-newton", "singular Jacobian", history, r=r)
        lam = 1.0
        while lam > 1e-8:
            trial = x + lam * step
            r_trial = _residual(problem, trial, p)
            res_trial = _norm(r_trial)
            if res_trial < (1.0 - 1e-4 * lam) * res or (res_trial <= tolerance):
                break
            lam *= 0.5
        else:
            return NewtonResult(x, False, it, res, "damped-newton", "line search failed (no descent)", history, r=r)
        x, r, res = trial, r_trial, res_trial
        history.append(res)
    converged = res <= tolerance
    return NewtonResult(x, converged, max_iterations, res, "damped-newton",
                        "" if converged else f"no convergence in {max_iterations} iterations", history, r=r)
