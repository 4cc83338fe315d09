"""Result object: summary, profiles, solver report, flags; JSON-serialisable."""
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


class Solution:
    """A solved problem.  ``converged`` is False unless Newton met the tolerance.

    ``profiles`` and ``identities`` are evaluated on first access, so sweeps that
    only read ``summary`` stay cheap.
    """

    def __init__(self, problem, summary: dict, solver: SolverReport, flags: list, outputs=None,
                 state: np.ndarray | None = None, profiles: dict | None = None, identities: dict | None = None):
        self.problem, self.summary, self.solver, self.flags = problem, summary, solver, flags
        self.state = state  # raw collocation unknowns (for warm starts)
        self._outputs = outputs
        if profiles is not None:
            self.__dict__["profiles"] = profiles
        if identities is not None:
            self.__dict__["identities"] = identities

    @property
    def converged(self) -> bool:
        return self.solver.converged

    @cached_property
    def profiles(self) -> dict:
        """z, m, nu, T, T_sqrt, q, u_t, u_tau on a dense grid up to 99.99 % of the mass."""
        return self._outputs.profiles()

    @cached_property
    def identities(self) -> dict:
        """Relative residuals: P_nn(0) = m_t, ∫ν dz = m, q(0) = ∫(−Γ_ii) dz."""
        return self._outputs.identities(self.profiles)

    def to_dict(self) -> dict:
        solver = asdict(self.solver)
        solver["identities"] = {k: float(v) for k, v in self.identities.items()}
        return {
            "summary": self.summary,
            "profiles": {k: np.asarray(v).tolist() for k, v in self.profiles.items()},
            "problem": self.problem.model_dump(mode="json", by_alias=True),
            "solver": solver,
            "flags": list(self.flags),
        }

    def to_json(self, path) -> None:
        with open(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1, default=float)
