"""A solved problem, the same for every model: summary, profiles, evaluation at any height, report, flags.

``Solution`` is public and model-independent.  What a model computes lies behind its declared
outputs (``solution.summary_outputs``, ``solution.profile_outputs``: key, long name, scale) and
the evaluation methods; nothing here, and nothing a user calls, reaches into a model's internals.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from granmodel.io import atomic_write_json, collapse, strict

#: Statuses of a :class:`Solution` (``solution.status``), the same strings in JSON and sweep tables.
STATUSES = ("converged", "flagged", "not_converged", "compact")

#: Model flags that mean a converged result lies outside the model's limits (status "flagged").  Not
#: limits: 'inclined_truncated_top' (the documented domain of every inclined bed, docs/reconstructions.md)
#: and 'slip_partly_indeterminate' (a property of the wall: no tangential momentum along a direction).
LIMIT_FLAGS = ("non_realisable_second_moment", "truncated top is denser")


@dataclass
class SolverReport:
    converged: bool
    iterations: int
    residual: float
    mesh_points: int
    mesh_intervals: int
    degree: int
    method: str
    wall_time_s: float
    message: str = ""
    error_estimate: float | None = None
    boundary_residuals: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Discrete:
    """The discrete solution behind a :class:`Solution`: model, mesh of its coordinate, the collocation
    unknowns and the build structure (e.g. a truncation depth) — what a warm start needs."""

    model: str
    mesh: np.ndarray
    unknowns: np.ndarray
    structure: dict


class Solution:
    """A solved problem.  ``converged`` is False unless Newton met the tolerance.

    * ``summary``: scalar results (declared in ``summary_outputs``), ``profiles``: fields on a dense
      grid of heights z (declared in ``profile_outputs``), both dimensionless (lengths σ, velocities
      (σg)^½, temperatures σg);
    * ``evaluate(name, z)``: any profile field at heights z; ``interpolant(name)`` the same as a callable;
      ``local_state(z)``: ν, G, T, K̂, ∇T at height z (the input of the velocity distributions);
    * ``solver``: the :class:`SolverReport`; ``flags``: warnings and degenerate states; ``identities``:
      relative residuals of the conservation identities; ``discrete``: the unknowns, for warm starts.

    ``profiles`` and ``identities`` are evaluated on first access, so sweeps that only read
    ``summary`` stay cheap.
    """

    def __init__(self, problem, model: str, summary: dict, solver: SolverReport, flags: list, outputs=None,
                 discrete: Discrete | None = None, profiles: dict | None = None, identities: dict | None = None,
                 outputs_declared: tuple = ((), ())):
        self.problem, self.model, self.summary, self.solver, self.flags = problem, model, summary, solver, flags
        self.discrete = discrete
        self.summary_outputs, self.profile_outputs = outputs_declared
        self.__outputs = outputs  # the model's evaluator; reached only through the methods below
        if profiles is not None:
            self.__dict__["profiles"] = profiles
        if identities is not None:
            self.__dict__["identities"] = identities

    def __repr__(self) -> str:
        state = "converged" if self.converged else "NOT converged"
        main = ", ".join(f"{k}={self.summary[k]:.6g}" for k in ("T_sqrt_base", "nu_base", "beta", "u_t")
                         if isinstance(self.summary.get(k), float))
        return f"<Solution {self.model}: {state}; {main}>"

    @property
    def converged(self) -> bool:
        return self.solver.converged

    @property
    def status(self) -> str:
        """"converged", "flagged" (converged, but a model limit is exceeded: see :attr:`limit_notes`),
        "not_converged" (including a point of a sweep whose solve raised) or "compact" (a compact,
        unthermalised bed: exact, no solve)."""
        if not self.converged:
            return "not_converged"
        if self.summary.get("state") == "compact":
            return "compact"
        return "flagged" if self.limit_notes else "converged"

    @property
    def limit_notes(self) -> list:
        """Why a converged result is flagged: the model's limit flags (:data:`LIMIT_FLAGS`) and a
        discretisation error estimate above the target (refinement stopped at solver.max_mesh_intervals)
        or unavailable (the half-mesh solve of the estimate did not converge)."""
        if not self.converged or self.summary.get("state") == "compact":
            return []
        notes = [f for f in self.flags if f.startswith(LIMIT_FLAGS)]
        est, opts = self.solver.error_estimate, getattr(self.problem, "solver", None)
        if est is not None and opts is not None and getattr(opts, "error_estimate", False):
            if not math.isfinite(est):
                notes.append("error_estimate_unavailable: the half-mesh solve of the error estimate did not "
                             f"converge (reported as null) at {self.solver.mesh_intervals} intervals")
            elif est > opts.target_error:
                notes.append(f"error_estimate_above_target: {est:.3g} > solver.target_error = {opts.target_error:g} "
                             f"at {self.solver.mesh_intervals} intervals (solver.max_mesh_intervals = "
                             f"{opts.max_mesh_intervals})")
        return notes

    @classmethod
    def failed(cls, problem, model: str, exc: BaseException, wall_time_s: float = 0.0) -> "Solution":
        """The record of a solve that raised ``exc`` (a failed sweep point): not converged, no fields,
        the reason in ``solver.message`` and ``flags``."""
        reason = f"{type(exc).__name__}: {exc}"
        report = SolverReport(False, 0, float("nan"), 0, 0, 0, "failed", wall_time_s, message=reason)
        return cls(problem, model, {"converged": False, "state": "failed"}, report, [f"failed: {reason}"],
                   profiles={}, identities={})

    @property
    def state(self):
        """The collocation unknowns (None for a compact bed)."""
        return None if self.discrete is None else self.discrete.unknowns

    @cached_property
    def profiles(self) -> dict:
        """Profile fields on a dense grid of heights z (see ``profile_outputs``)."""
        return self.__outputs.profiles()

    @cached_property
    def identities(self) -> dict:
        """Relative residuals: P_nn(0) = m_t, ∫ν dz = m, q(0) = ∫(−Γ_ii) dz (and the model's own)."""
        return self.__outputs.identities(self.profiles)

    def _evaluator(self):
        if self.__outputs is None:
            raise ValueError(f"a {self.summary.get('state', 'degenerate')} bed has no field to evaluate: "
                             f"flags {self.flags}")
        return self.__outputs

    def evaluate(self, name: str, z) -> np.ndarray:
        """Profile field ``name`` (a key of ``profiles``) at heights ``z`` (σ; 0 <= z < top)."""
        return self._evaluator().evaluate(name, np.atleast_1d(np.asarray(z, float)))

    def interpolant(self, name: str):
        """z ↦ field ``name`` at heights z."""
        return lambda z: self.evaluate(name, z)

    def local_state(self, z: float) -> dict:
        """ν, G, T, K̂ (3×3), ∇T and e at height z: the inputs of the velocity distributions (2.88)–(2.90)."""
        return self._evaluator().local_state(float(z))

    def evaluate_mass(self, names, mass_fraction) -> dict:
        """Fields ``names`` (T_sqrt, T, q, nu, free = 1 − ν/ν_m, u_t, u_tau, …) at mass fractions m/m_t < 1."""
        return self._evaluator().fields_at_mass(np.asarray(mass_fraction, float), tuple(names))

    def warm_start_fields(self, coordinate):
        """The model's fields at its own coordinate values (used by models to warm-start from this)."""
        return self._evaluator().warm_start_fields(np.asarray(coordinate, float))

    def to_dict(self) -> dict:
        """Strict JSON values: non-finite numbers (an unconverged state, an unavailable error estimate)
        become None, and a 'non_finite' flag says where and why.  ``status`` and the flags explaining
        it (:attr:`limit_notes`, beyond the model's own) are included."""
        solver = asdict(self.solver)
        solver["identities"] = {k: float(v) for k, v in self.identities.items()}
        data = {
            "model": self.model,
            "status": self.status,
            "summary": self.summary,
            "profiles": {k: np.asarray(v).tolist() for k, v in self.profiles.items()},
            "problem": self.problem.model_dump(mode="json", by_alias=True),
            "solver": solver,
        }
        data, paths = strict(data)
        flags = list(self.flags) + [n for n in self.limit_notes if n not in self.flags]
        if paths:
            why = ("the solve did not converge" if not self.converged else
                   "the half-mesh solve of the error estimate did not converge" if paths == ["solver.error_estimate"]
                   else "values without a finite limit")
            flags.append(f"non_finite: {', '.join(collapse(paths))} written as null ({why})")
        data["flags"] = flags
        return data

    def to_json(self, path) -> None:
        """Write :meth:`to_dict` as strict JSON, atomically (an existing file is replaced only by a
        complete one; :class:`~granmodel.errors.OutputError` if it cannot be written)."""
        atomic_write_json(path, self.to_dict())
