"""Flow particles and the bed they form."""
from __future__ import annotations

import re
from typing import Annotated

from pydantic import BeforeValidator, Field

from granmodel.parameters.types import Dimensional, InputModel, Real, real
from granmodel.units import mass_holdup_from_layers

MAX_MASS_HOLDUP = 1e4  # m_t in particle diameters: far deeper than any bed the models are meant for
STANDARD_GRAVITY = 9.81  # m/s², the default g (what the harmonic vibration always assumed)

_LAYERS = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*layers?\s*$")


class Particles(InputModel):
    """Identical smooth spheres (Chapter 2): restitution e and optional dimensional data."""

    restitution: Real = Field(gt=0.0, le=1.0, description="coefficient of restitution e, 0 < e <= 1")
    diameter_m: Annotated[Dimensional("m"), Field(gt=0.0, le=1.0)] | None = Field(None, description=(
        "particle diameter σ in m (or a quantity such as '2 mm'), at most 1 m; needed for a harmonic vibration "
        "and for results in SI units"))
    density_kg_m3: Annotated[Dimensional("kg/m**3"), Field(gt=0.0, le=1e5)] | None = Field(None, description=(
        "material density ρ_p in kg/m³ (or a quantity such as '2.5 g/cm^3'); needed for masses, mass flows, "
        "pressures and energy fluxes in SI units and for a hold-up given in kg/m²"))


def holdup(value):
    """m_t from a number (σ, (4.50)) or 'N layers' (N particles per σ² of floor: m_t = N π/6); a hold-up
    in kg/m² is converted by the Problem (it needs σ and ρ_p).  A number in a string is refused."""
    if isinstance(value, str):
        found = _LAYERS.match(value)
        if found:
            return real(mass_holdup_from_layers(float(found.group(1))))
        from granmodel.units import Quantity

        try:
            q = Quantity(value)
        except Exception:  # noqa: BLE001 - any unreadable string: the message below
            raise ValueError(f"bed.mass_holdup: cannot read '{value}'; give m_t in σ (a number), 'N layers' or a "
                             "mass per floor area such as '12 kg/m^2'") from None
        if q.dimensionless:
            raise ValueError(f"bed.mass_holdup: got the string '{value}'; give m_t in σ as a number (not a "
                             "string), or 'N layers', or a mass per floor area such as '12 kg/m^2'")
        if q.dimensionality == Quantity("1 kg/m^2").dimensionality:
            raise ValueError(f"bed.mass_holdup '{value}': a mass per floor area needs particles.diameter_m and "
                             "particles.density_kg_m3 (give the bed in a Problem)")
        raise ValueError(f"bed.mass_holdup '{value}' has dimension {q.dimensionality}; a hold-up is m_t in σ "
                         "(a number), 'N layers' or a mass per floor area such as '12 kg/m^2'")
    return real(value)


class Bed(InputModel):
    """Amount of material over the floor, its inclination and gravity."""

    mass_holdup: Annotated[float, BeforeValidator(holdup, json_schema_input_type=float | str)] = Field(
        gt=0.0, le=MAX_MASS_HOLDUP, description=(
            "m_t = ∫ν dz in particle diameters (4.50), at most 1e4; or 'N layers' (N particles per σ² of floor, "
            "m_t = N π/6) or a mass per floor area such as '12 kg/m^2' (m_t = M/(ρ_p σ), needs "
            "particles.diameter_m and particles.density_kg_m3); stored as m_t"))
    inclination_deg: Real = Field(0.0, ge=0.0, lt=90.0, description=(
        "Φ, floor inclination to the horizontal (4.1), (4.5); t points down the slope; Chapters 5-6 use 0"))
    gravity_m_s2: Annotated[Dimensional("m/s**2"), Field(gt=0.0, le=1e3)] = Field(STANDARD_GRAVITY, description=(
        "g in m/s² (or a quantity such as '1 g0'), at most 1000: the scale of β = B/(σg) for a harmonic "
        "vibration and of every result in SI units"))
