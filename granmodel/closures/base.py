"""Closure plugin interface: constitutive relations P, Q, Γ (Chapter 2)."""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field

from granmodel.closures.radial import RadialDistribution


class ClosureSpec(BaseModel):
    """Which closure, and its radial distribution (itself a plugin)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("isotropic", description="registered closure name (granmodel list)")
    radial_distribution: str = Field("lun_savage", description="registered radial distribution")
    packing_limit: float = Field(0.65, gt=0.0, lt=1.0, description="ν_m of the radial distribution")


class IsotropicClosure(ABC):
    """Constitutive relations for an isotropic Maxwellian (K̂ = 0), dimensionless (ρ_p = σ = 1).

    Tensor form: P_ij = p(ν, T) δ_ij, Q_kii = −κ(ν, T) ∂T/∂x_k, Γ_ii = γ(ν, T).
    """

    name: ClassVar[str]

    def __init__(self, radial: RadialDistribution):
        self.radial = radial

    @property
    def packing_limit(self) -> float:
        return self.radial.packing_limit

    # ``free`` = 1 − ν/ν_m, passed when known exactly (see RadialDistribution.g0)
    @abstractmethod
    def pressure(self, nu, T, e, free=None):
        """p with P_ij = p δ_ij."""

    @abstractmethod
    def conductivity(self, nu, T, e, free=None):
        """κ with the flux of K_ii, Q_kii = −κ ∂T/∂x_k."""

    @abstractmethod
    def dissipation(self, nu, T, e, free=None):
        """Γ_ii (negative: the collisional loss of tr K)."""
