"""Flow particles and the bed they form."""
from __future__ import annotations

from typing import Annotated

from pydantic import BeforeValidator, Field

from granmodel.parameters.types import InputModel, Real, real

MAX_MASS_HOLDUP = 1e4  # m_t in particle diameters: far deeper than any bed the models are meant for


class Particles(InputModel):
    """Identical smooth spheres (Chapter 2): restitution e and optional dimensional data."""

    restitution: Real = Field(gt=0.0, le=1.0, description="coefficient of restitution e, 0 < e <= 1")
    diameter_m: Annotated[float, Field(gt=0.0, le=1.0), BeforeValidator(real)] | None = Field(None, description=(
        "particle diameter σ in m, at most 1 m (dimensional input only)"))
    density_kg_m3: Annotated[float, Field(gt=0.0, le=1e5), BeforeValidator(real)] | None = Field(None, description=(
        "material density ρ_p in kg/m³ (optional)"))


class Bed(InputModel):
    """Amount of material over the floor."""

    mass_holdup: Real = Field(gt=0.0, le=MAX_MASS_HOLDUP, description="m_t = ∫ν dz in particle diameters (4.50)")
    inclination_deg: Real = Field(0.0, ge=0.0, lt=90.0, description=(
        "Φ, floor inclination to the horizontal (4.1), (4.5); t points down the slope; Chapters 5-6 use 0"))
