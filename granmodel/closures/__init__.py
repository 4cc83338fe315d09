"""Constitutive relations of Chapter 2: the tensor core (``tensor``), the closure plugin interfaces
(``base``), the built-in isotropic and second-moment closures (``isotropic``, ``anisotropic``), radial
distributions (``radial``) and the marginal velocity distributions (``velocity_distribution``)."""
