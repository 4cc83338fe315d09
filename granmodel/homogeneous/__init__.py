"""Homogeneous flows of Chapter 2: relaxation to equipartition (2.4) and simple shear (2.5)."""
