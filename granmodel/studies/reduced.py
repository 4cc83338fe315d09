"""Optimal design in the reduced space: for inputs that enter through the collision rule (the floor geometry).

The one-NLP method of :mod:`granmodel.studies.design` needs p(v) as a CasADi expression; the geometry of the
floor (``boundary.spacing_t``, ``spacing_alpha``, ``angle_deg``, ``size_ratio``) enters only through the
collision rule (:mod:`granmodel.geometry.quadrature`), whose nodes are not a smooth function of it.  Here the
BVP is eliminated instead:

    maximise (or minimise)   O_obj(v) = O_obj(X(v), p(v))
    over                     lo <= v <= hi
    subject to               lo_c <= O_c(v) <= hi_c,   no-touch margin(v) >= 0 (when the geometry varies)

X(v) is a plain warm-started solve of the BVP at v (Newton, on the discretisation of the solved start,
without the error estimate: every design point on the same mesh, so O(v) is one smooth function); the
gradients of objective and constraints are :func:`granmodel.sensitivity.sensitivity` at that solution
(exact implicit-function theorem; the geometry's part a central difference of R and O along the rule, one
sided where the rule's node count changes within the step, said in ``notes``; where it changes on both
sides the point has no gradient and the optimisation stops with that message).  IPOPT (through a CasADi
Callback) approximates the Hessian by limited-memory BFGS.  The design variables are scaled to [0, 1] by
their bounds; the objective by its value at the start.

The no-touch condition (3.59)–(3.61) of a bump array, l_max(r) − l(Δ_t, Δ_α, α) > 0, limits the geometry
beyond any box (the admissible spacing grows with the size ratio): it is a constraint of the program
(``no_touch_margin``, in bump diameters, at least :data:`NO_TOUCH_MARGIN` so the optimum is a valid input),
its gradient a central difference of the geometry alone (no solve).  A trial point outside the admissible
inputs, or where the BVP does not solve, is an evaluation error for IPOPT, which shortens the step.

The result is a :class:`granmodel.studies.design_result.DesignResult` with the contract of ``optimise``: the
optimum only if IPOPT returns Solve_Succeeded, the constraints hold and the plain re-solve at the optimum
(with its error estimate and refinement) converges; infeasible programs are reported as infeasible.
docs/design.md.
"""
from __future__ import annotations

import logging
import time

import casadi as ca
import numpy as np
from pydantic import ValidationError

from granmodel.errors import InputError
from granmodel.sensitivity import ParameterMap, replace_all, sensitivity
from granmodel.simulation import Simulation
from granmodel.studies.design_result import INFEASIBLE, DesignResult, IpoptProgress, active_sides

log = logging.getLogger("granmodel.studies.design")

GEOMETRY_FIELDS = ("spacing_t", "spacing_alpha", "angle_deg", "size_ratio")
BUMPY_KINDS = ("square", "skew")
NO_TOUCH_MARGIN = 1e-9  # the optimum keeps l_max − l at least this (bump diameters) inside the admissible geometry
MARGIN_STEP = 1e-7  # relative step of the central difference of the no-touch margin (geometry only, no solve)
TOLERANCE = 1e-8  # IPOPT's tol (scaled objective, design scaled to [0, 1])
KEEP_SOLUTIONS = 8  # design points whose Solution is kept for their gradient (the latest; older ones re-solved)


def is_geometry_path(path: str) -> bool:
    """True for a floor-geometry input (or inputs tied with a comma): boundary.spacing_t, spacing_alpha,
    angle_deg, size_ratio."""
    parts = [q.strip() for q in str(path).split(",")]
    return all(q.startswith("boundary.") and q.split(".", 1)[1] in GEOMETRY_FIELDS for q in parts)


def no_touch_margin(problem, values: dict) -> float | None:
    """l_max(r) − l(Δ_t, Δ_α, α) in bump diameters (positive: admissible, (3.59)–(3.61)) of ``problem``'s bump
    array with the geometry ``values`` set (not validated: it may be negative); None for a floor that is not
    a built-in bump array or a ridge."""
    from granmodel.boundaries.builtin import is_ridge, reach
    from granmodel.geometry.lattice import no_touch_radius

    b = problem.boundary.model_dump()
    if b.get("kind") not in BUMPY_KINDS:
        return None
    for path, value in values.items():
        for q in str(path).split(","):
            q = q.strip()
            if is_geometry_path(q):
                b[q.split(".", 1)[1]] = float(value)
    st = b["spacing_t"]
    sa = st if b["kind"] == "square" else b["spacing_alpha"]
    angle = 90.0 if b["kind"] == "square" else b["angle_deg"]
    if is_ridge(st, sa, angle) or min(st, sa) <= -1.0:
        return None
    try:
        return float(no_touch_radius(b["size_ratio"]) - reach(float(st), float(sa), float(angle)))
    except (ValueError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError):
        return float("nan")


def _why(exc) -> str:
    """The validator's message of a rejected input (a pydantic error's own line, not its help link)."""
    lines = [q.strip() for q in str(exc).splitlines() if q.strip() and not q.strip().startswith("For further")]
    return next((q for q in lines if "error" in q.lower() and q != lines[0]), lines[-1] if lines else type(exc).__name__)


class _Evaluator:
    """Design point v → plain warm-started solve on the start's discretisation, summary values, and (on
    demand) their exact sensitivities; one solve and at most one sensitivity per distinct point."""

    def __init__(self, base, paths, names, start):
        self.base, self.paths, self.names = base, list(paths), list(names)
        self.last = start
        self.points = {}
        self.solves = self.sensitivities = self.failed = 0
        self.notes = []
        self.one_sided, self.off_centre = {}, {}  # per path: gradients differenced one-sided / off-centre
        self.geometry = [p for p in self.paths if is_geometry_path(p)]
        self.margin_used = bool(self.geometry) and no_touch_margin(base, {}) is not None

    def key(self, v):
        return tuple(float(x) for x in np.ravel(v))

    def at(self, v) -> dict:
        k = self.key(v)
        if k in self.points:
            return self.points[k]
        entry = {"ok": False, "values": None, "margin": None, "solution": None, "error": ""}
        self.points[k] = entry
        values = dict(zip(self.paths, k))
        if self.margin_used:
            entry["margin"] = no_touch_margin(self.base, values)
        try:
            problem = replace_all(self.base, values)
        except (ValidationError, ValueError, InputError) as exc:
            entry["error"] = f"not an admissible input: {_why(exc)}"
            self.failed += 1
            return entry
        self.solves += 1
        try:
            sol = Simulation(problem).solve(warm_start=self.last)
        except Exception as exc:  # noqa: BLE001 - any failure of the model at a trial point is an evaluation error
            entry["error"] = f"the solve failed: {exc}"
            self.failed += 1
            return entry
        if not sol.converged or sol.discrete is None:
            entry["error"] = f"the BVP does not solve ({sol.status}: {sol.solver.message})"
            self.failed += 1
            return entry
        self.last = sol
        entry.update(ok=True, solution=sol, values=np.array([float(sol.summary[n]) for n in self.names]))
        held = [e for e in self.points.values() if e["solution"] is not None]
        for old in held[:-KEEP_SOLUTIONS]:  # memory: only the latest points keep their solution (re-solved if asked)
            old["solution"] = None
        return entry

    def jacobian(self, v):
        """d(names)/dv (len(names) × k) at v, and d(margin)/dv (k) or None."""
        entry = self.at(v)
        if not entry["ok"]:
            raise InputError(f"no gradient at {dict(zip(self.paths, self.key(v)))}: {entry['error']}")
        if "jacobian" not in entry:
            if entry["solution"] is None:  # dropped to save memory: solve the point again
                self.solves += 1
                entry["solution"] = Simulation(replace_all(self.base, dict(zip(self.paths, self.key(v))))).solve(
                    warm_start=self.last)
                if not entry["solution"].converged:
                    raise InputError(f"no gradient at {dict(zip(self.paths, self.key(v)))}: the re-solve failed")
            self.sensitivities += 1
            s = sensitivity(entry["solution"], self.names, self.paths, one_sided=True)
            for path, method in s.methods.items():
                if "one-sided" in method:
                    self.one_sided[path] = self.one_sided.get(path, 0) + 1
                    self.notes.append(method)
                elif "edge of the admissible" in method:
                    self.off_centre[path] = self.off_centre.get(path, 0) + 1
            entry["jacobian"] = np.asarray(s.matrix, float)
            entry["margin_gradient"] = self._margin_gradient(v) if self.margin_used else None
        return entry["jacobian"], entry["margin_gradient"]

    def _margin_gradient(self, v):
        v = np.asarray(v, float)
        grad = np.zeros(len(self.paths))
        for i, path in enumerate(self.paths):
            if path not in self.geometry:
                continue
            h = MARGIN_STEP * (1.0 + abs(v[i]))
            up, down = v.copy(), v.copy()
            up[i] += h
            down[i] -= h
            grad[i] = (no_touch_margin(self.base, dict(zip(self.paths, up)))
                       - no_touch_margin(self.base, dict(zip(self.paths, down)))) / (2.0 * h)
        return grad


class _Program(ca.Callback):
    """u ∈ [0, 1]^k (the scaled design) ↦ y = (scaled objective, constraint outputs, [no-touch margin]);
    NaN where the point has no solution (IPOPT treats it as an evaluation error and shortens the step)."""

    def __init__(self, ev, lo, span, factor, m, jac=False):
        ca.Callback.__init__(self)
        self.ev, self.lo, self.span, self.factor, self.m, self.is_jac = ev, lo, span, factor, m, jac
        self.k = len(lo)
        self._keep = []  # the Jacobian callbacks handed to CasADi (one per request): alive as long as this one
        self.construct("reduced_design_jac" if jac else "reduced_design", {"enable_fd": False})

    def design(self, u):
        return self.lo + self.span * np.asarray(u, float).ravel()

    def get_n_in(self):
        return 2 if self.is_jac else 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.k, 1) if i == 0 else ca.Sparsity.dense(self.m, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, self.k) if self.is_jac else ca.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        v = self.design(arg[0])
        if self.is_jac:
            try:
                J, dm = self.ev.jacobian(v)
            except InputError as exc:
                log.warning("optimise (reduced): %s", exc)
                self.ev.notes.append(str(exc))
                return [ca.DM.nan(self.m, self.k)]
            rows = [self.factor * J[0]] + list(J[1:]) + ([dm] if dm is not None else [])
            return [ca.DM(np.vstack(rows) * self.span[None, :])]
        entry = self.ev.at(v)
        if not entry["ok"] or (self.ev.margin_used and not np.isfinite(entry["margin"] or np.nan)):
            return [ca.DM.nan(self.m, 1)]
        y = [self.factor * entry["values"][0], *entry["values"][1:]]
        if self.ev.margin_used:
            y.append(entry["margin"])
        return [ca.DM(np.array(y, float))]

    def has_jacobian(self):
        return not self.is_jac

    def get_jacobian(self, name, inames, onames, opts):
        jac = _Program(self.ev, self.lo, self.span, self.factor, self.m, jac=True)
        self._keep.append(jac)
        return jac


def optimise_reduced(problem, objective, vary, constraints, maximise, start, max_iterations, progress,
                     t0, solves0):
    """The reduced-space program (module docstring); called by :func:`granmodel.studies.design.optimise` with
    ``vary`` and ``constraints`` normalised and a converged ``start``; a
    :class:`granmodel.studies.design_result.DesignResult`."""
    from granmodel.simulation import solve

    paths = list(vary)
    names = [objective] + [c for c in constraints if c != objective]
    sim0 = Simulation(start.problem)
    pmap = ParameterMap(start.problem, sim0.model, paths)
    other = [q for g in pmap.groups if g.kind == "difference" for q in g.paths if not is_geometry_path(q)]
    if other:
        raise InputError(f"{other}: not a design variable of optimise: it takes a statistical vibration's inputs, "
                         "inputs the parameter vector is affine in, and the floor geometry; a harmonic or tensor "
                         "vibration's inputs are differenced with an absolute step that is not scaled to SI values "
                         "(docs/design.md)")
    base = start.problem.replace("solver.error_estimate", False)
    ev = _Evaluator(base, paths, names, start)
    lo = np.array([vary[q][0] for q in paths])
    hi = np.array([vary[q][1] for q in paths])
    if not np.all(np.isfinite(lo) & np.isfinite(hi)):
        raise InputError("optimise: every design input needs both bounds")
    span = np.maximum(hi - lo, 1e-12)
    v_start = np.clip(pmap.values0, lo, hi)
    first = ev.at(v_start)
    if not first["ok"]:
        raise InputError(f"optimise: the start {dict(zip(paths, v_start))} does not solve on its discretisation: "
                         f"{first['error']}")
    o0 = float(first["values"][0])
    scale = 1.0 / max(abs(o0), 1e-3)
    factor = -scale if maximise else scale
    m = len(names) + (1 if ev.margin_used else 0)
    program = _Program(ev, lo, span, factor, m)
    u = ca.MX.sym("u", len(paths))
    y = program(u)
    cons = [names.index(c) for c in constraints]
    g = ca.vertcat(*[y[i] for i in cons], *([y[m - 1]] if ev.margin_used else []))
    lbg = [constraints[c][0] for c in constraints] + ([NO_TOUCH_MARGIN] if ev.margin_used else [])
    ubg = [constraints[c][1] for c in constraints] + ([np.inf] if ev.margin_used else [])
    tol = start.problem.solver.tolerance
    opts = {"ipopt.print_level": 5 if progress else 0, "print_time": False, "ipopt.max_iter": max_iterations,
            "ipopt.tol": TOLERANCE, "ipopt.constr_viol_tol": min(1e-9, tol * 10), "ipopt.sb": "yes",
            "ipopt.hessian_approximation": "limited-memory", "ipopt.mu_strategy": "adaptive",
            "show_eval_warnings": False}  # a NaN trial point is counted (failed_points) and said in the notes
    monitor = None
    if log.isEnabledFor(logging.INFO):
        monitor = IpoptProgress(objective, paths, len(paths), 0, int(g.shape[0]), 1.0 / factor, 1,
                            to_design=lambda x: lo + span * x)
        opts["iteration_callback"] = monitor
    solver = ca.nlpsol("reduced_design", "ipopt", {"x": u, "f": y[0], "g": g}, opts)
    sol = solver(x0=(v_start - lo) / span, lbx=0.0, ubx=1.0, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    us = np.clip(np.asarray(sol["x"]).ravel(), 0.0, 1.0)
    vs = lo + span * us
    values = dict(zip(paths, vs.tolist()))
    entry = ev.at(vs)
    outputs = dict(zip(names, entry["values"].tolist())) if entry["ok"] else {}
    if ev.margin_used:
        outputs["no_touch_margin"] = entry["margin"]
    lam_x = np.asarray(sol["lam_x"]).ravel() / span
    lam_g = np.asarray(sol["lam_g"]).ravel()
    success = status == "Solve_Succeeded" and entry["ok"]
    message = ""
    if not success:
        message = (("infeasible: no design found that meets the constraints; " if status in INFEASIBLE else "")
                   + f"IPOPT: {status}" + ("" if entry["ok"] else f"; at its last iterate {entry['error']}"))
    else:
        bad = [c for c in constraints if not constraints[c][0] - 10 * tol * max(1.0, abs(constraints[c][0]))
               <= outputs[c] <= constraints[c][1] + 10 * tol * max(1.0, abs(constraints[c][1]))]
        if ev.margin_used and not outputs["no_touch_margin"] > 0.0:
            bad.append("no_touch_margin")
        if bad:
            success, message = False, f"IPOPT: {status} but the constraints {bad} do not hold at its optimum"
    active = active_sides(paths, vs, lam_x, vary, {c: constraints[c] for c in constraints}, outputs,
                           lam_g[:len(constraints)])
    multipliers = {"bounds": dict(zip(paths, lam_x.tolist())),
                   "constraints": dict(zip(constraints, lam_g[:len(constraints)].tolist()))}
    if ev.margin_used:
        lam = float(lam_g[-1])
        marg = outputs.get("no_touch_margin")
        multipliers["geometry"] = {"no_touch_margin": lam}
        active["geometry"] = {"no_touch_margin": "lower" if marg is not None and abs(lam) > 1e-8
                              and marg <= 1e-6 else None}
    solution, verified, solves, notes_verify = None, None, solves0, None
    if success:
        solution = solve(replace_all(start.problem, values), warm_start=entry["solution"])
        solves += 1
        verified = float(solution.summary[objective]) if solution.converged else None
        if not solution.converged:
            success, message = False, f"the plain solve at the optimum did not converge: {solution.solver.message}"
        elif abs(verified - outputs[objective]) > 1e-5 * max(abs(verified), 1e-3):
            notes_verify = (f"the plain solve's {objective} ({verified:.10g}, mesh {solution.solver.mesh_intervals}) "
                            f"differs from the optimiser's ({outputs[objective]:.10g}, the start's mesh) by more "
                            "than 1e-5 relative: the discretisation error at the optimum")
    counts = {f"nlp_{k}": int(stats.get(f"n_call_nlp_{k}", 0)) for k in ("f", "g", "grad_f", "jac_g")}
    evaluations = {**counts, "plain_solves": solves + ev.solves, "design_points": ev.solves,
                   "sensitivities": ev.sensitivities, "failed_points": ev.failed, "nlp_rounds": 1,
                   "one_sided_gradients": dict(ev.one_sided)}
    notes = [f"reduced space: {ev.solves} warm-started solves on the start's discretisation, {ev.sensitivities} "
             f"sensitivities (implicit-function theorem), {ev.failed} trial points without a solution"] + ev.notes
    notes += [f"{q}: {n} of {ev.sensitivities} gradients differenced next to the edge of the admissible inputs "
              "(central difference on a step beside the point, not about it)" for q, n in ev.off_centre.items()]
    notes += [notes_verify] if notes_verify else []
    result = DesignResult(
        objective=objective, maximise=maximise, vary=vary, constraints=constraints, success=bool(success),
        status=status, values=values if success else None,
        objective_value=outputs[objective] if success else None, last_iterate=values, outputs=outputs,
        multipliers=multipliers, active=active, iterations=int(stats.get("iter_count", 0)), evaluations=evaluations,
        wall_time_s=time.perf_counter() - t0, rounds=1, message=message, solution=solution, verified_objective=verified,
        notes=notes, method="reduced")
    log.info("optimise %s (reduced space): %s (%s), %s; %d IPOPT iterations, %d plain solves, %d sensitivities, "
             "%.2f s", objective, "success" if result.success else "FAILED", status,
             ", ".join(f"{q} = {x:.6g}" for q, x in values.items())
             + (f", {objective} = {result.objective_value:.8g}" if result.objective_value is not None else ""),
             result.iterations, evaluations["plain_solves"], ev.sensitivities, result.wall_time_s)
    return result
