"""Flow particles and the bed they form."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class Particles(BaseModel):
    """Identical smooth spheres (Chapter 2): restitution e and optional dimensional data."""

    model_config = ConfigDict(extra="forbid")

    restitution: float = Field(gt=0.0, le=1.0, description="coefficient of restitution e, 0 < e <= 1")
    diameter_m: float | None = Field(None, gt=0.0, description="particle diameter σ in m (dimensional input only)")
    density_kg_m3: float | None = Field(None, gt=0.0, description="material density ρ_p in kg/m³ (optional)")


class Bed(BaseModel):
    """Amount of material over the floor."""

    model_config = ConfigDict(extra="forbid")

    mass_holdup: float = Field(gt=0.0, description="m_t = ∫ν dz in particle diameters (4.50)")
    inclination_deg: float = Field(0.0, ge=0.0, lt=90.0, description=(
        "Φ, floor inclination to the horizontal (4.1), (4.5); t points down the slope; Chapters 5-6 use 0"))
