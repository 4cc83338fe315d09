"""Isotropic nearly elastic closure of Jenkins & Richman (1985a), thesis Section 2.3.

Dimensionless with ρ_p = σ = 1 (P in ρ_p a², Q in ρ_p a³, Γ in ρ_p a³/σ).  As
stated after (2.49), e = 1 everywhere except in the factor (1 − e) of the
dissipation, and D_kk terms are dropped.  With those rules the relations of
Chapter 5 follow: (2.41) → (5.2), (2.47)–(2.48) → (5.6)–(5.7), (2.49) → (5.5);
docs/reconstructions.md carries the derivation.
"""
from __future__ import annotations

from math import pi, sqrt

from granmodel.closures.base import IsotropicClosure


class IsotropicJR85(IsotropicClosure):
    """P = 2(1+e)νGFT δ, Q_kii = −5μM ∂T/∂x_k, Γ_ii = −30(1−e)μT, at e = 1 but in (1−e)."""

    name = "isotropic"

    def F(self, nu, free=None):
        """F = 1 + 1/(2(1+e)G) at e = 1: (2.31) → (5.3)."""
        return 1.0 + 1.0 / (4.0 * self.radial.G(nu, free))

    def M(self, nu, free=None):
        """M of (2.48) at e = 1: 1 + (9π/32)(1 + 5/(12G))² (5.7)."""
        return 1.0 + 9.0 * pi / 32.0 * (1.0 + 5.0 / (12.0 * self.radial.G(nu, free))) ** 2

    def pressure(self, nu, T, e, free=None):
        """(2.41)/(5.2): p = 4νGFT = νT(1 + 4G)."""
        return nu * T * (1.0 + 4.0 * self.radial.G(nu, free))

    def conductivity(self, nu, T, e, free=None):
        """(2.47): κ = 5μM, written regular at ν → 0 (κ → (225√π/576) T^{1/2}/g_0)."""
        g0 = self.radial.g0(nu, free)
        nu2M = nu**2 + 9.0 * pi / 32.0 * (nu + 5.0 / (12.0 * g0)) ** 2  # ν²M
        return 8.0 * g0 * nu2M * T**0.5 / sqrt(pi)

    def dissipation(self, nu, T, e, free=None):
        """(2.49) without D_kk: Γ_ii = −30(1−e)μT = −48(1−e)νG T^{3/2}/√π."""
        return -48.0 * (1.0 - e) * nu * self.radial.G(nu, free) * T**1.5 / sqrt(pi)
