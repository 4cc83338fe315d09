"""Chapter 5: the isotropic, nearly elastic free-surface model (mass coordinate, exact free surface)."""
from granmodel.models.isotropic.model import IsotropicFreeSurface

__all__ = ["IsotropicFreeSurface"]
