"""Closures for the full second moment (Chapter 2): anisotropic K̂ and its dense limit."""
from __future__ import annotations

from granmodel.closures import tensor
from granmodel.closures.base import SecondMomentClosure


class AnisotropicKhat(SecondMomentClosure):
    """Full second moment K = Tδ + K̂ with the flux coefficients α(ν, e), β(ν, e) of (2.35)–(2.36)."""

    name = "anisotropic"

    def alpha_beta(self, G, e):
        return tensor.alpha_coefficient(G, e), tensor.beta_coefficient(G, e)


class DenseLimit(SecondMomentClosure):
    """Dense limit of (2.34): transport third moment K_ijk neglected, α = β = 1."""

    name = "dense"

    def alpha_beta(self, G, e):
        return 1.0, 1.0
