"""Example boundary plugin: a statistically isotropic, random array of hemispherical bumps.

In the spirit of Richman (1988) and Richman & Martin (1993): the bumps are scattered
at random with mean centre-to-centre distance (1 + Δ)d, so no direction in the plane is
preferred.  The accessible part of a bump is modelled, as there, by an axisymmetric cap
ξ <= θ_0 with sin θ_0 = ℓ/R, ℓ = (1 + Δ)/2 the mean half-distance and R = (1 + r)/2; the
flat area per bump is πℓ², so that the normal particle flux Σ W k_n = 1 as for every wall.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from granmodel.boundaries.base import Boundary, BoundaryParameters, QuadratureOptions
from granmodel.boundaries.builtin import in_plane_mirror, in_plane_rotation
from granmodel.geometry.lattice import no_touch_radius
from granmodel.geometry.quadrature import CollisionRule


class RandomArrayParameters(BoundaryParameters):
    """Random array: mean gap Δ between bumps, size ratio r = σ/d, wall restitution e_w."""

    kind: Literal["random_array"] = Field("random_array", description="bumps at random positions (a plugin example)")
    size_ratio: float = Field(1.0, gt=0.0, description="r = σ/d")
    mean_spacing: float = Field(ge=-1.0, le=2.0, description="mean gap Δ = s/d between neighbouring bumps")

    @field_validator("mean_spacing")
    @classmethod
    def _no_touch(cls, value: float, info: ValidationInfo) -> float:
        r = info.data.get("size_ratio", 1.0)
        bound = 2.0 * no_touch_radius(r) - 1.0
        if value <= -1.0 or 0.5 * (1.0 + value) >= no_touch_radius(r):
            raise ValueError(f"mean_spacing={value:g} violates the no-touch condition (3.59)–(3.61) for "
                             f"size_ratio={r:g}: admissible -1 < mean_spacing < {bound:.6f}")
        return value


class RandomArray(Boundary):
    """Statistically isotropic random bumpy wall (axisymmetric accessible cap)."""

    kind = "random_array"
    Parameters = RandomArrayParameters

    def collision_rule(self, quadrature: QuadratureOptions) -> CollisionRule:
        p = self.params
        radius, half = 0.5 * (1.0 + p.size_ratio), 0.5 * (1.0 + p.mean_spacing)
        theta0 = np.arcsin(half / radius)
        gx, wx = np.polynomial.legendre.leggauss(quadrature.n_xi)
        xi, wxi = 0.5 * theta0 * (gx + 1.0), 0.5 * theta0 * wx
        n_eta = 4 * quadrature.n_edge  # trapezoidal rule: exact for the trigonometric integrands
        eta = 2.0 * np.pi * (np.arange(n_eta) + 0.5) / n_eta
        XI, ETA = np.meshgrid(xi, eta, indexing="ij")
        W = np.outer(wxi * np.sin(xi), np.full(n_eta, 2.0 * np.pi / n_eta))
        dirs = np.stack([np.sin(XI) * np.cos(ETA), np.sin(XI) * np.sin(ETA), np.cos(XI)], axis=-1)
        return CollisionRule(dirs.reshape(-1, 3), (radius**2 / (np.pi * half**2)) * W.ravel())

    def symmetries(self) -> list:
        return [in_plane_rotation(37.0), in_plane_rotation(90.0), in_plane_mirror(0.0), in_plane_mirror(71.0)]
