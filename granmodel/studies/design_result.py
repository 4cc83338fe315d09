"""What both optimisation methods return and report: :class:`DesignResult`, which bounds and constraints
bind (:func:`active_sides`), IPOPT's progress lines (:class:`IpoptProgress`) and the statuses that mean
infeasible.  The methods: :mod:`granmodel.studies.design` (one NLP over design and collocation unknowns)
and :mod:`granmodel.studies.reduced` (the BVP eliminated by a solve per design point)."""
from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from granmodel.io import envelope, strict

log = logging.getLogger("granmodel.studies.design")  # the progress lines keep the optimiser's logger name

BOUND_ACTIVE = 1e-6  # a bound binds when the design sits within this (relative to the range) and its multiplier ≠ 0
MULTIPLIER_ZERO = 1e-8
#: IPOPT statuses that mean no feasible point was found (local infeasibility, or restoration could not find one)
INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed")


@dataclass
class DesignResult:
    """The outcome of :func:`granmodel.studies.design.optimise`.

    ``success``: IPOPT converged (``status``: its return status) *and* the optimum satisfies the BVP to the
    solver tolerance *and* the plain re-solve converged; ``values`` ({path: value}) and ``objective_value``
    are None otherwise (``last_iterate`` holds where IPOPT stopped).  ``multipliers``: IPOPT's multipliers of
    the design bounds and of the output constraints (sign: IPOPT's, for the minimised objective);
    ``active``: which bounds and constraints bind ("lower"/"upper"/None).  ``solution``: the plain solve at
    the optimum, with ``verified_objective`` (its summary value, after its own error estimate and mesh
    refinement).  ``evaluations``: IPOPT iterations and function evaluations, and the plain solves used.
    ``method``: "nlp" (one NLP over design and collocation unknowns) or "reduced" (the BVP eliminated by a
    solve per design point, :mod:`granmodel.studies.reduced`; its ``active`` and ``multipliers`` also carry
    ``geometry``: the no-touch condition of the bump array)."""

    objective: str
    maximise: bool
    vary: dict
    constraints: dict
    success: bool
    status: str
    values: dict | None
    objective_value: float | None
    last_iterate: dict
    outputs: dict
    multipliers: dict
    active: dict
    iterations: int
    evaluations: dict
    wall_time_s: float
    rounds: int = 1
    message: str = ""
    solution: object = None
    verified_objective: float | None = None
    notes: list = field(default_factory=list)
    method: str = "nlp"

    def to_dict(self) -> dict:
        """granmodel's one JSON shape, kind "optimum" (:func:`granmodel.io.envelope`); strict JSON values."""
        data = {k: v for k, v in asdict(self).items() if k != "solution"}
        data["vary"] = {k: list(v) for k, v in self.vary.items()}
        data["constraints"] = {k: list(v) for k, v in self.constraints.items()}
        sol = self.solution
        data["verification"] = None if sol is None else {
            "status": sol.status, "converged": sol.converged, "summary": sol.summary,
            "error_estimate": sol.solver.error_estimate, "mesh_intervals": sol.solver.mesh_intervals,
            "message": sol.solver.message, "problem": sol.problem.model_dump(mode="json", by_alias=True)}
        data, _ = strict(data)
        return envelope("optimum", data)


class IpoptProgress(ca.Callback):
    """IPOPT's iteration callback: one INFO line per iteration (objective, max |R|, the design inputs; the
    record also carries them as attributes ``design``, ``objective_value``, ``iteration``, ``round``, for a
    handler that draws the path).  IPOPT calls it at the start and after every iteration, restoration-phase
    ones included, so its count can exceed the iterations IPOPT reports.  It only reads the iterate and
    always returns 0 (continue): the optimisation is unchanged."""

    def __init__(self, objective, paths, k, n, ng, factor, round_, to_design=None):
        ca.Callback.__init__(self)
        self.objective, self.paths, self.k, self.n, self.ng = objective, paths, k, n, ng
        self.factor, self.round, self.count = factor, round_, 0
        self.to_design = to_design  # the design inputs from IPOPT's first k variables (reduced: scaled to [0, 1])
        self.construct("design_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.k + self.n)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        x = np.asarray(arg[0]).ravel()
        g = np.asarray(arg[2]).ravel()
        residual = float(np.max(np.abs(g[:self.n]))) if self.n else 0.0
        xs = x[:self.k] if self.to_design is None else self.to_design(x[:self.k])
        design = dict(zip(self.paths, np.asarray(xs, float).tolist()))
        value = float(arg[1]) * self.factor
        where = f"max |R| = {residual:.1e}" if self.n else "reduced space (the BVP solved at each point)"
        log.info("optimise round %d, IPOPT iterate %d: %s = %.8g, %s, %s", self.round, self.count,
                 self.objective, value, where, ", ".join(f"{q} = {v:.6g}" for q, v in design.items()),
                 extra={"design": design, "objective_value": value, "iteration": self.count, "round": self.round})
        self.count += 1
        return [0]


def active_sides(paths, design, lam_x, vary, constraints, outputs, lam_g) -> dict:
    """{"bounds": {path: side}, "constraints": {key: side}}: "lower"/"upper" where the design (or output) sits on
    that bound and its multiplier is not zero, else None."""
    active_b = {}
    for q, lam, val in zip(paths, lam_x, design):
        lo, hi = vary[q]
        span = max(hi - lo, 1e-12)
        side = "lower" if val - lo <= BOUND_ACTIVE * span else "upper" if hi - val <= BOUND_ACTIVE * span else None
        active_b[q] = side if side and abs(lam) > MULTIPLIER_ZERO else None
    active_c = {}
    for c, lam in zip(constraints, lam_g):
        val = outputs.get(c)
        if val is None:
            active_c[c] = None
            continue
        lo, hi = constraints[c]
        tol = BOUND_ACTIVE * max(abs(val), 1.0)
        side = "lower" if abs(val - lo) <= tol else "upper" if abs(hi - val) <= tol else None
        active_c[c] = side if side and abs(lam) > MULTIPLIER_ZERO else None
    return {"bounds": active_b, "constraints": active_c}
