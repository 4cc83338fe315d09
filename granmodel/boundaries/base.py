"""Boundary plugin interface: a boundary supplies its collision rule and transfer rates."""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from granmodel.boundaries import exact, transfer
from granmodel.geometry.quadrature import CollisionRule


class QuadratureOptions(BaseModel):
    """Resolution of the accessible-area quadrature (see granmodel.geometry.quadrature)."""

    model_config = ConfigDict(extra="forbid")

    n_edge: int = Field(8, ge=2, le=64, description="Gauss points along each half Voronoi edge")
    n_xi: int = Field(6, ge=2, le=64, description="Gauss points in ξ on [0, θ(η)]")
    n_psi: int = Field(24, ge=2, le=256, description="Gauss points across a ridge")


class BoundaryParameters(BaseModel):
    """Common boundary inputs; plugins subclass this with their own fields and ``kind``."""

    model_config = ConfigDict(extra="forbid")

    kind: str
    restitution: float = Field(gt=0.0, le=1.0, description="wall restitution e_w, 0 < e_w <= 1")
    rates: Literal["thesis", "exact"] = Field("thesis", description=(
        "wall transfer rates: 'thesis' (M to first order in the slip, F and D at zero slip, (3.29)–(3.37)) or "
        "'exact' (the Gaussian integrals (3.26)–(3.28) at any slip, docs/walls.md)"))
    wall_motion: Literal["gaussian", "harmonic"] = Field("gaussian", description=(
        "the floor's velocity with rates 'exact': 'gaussian' (statistical, covariance β, (3.24)) or 'harmonic' "
        "(the deterministic single-frequency orbit of covariance β, rates averaged over its phase; docs/walls.md)"))
    phase_points: int = Field(16, ge=4, le=64, description=(
        "phases of the harmonic wall's average (periodic trapezoidal rule); used with wall_motion 'harmonic'; "
        "at most 64: the build grows linearly (isotropic Fig 5.1 case: 16 phases 1.0 GB and 27 s, 32 phases "
        "1.8 GB and 51 s), and 16 already converge the driven case to 1e-11"))

    amplitude: Literal["none", "leading"] = Field("none", description=(
        "finite amplitude of the floor's orbit: 'none' (the wall depends on β only) or 'leading' (first order in "
        "the displacement X/σ: the contact point rides with the floor, so ρχ, T and u at contact are taken at the "
        "displaced height, docs/walls.md §3); 'leading' needs wall_motion 'harmonic' and a harmonic vibration "
        "(frequency and amplitudes), and density_gradient, temperature_gradient"))
    density_gradient: float | None = Field(None, allow_inf_nan=False, ge=-100.0, le=100.0, description=(
        "κ = ∂ln(νχ)/∂z at the floor, in 1/σ, for amplitude 'leading' (from a solution: "
        "granmodel.studies.walls.floor_gradients; self-consistent: ...walls.self_consistent_amplitude)"))
    temperature_gradient: float | None = Field(None, allow_inf_nan=False, ge=-100.0, le=100.0, description=(
        "λ = ∂ln T/∂z at the floor, in 1/σ, for amplitude 'leading' (as density_gradient)"))

    @model_validator(mode="after")
    def _harmonic_needs_exact(self):
        if self.wall_motion == "harmonic" and self.rates != "exact":
            raise ValueError("wall_motion 'harmonic' needs rates 'exact' (the thesis's rates are an expansion in "
                             "the slip, which the floor's velocity at a phase is not small against)")
        if self.amplitude == "leading":
            if self.wall_motion != "harmonic":
                raise ValueError("boundary.amplitude 'leading' needs wall_motion 'harmonic' (and rates 'exact'): a "
                                 "Gaussian wall has no orbit, hence no displacement")
            missing = [n for n in ("density_gradient", "temperature_gradient") if getattr(self, n) is None]
            if missing:
                raise ValueError(f"boundary.amplitude 'leading' needs boundary.{' and boundary.'.join(missing)} "
                                 "(∂ln(νχ)/∂z and ∂ln T/∂z at the floor, 1/σ; from a solution with "
                                 "granmodel.studies.walls.floor_gradients, docs/walls.md §3)")
        else:
            given = [n for n in ("density_gradient", "temperature_gradient") if getattr(self, n) is not None]
            if given:
                raise ValueError(f"boundary.{given[0]} is used only with boundary.amplitude 'leading' "
                                 f"(amplitude is '{self.amplitude}')")
        return self


class Boundary(ABC):
    """A vibrating boundary (Chapter 3).

    Subclasses set ``kind`` and ``Parameters`` and return a :class:`CollisionRule`;
    the transfer rates M, F, D (3.26)–(3.37) follow from the rule.  A boundary with
    different collision dynamics (e.g. friction) overrides :meth:`transfer_rates`.
    """

    kind: ClassVar[str]
    Parameters: ClassVar[type[BoundaryParameters]]

    def __init__(self, params: BoundaryParameters):
        self.params = params

    @property
    def restitution(self) -> float:
        """The wall restitution e_w (``params.restitution``)."""
        return self.params.restitution

    @abstractmethod
    def collision_rule(self, quadrature: QuadratureOptions) -> CollisionRule:
        """Directions and weights of the collision-frequency measure (3.20)."""

    def contact_distance(self) -> float:
        """σ̄ = (d + σ)/2 in flow-particle diameters, (1 + r)/(2r) with r = σ/d: the lever arm of the
        velocity-gradient term of M (3.29), (3.32).  1 for boundaries without a size ratio (flat wall,
        where k = n and the term vanishes)."""
        r = getattr(self.params, "size_ratio", None)
        return 1.0 if r is None else (1.0 + r) / (2.0 * r)

    def symmetries(self) -> list:
        """Orthogonal 3×3 maps (t, τ, n components, n fixed) that carry the array onto itself.

        ``granmodel.testing.check_boundary`` verifies that the transfer rates transform
        accordingly.  The default claims only the identity.
        """
        return [np.eye(3)]

    @classmethod
    def transfer_rates(cls, rule, nu_chi, T, beta, slip, e_w, Khat=None, velocity_gradient=None,
                       contact_distance=1.0, wall=None) -> transfer.TransferRates:
        """M_i (3.29)–(3.32), F_ij (3.33), D_ij (3.34) at the wall: the one hook every model calls.

        For an isotropic Maxwellian flow without velocity gradient (Chapter 5) ``Khat`` and
        ``velocity_gradient`` are None; a second-moment model (Chapters 4/6) passes the deviatoric
        second moment K̂ and ∂u/∂x_3 at the wall with the contact distance σ̄, which enter M to first
        order.  ``rule`` is (directions, weights), numeric or symbolic, so that one compiled problem
        serves every geometry of the same boundary class.  A boundary with other collision dynamics
        overrides this method (keeping the signature); every model then uses its rates.

        ``wall`` (an :class:`~granmodel.boundaries.exact.WallSpec`, from ``boundary.rates`` and
        ``boundary.wall_motion``) selects the exact rates of :mod:`granmodel.boundaries.exact`; models pass it
        only when it is not None (the thesis's rates), so an override without it still serves the default.
        """
        if wall is not None:
            return exact.exact_transfer_rates(rule, nu_chi, T, beta, slip, e_w, Khat, velocity_gradient,
                                              contact_distance, wall)
        return transfer.transfer_rates(rule, nu_chi, T, beta, slip, e_w, Khat, velocity_gradient, contact_distance)
