"""Independent oracles for solved beds, written from the thesis with numpy/scipy only.

Nothing here imports granmodel: the constitutive relations, the radial distribution, the
vibration tensor, the collision-direction quadrature and the boundary-value solver are
re-derived from the thesis (and the corrections documented in docs/reconstructions.md), so
that a test comparing granmodel against these modules checks the physics, not a shared helper.

* :mod:`tests.oracle.common` — radial distribution, vibration tensor β (4.52)–(4.55), (5.8),
  and the accessible collision directions of a flat wall or a bumpy array (Sections 3.1–3.3).
* :mod:`tests.oracle.isotropic` — the Chapter 5 free-surface problem, solved with
  ``scipy.integrate.solve_bvp`` in the mass coordinate.
* :mod:`tests.oracle.floor_balance` — the anisotropic floor balance (3.1), (3.2) evaluated
  from its tensor form with the rates (3.26)–(3.37).
"""
