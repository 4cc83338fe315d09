"""Discretisation of a model's BVP: meshes and Gauss–Legendre collocation (built once in CasADi), and the cache of builds."""
