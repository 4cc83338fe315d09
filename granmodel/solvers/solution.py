"""Result object: summary, profiles, solver report, flags; JSON-serialisable."""
from __future__ import annotations

import json
from dataclasses import dataclass, field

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
    identities: dict = field(default_factory=dict)


@dataclass
class Solution:
    """A solved problem.  ``summary['converged']`` is False unless Newton met the tolerance."""

    problem: object
    summary: dict
    profiles: dict
    solver: SolverReport
    flags: list = field(default_factory=list)
    state: np.ndarray | None = None  # raw collocation unknowns (for warm starts)

    @property
    def converged(self) -> bool:
        return self.solver.converged

    def to_dict(self) -> dict:
        return {
            "summary": self.summary,
            "profiles": {k: np.asarray(v).tolist() for k, v in self.profiles.items()},
            "problem": self.problem.model_dump(mode="json", by_alias=True),
            "solver": {k: v for k, v in self.solver.__dict__.items()},
            "flags": list(self.flags),
        }

    def to_json(self, path) -> None:
        with open(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1, default=float)
