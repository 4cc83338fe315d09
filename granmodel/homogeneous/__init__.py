"""Homogeneous flows of Chapter 2: relaxation to equipartition (2.4) and simple shear (2.5)."""
from __future__ import annotations

from granmodel.parameters.particles import Particles


def restitution(particles) -> float:
    """e from a :class:`Particles` model or a number in [0, 1] (e = 0 is admitted here: Fig 2.4)."""
    if isinstance(particles, Particles):
        return particles.restitution
    e = float(particles)
    if not 0.0 <= e <= 1.0:
        raise ValueError(f"restitution must lie in [0, 1], got {e}")
    return e
