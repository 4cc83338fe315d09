"""Example closure plugin: the Carnahan–Starling radial distribution g_0 = (1 − ν/2)/(1 − ν)³.

Registers ``carnahan_starling`` (granmodel.radial_distributions) and ``isotropic_cs``
(granmodel.closures), the isotropic JR85 closure that always uses it.  Carnahan–Starling
diverges only at ν = 1, so its packing limit is 1 whatever the config says: the solver
needs p → ∞ at the packing limit to find ν from P_nn.
"""
from __future__ import annotations

from granmodel.closures.isotropic import IsotropicJR85
from granmodel.closures.radial import RadialDistribution


class CarnahanStarling(RadialDistribution):
    """g_0 = (1 − ν/2)/(1 − ν)³ (Carnahan & Starling 1969)."""

    name = "carnahan_starling"

    def __init__(self, packing_limit: float = 1.0):
        super().__init__(1.0)  # where (1 − ν)^-3 diverges; a lower ν_m would cap p

    def g0(self, nu, free=None):
        return (1.0 - 0.5 * nu) / (1.0 - nu) ** 3


class IsotropicCarnahanStarling(IsotropicJR85):
    """Isotropic nearly elastic JR85 closure with the Carnahan–Starling g_0."""

    name = "isotropic_cs"

    def __init__(self, radial: RadialDistribution):
        super().__init__(CarnahanStarling())
