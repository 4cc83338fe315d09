"""Optimal design: one nonlinear program over design inputs and collocation unknowns, solved by IPOPT.

    maximise (or minimise)   O_obj(X, p(v))
    over                     v (design inputs, lo <= v <= hi) and X (the collocation unknowns)
    subject to               R(X; p(v)) = 0            (the BVP residuals: the model's discretisation)
                             lo_c <= O_c(X, p(v)) <= hi_c   (output constraints)

p(v) is :meth:`granmodel.sensitivity.ParameterMap.expression` (exact for vibration and affine inputs) and the
outputs are the model's symbolic summary (:meth:`granmodel.models.base.Model.symbolic_summary`), so IPOPT
(bundled with CasADi) gets exact first and second derivatives.  The NLP lives on the discretisation of the
solved start (its mesh and truncation), warm-started from it; outputs whose coordinate is found by a search
(density peak, top) are linearised at the start, so the program is re-linearised at the optimum until the
model's own evaluator agrees with the NLP's outputs there.  The optimum is then re-verified by a plain
:func:`granmodel.solve` (with its error estimate and mesh refinement).  An IPOPT failure or an infeasible
program is reported as such (``success`` False, IPOPT's status), never as an optimum.  docs/design.md.
"""
from __future__ import annotations

import logging
import time

import casadi as ca
import numpy as np

from granmodel.errors import InputError
from granmodel.sensitivity import ParameterMap, symbolic_outputs
from granmodel.simulation import Simulation
from granmodel.studies.design_result import INFEASIBLE, DesignResult, IpoptProgress, active_sides

log = logging.getLogger(__name__)

AGREEMENT = 1e-9  # the evaluator must reproduce the NLP's outputs at the optimum to this (relative)
MAX_ROUNDS = 4


def _bounds(spec, what: str) -> tuple:
    lo, hi = spec
    lo = -np.inf if lo is None else float(lo)
    hi = np.inf if hi is None else float(hi)
    if not lo <= hi:
        raise InputError(f"{what}: lower bound {lo:g} above upper bound {hi:g}")
    return lo, hi


def optimise(problem, objective: str, vary: dict, constraints: dict | None = None, maximise: bool = True,
             start=None, max_iterations: int = 200, verify: bool = True, progress: bool = False,
             method: str = "auto") -> DesignResult:
    """Maximise (``maximise=True``) or minimise summary ``objective`` over ``vary`` ({input path: (lo, hi)})
    subject to ``constraints`` ({summary key: (lo, hi)}, None for an open side), as one NLP (module
    docstring).  ``start``: a converged Solution to warm-start from (default: ``problem`` with the design
    inputs clipped into their bounds, solved).  Works for any model with a symbolic summary.

    ``method``: "nlp" (the one NLP), "reduced" (the BVP eliminated by a warm-started solve per design point,
    gradients by :func:`granmodel.sensitivity.sensitivity`, IPOPT with a limited-memory Hessian:
    :mod:`granmodel.studies.reduced`; the only method for the floor geometry, boundary.spacing_t,
    spacing_alpha, angle_deg, size_ratio, which enters through the collision rule) or "auto" (reduced if a
    geometry input is in ``vary``, else nlp)."""
    from granmodel.simulation import solve
    from granmodel.studies.reduced import is_geometry_path, optimise_reduced

    t0 = time.perf_counter()
    vary = {str(k): _bounds(v, f"vary {k}") for k, v in dict(vary).items()}
    constraints = {str(k): _bounds(v, f"constraint {k}") for k, v in dict(constraints or {}).items()}
    if not vary:
        raise InputError("optimise: give at least one design input (vary)")
    paths = list(vary)
    if method not in ("auto", "nlp", "reduced"):
        raise InputError(f"optimise: method {method!r}: expected 'auto', 'nlp' or 'reduced'")
    geometry = [q for q in paths if is_geometry_path(q)]
    if method == "auto":
        method = "reduced" if geometry else "nlp"
    elif method == "nlp" and geometry:
        raise InputError(f"{geometry}: the floor geometry enters through the collision rule, whose nodes are not a "
                         "smooth function of it, so it cannot be a variable of the one NLP; use method='reduced' "
                         "(or 'auto'; docs/design.md)")
    solves = 0
    if start is None:
        pmap0 = ParameterMap(problem, Simulation(problem).model, paths)
        v_start = np.clip(pmap0.values0, [vary[p][0] for p in paths], [vary[p][1] for p in paths])
        start = solve(pmap0.problem_with(dict(zip(paths, v_start))))
        solves += 1
    if not start.converged or start.discrete is None:
        raise InputError(f"optimise needs a converged, thermalised start (status {start.status}: {start.solver.message})")
    if method == "reduced":
        if not verify:
            raise InputError("optimise: the reduced method always re-verifies its optimum by a plain solve")
        return optimise_reduced(problem, objective, vary, constraints, maximise, start, max_iterations, progress,
                                t0, solves)
    names = [objective] + [c for c in constraints if c != objective]
    rounds, iterations, counts, notes = 0, 0, {"nlp_f": 0, "nlp_g": 0, "nlp_grad_f": 0, "nlp_jac_g": 0,
                                               "nlp_hess_l": 0}, []
    current = start
    while True:
        rounds += 1
        r = _solve_nlp(current, objective, names, vary, constraints, maximise, max_iterations, progress, rounds)
        iterations += r["iterations"]
        for k in counts:
            counts[k] += r["stats"].get(f"n_call_{k}", 0)
        if not r["success"]:
            break
        # the model's own evaluator at the NLP optimum, on the same discretisation: a Newton polish from X*
        sim = r["sim"]
        res = sim.solver.solve(sim.compiled, r["X"], ca.DM(r["p"]), fast=False)
        if not res.converged:
            r.update(success=False, message=f"the BVP at the NLP optimum does not solve by Newton: {res.message}")
            break
        setup = _setup_of(r["pmap"], r["values"])
        summary = sim.model.outputs(sim.compiled, res.x, ca.DM(r["p"]), setup).summary()
        worst = max(abs(summary[n] - r["outputs"][n]) / max(abs(summary[n]), 1.0) for n in names)
        if worst <= AGREEMENT or rounds >= MAX_ROUNDS:
            if worst > AGREEMENT:
                notes.append(f"the evaluator and the NLP differ by {worst:.2e} after {rounds} re-linearisations")
            break
        notes.append(f"round {rounds}: re-linearised at the optimum (evaluator vs NLP {worst:.2e})")
        current = _solution_at(sim, r["pmap"], r["values"], res)
    values = r["values"] if r["success"] else None
    solution, verified = None, None
    if r["success"] and verify:
        solution = solve(r["pmap"].problem_with(values).replace("solver.mesh_intervals",
                                                                 start.problem.solver.mesh_intervals),
                         warm_start=current)
        solves += 1
        verified = float(solution.summary[objective]) if solution.converged else None
        if not solution.converged:
            r.update(success=False, message=f"the plain solve at the optimum did not converge: {solution.solver.message}")
            values = None
    result = DesignResult(
        objective=objective, maximise=maximise, vary=vary, constraints=constraints, success=bool(r["success"]),
        status=r["status"], values=values, objective_value=r["outputs"][objective] if values is not None else None,
        last_iterate=r["values"], outputs=r["outputs"], multipliers=r["multipliers"], active=r["active"],
        iterations=iterations, evaluations={**counts, "plain_solves": solves, "nlp_rounds": rounds},
        wall_time_s=time.perf_counter() - t0, rounds=rounds, message=r["message"], solution=solution,
        verified_objective=verified, notes=notes)
    log.info("optimise %s: %s (%s), %s; %d IPOPT iterations in %d round%s, %d plain solve%s, %.2f s", objective,
             "success" if result.success else "FAILED", result.status,
             ", ".join(f"{q} = {x:.6g}" for q, x in (values or r["values"]).items())
             + (f", {objective} = {result.objective_value:.8g}" if result.objective_value is not None else ""),
             iterations, rounds, "" if rounds == 1 else "s", solves, "" if solves == 1 else "s", result.wall_time_s)
    return result


def _inside_limits(problem, paths, values, spans, relative: float = 1e-9) -> np.ndarray:
    """The NLP's design values with those within ``relative`` of their design span outside a field's closed
    limit set to that limit.  IPOPT relaxes bounds (its bound_relax_factor) and a design range may extend past
    a field's limit where the map is smooth through it (φ < 0, docs/design.md): an optimum on the limit then
    ends a round-off away on either side, and the configuration refuses the far side."""
    values = np.array(values, float)
    for k, path in enumerate(paths):
        lower, upper = problem.closed_limits(path)
        tol = relative * spans[k]
        if lower is not None and lower - tol <= values[k] < lower:
            values[k] = lower
        if upper is not None and upper < values[k] <= upper + tol:
            values[k] = upper
    return values


def _setup_of(pmap, values):
    from granmodel.models.base import ProblemSetup

    return ProblemSetup.from_problem(pmap.problem_with(values))


def _solution_at(sim, pmap, values, res):
    """A Solution of the problem with ``values`` on ``sim``'s discretisation from Newton result ``res``."""
    target = Simulation(pmap.problem_with(values).replace("solver.mesh_intervals",
                                                          sim.problem.solver.mesh_intervals)
                        .replace("solver.error_estimate", False), sim.solver, sim.cache)
    return target.solve(warm_start=_Warm(sim, res.x))


class _Warm:
    """A stand-in warm start (the unknowns on the same discretisation) for Simulation.solve."""

    def __init__(self, sim, x):
        from granmodel.solution import Discrete

        self.discrete = Discrete(sim.model_cls.name, sim.compiled.mesh.copy(), x, dict(sim.model.structure))


def _solve_nlp(start, objective, names, vary, constraints, maximise, max_iterations, progress, round_=1) -> dict:
    sim = Simulation(start.problem)
    paths = list(vary)
    pmap = ParameterMap(start.problem, sim.model, paths)
    X0 = np.asarray(start.discrete.unknowns, float)
    evaluator = sim.model.outputs(sim.compiled, X0, sim.p, sim.setup)
    O = symbolic_outputs(sim.model, sim.compiled, evaluator, names)
    k, n = len(paths), sim.compiled.n_unknowns
    v = ca.SX.sym("v", k)
    X = ca.SX.sym("X", n)
    p = pmap.expression(v)
    outs = O(X, p)
    R = sim.compiled.residual(X, p)
    o0 = float(np.asarray(O(X0, sim.p)).ravel()[0])
    scale = 1.0 / max(abs(o0), 1e-3)  # objective of order one
    f = (-scale if maximise else scale) * outs[0]
    cons = [names.index(c) for c in constraints]
    g = ca.vertcat(R, *[outs[i] for i in cons])
    lbg = np.concatenate([np.zeros(n), [constraints[c][0] for c in constraints]])
    ubg = np.concatenate([np.zeros(n), [constraints[c][1] for c in constraints]])
    lbx = np.concatenate([[vary[q][0] for q in paths], np.full(n, -np.inf)])
    ubx = np.concatenate([[vary[q][1] for q in paths], np.full(n, np.inf)])
    opts = {"ipopt.print_level": 5 if progress else 0, "print_time": False, "ipopt.max_iter": max_iterations,
            "ipopt.tol": 1e-10, "ipopt.constr_viol_tol": start.problem.solver.tolerance,
            "ipopt.sb": "yes", "ipopt.mu_strategy": "adaptive"}
    monitor = None
    if log.isEnabledFor(logging.INFO):  # progress lines (the CLI's default level); no callback otherwise
        monitor = IpoptProgress(objective, paths, k, n, int(g.shape[0]), -1.0 / scale if maximise else 1.0 / scale, round_)
        opts["iteration_callback"] = monitor
    solver = ca.nlpsol("design", "ipopt", {"x": ca.vertcat(v, X), "f": f, "g": g}, opts)
    w0 = np.concatenate([np.clip(pmap.values0, lbx[:k], ubx[:k]), X0])
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    w = np.asarray(sol["x"]).ravel()
    w[:k] = _inside_limits(start.problem, paths, np.clip(w[:k], lbx[:k], ubx[:k]), ubx[:k] - lbx[:k])
    vals = dict(zip(paths, w[:k].tolist()))
    Xs = w[k:]
    p_opt = np.asarray(ca.Function("p", [v], [p])(w[:k])).ravel()
    out_vals = np.asarray(O(Xs, p_opt)).ravel()
    residual = float(np.max(np.abs(np.asarray(sim.compiled.residual(Xs, p_opt)).ravel())))
    status = str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False)) and residual <= 10.0 * start.problem.solver.tolerance
    message = "" if success else (("infeasible: no design found that meets the BVP and the constraints; "
                                   if status in INFEASIBLE else "") + f"IPOPT: {status}"
                                  + (f"; max |R| = {residual:.2e}" if stats.get("success") else ""))
    lam_x = np.asarray(sol["lam_x"]).ravel()[:k]
    lam_g = np.asarray(sol["lam_g"]).ravel()[n:]
    active = active_sides(paths, w[:k], lam_x, vary, constraints, dict(zip(names, out_vals.tolist())), lam_g)
    return {"success": success, "status": status, "message": message, "values": vals, "X": Xs, "p": p_opt,
            "outputs": dict(zip(names, out_vals.tolist())), "iterations": int(stats.get("iter_count", 0)),
            "stats": stats, "sim": sim, "pmap": pmap, "residual": residual,
            "multipliers": {"bounds": dict(zip(paths, lam_x.tolist())), "constraints": dict(zip(constraints,
                                                                                               lam_g.tolist()))},
            "active": active}


