"""granmodel: kinetic-theory models of vibrated granular beds over bumpy boundaries.

The public API — the names users and plugins import, whatever the folders below are called:

    >>> from granmodel import Problem, solve, sweep
    >>> sol = solve(Problem.from_file("examples/fig5_1.yaml"))      # doctest: +SKIP
    >>> sol.summary["T_sqrt_base"], sol.evaluate("nu", [0.0, 2.0])   # doctest: +SKIP

``Problem`` (declarative inputs), ``solve`` / ``Simulation`` (the one pipeline), ``sweep`` /
``maximise`` / ``optimise`` (studies), ``Solution`` (results), ``registry`` (models, closures, boundaries, radial
distributions), ``Model`` (the base class of a model plugin), ``NewtonSolver`` (owned solver state),
``CompiledCache`` (the explicit cache of compiled discretisations).
"""
from granmodel import registry
from granmodel.discretisation.cache import CompiledCache
from granmodel.errors import (
    GranmodelError,
    InputError,
    ModelMismatchError,
    NoSteadyStateError,
    NotConvergedError,
    OutputError,
    UnknownPluginError,
)
from granmodel.models.base import Model
from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation, solve
from granmodel.solution import Solution
from granmodel.solvers.newton import NewtonSolver
from granmodel.studies.design import optimise
from granmodel.studies.sweep import grid_sweep, maximise, sweep
from granmodel.version import __version__

__all__ = ["CompiledCache", "GranmodelError", "InputError", "Model", "ModelMismatchError", "NewtonSolver",
           "NoSteadyStateError", "NotConvergedError", "OutputError", "Problem", "Simulation", "Solution",
           "UnknownPluginError", "grid_sweep", "maximise", "optimise", "registry", "solve", "sweep", "__version__"]
