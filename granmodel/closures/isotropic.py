"""Isotropic nearly elastic closure of Jenkins & Richman (1985a), thesis Section 2.3.

Dimensionless with ρ_p = σ = 1 (P in ρ_p a², Q in ρ_p a³, Γ in ρ_p a³/σ).  The
relations are the isotropic parts of the tensor core (granmodel.closures.tensor)
with, as stated after (2.49), e = 1 everywhere except in the factor (1 − e) of the
dissipation, and no D_kk terms.  They reduce to the Chapter 5 forms:
(2.41) → (5.2), (2.47)–(2.48) → (5.6)–(5.7), (2.49) → (5.5); docs/reconstructions.md
carries the derivation.
"""
from __future__ import annotations

from granmodel.closures import tensor
from granmodel.closures.base import IsotropicClosure

ELASTIC = 1.0


class IsotropicJR85(IsotropicClosure):
    """P = 2(1+e)νGFT δ, Q_kii = −5μM ∂T/∂x_k, Γ_ii = −30(1−e)μT, at e = 1 but in (1−e)."""

    name = "isotropic"

    def F(self, nu, free=None):
        """F = 1 + 1/(4G): (2.31) at e = 1, (5.3)."""
        return tensor.F_coefficient(self.radial.G(nu, free), ELASTIC)

    def M(self, nu, free=None):
        """M = 1 + (9π/32)(1 + 5/(12G))²: (2.48) at e = 1, (5.7)."""
        return tensor.M_coefficient(self.radial.G(nu, free), ELASTIC)

    def pressure(self, nu, T, e, free=None):
        """(2.41)/(5.2): p = 4νGFT = νT(1 + 4G)."""
        return tensor.isotropic_pressure(nu, self.radial.G(nu, free), T, ELASTIC)

    def conductivity(self, nu, T, e, free=None):
        """(2.47): κ = 5μM = 8νGM T^{1/2}/√π (finite as ν → 0: νGM → 25/(144 g_0)·9π/32)."""
        return tensor.isotropic_conductivity(nu, self.radial.G(nu, free), T, ELASTIC)

    def dissipation(self, nu, T, e, free=None):
        """(2.49) without D_kk: Γ_ii = −30(1−e)μT = −48(1−e)νG T^{3/2}/√π."""
        return (1.0 - e) * tensor.dissipation_per_inelasticity(nu, self.radial.G(nu, free), T, ELASTIC)
