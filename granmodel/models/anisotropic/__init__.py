"""Chapters 4 and 6: the anisotropic (second-moment) free-surface model, ζ = −ln(1 − m/m_t)."""
from granmodel.models.anisotropic.model import AnisotropicFreeSurface

__all__ = ["AnisotropicFreeSurface"]
