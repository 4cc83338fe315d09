"""Radial distribution at contact, g_0(ν), and G = ν g_0 (Section 2.2), as plugins.

Registered in the ``granmodel.radial_distributions`` entry-point group.  Each
works on floats, numpy arrays and CasADi symbols (derivatives come from CasADi).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import casadi as ca


class RadialDistribution(ABC):
    """g_0(ν) with the packing limit ν_m at which it diverges.

    The free-surface solver inverts p(ν, T) = P_nn for ν ∈ (0, ν_m), which needs
    p → ∞ as ν → ν_m: ν_m must be where g_0 diverges.
    """

    name: ClassVar[str]

    def __init__(self, packing_limit: float = 0.65):
        if not 0.0 < packing_limit <= 1.0:
            raise ValueError(f"packing_limit must lie in (0, 1], got {packing_limit}")
        self.packing_limit = packing_limit

    @abstractmethod
    def g0(self, nu, free=None):
        """Radial distribution function at contact.

        ``free`` = 1 − ν/ν_m when the caller knows it exactly (near random close packing
        it cannot be recovered from ν in floating point); implementations may ignore it.
        """

    def G(self, nu, free=None):
        """G(ν) = ν g_0(ν)."""
        return nu * self.g0(nu, free)


class LunSavage(RadialDistribution):
    """g_0 = (1 − ν/ν_m)^(−5ν_m/2), so G = ν/(1 − ν/ν_m)^(5ν_m/2): the thesis's choice (Ch 5, 6)."""

    name = "lun_savage"

    def g0(self, nu, free=None):
        if free is None:
            free = 1.0 - nu / self.packing_limit
        exponent = -2.5 * self.packing_limit
        if isinstance(free, (ca.SX, ca.MX)):
            # the same power as exp(c log(1 − ν/ν_m)): its derivative reuses the exp and the log, where CasADi
            # differentiates a power into a second power (two pow calls per point, each ~2x an exp)
            return ca.exp(exponent * ca.log(free))
        return free ** exponent
