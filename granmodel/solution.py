"""A solved problem, the same for every model: summary, profiles, evaluation at any height, report, flags.

``Solution`` is public and model-independent.  What a model computes lies behind its declared
outputs (``solution.summary_outputs``, ``solution.profile_outputs``: key, long name, scale) and
the evaluation methods; nothing here, and nothing a user calls, reaches into a model's internals.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np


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
        solver = asdict(self.solver)
        solver["identities"] = {k: float(v) for k, v in self.identities.items()}
        return {
            "model": self.model,
            "summary": self.summary,
            "profiles": {k: np.asarray(v).tolist() for k, v in self.profiles.items()},
            "problem": self.problem.model_dump(mode="json", by_alias=True),
            "solver": solver,
            "flags": list(self.flags),
        }

    def to_json(self, path) -> None:
        with open(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1, default=float)
