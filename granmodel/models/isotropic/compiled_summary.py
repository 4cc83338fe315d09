"""The isotropic summary in one pass of compiled code: the evaluator's formulas and points, fewer calls.

:meth:`granmodel.models.isotropic.outputs.IsotropicOutputs.summary` evaluates the Chapter 5 summary
through a few dozen small numpy calls (about 2.5 ms a solution, twice per point with the error
estimate).  Here the same quantities at the same points with the same rules:

* at the Legendre collocation points — the height integral's nodes on whole mesh intervals from degree 5
  up (:func:`interval_rule`) and most of the density peak's scan (:func:`peak_scan`) — the states and λ are
  the solution's own unknowns, taken from X by index; λ there is refined by
  :data:`COLLOCATION_REFINE_STEPS` Newton steps on p(ν(λ), T) = m_t(1 − x) ((5.1)–(5.3)), which the unknown
  satisfies to the solver's tolerance already (the evaluator's four steps from it reach the same root);
* at the scan's mesh nodes (λ is not an unknown there) and at the Gauss nodes (:data:`HEIGHT_RULE`) of the
  height integral on [x_i, 0.99] (below degree 5 also on whole intervals), the states and λ are one sparse
  product with X
  (:meth:`CollocationProblem.interpolation_matrices`, built once per mesh) and λ takes the evaluator's
  four Newton steps;
* the local quantities — λ, ν, h = T(1 + 4G) (the height's integrand, dz/dx = h/(1 − x)) and dν/dx (from
  (5.6)) — are one call of a mapped SX function per point set (:func:`point_function`);
* β = z(0.99) and the peak's height by the evaluator's rule (log singularity at x = 1 subtracted);
* the density peak: the evaluator's bracket (the sign change of dν/dx with the largest ν), then a
  safeguarded Newton iteration on dν/dx inside it in one function of the bracket's interval
  (:func:`peak_function`), in place of the evaluator's Chebyshev root.  If it has not converged to
  round-off (last step > :data:`PEAK_STEP_TOLERANCE`) the evaluator's summary is used instead.

Agreement with the evaluator: tests/test_compiled_summary.py (≤ 1e-10 relative on every key) on converged
solutions.  On an unconverged one (reported as such), whose λ is off the pressure equation, the one step
at the collocation points and the evaluator's four can end apart: measured (the driven case's solution with
random perturbations) 7e-10 at a residual of 0.012, 9e-8 at 0.085, 6e-6 at 1.1, 1e-4 at 3.  (Two steps there
until 2026-12-25: 1e-12 at 0.13, 1.4e-7 at 2.9; on converged solutions the second step changed the summaries
by ≤ 4.2e-16 and no error estimate at all, and cost 11 % of the first pass.)
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from granmodel.discretisation import native
from granmodel.discretisation.collocation import NumericFunction, sparse_dm
from granmodel.discretisation.meshes import interval_index
from granmodel.models.isotropic.outputs import HEIGHT_RULE, MASS_FRACTION_HEIGHT, interval_rule, peak_scan
from granmodel.models.outputs import slip_direction_deg
from granmodel.models.symbolic import lagrange_basis

PEAK_NEWTON_STEPS = 10
PEAK_STEP_TOLERANCE = 1e-13  # relative to the bracket's interval: Newton's last step must be at round-off
REFINE_STEPS = 4  # as IsotropicModel.refine_logit
COLLOCATION_REFINE_STEPS = 1  # at the collocation points, from λ that solves the pressure equation to ~1e-10:
#   Newton's one step squares that error (a second step changed the summaries by ≤ 4.2e-16, module docstring)
POINT_FIELDS = ("w", "q", "nu", "free", "h", "slope")  # rows of point_function's output, by name: FIELD[name]
FIELD = {name: row for row, name in enumerate(POINT_FIELDS)}
COLLOCATION_FIELDS = ("nu", "h", "slope")  # the fields the summary takes at the collocation points
PASS_OUTPUTS = ("bracket_score", "z_nodes", "scalars")  # the first pass's outputs, in order
PASS_SCALARS = ("beta", "w0", "q0", "nu0", "w_top", "h_top", "u_t", "u_tau")  # its scalars, in order


def point_function(model, fields=POINT_FIELDS, refine_steps: int = REFINE_STEPS) -> ca.Function:
    """(y, a, x, m_t, e) ↦ the column of ``fields`` (of :data:`POINT_FIELDS`: w, q, ν, free, h = T(1 + 4G),
    dν/dx; or "lam", the refined λ) at one point x < 1 from the interpolated states y and λ a (the evaluator's
    ``state``, ``_h`` and ``density_slope``), λ refined by ``refine_steps`` Newton steps.  Only the two scalar
    parameters are inputs, so that a map over many points does not repeat the wall's parameter vector."""
    y = ca.SX.sym("y", model.states.size)
    a = ca.SX.sym("a", model.algebraics.size)
    x, m_t, e = ca.SX.sym("x"), ca.SX.sym("m_t"), ca.SX.sym("e")
    Y = model.states.unpack(y)
    w = ca.exp(Y["ln_w"])
    q = Y["q_over_w"] * w
    T = w * w
    lv = ca.SX.sym("lv")
    nv, fv = model.packing(lv)
    log_p = ca.log(model.closure.pressure(nv, T, e, fv))
    newton = ca.Function("refine_step", [lv, x, y, m_t, e],
                         [lv - (log_p - ca.log(m_t * (1.0 - x))) / ca.jacobian(log_p, lv)])
    dlogp = ca.Function("dlogp", [lv, y, e], [ca.jacobian(log_p, lv)])
    lam = model.algebraics.unpack(a)["logit_nu"]
    for _ in range(refine_steps):
        lam = newton(lam, x, y, m_t, e)
    nu, free = model.packing(lam)
    h = T * (1.0 + 4.0 * model.closure.radial.G(nu, free))
    dT = -m_t * q / (nu * model.closure.conductivity(nu, T, e, free))  # (5.6)
    slope = nu * free * (-1.0 / (1.0 - x) - dT / T) / dlogp(lam, y, e)  # p ∝ T at fixed λ
    values = {"w": w, "q": q, "nu": nu, "free": free, "h": h, "slope": slope, "lam": lam}
    return ca.Function("iso_point", [y, a, x, m_t, e], [ca.vertcat(*[values[f] for f in fields])])


def map_points(point: ca.Function, current: str, ns: int, na: int, y, a, x, m_t, e):
    """A :func:`point_function` over many points inside an MX graph: its native code for mode ``current`` where
    compiled, mapped over the columns of y (ns × n) and a (na × n), given point by point as vectors, at the
    points x (n numbers); m_t and e given once for all points.  The (fields × n) result."""
    n = len(x)
    return native.compiled(point, current).map(n, [False, False, False, True, True], [False])(
        ca.reshape(y, ns, n), ca.reshape(a, na, n), ca.DM(np.asarray(x, float)).T, m_t, e)


def peak_function(model, degree: int, tau: np.ndarray) -> ca.Function:
    """(Y, A, a, b, lo, hi, m_t, e, z_a, h_top) ↦ (x*, ν(x*), z(x*), last Newton step): the root of dν/dx in the
    bracket [lo, hi] ⊂ [a, b] of one mesh interval, by Newton safeguarded by bisection, from the interval's
    state values Y ((d+1)·ns, the interval start and its Legendre points) and λ values A (d·na); z_a is the
    height at the interval's start, h_top = T(1).

    An MX graph calling two SX functions — one Newton step's dν/dx and its derivative, and the point fields at
    one point of the interval — :data:`PEAK_NEWTON_STEPS` and len(HEIGHT_RULE) + 1 times: the same operations as
    the SX functions inlined, but generated as C once each (the inlined SX graph took gcc 2.5–2.9 s, the first
    solve's longest compilation; this graph 0.4–0.5 s)."""
    ns, na = model.states.size, model.algebraics.size
    Y = ca.SX.sym("Y", ns * (degree + 1))
    A = ca.SX.sym("A", na * degree)
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    m_t, e = ca.SX.sym("m_t"), ca.SX.sym("e")
    point = point_function(model)
    c = ca.SX.sym("c")
    s = (c - a) / (b - a)
    ys = sum(ell * Y[k * ns:(k + 1) * ns] for k, ell in enumerate(lagrange_basis(tau, s)))
    al = sum(ell * A[k * na:(k + 1) * na] for k, ell in enumerate(lagrange_basis(tau[1:], s)))
    fields = point(ys, al, c, m_t, e)
    slope = fields[FIELD["slope"]]
    step = ca.Function("peak_slope", [c, Y, A, a, b, m_t, e], [slope, ca.jacobian(slope, c)])
    local = ca.Function("peak_point", [c, Y, A, a, b, m_t, e], [fields])

    Ym, Am = ca.MX.sym("Y", Y.numel()), ca.MX.sym("A", A.numel())
    am, bm, lo, hi, z_a, h_top, m_tm, em = (ca.MX.sym(n) for n in ("a", "b", "lo", "hi", "z_a", "h_top", "m_t", "e"))
    x, last, low, high = 0.5 * (lo + hi), 0.0 * lo, lo, hi
    for _ in range(PEAK_NEWTON_STEPS):
        sv, ds = step(x, Ym, Am, am, bm, m_tm, em)
        low = ca.if_else(sv > 0, x, low)  # dν/dx > 0 below the peak
        high = ca.if_else(sv > 0, high, x)
        trial = x - sv / ds
        new = ca.if_else(ca.logic_and(trial >= low, trial <= high), trial, 0.5 * (low + high))
        last, x = new - x, new
    g, wgl = HEIGHT_RULE
    nodes = [am + 0.5 * (x - am) * (gk + 1.0) for gk in g]
    partial = 0.5 * (x - am) * sum(wk * (local(ck, Ym, Am, am, bm, m_tm, em)[FIELD["h"]] - h_top) / (1.0 - ck)
                                   for wk, ck in zip(wgl, nodes))
    z = z_a + partial - h_top * ca.log(1.0 - x)
    nu = local(x, Ym, Am, am, bm, m_tm, em)[FIELD["nu"]]
    return ca.Function("iso_peak", [Ym, Am, am, bm, lo, hi, m_tm, em, z_a, h_top], [x, nu, z, last])


class IsotropicCompiledSummary:
    """The summary of :class:`IsotropicOutputs` for any solution X on one compiled mesh (module docstring).

    ``point``: :func:`point_function` (every field, four steps) for the scan's mesh nodes; ``collocation``:
    the fields ν, h, dν/dx with :data:`COLLOCATION_REFINE_STEPS` for the collocation points; ``height``: h
    (four steps) for the partial interval's Gauss nodes; ``peak``: :func:`peak_function`; ``slip``: (w(0), p) ↦
    the slip u at the base (:meth:`IsotropicFreeSurface.slip_function`)."""

    def __init__(self, model, compiled, point: ca.Function, collocation: ca.Function, height: ca.Function,
                 peak: ca.Function, slip: ca.Function):
        self.model, self.compiled = model, compiled
        self._functions = {"point": point, "collocation": collocation, "height": height, "slip": slip}
        self._peak = NumericFunction(peak, native=True)  # numbers in and out without DM conversions
        mesh = np.asarray(compiled.mesh, float)
        self.mesh = mesh
        N, d = compiled.n_intervals, compiled.degree
        self.scan = peak_scan(compiled)  # node_i, its d Legendre points, node_i+1, ... up to PROFILE_TOP
        in_scan = np.zeros(N * (d + 1), bool)
        in_scan[:len(self.scan)] = True
        in_scan = in_scan.reshape(N, d + 1)
        self._scan_nodes = np.nonzero(in_scan[:, 0])[0]  # mesh nodes of the scan (from the floor x = 0)
        self._in_scan = in_scan
        self._colloc_x = compiled.collocation_x()
        self._whole_x, self._whole_w, self._whole_at_collocation = interval_rule(compiled)
        g, wgl = HEIGHT_RULE
        j = int(interval_index(mesh, MASS_FRACTION_HEIGHT))
        self._beta_interval = j
        self._partial = 0.5 * (MASS_FRACTION_HEIGHT - mesh[j]) * (g + 1.0) + mesh[j]
        self._partial_weights = 0.5 * (MASS_FRACTION_HEIGHT - mesh[j]) * wgl
        self._scan_x = mesh[self._scan_nodes]
        self._m_t, self._e = (model.parameters.slice(name).start for name in ("m_t", "e"))
        self._interval_states, self._interval_algebraic = compiled.interval_positions
        self._ln_w = model.states.slice("ln_w").start
        # (X, p) ↦ every point value the summary takes, in one call: built once per native-code mode
        self._first_pass = native.PerMode(self._build_first_pass)

    def _build_first_pass(self, current: str) -> NumericFunction:
        """:meth:`_first_pass_graph` as one piece of native code where mode ``current`` allows
        (:func:`granmodel.discretisation.native.whole`)."""
        graph = None if current == "never" else self._first_pass_graph("never")
        if graph is not None:  # the first compilations of the first pass and of the peak's function at once
            native.prefetch([graph, self._peak.function], current)
        return NumericFunction(native.whole(self._first_pass_graph, current, graph))

    def _first_pass_graph(self, current: str) -> ca.Function:
        """One MX function of (X, p) calling the point functions (native code where the mode allows, mapped
        over their points) on what they take — at the collocation points the unknowns by index; at the scan's
        mesh nodes, the partial interval's Gauss nodes, the top (and below degree 5 the whole intervals' Gauss
        nodes) the states and λ as one sparse product with X (:meth:`CollocationProblem.interpolation_matrices`)
        — and doing the sums of the height integral, so that a summary is this call, the choice of the peak's
        bracket and the peak's call.  Outputs (:data:`PASS_OUTPUTS`): per segment k of :attr:`scan` the bracket's
        score, ν_k where dν/dx changes sign from + to − on [scan_k, scan_k+1] and −1 elsewhere (ν > 0: the peak's
        bracket is the first segment of largest score, the evaluator's rule; none if that is −1), the height
        z at every mesh node (the integral's sums interval by interval), and the scalars of
        :data:`PASS_SCALARS`: β = z(0.99) ((5.1)'s heights, log singularity at x = 1 subtracted), T^½ and q at
        the floor, ν at the floor, T^½ at the top, h_top = T(1), and the slip u_t, u_τ."""
        compiled, model, f = self.compiled, self.model, self._functions
        ns, na = model.states.size, model.algebraics.size
        X, p = ca.MX.sym("X", compiled.n_unknowns), ca.MX.sym("p", model.parameters.size)
        m_t, e = p[self._m_t], p[self._e]
        N, d = self._colloc_x.shape

        def mapped(name, y, a, x):
            return map_points(f[name], current, ns, na, y, a, x, m_t, e)

        states, algebraic = compiled.positions["states"], compiled.positions["algebraic"]
        colloc = mapped("collocation", X[states.reshape(-1).tolist()], X[algebraic.reshape(-1).tolist()],
                        self._colloc_x.ravel())  # (fields, N·d), point k = interval k // d, point k % d
        matrices = {"node": compiled.interpolation_matrices(self._scan_x),
                    "partial": compiled.interpolation_matrices(self._partial),
                    "top": compiled.interpolation_matrices(np.array([1.0]))}
        if not self._whole_at_collocation:
            matrices["whole"] = compiled.interpolation_matrices(self._whole_x.ravel())
        at = {name: tuple(ca.mtimes(sparse_dm(m), X) for m in pair) for name, pair in matrices.items()}
        nodes = mapped("point", *at["node"], self._scan_x)  # (POINT_FIELDS, scan nodes)
        w_top = ca.exp(at["top"][0][self._ln_w])
        h_top = w_top * w_top
        if self._whole_at_collocation:
            h_whole = colloc[COLLOCATION_FIELDS.index("h"), :].T
        else:
            h_whole = mapped("height", *at["whole"], self._whole_x.ravel()).T
        xw, ww = self._whole_x.ravel(), self._whole_w.ravel()
        integrand = (h_whole - h_top) * ca.DM(ww / (1.0 - xw))  # point by point, interval-major
        per_interval = ca.mtimes(ca.DM(np.kron(np.eye(N), np.ones((1, xw.size // N)))), integrand)
        z_nodes = ca.mtimes(ca.DM(np.tril(np.ones((N + 1, N)), -1)), per_interval)  # z at the mesh nodes
        h_partial = mapped("height", *at["partial"], self._partial).T
        part = ca.dot(ca.DM(self._partial_weights / (1.0 - self._partial)), h_partial - h_top)
        beta = z_nodes[self._beta_interval] + part - h_top * np.log1p(-MASS_FRACTION_HEIGHT)
        # the scan: per interval its mesh node (if in the scan) then its d collocation points, up to PROFILE_TOP
        grid = np.full((N, d + 1), -1, int)
        grid[self._scan_nodes, 0] = np.arange(len(self._scan_nodes))
        grid[:, 1:] = len(self._scan_nodes) + np.arange(N * d).reshape(N, d)
        order = grid[self._in_scan].tolist()

        def on_scan(node_field, colloc_field):
            return ca.vertcat(nodes[FIELD[node_field], :].T, colloc[COLLOCATION_FIELDS.index(colloc_field), :].T)[order]

        w0 = nodes[FIELD["w"], 0]  # the first scan node is the floor x = 0
        u = f["slip"](w0, p)
        scalars = {"beta": beta, "w0": w0, "q0": nodes[FIELD["q"], 0], "nu0": nodes[FIELD["nu"], 0], "w_top": w_top,
                   "h_top": h_top, "u_t": u[0], "u_tau": u[1]}
        slope, nu = on_scan("slope", "slope"), on_scan("nu", "nu")
        down = ca.logic_and(slope[:-1] > 0, slope[1:] <= 0)  # the evaluator's sign change of dν/dx, segment by segment
        score = ca.if_else(down, nu[:-1], -1.0)
        outputs = [score, z_nodes, ca.vertcat(*[scalars[k] for k in PASS_SCALARS])]
        return ca.Function("iso_summary_points", [X, p], outputs, ["X", "p"], list(PASS_OUTPUTS))

    def __call__(self, X: np.ndarray, p, fallback) -> dict:
        """The summary of X (parameters p); ``fallback()`` gives the evaluator's summary where the peak
        iteration does not converge."""
        X = np.asarray(X, float).ravel()
        pv = np.asarray(p, float).ravel()
        score, z_nodes, values = self._first_pass()(X, pv)
        s = dict(zip(PASS_SCALARS, values.tolist()))
        k = int(score.argmax())  # the first of the largest ν among the sign changes of dν/dx (−1: none)
        if score[k] < 0.0:
            nu_max, beta_d = s["nu0"], 0.0
        else:
            d = self.compiled.degree
            lo, hi = float(self.scan[k]), float(self.scan[k + 1])
            i = k // (d + 1)  # the scan runs interval by interval: node i, then interval i's d Legendre points
            a, b = float(self.mesh[i]), float(self.mesh[i + 1])
            m_t, e = float(pv[self._m_t]), float(pv[self._e])
            _, nu_max, beta_d, last = (float(v[0]) for v in self._peak(
                X[self._interval_states[i]].ravel(), X[self._interval_algebraic[i]].ravel(), a, b, lo, hi, m_t, e,
                float(z_nodes[i]), s["h_top"]))
            if not abs(last) <= PEAK_STEP_TOLERANCE * (b - a):
                return fallback()
        w0, w_top, u_t, u_tau, m_t = s["w0"], s["w_top"], s["u_t"], s["u_tau"], float(pv[self._m_t])
        return {
            "T_sqrt_base": w0, "T_sqrt_top": w_top, "T_base": w0 ** 2, "T_top": w_top ** 2,
            "nu_base": s["nu0"], "nu_max": nu_max, "beta_d": beta_d, "beta": s["beta"],
            "u_t": u_t, "u_tau": u_tau, "slip": math.hypot(u_t, u_tau),
            "slip_direction_deg": slip_direction_deg(u_t, u_tau, w0), "q_base": s["q0"],
            "mass_flow_t": m_t * u_t, "mass_flow_tau": m_t * u_tau,
        }

