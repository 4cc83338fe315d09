"""What a model is: the declaration the one simulation pipeline (:mod:`granmodel.simulation`) solves.

A model is a semi-explicit DAE boundary-value problem on a 1-D coordinate plus everything the
pipeline needs to solve it and to report on it.  It declares, by name (never by position):

* ``states`` (differential fields), ``algebraics`` (algebraic fields at the collocation points) and
  ``end_algebraics`` (algebraic unknowns at the two ends), each a :class:`~granmodel.layout.NamedLayout`;
* ``parameters``: the layout of the numeric parameter vector of one compiled build;
* ``coordinate``: the independent variable and its domain;
* ``rhs``, ``algebraic`` and ``boundary_residual`` (named base and top blocks);
* ``summary_outputs`` and ``profile_outputs``: every reported quantity with its long name and its
  scale (granmodel is dimensionless: lengths in σ, velocities in (σg)^½, temperatures in σg);
* what it needs of a closure (``requires``: closure capabilities, see
  :attr:`granmodel.closures.base.Closure.capabilities`) and which problems it accepts;
* an initial guess (it may solve another model through the public API), a warm start from a
  previous solution, its degenerate limit (the compact unthermalised bed), flags, the error
  measure between two meshes and, optionally, a refinement of its domain.

Models register under the entry-point group ``granmodel.models``; ``Problem.model`` names one, or
the closure's ``default_model`` is used.  Nothing in the pipeline depends on which model it runs.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from granmodel import registry
from granmodel.boundaries.base import QuadratureOptions
from granmodel.errors import ModelMismatchError
from granmodel.layout import NamedLayout
from granmodel.parameters.types import json_key

# The hooks below receive the pipeline (a granmodel.simulation.Simulation, "sim"), read a
# granmodel.solution.Solution and return granmodel.solvers.newton.NewtonResult: named here, not imported
# (models never know the pipeline).


@dataclass(frozen=True)
class Coordinate:
    """The independent variable of a model's BVP."""

    name: str
    long_name: str
    domain: str


@dataclass(frozen=True)
class Output:
    """A reported quantity: key, long name, scale and symbol.

    ``scale`` is the unit of the dimensionless number, written in σ, g and ρ_p (e.g. "(σg)^½"; the
    grammar and the SI conversion are :mod:`granmodel.units`); ``symbol`` is its mathtext symbol
    for plot axes (e.g. r"$u_t$"; the key when empty).
    """

    name: str
    long_name: str
    scale: str = "1"
    symbol: str = ""


@dataclass(frozen=True)
class ProblemSetup:
    """The numbers of a :class:`~granmodel.parameters.problem.Problem` as every model sees them:
    the boundary plugin instance, its collision rule, β = B/(σg) and the tangential projector."""

    problem: object
    boundary: object
    rule: object
    beta: np.ndarray
    tangential_rank: int
    projector: np.ndarray

    @classmethod
    def from_problem(cls, problem) -> "ProblemSetup":
        """The setup of ``problem``: its boundary plugin instance, collision rule, β and tangential projector."""
        boundary = registry.boundaries[problem.boundary.kind](problem.boundary)
        rule = collision_rule(problem.boundary.kind, json_key(problem.boundary), json_key(problem.solver.quadrature))
        rank, projector = rule.tangential_rank()
        return cls(problem, boundary, rule, problem.beta(), rank, projector)

    @property
    def n_nodes(self) -> int:
        """Collision-rule nodes of the compiled problem (:func:`compiled_rule_size` of the rule's size)."""
        return compiled_rule_size(self.rule.size)

    @property
    def mass_holdup(self) -> float:
        """m_t, ``problem.bed.mass_holdup``."""
        return self.problem.bed.mass_holdup

    @property
    def restitution(self) -> float:
        """e, ``problem.particles.restitution``."""
        return self.problem.particles.restitution

    def energy_input_capacity(self) -> float:
        """Σ W k·β·k: zero iff no collision can receive energy from the vibration (F_ii ≡ 0)."""
        return float(np.dot(self.rule.moment_matrix().ravel(), self.beta.ravel()))  # β : Σ W k kᵀ


def compiled_rule_size(rule_size: int) -> int:
    """Node count of the compiled problem: the rule's size rounded up to a multiple of 64.

    Geometries whose rules fit the same size (e.g. every rectangular or every hexagonal cell at the
    same quadrature resolution) share one CasADi build; padding nodes have zero weight.
    """
    return 64 * -(-rule_size // 64)


_RULES: dict = {}


def collision_rule(kind: str, boundary_json: str, quadrature_json: str):
    """Collision rules depend only on the boundary geometry: cached (256 most recent) across sweeps."""
    key = (kind, boundary_json, quadrature_json)
    if key not in _RULES:
        cls = registry.boundaries[kind]
        boundary = cls(cls.Parameters.model_validate_json(boundary_json))
        if len(_RULES) >= 256:
            _RULES.pop(next(iter(_RULES)))
        _RULES[key] = boundary.collision_rule(QuadratureOptions.model_validate_json(quadrature_json))
    return _RULES[key]


class Model(ABC):
    """Base class of every free-surface model (see the module docstring for the contract)."""

    name: ClassVar[str]
    requires: ClassVar[frozenset] = frozenset()
    coordinate: ClassVar[Coordinate]
    states: ClassVar[NamedLayout]
    algebraics: ClassVar[NamedLayout]
    end_algebraics: ClassVar[NamedLayout] = NamedLayout([])
    summary_outputs: ClassVar[tuple] = ()
    profile_outputs: ClassVar[tuple] = ()
    fast_method: ClassVar[str] = "casadi"  # warm-start Newton: CasADi 'fast_newton' or the LU 'chord'
    # chord Newton: factor at the start instead of reusing the given factors when those would need more than
    # this many steps (from the start's residual and their last contraction); None: always reuse first.  Worth
    # it where a Jacobian and its factors cost a few steps (solvers.newton.chord_newton, docs/solver.md)
    chord_refresh_steps: ClassVar[float | None] = None
    # the ends' rows (boundary_residual) built as an MX graph, in which the wall's quadrature sums over its nodes
    # are whole-vector operations, instead of a scalar SX graph; the MX build is compiled where its C is small
    # (docs/solver.md, native code).  Residual alone / residual and Jacobian, 384 nodes: isotropic SX VM 76 /
    # 155 us, MX VM 18 / 28, MX native 12 / 18; anisotropic SX VM 105 / 187, MX VM 34 / 204, MX native 16 / (C too
    # large: the VM's 204)
    vectorised_ends: ClassVar[bool] = False

    def __init__(self, closure, boundary_cls, n_nodes: int, structure: tuple = ()):
        self.closure, self.boundary_cls, self.n_nodes = closure, boundary_cls, n_nodes
        self.structure = dict(structure)

    # --- declaration -------------------------------------------------------------------------
    @classmethod
    def check_problem(cls, problem, closure_cls) -> None:
        """Raise :class:`ModelMismatchError` if this model cannot solve ``problem``."""
        missing = cls.requires - frozenset(getattr(closure_cls, "capabilities", ()))
        if missing:
            raise ModelMismatchError(
                f"model '{cls.name}' needs a closure with {sorted(missing)}; closure '{problem.closure.name}' "
                f"provides {sorted(getattr(closure_cls, 'capabilities', ()))}")

    @classmethod
    def structure_of(cls, problem) -> tuple:
        """Hashable build options beyond mesh and rule size (e.g. a truncation depth): part of the cache key."""
        return ()

    @property
    @abstractmethod
    def parameters(self) -> NamedLayout:
        """Layout of the numeric parameter vector of this build."""

    @abstractmethod
    def mesh(self, n_intervals: int, grading: float) -> np.ndarray:
        """Mesh nodes of the coordinate for ``n_intervals`` intervals."""

    @abstractmethod
    def rhs(self, x, y, a, p):
        """dy/dx at one collocation point (CasADi; ``x`` is an SX scalar: the discretisation builds one
        interval's equations for all intervals, the position an input)."""

    @abstractmethod
    def algebraic(self, x, y, a, p):
        """Algebraic residual at one point (CasADi)."""

    @abstractmethod
    def boundary_residual(self, y0, y1, p, a0=None, a1=None) -> tuple[dict, dict]:
        """Named residual blocks at the base and at the top (CasADi)."""

    @abstractmethod
    def parameter_values(self, setup: ProblemSetup) -> np.ndarray:
        """The parameter vector of ``setup`` (:attr:`parameters` layout)."""

    @abstractmethod
    def outputs(self, compiled, X, p, setup: ProblemSetup):
        """The :class:`~granmodel.models.outputs.Outputs` of a discrete solution."""

    @abstractmethod
    def initial_guess(self, sim, mass_holdup: float | None = None) -> np.ndarray:
        """Cold-start unknowns (for the bed of ``mass_holdup`` if given, for continuation).  Raises
        :class:`~granmodel.errors.NotConvergedError` if no guess can be built (e.g. the solve it starts
        from did not converge): the pipeline then tries the fallback, and else reports not converged."""

    @abstractmethod
    def warm_state(self, sim, solution):
        """Unknowns on ``sim``'s discretisation from a previous solution of this model on another mesh
        (the pipeline reuses the unknowns as they are on the same mesh), or None if it cannot be used."""

    # --- optional hooks (defaults suit a horizontal bed) -----------------------------------------
    def degenerate(self, setup: ProblemSetup) -> str | None:
        """Why the bed is compact and unthermalised (no energy input), or None."""
        if setup.energy_input_capacity() <= 1e-14 * (1.0 + setup.beta.trace()):
            return ("no energy input: the vibration has no component along any collision normal of this "
                    "boundary (F_ii = 0)")
        return None

    def compact_profiles(self, setup: ProblemSetup, z: np.ndarray) -> tuple[dict, dict]:
        """(extra summary keys, extra profiles) of the compact bed beyond the common ones."""
        return {}, {}

    def cold_start(self, sim):
        """A model-specific cold solve, or None for: initial guess, damped Newton."""
        return None

    def fallback(self, sim):
        """What to try when the direct cold solve fails (None: nothing): continuation in m_t from a shallow bed."""
        return sim.mass_continuation()

    def flags(self, out, setup: ProblemSetup) -> list:
        """Model-specific flags (strings) of a solution evaluated by ``out``; none by default."""
        return []

    def boundary_diagnostics(self, out, setup: ProblemSetup) -> dict:
        """Boundary-condition residuals that are not rows of the system (e.g. a slip solved in closed form)."""
        return {}

    @abstractmethod
    def discretisation_error(self, summary: dict, other: dict, setup: ProblemSetup) -> float:
        """Max relative change of the summary between this mesh and the half mesh."""

    def refine_domain(self, solution):
        """(Problem with a larger domain, why) if ``solution`` shows the domain was too small, else None."""
        return None

    def compiled_summary(self, compiled):
        """A fast evaluation of the summary on ``compiled``'s mesh: a callable ``(X, p, fallback) -> dict``
        giving the same keys and values as ``outputs(compiled, X, p, setup).summary()`` (``fallback()``: that
        summary, for the callable to return where its own evaluation cannot vouch for a value), or None.
        Default None: the pipeline uses the evaluator's summary."""
        return None

    def symbolic_summary(self, compiled, X, p, outputs, names) -> dict:
        """Summary keys ``names`` as CasADi SX expressions of the unknowns X and the parameters p of
        ``compiled`` (for exact sensitivities and optimal design, :mod:`granmodel.sensitivity`); ``outputs``
        is the numeric evaluator at the solved point (to locate coordinates found by a search, which the
        expressions linearise there: docs/design.md).  Raise KeyError for a key without a symbolic form.
        Default: none (sensitivities and ``optimise`` then refuse this model's outputs by name)."""
        raise KeyError(f"the {self.name} model declares no symbolic summary outputs (Model.symbolic_summary)")
