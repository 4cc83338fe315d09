"""Nonlinear solvers: Newton with the exact sparse Jacobian and owned factorisations (``newton``) and
natural-parameter continuation (``continuation``)."""
