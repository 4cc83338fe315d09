"""Example model plugin: the isotropic nearly elastic bed with shear (``sheared_isotropic``).

granmodel's ``isotropic`` model (Chapter 5) has no shear stress and one uniform slip; this model
adds a height-dependent mean velocity u_t(z), u_τ(z) with the shear stress of the same closure
((2.43)–(2.46)), so that it solves inclined beds (Φ = ``bed.inclination_deg`` > 0).  It registers
under the entry-point group ``granmodel.models``; a config selects it with ``model: sheared_isotropic``.
See README.md for the derivation.
"""
from granmodel_sheared_bed.model import ShearedIsotropic

__all__ = ["ShearedIsotropic"]
