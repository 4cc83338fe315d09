"""Gauss–Legendre collocation of a semi-explicit DAE boundary-value problem, built once in CasADi.

A model (:class:`granmodel.models.base.Model`) supplies its named layouts (``states``,
``algebraics``, ``end_algebraics``, ``parameters``), ``rhs(x, y, a, p)``, ``algebraic(x, y, a, p)``
and ``boundary_residual(y(0), y(1), p, a_base, a_top)`` → named (base, top) residual blocks on its
mesh [x_0, x_N].  A model with end algebraics has algebraic unknowns at the two end nodes too,
constrained by ``algebraic(x_end, y_end, a_end, p)`` and passed to ``boundary_residual``.  The rows of
every named boundary block are recorded in :attr:`CollocationProblem.residual_rows`.  The discretisation has the
differential states at the mesh nodes and at d Legendre points per interval and
the algebraic unknowns at the Legendre points only (never at the free surface
x = 1, where ν = 0).  Unknowns and equations are interleaved interval by
interval, so the Jacobian is block-banded.  Parameters are CasADi symbols: one
build serves every parameter value of a sweep.

The build differentiates small graphs only: one interval's equations (:func:`interval_function`, shared by
every interval: the mesh position and length are its inputs) and the two ends' rows (:func:`ends_function`);
R and the Jacobian's nonzeros are these functions on every interval's unknowns, scattered into the global
CSC pattern.  The interval's graph has its common subexpressions merged (``ca.cse``: 24 % fewer
instructions for the whole anisotropic residual, bit-identical values) before it is inlined; the ends'
graph (the wall's quadrature) is not when it is SX: merging it costs 0.1–0.3 s a build for a few µs a residual.
What Newton evaluates is an MX Function calling two pieces: the intervals' rows — with native code
(:mod:`granmodel.discretisation.native`) the compiled interval function mapped over the intervals, else one
SX graph with the interval's inlined N times (in CasADi's VM twice as fast as a map over the intervals) —
and the ends' rows, built as an MX graph for a model that declares ``vectorised_ends`` (the wall's quadrature
sums as whole-vector operations; merged by ``ca.cse``, which is cheap there; compiled as native code where its
C is small, :func:`granmodel.discretisation.native.eligible`), else as SX (in the VM).  The whole
residual as one SX graph (:attr:`CollocationProblem.symbolic`), for what differentiates or embeds it, is
built on first use.  CasADi's AD of that graph gives the same pattern and values as the assembled
Jacobian (tests/test_collocation.py) in 3–5× the build time.
"""
from __future__ import annotations

import threading
import time
import weakref
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property, lru_cache, partial

import casadi as ca
import numpy as np

from granmodel.discretisation import native
from granmodel.discretisation.meshes import interval_index
from granmodel.memo import recall
from granmodel.solvers.linear import IntervalBlocks

SHARED_P = [False, False, False, True]  # an interval function mapped over the intervals: p given once for all
CACHED_MIN_POINTS = 64  # interpolant: point sets of at least this many points go through cached sparse
#                         interpolation matrices; smaller ones are evaluated directly
CACHED_POINT_SETS = 16  # interpolation matrices kept per build (the most recently used point sets)


class NumericFunction:
    """A CasADi Function evaluated numpy in, numpy out through CasADi's buffer API: no DM conversion of
    the inputs or outputs (for the residual of a 2 864-unknown problem that halves the cost of a call).
    Inputs are copied into buffers and outputs out of them, so the arrays given and returned are the
    caller's; one set of buffers per thread.

    With ``native=True`` the function is evaluated as native code where the mode of
    :mod:`granmodel.discretisation.native` allows (the same values, faster); with ``map_size=n`` it is
    evaluated as ``function.map(n)`` over n points, the inputs numbered in ``shared`` given once for all
    points rather than repeated.  Copies and pickles carry the function and these settings only: the
    native code is loaded again (from the disk cache) where they are used."""

    def __init__(self, function: ca.Function, native: bool = False, map_size: int | None = None,
                 shared: tuple = ()):
        self.function, self.native, self.map_size, self.shared = function, native, map_size, tuple(shared)
        self._local = threading.local()
        self._by_mode = {}  # mode -> the Function that runs (built once: compiling or loading costs ms)

    def __getstate__(self) -> dict:  # copies and pickles carry the function, not this thread's buffers
        return {"function": self.function, "native": self.native, "map_size": self.map_size, "shared": self.shared}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state)

    def _evaluated(self, current: str) -> ca.Function:
        """The Function that runs: native or not (mode ``current``), mapped or not."""
        found = self._by_mode.get(current)
        if found is None:
            f = native.compiled(self.function, current) if self.native else self.function
            is_native = f is not self.function
            if self.map_size is not None:
                reduce_in = [i in self.shared for i in range(f.n_in())]
                f = f.map(self.map_size, reduce_in, [False] * f.n_out())
            found = self._by_mode[current] = (f, is_native)
        return found[0]

    @property
    def is_native(self) -> bool:
        """Whether the function runs as native code in the current mode (compiled or loaded on first ask)."""
        current = native.mode() if self.native else "never"
        self._evaluated(current)
        return self._by_mode[current][1]

    def _state(self):
        current = native.mode() if self.native else "never"
        state = getattr(self._local, "state", None)
        if state is None or state[0] != current:
            f = self._evaluated(current)
            buf, run = f.buffer()
            ins = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
            outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
            for i, a in enumerate(ins):
                buf.set_arg(i, memoryview(a))
            for i, o in enumerate(outs):
                buf.set_res(i, memoryview(o))
            dense = [f.sparsity_out(i).is_dense() for i in range(f.n_out())]
            rows = [None if d else np.array(f.sparsity_out(i).find()) for i, d in enumerate(dense)]  # column-major
            numel = [f.numel_out(i) for i in range(f.n_out())]
            held = [None] * len(ins)  # per input: the frozen array its buffer holds a copy of (__call__)
            all_dense = all(r is None for r in rows)
            state = self._local.state = (current, f, run, ins, outs, rows, numel, buf, held, all_dense)  # f, buf alive
        return state

    def __call__(self, *args) -> list:
        """The outputs (dense numpy vectors, in the function's column-major order) at the inputs ``args``
        (array-likes of the inputs' sizes; for a mapped function an input of one point's size is repeated
        for every point, as CasADi does).  An array that is read-only and owns its data (a simulation's parameter
        vector: 2 730 numbers for the isotropic default wall) is copied into its input's buffer once, not again
        while it is given again."""
        _, _, run, ins, outs, rows, numel, _, held, all_dense = self._state()
        for i, (buffer, value) in enumerate(zip(ins, args)):
            if value is held[i]:  # frozen, and in the buffer already
                continue
            held[i] = None
            if type(value) is float:  # a number: the input, or a mapped function's input repeated
                buffer.fill(value)
                continue
            if type(value) is np.ndarray and value.ndim == 1 and value.size == buffer.size:
                buffer[:] = value  # the common case, without the conversions below
                if not value.flags.writeable and value.flags.owndata:
                    held[i] = value
                continue
            value = np.asarray(value, float).ravel(order="F")
            if value.size != buffer.size and value.size and buffer.size % value.size == 0:
                value = np.tile(value, buffer.size // value.size)  # a mapped function's repeated input
            buffer[:] = value
        run()
        if all_dense:
            return [out.copy() for out in outs]
        result = []
        for k, out in enumerate(outs):
            if rows[k] is None:
                result.append(out.copy())
            else:  # a sparse output: its nonzeros scattered into the dense (column-major) vector
                full = np.zeros(numel[k])
                full[rows[k]] = out
                result.append(full)
        return result


def sparse_dm(matrix) -> ca.DM:
    """A scipy sparse matrix as a CasADi DM of the same pattern (column-compressed, as CasADi stores it): an
    interpolation matrix (:meth:`CollocationProblem.interpolation_matrices`) as a constant of an MX graph."""
    import scipy.sparse as sp

    csc = sp.csc_matrix(matrix)
    csc.sort_indices()
    pattern = ca.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return ca.DM(pattern, csc.data.tolist())


@dataclass(frozen=True)
class IntervalRows:
    """One mesh interval's rows (:func:`interval_function`): (r, the Jacobian's nonzeros) and r alone, as
    Functions of (z, x_i, h, p), and the Jacobian's sparsity."""

    function: ca.Function
    residual: ca.Function
    sparsity: ca.Sparsity


@dataclass(frozen=True)
class SymbolicResidual:
    """R(X; p) as one SX graph (:attr:`CollocationProblem.symbolic`): the symbols X and p, and R."""

    X: ca.SX
    p: ca.SX
    R: ca.SX


@dataclass(frozen=True)
class EndRows:
    """The two ends' rows (:func:`ends_function`): (r, the Jacobian's nonzeros) and r alone, as Functions of
    (z, p), the Jacobian's sparsity, and the row counts of the model's named base and top blocks."""

    function: ca.Function
    residual: ca.Function
    sparsity: ca.Sparsity
    base_sizes: dict
    top_sizes: dict


@lru_cache(maxsize=64)
def _lagrange_denominators(points: bytes, count: int) -> np.ndarray:
    """Π_{r≠k} (x_k − x_r) for the points x (their float64 bytes), read-only."""
    x = np.frombuffer(points, float, count)
    gaps = x[:, None] - x[None, :]
    np.fill_diagonal(gaps, 1.0)
    out = np.prod(gaps, axis=1)
    out.flags.writeable = False
    return out


@lru_cache(maxsize=None)
def legendre_tableau(degree: int):
    """Collocation points τ_1..τ_d, derivative matrix C[k, j] = ℓ_k'(τ_j) and end weights ℓ_k(1) (computed once
    per degree; read-only arrays)."""
    tau = np.append(0.0, ca.collocation_points(degree, "legendre"))
    C = np.zeros((degree + 1, degree + 1))
    D = np.zeros(degree + 1)
    for k in range(degree + 1):
        coeff = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != k:
                coeff *= np.poly1d([1.0, -tau[r]]) / (tau[k] - tau[r])
        D[k] = coeff(1.0)
        deriv = np.polyder(coeff)
        C[k] = deriv(tau)
    for array in (tau, C, D):
        array.flags.writeable = False
    return tau, C, D


def interval_function(model, tau: np.ndarray, C: np.ndarray, D: np.ndarray) -> IntervalRows:
    """One mesh interval's equations and their Jacobian (:class:`IntervalRows`).

    The function maps (z, x_i, h, p) to (r, the Jacobian's nonzeros dr/dz in CSC order), the residual to r:
    z = (y_i, (y_ij, a_ij)_{j=1..d}, y_{i+1}) the interval's unknowns, in the order they sit in X, x_i its start, h its
    length; r = ((C·y)_j − h f(x_ij, y_ij, a_ij, p), g(x_ij, y_ij, a_ij, p))_{j=1..d}, then continuity
    y_{i+1} − Σ_k D_k y_ik, with x_ij = x_i + h τ_j.  Every interval shares it, so the Jacobian is
    differentiated once on a graph of one interval rather than on the whole mesh's."""
    degree = len(tau) - 1
    ns, na = model.states.size, model.algebraics.size
    p = ca.SX.sym("p", model.parameters.size)
    ys = [ca.SX.sym(f"y_{k}", ns) for k in range(degree + 1)]
    algebraic = [ca.SX.sym(f"a_{k}", na) for k in range(1, degree + 1)]
    y_next = ca.SX.sym("y_next", ns)
    start, h = ca.SX.sym("x_i"), ca.SX.sym("h")
    eqs = []
    for j in range(1, degree + 1):
        xj = start + h * tau[j]
        slope = sum(C[k, j] * ys[k] for k in range(degree + 1))
        eqs.append(slope - h * model.rhs(xj, ys[j], algebraic[j - 1], p))
        eqs.append(model.algebraic(xj, ys[j], algebraic[j - 1], p))
    eqs.append(y_next - sum(D[k] * ys[k] for k in range(degree + 1)))
    z = ca.vertcat(ys[0], *[v for j in range(degree) for v in (ys[j + 1], algebraic[j])], y_next)
    r = ca.vertcat(*eqs)
    J = ca.jacobian(r, z)
    r, nonzeros = ca.cse([r, ca.vertcat(*J.nonzeros())])  # common subexpressions merged once
    inputs = [z, start, h, p]
    return IntervalRows(ca.Function("interval", inputs, [r, nonzeros]), ca.Function("interval_r", inputs, [r]),
                        J.sparsity())


def ends_function(model, x_base: float, x_top: float, symbols=ca.SX, sparsity: ca.Sparsity | None = None) -> EndRows:
    """The rows at the two ends (:class:`EndRows`).

    ``symbols``: ca.SX (scalar graph) or ca.MX (the wall's quadrature sums as whole-vector operations:
    :attr:`granmodel.models.base.Model.vectorised_ends`).  Both give the same Jacobian sparsity — the MX
    Jacobian is projected onto ``sparsity``, the SX build's, whose pattern is exact — and the same values.

    The function maps (z, p) to (r, the Jacobian's nonzeros dr/dz in CSC order): z = (y(x_0), a_base,
    y(x_N), a_top) — the end algebraics (empty for a model without them) — and r = (g at the base, the
    model's named base blocks, g at the top, its named top blocks), in the order the blocks are returned by
    ``boundary_residual``."""
    ns, nb = model.states.size, model.end_algebraics.size
    p = symbols.sym("p", model.parameters.size)
    y_first, y_last = symbols.sym("y_base", ns), symbols.sym("y_top", ns)
    a_base, a_top = (symbols.sym("a_base", nb), symbols.sym("a_top", nb)) if nb else (None, None)
    base, top = model.boundary_residual(y_first, y_last, p, a_base, a_top)
    parts, unknowns = [], [y_first, y_last]
    if nb:
        parts.append(model.algebraic(x_base, y_first, a_base, p))
        unknowns = [y_first, a_base, y_last, a_top]
    parts += list(base.values())
    if nb:
        parts.append(model.algebraic(x_top, y_last, a_top, p))
    parts += list(top.values())
    z, r = ca.vertcat(*unknowns), ca.vertcat(*parts)
    J = ca.jacobian(r, z)
    sizes = [{name: int(block.shape[0]) for name, block in blocks.items()} for blocks in (base, top)]
    if symbols is ca.SX:
        sparsity, nonzeros = J.sparsity(), ca.vertcat(*J.nonzeros())
    else:  # the exact pattern (MX's may hold structural zeros); the model builds the quadrature's sums twice
        sparsity = ends_function(model, x_base, x_top).sparsity if sparsity is None else sparsity
        r, nonzeros = ca.cse([r, ca.project(J, sparsity).nz[:]])
    return EndRows(ca.Function("ends", [z, p], [r, nonzeros]), ca.Function("ends_r", [z, p], [r]), sparsity, *sizes)


_ROWS = weakref.WeakKeyDictionary()  # model -> {(degree, x_base, x_top): its rows' functions} (_rows)
_ROWS_LOCK = threading.Lock()
ROW_BUILDS_KEPT = 16  # per model: (degree, end coordinates) pairs; a model's ends are fixed, degrees 2–9


def _rows(model, tau, C, D, x_base: float, x_top: float) -> tuple:
    """(one interval's rows, the ends' rows in scalar form — the exact pattern and the symbolic graph's —, the
    ends' rows Newton evaluates: the scalar ones or, where the model declares ``vectorised_ends``, the MX
    build), built once per model instance, degree and end coordinates: they do not depend on the mesh, so
    every mesh of a model (refinements, the half mesh) shares them."""
    def build():
        scalar_ends = ends_function(model, x_base, x_top)
        ends = ends_function(model, x_base, x_top, ca.MX, scalar_ends.sparsity) if model.vectorised_ends else scalar_ends
        return interval_function(model, tau, C, D), scalar_ends, ends

    with _ROWS_LOCK:
        table = _ROWS.setdefault(model, OrderedDict())
    return recall(table, (len(tau) - 1, x_base, x_top), build, ROW_BUILDS_KEPT)


@dataclass(frozen=True)
class _Assembly:
    """What R and its Jacobian are assembled from: one interval's rows, the ends' rows, the columns of X each
    takes, and the permutation of their Jacobian nonzeros into CSC order (:class:`CollocationProblem`)."""

    interval: IntervalRows
    ends: EndRows
    interval_columns: np.ndarray  # (N, unknowns of one interval)
    end_columns: np.ndarray
    order: np.ndarray
    n_unknowns: int

    def inlined(self, mesh, jacobian: bool = True) -> tuple:
        """The intervals' rows (r, nonzeros) and r alone as SX Functions of (X, p): the interval inlined N
        times, its position and length constants; with ``jacobian=False`` only r alone (as a 1-tuple)."""
        N = len(mesh) - 1
        Xs, ps = ca.SX.sym("X", self.n_unknowns), ca.SX.sym("p", self.interval.function.size1_in(3))
        args = [(Xs[self.interval_columns[i].tolist()], mesh[i], mesh[i + 1] - mesh[i], ps) for i in range(N)]
        alone = ca.Function("intervals_r", [Xs, ps], [ca.vertcat(*[self.interval.residual(*a) for a in args])])
        if not jacobian:
            return (alone,)
        rows = [self.interval.function(*a) for a in args]
        return (ca.Function("intervals", [Xs, ps], [ca.vertcat(*[r for r, _ in rows]), ca.vertcat(*[j for _, j in rows])]),
                alone)

    def _mapped_inputs(self, X, mesh) -> tuple:
        """The interval function's inputs but p for a map over the intervals: Z (column i: interval i's unknowns
        gathered from X), the intervals' starts and lengths (constants of the graph)."""
        N, width = self.interval_columns.shape
        Z = ca.reshape(X[self.interval_columns.ravel().tolist()], width, N)
        return Z, ca.DM(np.asarray(mesh[:-1])).T, ca.DM(np.diff(mesh)).T

    @staticmethod
    def _ends_compiled(function: ca.Function) -> bool:
        """Whether the ends' rows ``function`` is compiled (:meth:`_ends_code`): their MX build only."""
        return function.is_a("MXFunction")

    @staticmethod
    def _ends_code(function: ca.Function, current: str) -> ca.Function:
        """The ends' rows as they run: the MX build (a model's ``vectorised_ends``) as native code where the
        mode allows and its generated C is small (:func:`native.eligible`; the isotropic ends' residual
        18 -> 12 us, the anisotropic ones' 34 -> 16 us), the scalar SX build in the VM (compiled, 23 000–38 000
        instructions take gcc 10 s or more for a few microseconds)."""
        return native.compiled(function, current) if _Assembly._ends_compiled(function) else function

    def functions(self, model, mesh, in_row_order, current: str) -> tuple:
        """(R alone, (R, the Jacobian's nonzeros in CSC order)) as NumericFunctions of (X, p), and whether the
        intervals' rows in them are native code mapped over the intervals (``current`` not 'never' and the
        interval compiled) or the inlined SX graph."""
        X, p = ca.MX.sym("X", self.n_unknowns), ca.MX.sym("p", model.parameters.size)
        z_ends = X[self.end_columns.tolist()]
        build = partial(self._residual_graph, model, mesh, in_row_order)
        graph = (build("never") if self._ends_compiled(self.ends.residual) and current != "never"
                 and native.eligible(self.interval.function) else None)  # what R compiled whole would be
        # their first compilations at once (the longest one's time, not the sum): the interval's rows, the ends'
        # rows where they are compiled, R alone compiled whole
        ends = [self.ends.function] if self._ends_compiled(self.ends.function) else []
        native.prefetch([self.interval.function, *ends, *([] if graph is None else [graph])], current)
        r_ends, j_ends = self._ends_code(self.ends.function, current)(z_ends, p)
        both = native.compiled(self.interval.function, current)
        # R alone, which every chord step evaluates, is compiled whole where the ends' rows are the MX build (the
        # gathers of X and the row order in the C too: isotropic 32×5, 24 -> 20 µs; a scalar SX build's C would
        # be too large); its pieces' own native code (the interval's and the ends' rows alone, 0.2 and 0.4 s of
        # gcc) is then not needed and not compiled (native.whole builds the graph on their VM forms)
        whole = self._ends_compiled(self.ends.residual) and both is not self.interval.function
        in_vm = both is self.interval.function or (
            not whole and native.compiled(self.interval.residual, current) is self.interval.residual)
        if in_vm:  # the VM: the inlined graph
            intervals, intervals_r = self.inlined(mesh)
            r_intervals, j_intervals = intervals(X, p)
            r_alone = intervals_r(X, p)
        else:
            N = len(mesh) - 1
            r_intervals, j_intervals = (ca.vec(v) for v in both.map(N, SHARED_P, [False, False])(
                *self._mapped_inputs(X, mesh), p))
        R = in_row_order(r_ends, r_intervals)
        values = ca.vertcat(j_ends, j_intervals)[self.order.tolist()]
        jacobian = NumericFunction(ca.Function("jacobian_values", [X, p], [R, values]))
        if in_vm:
            R_alone = in_row_order(self._ends_code(self.ends.residual, current)(z_ends, p), r_alone)  # without the Jacobian's work
            return NumericFunction(ca.Function("residual_values", [X, p], [R_alone])), jacobian, False
        # else the graph calling the native pieces
        return NumericFunction(native.whole(build, current, graph) if whole else build(current)), jacobian, True

    def _residual_graph(self, model, mesh, in_row_order, current: str) -> ca.Function:
        """R alone as an MX function of (X, p): the ends' rows and the interval's rows mapped over the intervals,
        each as its code for mode ``current`` runs it (:meth:`_ends_code`, :func:`native.compiled`)."""
        X, p = ca.MX.sym("X", self.n_unknowns), ca.MX.sym("p", model.parameters.size)
        alone = native.compiled(self.interval.residual, current)
        r = ca.vec(alone.map(len(mesh) - 1, SHARED_P, [False])(*self._mapped_inputs(X, mesh), p))
        ends = self._ends_code(self.ends.residual, current)
        return ca.Function("residual_values", [X, p], [in_row_order(ends(X[self.end_columns.tolist()], p), r)])


class CollocationProblem:
    """The discretised BVP R(X; p) = 0 with its exact sparse Jacobian."""

    def __init__(self, model, n_intervals: int, degree: int, mesh):
        t0 = time.perf_counter()
        self.model, self.n_intervals, self.degree = model, n_intervals, degree
        self.mesh = np.array(mesh, float)  # its own read-only copy: solutions on it share it (Discrete.mesh)
        if self.mesh.ndim != 1 or len(self.mesh) != n_intervals + 1 or np.any(np.diff(self.mesh) <= 0):
            raise ValueError("mesh must be increasing with n_intervals + 1 nodes")
        self.mesh.flags.writeable = False
        self.n_states, self.n_algebraic = model.states.size, model.algebraics.size
        self.n_end_algebraic = nb = model.end_algebraics.size
        self.fast_method, self.chord_refresh_steps = model.fast_method, model.chord_refresh_steps
        self.tau, C, D = legendre_tableau(degree)
        ns, na, N = self.n_states, self.n_algebraic, n_intervals
        interval, scalar_ends, ends = _rows(model, self.tau, C, D, float(self.mesh[0]), float(self.mesh[-1]))
        base, top = ends.base_sizes, ends.top_sizes
        self.n_unknowns = n = N * self._stride + ns + 2 * nb
        pos = self.positions
        # each interval's unknowns z = (y_i, (y_ij, a_ij)_j, y_{i+1}) and rows (its d(ns + na) + ns equations)
        interval_columns = np.hstack([pos["nodes"][:-1], self._interior_columns, pos["nodes"][1:]])
        end_columns = np.concatenate([pos["nodes"][0], pos["end_algebraic"][0], pos["nodes"][-1],
                                      pos["end_algebraic"][1]])
        n_base = nb + sum(s for s in base.values())
        rows_per_interval = degree * (ns + na) + ns
        interval_rows = n_base + rows_per_interval * np.arange(N)[:, None] + np.arange(rows_per_interval)[None, :]
        end_rows = np.concatenate([np.arange(n_base), n_base + N * rows_per_interval
                                   + np.arange(ends.function.size1_out(0) - n_base)])
        if end_rows[-1] + 1 != n:
            raise RuntimeError(f"{end_rows[-1] + 1} equations for {n} unknowns")
        rows = {}
        for blocks, start in ((base, nb), (top, n_base + N * rows_per_interval + nb)):
            for name, size in blocks.items():
                rows[name] = slice(start, start + size)
                start += size
        self.residual_rows = rows  # name of a boundary block -> its rows of R
        # the Jacobian's pattern from the blocks' (row, column) triplets; its nonzeros in CSC order
        trip_rows = [end_rows[np.array(ends.sparsity.row(), dtype=int)]]
        trip_cols = [end_columns[np.array(ends.sparsity.get_col(), dtype=int)]]
        r_loc, c_loc = np.array(interval.sparsity.row()), np.array(interval.sparsity.get_col())
        trip_rows.append(interval_rows[:, r_loc].ravel())
        trip_cols.append(interval_columns[:, c_loc].ravel())
        trip_rows, trip_cols = np.concatenate(trip_rows), np.concatenate(trip_cols)
        order = np.lexsort((trip_rows, trip_cols))  # CSC: by column, then by row
        row, col = trip_rows[order], trip_cols[order]
        if np.any((np.diff(col) == 0) & (np.diff(row) == 0)):
            raise RuntimeError("overlapping Jacobian blocks")  # every row belongs to one block
        colind = np.concatenate([[0], np.cumsum(np.bincount(col, minlength=n))])
        self._n_base = n_base
        self._interval_rows = interval_rows
        for index in (row, colind):
            index.flags.writeable = False
        self._csc_structure = (row, colind, (n, n))
        self.jacobian_nnz = len(row)
        self._assembly = _Assembly(interval, ends, interval_columns, end_columns, order, n)
        self._pieces = (scalar_ends.residual, end_columns)
        self._numeric = {}  # mode -> (residual_values, jacobian_values, native?): built on first use (_numeric_functions)
        self._numeric_functions(native.mode())
        self._rootfinders = {}
        self._matrices, self._matrices_lock = {}, threading.Lock()
        self.build_time = time.perf_counter() - t0

    @property
    def uses_native_code(self) -> bool:
        """Whether Newton's residual and Jacobian run the intervals' rows as native code in the current mode
        (:mod:`granmodel.discretisation.native`); built for that mode on first ask."""
        return self._numeric_functions(native.mode())[2]

    def _numeric_functions(self, current: str) -> tuple:
        """The NumericFunctions Newton evaluates — R alone, and (R, the Jacobian's nonzeros in CSC order) —
        for native-code mode ``current``, built once per mode.  Each is an MX Function calling two pieces:
        the ends' rows, and the intervals' rows: with native code, the compiled interval function mapped
        over the intervals (the mesh positions as constants of the MX graph, so one compilation serves every
        mesh); in CasADi's VM, one SX graph with the interval's inlined N times (twice as fast there as a
        map over the intervals)."""
        if current not in self._numeric:
            self._numeric[current] = self._assembly.functions(self.model, self.mesh, self._in_row_order, current)
        return self._numeric[current]

    def _in_row_order(self, r_ends, r_intervals):
        """R from the ends' rows and the intervals': the base's rows, the intervals', the top's."""
        return ca.vertcat(r_ends[:self._n_base], r_intervals, r_ends[self._n_base:])

    @cached_property
    def symbolic(self) -> SymbolicResidual:
        """R(X; p) as one SX graph (:class:`SymbolicResidual`), the intervals' equations inlined and the ends' rows in scalar
        form (built on first use, for what differentiates or embeds it: design, sensitivities, CasADi's
        rootfinder).  Newton evaluates the mapped functions built above, with the same values."""
        ends_r, end_columns = self._pieces
        X, p = ca.SX.sym("X", self.n_unknowns), ca.SX.sym("p", self.model.parameters.size)
        (intervals_r,) = self._assembly.inlined(self.mesh, jacobian=False)
        return SymbolicResidual(X, p, self._in_row_order(ends_r(X[end_columns.tolist()], p), intervals_r(X, p)))

    @cached_property
    def residual(self) -> ca.Function:
        """R(X; p) as a CasADi Function of the SX graph :attr:`symbolic` (callable with SX, MX or numbers)."""
        sym = self.symbolic
        return ca.Function("residual", [sym.X, sym.p], [sym.R])

    def __getstate__(self) -> dict:  # copies and pickles: without the lock, the interpolation cache, the SX graph
        state = dict(self.__dict__)
        for lazy in ("_matrices_lock", "symbolic", "residual"):
            state.pop(lazy, None)
        state["_matrices"], state["_numeric"] = {}, {}  # native code is loaded again where it is used
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._matrices_lock = threading.Lock()

    def boundary_residuals(self, r: np.ndarray) -> dict:
        """max |R| over the rows of each named boundary block."""
        return {name: (abs(float(r[rows.start])) if rows.stop - rows.start == 1 else float(np.abs(r[rows]).max()))
                for name, rows in self.residual_rows.items()}  # (a one-row block, most of them, without numpy)

    def residual_values(self, X, p) -> np.ndarray:
        """R(X; p) as a numpy vector (:attr:`residual`, evaluated without DM conversions)."""
        return self._numeric_functions(native.mode())[0](X, p)[0]

    def residual_and_jacobian_values(self, X, p) -> tuple:
        """R and the Jacobian's nonzeros in the CSC order of :attr:`jacobian_structure` (numpy vectors)."""
        return tuple(self._numeric_functions(native.mode())[1](X, p))

    @cached_property
    def interval_blocks(self) -> IntervalBlocks:
        """Where the Jacobian's interval blocks are (:class:`~granmodel.solvers.linear.IntervalBlocks`, for the
        static condensation): per interval its collocation-point unknowns, its d(ns + na) collocation rows, its
        ns continuity rows, and the node states."""
        m, rows = self.degree * (self.n_states + self.n_algebraic), self._interval_rows
        return IntervalBlocks(self._interior_columns, rows[:, :m], rows[:, m:], self.positions["nodes"])

    @cached_property
    def _interior_columns(self) -> np.ndarray:
        """(N, d(ns + na)): each interval's collocation-point unknowns (states and algebraics, point by point)."""
        pos = self.positions
        return np.concatenate([pos["states"], pos["algebraic"]], axis=2).reshape(self.n_intervals, -1)

    @property
    def jacobian_structure(self) -> tuple:
        """(row indices, column pointers, shape) of the Jacobian's CSC pattern (read-only arrays)."""
        return self._csc_structure

    def residual_and_jacobian(self, X, p):
        """R (numpy) and the Jacobian as scipy CSC (CasADi's column-compressed pattern, no conversion)."""
        import scipy.sparse as sp

        r, values = self.residual_and_jacobian_values(X, p)
        row, colind, shape = self._csc_structure
        return r, sp.csc_matrix((values, row, colind), shape=shape)

    # --- layout ------------------------------------------------------------------------
    @property
    def _stride(self) -> int:
        return self.n_states + self.degree * (self.n_states + self.n_algebraic)

    @cached_property
    def positions(self) -> dict:
        """The index in X of every entry of :meth:`unpack`'s blocks (int arrays of the blocks' shapes)."""
        return {k: np.rint(v).astype(int) for k, v in self.unpack(np.arange(self.n_unknowns, dtype=float)).items()}

    @cached_property
    def interval_positions(self) -> tuple:
        """(states (N, d+1, ns), algebraics (N, d, na)): the index in X of each interval's polynomial values —
        the states at its start node and its Legendre points, the algebraics at its Legendre points."""
        pos = self.positions
        return np.concatenate([pos["nodes"][:-1, None, :], pos["states"]], axis=1), pos["algebraic"]

    def unpack(self, X: np.ndarray) -> dict:
        """Node states (N+1, ns), collocation states (N, d, ns) and algebraics (N, d, na)."""
        ns, na, d, N, nb = self.n_states, self.n_algebraic, self.degree, self.n_intervals, self.n_end_algebraic
        X = np.asarray(X, float).ravel()
        ends = np.concatenate([X[ns:ns + nb], X[len(X) - nb:]])
        X = np.concatenate([X[:ns], X[ns + nb:len(X) - nb]])
        body = X[: N * self._stride].reshape(N, self._stride)
        nodes = np.vstack([body[:, :ns], X[N * self._stride:][None, :]])
        inner = body[:, ns:].reshape(N, d, ns + na)
        return {"nodes": nodes, "states": inner[:, :, :ns], "algebraic": inner[:, :, ns:],
                "end_algebraic": ends.reshape(2, nb)}

    def pack(self, nodes: np.ndarray, states: np.ndarray, algebraic: np.ndarray,
             end_algebraic: np.ndarray | None = None) -> np.ndarray:
        """Inverse of :meth:`unpack`; ``end_algebraic`` (2, n_end_algebraic) at the base and top nodes."""
        N, ns, nb = self.n_intervals, self.n_states, self.n_end_algebraic
        inner = np.concatenate([states, algebraic], axis=2).reshape(N, -1)
        body = np.hstack([nodes[:-1], inner]).ravel()
        ends = np.zeros((2, 0)) if end_algebraic is None else np.asarray(end_algebraic, float).reshape(2, -1)
        if ends.shape[1] != nb:
            raise ValueError(f"{nb} algebraic values expected at each end")
        return np.concatenate([body[:ns], ends[0], body[ns:], nodes[-1], ends[1]])

    def collocation_x(self) -> np.ndarray:
        """x of the Legendre points, shape (N, d)."""
        h = np.diff(self.mesh)
        return self.mesh[:-1, None] + h[:, None] * self.tau[None, 1:]

    def _locate(self, x):
        x = np.minimum(np.maximum(np.asarray(x, float), self.mesh[0]), self.mesh[-1])  # np.clip, without its wrapper
        i = interval_index(self.mesh, x)
        return i, (x - self.mesh[i]) / (self.mesh[i + 1] - self.mesh[i])

    @staticmethod
    def _lagrange(points: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Lagrange basis through ``points`` evaluated at s, shape (len(s), len(points)):
        ℓ_k(s) = Π_{r≠k} (s − x_r)/(x_k − x_r), from prefix and suffix products of (s − x_r) (in place, the
        denominators once per point set: :func:`_lagrange_denominators`)."""
        diff = np.asarray(s, float)[:, None] - points[None, :]
        n, K = diff.shape
        prefix, suffix = np.ones((n, K)), np.ones((n, K))
        if K > 1:
            np.cumprod(diff[:, :-1], axis=1, out=prefix[:, 1:])
            np.cumprod(diff[:, :0:-1], axis=1, out=suffix[:, -2::-1])  # suffix[:, k] = Π_{r>k} (s − x_r)
        return prefix * suffix / _lagrange_denominators(points.tobytes(), K)[None, :]

    def interpolant(self, X: np.ndarray):
        """Callable x ↦ (states (len(x), ns), algebraics (len(x), na)) from the collocation polynomials.

        States use the degree-d polynomial through the interval start and the d Legendre
        points; algebraics the degree-(d−1) polynomial through the Legendre points.
        """
        flat = np.asarray(X, float).ravel()
        state_positions, algebraic_positions = self.interval_positions
        states, algebraic = flat[state_positions], flat[algebraic_positions]  # (N, d+1, ns), (N, d, na)

        def evaluate(x):
            x = np.asarray(x, float)
            if x.ndim == 1 and x.size >= CACHED_MIN_POINTS:  # a scan or a quadrature rule: the same points
                Ly, La = self.matrices_at(x)                    # on every solution of this mesh
                return (Ly @ flat).reshape(-1, self.n_states), (La @ flat).reshape(-1, self.n_algebraic)
            i, s = self._locate(x)
            ys = np.einsum("pk,pkn->pn", self._lagrange(self.tau, s), states[i])
            ya = np.einsum("pk,pkn->pn", self._lagrange(self.tau[1:], s), algebraic[i])
            return ys, ya

        return evaluate

    def matrices_at(self, x: np.ndarray) -> tuple:
        """:meth:`interpolation_matrices` at ``x``, kept for the last CACHED_POINT_SETS point sets."""
        key = x.tobytes()
        with self._matrices_lock:
            found = self._matrices.pop(key, None)
            if found is None:
                found = self.interpolation_matrices(x)
            self._matrices[key] = found  # most recent last
            while len(self._matrices) > CACHED_POINT_SETS:
                self._matrices.pop(next(iter(self._matrices)))
        return found

    def interpolation_matrices(self, x):
        """The collocation polynomials of :meth:`interpolant` at the points ``x`` as linear maps of X:
        sparse (Ly, La) with ``Ly @ X`` the states at x, point by point (len(x)·n_states,) and ``La @ X``
        the algebraics (len(x)·n_algebraic,).  For outputs evaluated at fixed points of a mesh, built once."""
        import scipy.sparse as sp

        states, algebraic = self.interval_positions
        i, s = self._locate(x)

        def matrix(basis, columns):  # basis (P, K), columns (N, K, n) -> (P·n, n_unknowns)
            P, K = basis.shape
            n = columns.shape[2]
            rows = np.broadcast_to(np.arange(P)[:, None, None] * n + np.arange(n)[None, None, :], (P, K, n))
            cols = columns[i]  # (P, K, n)
            vals = np.broadcast_to(basis[:, :, None], (P, K, n))
            return sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(P * n, self.n_unknowns))

        return (matrix(self._lagrange(self.tau, s), states),
                matrix(self._lagrange(self.tau[1:], s), algebraic))

    # --- solves ------------------------------------------------------------------------
    def rootfinder(self, tolerance: float, max_iterations: int):
        """CasADi's compiled full-step Newton with sparse QR ('fast_newton'): the fast path for warm starts.

        Built once per (tolerance, max_iterations) and kept with the build: it is compiled code, it holds
        no state between calls."""
        key = (tolerance, max_iterations)
        if key not in self._rootfinders:
            sym = self.symbolic
            self._rootfinders[key] = ca.rootfinder("rf", "fast_newton", {"x": sym.X, "p": sym.p, "g": sym.R}, {
                "abstol": tolerance, "max_iter": max_iterations, "error_on_fail": False,
            })
        return self._rootfinders[key]
