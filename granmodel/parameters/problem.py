"""The composed problem: closure + particles + boundary + vibration + bed + solver options."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, SerializeAsAny, field_validator, model_validator

from granmodel import registry
from granmodel.boundaries.base import BoundaryParameters, QuadratureOptions
from granmodel.closures.base import ClosureSpec
from granmodel.parameters.particles import Bed, Particles
from granmodel.parameters.vibration import Vibration


class SolverOptions(BaseModel):
    """Collocation mesh in the mass coordinate and Newton settings."""

    model_config = ConfigDict(extra="forbid")

    mesh_intervals: int = Field(32, ge=4, le=2000, description="collocation intervals on m ∈ [0, m_t]")
    degree: int = Field(5, ge=2, le=9, description="Gauss–Legendre collocation points per interval")
    mesh_grading: float = Field(2.0, ge=1.0, le=8.0, description="nodes x = 1 − (1 − s)^g refine toward the top")
    tolerance: float = Field(1e-10, gt=0.0, lt=1e-3, description="max-norm of the scaled residual")
    max_iterations: int = Field(80, ge=1, le=1000)
    error_estimate: bool = Field(True, description="also solve on a mesh of half the intervals and compare")
    target_error: float = Field(1e-6, gt=0.0, description="refine (double the intervals) while the estimate exceeds")
    max_mesh_intervals: int = Field(256, ge=4, le=4000, description="refinement stops at this many intervals")
    truncation_depth: float = Field(25.0, ge=8.0, le=80.0, description=(
        "anisotropic model: the domain ends at ζ = −ln(1 − m/m_t) = this value (mass fraction e^−ζ above)"))
    max_truncation_depth: float = Field(55.0, ge=8.0, le=80.0, description=(
        "anisotropic model: the truncation deepens by 10 while the top (ν = 1e-6) lies above it, up to this"))
    quadrature: QuadratureOptions = QuadratureOptions()


class Problem(BaseModel):
    """A vibrated bed, declaratively.  ``Problem.from_file`` reads YAML, JSON or TOML."""

    model_config = ConfigDict(extra="forbid")

    model: str | None = Field(None, description=(
        "registered model (granmodel list); default: the closure's model (isotropic -> 'isotropic', "
        "second-moment closures -> 'anisotropic')"))
    closure: ClosureSpec = ClosureSpec()
    particles: Particles
    boundary: SerializeAsAny[BoundaryParameters]
    vibration: Vibration
    bed: Bed
    solver: SolverOptions = SolverOptions()

    @field_validator("closure", mode="before")
    @classmethod
    def _closure_name(cls, value):
        spec = ClosureSpec(name=value) if isinstance(value, str) else ClosureSpec.model_validate(value)
        registry.closures[spec.name]  # raises with the registered names
        registry.radial_distributions[spec.radial_distribution]
        return spec

    @field_validator("model")
    @classmethod
    def _model_name(cls, value):
        if value is not None and value not in registry.models:
            raise ValueError(f"unknown model '{value}'; registered: {', '.join(registry.models)}")
        return value

    @field_validator("boundary", mode="before")
    @classmethod
    def _boundary_kind(cls, value):
        if isinstance(value, BoundaryParameters):
            return value
        if not isinstance(value, dict) or "kind" not in value:
            raise ValueError(f"boundary needs a 'kind' (registered: {', '.join(registry.boundaries)})")
        return registry.boundaries[value["kind"]].Parameters.model_validate(value)

    @model_validator(mode="after")
    def _vibration_is_dimensionable(self):
        self.beta()  # harmonic input needs the particle diameter
        return self

    def beta(self) -> np.ndarray:
        """β = B/(σg), 3×3 in (t, τ, n)."""
        return self.vibration.beta(self.particles)

    def replace(self, path: str, value: Any) -> "Problem":
        """A validated copy with the dotted field ``path`` (e.g. 'vibration.theta_deg') set.

        Comma-separated paths are tied: 'particles.restitution,boundary.restitution' sets
        e = e_w together (the e = e_w sweeps of Chapters 5 and 6).
        """
        data = self.model_dump(by_alias=True)
        for one in path.split(","):
            node = data
            keys = one.strip().split(".")
            for key in keys[:-1]:
                if not isinstance(node, dict) or key not in node:
                    raise KeyError(f"no field '{one}' in Problem")
                node = node[key]
            if not isinstance(node, dict) or keys[-1] not in node:
                raise KeyError(f"no field '{one}' in Problem")
            node[keys[-1]] = value
        return Problem.model_validate(data)

    @classmethod
    def from_file(cls, path: str | Path) -> "Problem":
        return cls.model_validate(load_mapping(path))


def load_mapping(path: str | Path) -> dict:
    """Read a YAML, JSON or TOML file into a dict."""
    path = Path(path)
    text = path.read_text()
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        import yaml

        return yaml.safe_load(text)
    if suffix == ".json":
        return json.loads(text)
    if suffix == ".toml":
        import tomllib

        return tomllib.loads(text)
    raise ValueError(f"unknown config format '{suffix}' (use .yaml, .yml, .json or .toml)")
