"""Built-in boundaries: flat wall, square and general skew bump arrays (Sections 3.1, 3.3).

They register through the ``granmodel.boundaries`` entry-point group exactly as a
third-party plugin would (see pyproject.toml).
"""
from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
from pydantic import ConfigDict, Field, ValidationInfo, field_validator, model_validator

from granmodel.boundaries.base import Boundary, BoundaryParameters, QuadratureOptions
from granmodel.geometry.lattice import BumpLattice, no_touch_radius, ridge_geometry
from granmodel.geometry.quadrature import CollisionRule, flat_rule, lattice_rule, ridge_rule
from granmodel.parameters.types import Real

MAX_SPACING = 100.0  # Δ = s/d: wider gaps than 100 bump diameters are a flat floor for every size ratio here
MAX_SIZE_RATIO = 100.0  # r = σ/d
# immutable (a validated Problem never holds an unchecked value); the nearest valid key is suggested by Problem
_INPUT_CONFIG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def in_plane_rotation(angle_deg: float) -> np.ndarray:
    """Rotation about n by ``angle_deg`` in (t, τ, n) components."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def in_plane_mirror(angle_deg: float) -> np.ndarray:
    """Reflection across the in-plane line at ``angle_deg`` from t."""
    c, s = np.cos(np.radians(2 * angle_deg)), np.sin(np.radians(2 * angle_deg))
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, 1.0]])


class FlatParameters(BoundaryParameters):
    """Flat vibrating wall: every collision has k = n."""

    model_config = _INPUT_CONFIG

    kind: Literal["flat"] = Field("flat", description="a flat, bumpless floor")


class FlatWall(Boundary):
    """Flat vibrating wall (exact k = n limit); transmits no tangential momentum."""

    kind = "flat"
    Parameters = FlatParameters

    def collision_rule(self, quadrature: QuadratureOptions) -> CollisionRule:
        return flat_rule()

    def symmetries(self) -> list:
        return [in_plane_rotation(37.0), in_plane_rotation(90.0), in_plane_mirror(0.0), in_plane_mirror(23.0)]


THIN_CELL = 1e-9  # a cell factor 1 + Δ_t, 1 + Δ_α or sin α below this: reach takes the ridge limit


def is_ridge(spacing_t: float, spacing_alpha: float, angle_deg: float) -> bool:
    return spacing_t <= -1.0 or spacing_alpha <= -1.0 or angle_deg == 0.0


@lru_cache(maxsize=4096)
def reach(spacing_t: float, spacing_alpha: float, angle_deg: float) -> float:
    """Largest horizontal distance l from a bump centre to where a flow particle can sit, (3.60)."""
    alpha = np.radians(angle_deg)
    if is_ridge(spacing_t, spacing_alpha, angle_deg):
        return 0.5 * ridge_geometry(spacing_t, spacing_alpha, alpha)[1]
    lattice = BumpLattice.from_spacings(spacing_t, spacing_alpha, alpha)
    factors = {"t": 1.0 + spacing_t, "alpha": 1.0 + spacing_alpha, "angle": abs(np.sin(alpha))}
    thinnest = min(factors, key=factors.get)
    if lattice.is_degenerate or factors[thinnest] < THIN_CELL:
        # bumps all but merged (the Voronoi construction has no vertices): the ridge limit of the same array,
        # continuous with the lattice's reach as the thinnest factor goes to zero
        return reach(-1.0 if thinnest == "t" else spacing_t, -1.0 if thinnest == "alpha" else spacing_alpha,
                     0.0 if thinnest == "angle" else angle_deg)
    return lattice.voronoi_cell().vertex_radius


def _largest_admissible(f, lo: float = -1.0, hi: float = MAX_SPACING) -> float:
    """Largest x in [lo, hi] with f(x) < 0 for an f increasing in x (bisection)."""
    if f(hi) < 0:
        return hi
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return lo


def degenerate_cell(spacing_t: float, spacing_alpha: float, angle_deg: float) -> str | None:
    """Message if a (non-ridge) array has a unit cell too thin to integrate (bumps all but merged), else None."""
    if is_ridge(spacing_t, spacing_alpha, angle_deg):
        return None
    lattice = BumpLattice.from_spacings(spacing_t, spacing_alpha, np.radians(angle_deg))
    if not lattice.is_degenerate:
        return None
    return (f"spacing_t={spacing_t:g}, spacing_alpha={spacing_alpha:g}, angle_deg={angle_deg:g} give a unit cell of "
            f"area (1+Δ_t)(1+Δ_α) sin α = {lattice.cell_area:.3g}, below 1e-12: the bumps merge into ridges; use "
            "spacing -1 exactly for ridges, or spacings and angle with a cell area of at least 1e-12")


def no_touch_violation(spacing_t: float, spacing_alpha: float, angle_deg: float, size_ratio: float,
                       square: bool = False) -> str | None:
    """Message if a flow particle can touch the flat base, condition (3.59)–(3.61), else None."""
    msg = degenerate_cell(spacing_t, spacing_alpha, angle_deg)
    if msg:
        return msg
    lmax = no_touch_radius(size_ratio)
    if reach(spacing_t, spacing_alpha, angle_deg) < lmax:
        return None
    if square:
        bound = _largest_admissible(lambda x: reach(x, x, 90.0) - lmax)
        return (f"square array with spacing {spacing_t:g} violates the no-touch condition (3.59)–(3.61) "
                f"for size_ratio={size_ratio:g}: the largest admissible spacing is {bound:.6f}")
    bt = _largest_admissible(lambda x: reach(x, spacing_alpha, angle_deg) - lmax)
    ba = _largest_admissible(lambda x: reach(spacing_t, x, angle_deg) - lmax)
    return (f"spacing_t={spacing_t:g} with spacing_alpha={spacing_alpha:g}, angle_deg={angle_deg:g}, "
            f"size_ratio={size_ratio:g} violates the no-touch condition (3.59)–(3.61) "
            f"(a flow particle would reach the flat base): the largest admissible spacing_t is {bt:.6f} "
            f"for this spacing_alpha" + (f", or spacing_alpha <= {ba:.6f} for this spacing_t" if ba > -1 else ""))


MIN_ANGLE_DEG = 0.1  # below this (but above 0) the cell is too thin for the edge quadrature


class _BumpyParameters(BoundaryParameters):
    model_config = _INPUT_CONFIG

    size_ratio: Real = Field(1.0, gt=0.0, le=MAX_SIZE_RATIO, description="r = σ/d, flow-particle over bump diameter")


def _array_rule(spacing_t, spacing_alpha, angle_deg, size_ratio, quadrature: QuadratureOptions):
    alpha = np.radians(angle_deg)
    if is_ridge(spacing_t, spacing_alpha, angle_deg):
        direction, spacing = ridge_geometry(spacing_t, spacing_alpha, alpha)
        return ridge_rule(direction, spacing, size_ratio, quadrature.n_psi)
    lattice = BumpLattice.from_spacings(spacing_t, spacing_alpha, alpha)
    return lattice_rule(lattice, size_ratio, quadrature.n_edge, quadrature.n_xi)


class SquareParameters(_BumpyParameters):
    """Square array: α = 90°, Δ_t = Δ_α (Section 3.1)."""

    kind: Literal["square"] = Field("square", description="a square array of hemispherical bumps (α = 90°)")
    angle_deg: Real = Field(90.0, description="must be 90 for a square array")
    spacing_alpha: Real | None = Field(None, description="must equal spacing_t if given")
    spacing_t: Real = Field(ge=-1.0, le=MAX_SPACING, description="Δ = s/d, gap between bumps over bump diameter")

    @model_validator(mode="before")
    @classmethod
    def _single_spacing(cls, data):
        if isinstance(data, dict) and "spacing" in data:
            data = dict(data)
            if "spacing_t" in data:  # one of them would silently win
                raise ValueError("give either 'spacing' or 'spacing_t' for a square array, not both")
            data["spacing_t"] = data.pop("spacing")
        return data

    @field_validator("spacing_t")
    @classmethod
    def _square_and_no_touch(cls, value: float, info: ValidationInfo) -> float:
        d = info.data
        if d.get("angle_deg", 90.0) != 90.0:
            raise ValueError(f"a square array has angle_deg = 90, got {d['angle_deg']} (use kind 'skew')")
        if d.get("spacing_alpha") is not None and d["spacing_alpha"] != value:
            raise ValueError(f"a square array has spacing_alpha = spacing_t, got {d['spacing_alpha']} and "
                             f"{value} (use kind 'skew')")
        if value <= -1.0:
            raise ValueError("spacing -1 merges all bumps into a plane (use kind 'flat')")
        msg = no_touch_violation(value, value, 90.0, d.get("size_ratio", 1.0), square=True)
        if msg:
            raise ValueError(msg)
        return value


class SquareArray(Boundary):
    """Square array of hemispheres, α = 90°, Δ_t = Δ_α (Sections 3.1, 3.3)."""

    kind = "square"
    Parameters = SquareParameters

    def collision_rule(self, quadrature: QuadratureOptions) -> CollisionRule:
        p = self.params
        return _array_rule(p.spacing_t, p.spacing_t, 90.0, p.size_ratio, quadrature)

    def symmetries(self) -> list:
        """The square's point group C4v: quarter turn and the mirrors along t, τ and the diagonal."""
        return [in_plane_rotation(90.0), in_plane_mirror(0.0), in_plane_mirror(90.0), in_plane_mirror(45.0)]


class SkewParameters(_BumpyParameters):
    """General array of Fig 3.3: rows along t with gap Δ_t, second direction at α with gap Δ_α.

    Δ = −1 closes the gaps along one direction into ridges (smooth along it);
    α = 0 is admitted as the limit α → 0 with Δ_t = Δ_α (ridges along τ).
    """

    kind: Literal["skew"] = Field("skew", description="a general (skew) array of hemispherical bumps at angle α")
    angle_deg: Real = Field(ge=0.0, le=90.0, description="array angle α in degrees, 0 <= α <= 90")
    spacing_alpha: Real = Field(ge=-1.0, le=MAX_SPACING, description="Δ_α = s_α/d >= -1")
    spacing_t: Real = Field(ge=-1.0, le=MAX_SPACING, description="Δ_t = s_t/d >= -1")

    @field_validator("spacing_t")
    @classmethod
    def _no_touch(cls, value: float, info: ValidationInfo) -> float:
        d = info.data
        if "angle_deg" not in d or "spacing_alpha" not in d:
            return value  # the other field's own error is reported
        angle, sa = d["angle_deg"], d["spacing_alpha"]
        if 0.0 < angle < MIN_ANGLE_DEG:
            raise ValueError(f"angle_deg = {angle:g} lies below {MIN_ANGLE_DEG}°, where the nearly collinear rows "
                             "cannot be integrated reliably; use angle_deg = 0 (the ridge limit) or a larger angle")
        if value <= -1.0 and sa <= -1.0:
            raise ValueError("spacing_t = spacing_alpha = -1 merges all bumps into a plane (use kind 'flat')")
        if angle == 0.0 and value != sa and value > -1.0 and sa > -1.0:
            raise ValueError("angle_deg = 0 is admitted only as the limit with spacing_t = spacing_alpha "
                             "(ridges along τ); the rows are otherwise collinear")
        msg = no_touch_violation(value, sa, angle, d.get("size_ratio", 1.0))
        if msg:
            raise ValueError(msg)
        return value


class SkewArray(Boundary):
    """General (skew) array α, Δ_t, Δ_α of Fig 3.3, including ridges (Δ = −1)."""

    kind = "skew"
    Parameters = SkewParameters

    def collision_rule(self, quadrature: QuadratureOptions) -> CollisionRule:
        p = self.params
        return _array_rule(p.spacing_t, p.spacing_alpha, p.angle_deg, p.size_ratio, quadrature)

    def symmetries(self) -> list:
        """Every Bravais lattice is centrosymmetric; rectangular (α = 90°) and rhombic (Δ_t = Δ_α)
        arrays, and ridges, are also mirror symmetric."""
        p = self.params
        out = [in_plane_rotation(180.0)]
        if p.angle_deg == 90.0 or is_ridge(p.spacing_t, p.spacing_alpha, p.angle_deg):
            if p.spacing_alpha <= -1.0:
                out += [in_plane_mirror(p.angle_deg), in_plane_mirror(p.angle_deg + 90.0)]
            elif p.spacing_t <= -1.0 or p.angle_deg == 90.0:
                out += [in_plane_mirror(0.0), in_plane_mirror(90.0)]
            else:  # α → 0 limit: ridges along τ
                out += [in_plane_mirror(0.0), in_plane_mirror(90.0)]
        if p.spacing_t == p.spacing_alpha and p.spacing_t > -1.0 and p.angle_deg > 0.0:
            out += [in_plane_mirror(p.angle_deg / 2.0), in_plane_mirror(p.angle_deg / 2.0 + 90.0)]
        return out
