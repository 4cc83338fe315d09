"""Boundary geometry: bump lattices and their Voronoi cells (``lattice``) and the quadrature rules over
the accessible collision directions (``quadrature``)."""
