"""The wall-rate options of a boundary (``boundary.rates``, ``boundary.wall_motion``, ``boundary.phase_points``)
as the models need them: part of the build structure (a different CasADi expression), extra parameter
blocks (the harmonic orbit) and the :class:`~granmodel.boundaries.exact.WallSpec` of a build.

The thesis's rates (the default) add nothing: no structure entry, no parameter, ``wall=None`` in the rate
contract, so default builds are exactly those without this module.  See docs/walls.md.
"""
from __future__ import annotations

import numpy as np

from granmodel.boundaries.exact import WallSpec, harmonic_orbit, orbit_rank
from granmodel.errors import ModelMismatchError


def wall_structure(problem) -> tuple:
    """Build-structure entries of the wall option: () for the thesis's rates."""
    b = problem.boundary
    rates = getattr(b, "rates", "thesis")
    if rates == "thesis":
        return ()
    motion = getattr(b, "wall_motion", "gaussian")
    out = (("wall_rates", rates), ("wall_motion", motion))
    if motion == "harmonic":
        out += (("phase_points", int(b.phase_points)), ("orbit_rank", min(orbit_rank(problem.beta()), 2)))
    return out


def check_wall_option(problem) -> None:
    """ModelMismatchError if a harmonic wall is asked for a β that no single-frequency orbit has (rank 3)."""
    if dict(wall_structure(problem)).get("wall_motion") == "harmonic":
        try:
            harmonic_orbit(problem.beta())
        except ValueError as exc:
            raise ModelMismatchError(f"boundary.wall_motion 'harmonic': {exc}") from None


def wall_option_parameters(structure: dict) -> list:
    """Parameter blocks of the option: the orbit (a, b) (6) for a harmonic wall, else none."""
    return [("orbit", 6)] if structure.get("wall_motion") == "harmonic" else []


def wall_option_values(setup, structure: dict) -> dict:
    """Values of :func:`wall_option_parameters` for a problem (the orbit from its β)."""
    if structure.get("wall_motion") != "harmonic":
        return {}
    a, b = harmonic_orbit(setup.beta)
    return {"orbit": np.concatenate([a, b])}


def wall_spec(structure: dict, P: dict) -> WallSpec | None:
    """The WallSpec of a build (symbolic orbit from the unpacked parameters ``P``), None for the thesis."""
    if structure.get("wall_rates", "thesis") == "thesis":
        return None
    if structure["wall_motion"] == "gaussian":
        return WallSpec("gaussian")
    orbit = P["orbit"]
    return WallSpec("harmonic", (orbit[0:3], orbit[3:6]), structure["phase_points"], structure["orbit_rank"])
