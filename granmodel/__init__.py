"""granmodel: kinetic-theory models of vibrated granular beds over bumpy boundaries.

    >>> from granmodel import Problem, solve, sweep
    >>> sol = solve(Problem.from_file("examples/fig5_1.yaml"))      # doctest: +SKIP
"""
from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation, solve
from granmodel.sweep import sweep

__version__ = "0.1.0"
__all__ = ["Problem", "Simulation", "solve", "sweep", "__version__"]
