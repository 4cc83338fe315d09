"""Closure plugin interfaces: constitutive relations P, Q, Γ (Chapter 2)."""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field

from granmodel.closures import tensor
from granmodel.closures.radial import RadialDistribution


class ClosureSpec(BaseModel):
    """Which closure, and its radial distribution (itself a plugin)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("isotropic", description="registered closure name (granmodel list)")
    radial_distribution: str = Field("lun_savage", description="registered radial distribution")
    packing_limit: float = Field(0.65, gt=0.0, lt=1.0, description="ν_m of the radial distribution")


class Closure(ABC):
    """A closure built on a radial distribution (itself a plugin)."""

    name: ClassVar[str]
    capabilities: ClassVar[frozenset] = frozenset()  # what models may rely on (Model.requires)
    default_model: ClassVar[str]  # the model a problem with this closure runs unless it names one

    def __init__(self, radial: RadialDistribution):
        self.radial = radial

    @property
    def packing_limit(self) -> float:
        """ν_m, the volume fraction at which the radial distribution diverges."""
        return self.radial.packing_limit


class IsotropicClosure(Closure):
    """Constitutive relations for an isotropic Maxwellian (K̂ = 0), dimensionless (ρ_p = σ = 1).

    Tensor form: P_ij = p(ν, T) δ_ij, Q_kii = −κ(ν, T) ∂T/∂x_k, Γ_ii = γ(ν, T).
    """

    capabilities = frozenset({"isotropic"})
    default_model = "isotropic"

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


class SecondMomentClosure(Closure):
    """Constitutive relations for the full second moment (Chapter 2), tensor valued.

    Subclasses choose α, β of the flux (2.34); everything else is the shared core
    ``granmodel.closures.tensor``.  Arguments are numpy arrays (or object arrays of
    CasADi scalars) in the conventions documented there.
    """

    capabilities = frozenset({"second_moment"})
    default_model = "anisotropic"

    @abstractmethod
    def alpha_beta(self, G, e):
        """(α, β) of the flux of second moment (2.34)."""

    def pressure_tensor(self, nu, T, Khat, D, e, free=None):
        """P_ij (2.30)."""
        return tensor.pressure_tensor(nu, self.radial.G(nu, free), T, Khat, D, e)

    def flux_of_second_moment(self, nu, T, gradT, gradKhat, e, free=None):
        """Q_ijk (2.34)."""
        G = self.radial.G(nu, free)
        a, b = self.alpha_beta(G, e)
        return tensor.flux_of_second_moment(nu, G, T, gradT, gradKhat, e, a, b)

    def source_of_second_moment(self, nu, T, Khat, L, e, free=None):
        """Γ_ij (2.37)–(2.38) with L_ij = ∂u_i/∂x_j."""
        return tensor.source_of_second_moment(nu, self.radial.G(nu, free), T, Khat, L, e)
