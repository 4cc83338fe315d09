"""Exact sensitivities of summary outputs to numeric inputs, by the implicit-function theorem.

For the converged collocation system R(X; p) = 0 of a solution (its own mesh, degree and truncation),
an output O(X, p) and an input v with parameter vector p(v),

    dX/dv = −J_X⁻¹ J_p dp/dv,        dO/dv = O_X dX/dv + O_p dp/dv,

with J_X = ∂R/∂X the exact sparse Jacobian (factored once, SuperLU, reused for every input), J_p dp/dv
by forward automatic differentiation of the residual, and O the model's symbolic summary
(:meth:`granmodel.models.base.Model.symbolic_summary`).  Derivation and limits: docs/design.md.

The input → parameter map (:class:`ParameterMap`) goes through the model's own parameter vector
(``model.parameter_values(setup)``), so no model-specific code is needed here:

* ``vibration.*`` (statistical kind: energy, theta_deg, phi_deg, phase_nt_deg, phase_ntau_deg) enter
  only through β = B/(σg) (4.53)–(4.55), (5.8), written here in CasADi (exact); ∂p/∂β is the slope of
  the model's parameter vector along each β component, which is affine for every built-in model (checked:
  a map that is not affine is refused with a clear error);
* inputs whose parameter vector is affine in them (bed.mass_holdup, particles.restitution,
  boundary.restitution, and tied paths such as 'particles.restitution,boundary.restitution'): the exact
  slope (checked affine as above);
* every other numeric path, in particular the geometry of the floor (boundary.spacing_t, spacing_alpha,
  angle_deg, size_ratio), whose collision rule (nodes and weights) is built numerically by
  :mod:`granmodel.geometry.quadrature`: a central finite difference **on that part only**, of R(X0, p(v))
  and O(X0, p(v)) at the solved X0 (step :data:`GEOMETRY_STEP` (1 + |v|); truncation O(step²) ≈ 1e-12
  relative).  It is taken on R and O, not on p, because the rule's nodes are not a continuous function of
  the geometry (their order and the cell's shape change at symmetric arrays) while the sums over them are;
  the solve dX/dv = −J_X⁻¹ ∂R/∂v is still exact.  Where the rule's node count changes within the step
  the derivative is refused (InputError).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse.linalg as spla
from pydantic import ValidationError

from granmodel.discretisation.meshes import same_mesh
from granmodel.errors import InputError
from granmodel.layout import SYMMETRIC_PAIRS
from granmodel.models.base import ProblemSetup

GEOMETRY_STEP = 1e-6  # relative step of the central difference of the rule-dependent parameters
AFFINE_STEP = 1e-3  # step of the affinity check and slope of affine inputs (exact for an affine map)
STATISTICAL_FIELDS = ("energy", "theta_deg", "phi_deg", "phase_nt_deg", "phase_ntau_deg")
AGREEMENT = 1e-8  # the symbolic summary must reproduce the evaluator's summary to this (relative, floor 1e-12)


def _cosd(x):
    return ca.cos(x * (np.pi / 180.0))


def _sind(x):
    return ca.sin(x * (np.pi / 180.0))


def statistical_beta(values: dict) -> ca.SX:
    """β (3×3, (t, τ, n)) of a statistical vibration from its fields (floats or CasADi): (4.53)–(4.55), (5.8),
    V = √(3E)(sin θ cos φ, sin θ sin φ, cos θ), β_ij = V_i V_j cos ξ_ij, ξ_tτ = ξ_nτ − ξ_nt
    (:meth:`granmodel.parameters.vibration.StatisticalVibration.beta`)."""
    E, th, ph = values["energy"], values["theta_deg"], values["phi_deg"]
    xnt, xnta = values["phase_nt_deg"], values["phase_ntau_deg"]
    v = ca.sqrt(3.0 * E) * ca.vertcat(_sind(th) * _cosd(ph), _sind(th) * _sind(ph), _cosd(th))
    c = [[1.0, _cosd(xnta - xnt), _cosd(xnt)], [_cosd(xnta - xnt), 1.0, _cosd(xnta)], [_cosd(xnt), _cosd(xnta), 1.0]]
    return ca.vertcat(*[ca.horzcat(*[v[i] * v[j] * c[i][j] for j in range(3)]) for i in range(3)])


def replace_all(problem, values: dict):
    """``problem`` with every {path: value} of ``values`` set (comma-separated paths tied, as in
    :meth:`granmodel.parameters.problem.Problem.replace`) and validated once: the geometry's validators check
    one field against another (e.g. the no-touch condition of a spacing against the size ratio), so setting
    the fields one at a time could reject a valid combination on the way."""
    if len(values) <= 1:
        out = problem
        for path, value in values.items():
            out = out.replace(path, float(value))
        return out
    data = problem.model_dump(by_alias=True)
    for path, value in values.items():
        for one in path.split(","):
            node, keys = data, one.strip().split(".")
            for key in keys[:-1]:
                node = node.get(key) if isinstance(node, dict) else None
            if not isinstance(node, dict) or keys[-1] not in node:
                problem.replace(one.strip(), float(value))  # raises the UnknownFieldError naming the nearest path
            node[keys[-1]] = float(value)
    return type(problem).model_validate(data)


def _get(problem, path: str) -> float:
    node = problem
    for key in path.split(",")[0].strip().split("."):
        node = getattr(node, key)
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise InputError(f"'{path}' is not a numeric input (value {node!r})")
    return float(node)


@dataclass
class _Group:
    kind: str  # "beta", "affine" or "difference"
    paths: list
    slope: np.ndarray | None = None  # affine: dp/dv (np, k)


class ParameterMap:
    """The map from numeric input paths of ``problem`` to the parameter vector of ``model``'s build.

    ``jacobian()`` is dp/dv at the problem's values (np × len(paths)); ``expression(v)`` p(v) as a CasADi
    expression of the CasADi vector v (for :func:`granmodel.studies.design.optimise`); ``numeric(v)`` the
    model's own parameter vector of the problem with the values v set (the reference the others are
    checked against).  ``methods`` says per path how it is differentiated ("exact (β)", "exact (affine)",
    "central difference of the collision rule")."""

    def __init__(self, problem, model, paths):
        self.problem, self.model, self.paths = problem, model, [str(p) for p in paths]
        if len(set(self.paths)) != len(self.paths):
            raise InputError(f"inputs repeated: {self.paths}")
        self.values0 = np.array([_get(problem, p) for p in self.paths])
        self.setup0 = ProblemSetup.from_problem(problem)
        self.p0 = np.asarray(model.parameter_values(self.setup0), float).ravel()
        self.methods, self.groups, self.difference_notes = {}, [], {}
        statistical = getattr(problem.vibration, "kind", "") == "statistical"
        beta_paths = [p for p in self.paths if statistical and p.startswith("vibration.")
                      and p.split(".", 1)[1] in STATISTICAL_FIELDS]
        if beta_paths:
            self.groups.append(_Group("beta", beta_paths))
            self._beta_slope = self._beta_jacobian()
            for p in beta_paths:
                self.methods[p] = "exact (through β, (4.53)–(4.55), (5.8))"
        for p in self.paths:
            if p in beta_paths:
                continue
            slope = self._affine_slope(p)
            if slope is not None:
                self.groups.append(_Group("affine", [p], slope[:, None]))
                self.methods[p] = "exact (the parameter vector is affine in it)"
            else:
                self.groups.append(_Group("difference", [p]))
                self.methods[p] = (f"central difference (relative step {GEOMETRY_STEP:g}) of the residual and outputs "
                                   "along the collision rule it changes; exact elsewhere")

    # --- numeric parameter vectors ------------------------------------------------------------------
    def problem_with(self, values: dict):
        """The problem with ``values`` ({path: value}) set together and validated once (:func:`replace_all`)."""
        return replace_all(self.problem, values)

    def _p_of(self, values: dict) -> np.ndarray:
        setup = ProblemSetup.from_problem(self.problem_with(values))
        try:
            p = np.asarray(self.model.parameter_values(setup), float).ravel()
        except ValueError as exc:  # e.g. a rule with more nodes than this build holds
            raise InputError(f"{values}: the collision rule changes structure here and no longer fits this build "
                             f"({exc})") from exc
        if p.shape != self.p0.shape:
            raise InputError(f"{values}: the parameter vector changes size ({p.size} vs {self.p0.size}): the "
                             "collision rule no longer fits this build")
        return p

    def numeric(self, v) -> np.ndarray:
        """The model's parameter vector with the inputs set to v."""
        return self._p_of(dict(zip(self.paths, np.ravel(v))))

    def admissible_steps(self, path: str, value: float, h: float):
        """(v − h, v + h) if both are valid inputs, else a one-sided pair inside the admissible range."""
        why = []

        def ok(x):
            try:
                self.problem_with({path: x})
                return True
            except (ValidationError, ValueError, InputError) as exc:
                why.append(str(exc).splitlines()[-1] if str(exc) else type(exc).__name__)
                return False
        for lo, hi in ((value - h, value + h), (value, value + 2 * h), (value - 2 * h, value)):
            if ok(lo) and ok(hi) and ok(0.5 * (lo + hi)):
                return lo, hi
        raise InputError(f"'{path}' = {value:g}: no admissible neighbourhood of width {h:g} to differentiate in "
                         f"({why[0] if why else ''})")

    def _affine_slope(self, path: str):
        """dp/dv if p is affine in v (second difference at round-off), else None."""
        v0 = _get(self.problem, path)
        h = AFFINE_STEP * (1.0 + abs(v0))
        lo, hi = self.admissible_steps(path, v0, h)
        mid = 0.5 * (lo + hi)
        p_lo, p_mid, p_hi = (self._p_of({path: x}) for x in (lo, mid, hi))
        scale = 1e-12 * (1.0 + np.abs(p_mid))
        if np.all(np.abs(p_hi - 2.0 * p_mid + p_lo) <= scale):
            return (p_hi - p_lo) / (hi - lo)
        return None

    def _beta_jacobian(self) -> np.ndarray:
        """∂p/∂β (np × 6, SYMMETRIC_PAIRS order), checked affine."""
        beta0 = np.asarray(self.setup0.beta, float)
        h = AFFINE_STEP * (1.0 + np.abs(beta0).max())
        cols = []
        for i, j in SYMMETRIC_PAIRS:
            E = np.zeros((3, 3))
            E[i, j] = E[j, i] = 1.0
            p = [np.asarray(self.model.parameter_values(dataclasses.replace(self.setup0, beta=beta0 + s * h * E)),
                            float).ravel() for s in (-1.0, 0.0, 1.0)]
            if not np.all(np.abs(p[2] - 2.0 * p[1] + p[0]) <= 1e-12 * (1.0 + np.abs(p[1]))):
                raise InputError(f"the {self.model.name} model's parameter vector is not affine in β: vibration "
                                 "inputs cannot be mapped exactly")
            cols.append((p[2] - p[0]) / (2.0 * h))
        return np.column_stack(cols)

    def _vibration_values(self, v):
        vib = self.problem.vibration
        values = {f: getattr(vib, f) for f in STATISTICAL_FIELDS}
        for path, x in zip(self.paths, v):
            if path.startswith("vibration.") and path.split(".", 1)[1] in values:
                values[path.split(".", 1)[1]] = x
        return values

    # --- derivatives -------------------------------------------------------------------------------
    def jacobian(self) -> np.ndarray:
        """dp/dv at the problem's values (np × len(paths))."""
        J = np.zeros((self.p0.size, len(self.paths)))
        for g in self.groups:
            for path in g.paths:
                k = self.paths.index(path)
                if g.kind == "beta":
                    x = ca.SX.sym("x")
                    v = [ca.DM(val) for val in self.values0]
                    v[k] = x
                    B = statistical_beta(self._vibration_values(v))
                    dB = ca.Function("dB", [x], [ca.jacobian(ca.vertcat(*[B[i, j] for i, j in SYMMETRIC_PAIRS]),
                                                             x)])(self.values0[k])
                    J[:, k] = self._beta_slope @ np.asarray(dB).ravel()
                elif g.kind == "affine":
                    J[:, k] = g.slope[:, 0]
                # "difference" inputs: a column of zeros here; their effect is differenced on R and O
                # (sums over the rule's nodes, invariant to the order of the nodes): difference_pair
        return J

    def difference_pair(self, path: str, one_sided: bool = False):
        """(lo, hi, p(lo), p(hi)) of a central difference in a rule-dependent input; InputError if the collision
        rule changes structure (node count) in between (a symmetric array, where the cell's shape changes).
        ``one_sided``: there, a one-sided pair (v, v + h) or (v − h, v) on the side where the rule keeps the
        node count of v (a first-order difference, said in :attr:`difference_notes`) if there is one.  A pair
        not centred at v (one-sided, or next to the edge of the admissible inputs, :meth:`admissible_steps`)
        is recorded in :attr:`difference_notes`."""
        v0 = _get(self.problem, path)
        h = GEOMETRY_STEP * (1.0 + abs(v0))
        lo, hi = self.admissible_steps(path, v0, h)

        def size(x):
            return ProblemSetup.from_problem(self.problem_with({path: x})).rule.size
        n0 = size(v0)
        sizes = {size(x) for x in (lo, hi)} | {n0}
        if len(sizes) > 1:
            why = (f"'{path}' = {v0:g}: the collision rule changes structure here ({sorted(sizes)} nodes "
                   f"within ±{GEOMETRY_STEP:g})")
            if not one_sided:
                raise InputError(f"{why}: the outputs are not differentiable in it at this point")
            for a, b in ((v0, v0 + h), (v0 - h, v0)):
                try:
                    if size(a) == n0 and size(b) == n0:
                        lo, hi = a, b
                        break
                except (ValidationError, ValueError, InputError):
                    continue
            else:
                raise InputError(f"{why} on both sides: no one-sided difference keeps the rule of this point")
            self.difference_notes[path] = f"{why}: one-sided difference on [{lo:.9g}, {hi:.9g}] (first order)"
        elif abs(0.5 * (lo + hi) - v0) > 1e-3 * h:
            self.difference_notes[path] = (f"'{path}' = {v0:g} at the edge of the admissible inputs: difference "
                                           f"on [{lo:.9g}, {hi:.9g}], centred {0.5 * (lo + hi) - v0:+.1e} off v")
        return lo, hi, self._p_of({path: lo}), self._p_of({path: hi})

    @property
    def exact(self) -> bool:
        """True if no input needs the finite difference of the collision rule."""
        return all(g.kind != "difference" for g in self.groups)

    def expression(self, v):
        """p(v) as a CasADi expression of the vector v (len(paths)): p0 plus each group's change, exact for
        β and affine inputs (InputError for a rule-dependent input).  Valid for parameter vectors that are a sum of per-group blocks (each input lands
        in its own named blocks: every built-in model): :meth:`check_expression` verifies it at a point."""
        p = ca.DM(self.p0)
        for g in self.groups:
            idx = [self.paths.index(q) for q in g.paths]
            if g.kind == "beta":
                vals = self._vibration_values([v[i] if i in idx else ca.DM(self.values0[i])
                                               for i in range(len(self.paths))])
                B = statistical_beta(vals)
                b = ca.vertcat(*[B[i, j] for i, j in SYMMETRIC_PAIRS])
                b0 = np.array([self.setup0.beta[i, j] for i, j in SYMMETRIC_PAIRS])
                p = p + ca.mtimes(ca.DM(self._beta_slope), b - b0)
            elif g.kind == "affine":
                p = p + ca.DM(g.slope[:, 0]) * (v[idx[0]] - self.values0[idx[0]])
            else:
                raise InputError(f"'{g.paths[0]}' changes the collision rule, whose nodes are not a smooth function "
                                 "of the geometry (docs/design.md): it has sensitivities (Solution.sensitivity) but "
                                 "cannot be a design variable of optimise's one NLP (its reduced method takes the geometry)")
        return p

    def check_expression(self, v) -> float:
        """max |expression(v) − numeric(v)| / (1 + |p|) at the values v (the separability check)."""
        x = ca.SX.sym("v", len(self.paths))
        f = ca.Function("p_of_v", [x], [self.expression(x)])
        a = np.asarray(f(np.asarray(v, float))).ravel()
        b = self.numeric(v)
        return float(np.max(np.abs(a - b) / (1.0 + np.abs(b))))


# --- sensitivities of a solution ---------------------------------------------------------------------
@dataclass
class Sensitivity:
    """d(output)/d(input) of a solution: ``matrix[i, j]`` = d outputs[i] / d inputs[j] (per unit of the input
    as given, e.g. per degree); ``values`` the outputs at the solution; ``methods`` per input how its
    parameter map was differentiated; ``residual`` the Newton residual of the system it linearises."""

    outputs: list
    inputs: list
    matrix: np.ndarray
    values: dict
    methods: dict
    residual: float
    notes: list = field(default_factory=list)

    def __getitem__(self, key):
        out, inp = key
        return float(self.matrix[self.outputs.index(out), self.inputs.index(inp)])

    def as_dict(self) -> dict:
        """{output: {input: derivative}}."""
        return {o: {i: float(self.matrix[a, b]) for b, i in enumerate(self.inputs)} for a, o in enumerate(self.outputs)}


def _as_list(x) -> list:
    return [x] if isinstance(x, str) else list(x)


class Build:
    """A problem's model, compiled collocation problem (from the shared cache), setup and parameter vector: what
    :class:`granmodel.simulation.Simulation` builds, without the pipeline (which imports the Solution)."""

    def __init__(self, problem, cache=None):
        from granmodel import registry
        from granmodel.discretisation.cache import default_cache

        self.problem = problem
        self.model_cls = registry.models[registry.model_name(problem)]
        self.setup = ProblemSetup.from_problem(problem)
        self.model, self.compiled = (default_cache if cache is None else cache).get(self.model_cls, problem,
                                                                                    self.setup.n_nodes)
        self.p = ca.DM(self.model.parameter_values(self.setup))


class Linearisation:
    """The solved collocation system of a solution with its symbolic outputs: shared by :func:`sensitivity`
    and the finite-difference reference :func:`finite_difference`."""

    def __init__(self, solution, outputs, inputs):
        if not solution.converged or solution.discrete is None:
            raise InputError(f"sensitivities need a converged, thermalised solution (status {solution.status})")
        self.solution, self.outputs, self.inputs = solution, _as_list(outputs), _as_list(inputs)
        self.sim = sim = Build(solution.problem)
        d = solution.discrete
        if d.model != sim.model_cls.name or len(d.unknowns) != sim.compiled.n_unknowns \
                or not same_mesh(d.mesh, sim.compiled.mesh):
            raise InputError("the solution's discretisation is not its problem's build (a solution rebuilt from a file "
                             "holds no discrete state: solve it again)")
        self.X0, self.p0 = np.asarray(d.unknowns, float), np.asarray(sim.p, float).ravel()
        self.pmap = ParameterMap(solution.problem, sim.model, self.inputs)
        self.evaluator = sim.model.outputs(sim.compiled, self.X0, sim.p, sim.setup)
        self.output_function = symbolic_outputs(sim.model, sim.compiled, self.evaluator, self.outputs)
        values = np.asarray(self.output_function(self.X0, self.p0)).ravel()
        for name, value in zip(self.outputs, values):
            ref = float(solution.summary[name])
            if not abs(value - ref) <= AGREEMENT * max(abs(ref), 1e-12 / AGREEMENT):
                raise InputError(f"'{name}' is not differentiable at this solution: its symbolic form gives {value:.12g}, "
                                 f"the summary {ref:.12g} (e.g. the direction of a slip below round-off)")
        self.values = dict(zip(self.outputs, values.tolist()))

    def summary_at(self, X, values) -> dict:
        """The evaluator's summary (numeric, the model's own) of unknowns X for the problem with the inputs set
        to ``values`` (its parameter vector and setup: evaluators read m_t, e from the setup)."""
        sim = self.sim
        setup = ProblemSetup.from_problem(self.pmap.problem_with(dict(zip(self.inputs, np.ravel(values)))))
        p = ca.DM(self.pmap.numeric(values))
        return sim.model.outputs(sim.compiled, X, p, setup).summary()


def symbolic_outputs(model, compiled, evaluator, names) -> ca.Function:
    """(X, p) ↦ the summary keys ``names`` (CasADi Function of the model's symbolic summary)."""
    X = ca.SX.sym("X", compiled.n_unknowns)
    p = ca.SX.sym("p", model.parameters.size)
    declared = [o.name for o in model.summary_outputs]
    unknown = [n for n in names if n not in declared]
    if unknown:
        raise InputError(f"{unknown}: not summary outputs of the {model.name} model; declared: {', '.join(declared)}")
    def owner(attr):
        return next(c for c in type(model).__mro__ if attr in vars(c))

    if owner("symbolic_summary") is not owner("outputs"):  # an inherited mirror of another evaluator
        raise InputError(f"the {model.name} model evaluates its outputs itself ({owner('outputs').__name__}.outputs) "
                         f"but inherits symbolic_summary from {owner('symbolic_summary').__name__}: it must declare "
                         "its own (Model.symbolic_summary) before its outputs can be differentiated")
    try:
        exprs = model.symbolic_summary(compiled, X, p, evaluator, list(names))
    except KeyError as exc:
        raise InputError(f"no exact derivative of {list(names)} in the {model.name} model: "
                         f"{exc.args[0] if exc.args else exc}") from exc
    return ca.Function("outputs", [X, p], [ca.vertcat(*[exprs[n] for n in names])])


def sensitivity(solution, outputs, inputs, one_sided: bool = False) -> Sensitivity:
    """d(summary ``outputs``)/d(numeric ``inputs``) of ``solution`` by the implicit-function theorem (module
    docstring); ``outputs``, ``inputs``: a key/path or lists of them.  ``one_sided``: where the collision
    rule changes its node count within the central step of a geometry input, difference on the side that
    keeps it (first order; said in ``notes`` and ``methods``) instead of refusing (the default)."""
    lin = Linearisation(solution, outputs, inputs)
    sim, X0, p0 = lin.sim, lin.X0, lin.p0
    r, J = sim.compiled.residual_and_jacobian(X0, ca.DM(p0))
    dp = lin.pmap.jacobian()
    Xm, pm, V = ca.MX.sym("X", len(X0)), ca.MX.sym("p", len(p0)), ca.MX.sym("V", len(p0), dp.shape[1])
    R = sim.compiled.residual(Xm, pm)
    Rp = np.asarray(ca.Function("jp", [Xm, pm, V], [ca.jtimes(R, pm, V)])(X0, p0, dp))
    Op_direct = np.zeros((len(lin.outputs), dp.shape[1]))
    for g in lin.pmap.groups:
        if g.kind == "difference":  # R and O differenced along the rule (docs/design.md)
            k = lin.inputs.index(g.paths[0])
            lo, hi, p_lo, p_hi = lin.pmap.difference_pair(g.paths[0], one_sided=one_sided)
            Rp[:, k] = (np.asarray(sim.compiled.residual(X0, p_hi)).ravel()
                        - np.asarray(sim.compiled.residual(X0, p_lo)).ravel()) / (hi - lo)
            Op_direct[:, k] = (np.asarray(lin.output_function(X0, p_hi)).ravel()
                               - np.asarray(lin.output_function(X0, p_lo)).ravel()) / (hi - lo)
    lu = spla.splu(J.tocsc())
    dX = -lu.solve(Rp)
    Xs, ps = ca.SX.sym("X", len(X0)), ca.SX.sym("p", len(p0))
    O = lin.output_function(Xs, ps)
    grads = ca.Function("grads", [Xs, ps], [ca.jacobian(O, Xs), ca.jacobian(O, ps)])
    OX, Op = (np.asarray(ca.DM(g)) for g in grads(X0, p0))
    matrix = OX @ dX + Op @ dp + Op_direct
    notes = [f"{k}: {v}" for k, v in lin.pmap.methods.items()] + list(lin.pmap.difference_notes.values())
    methods = {k: v + (f" ({lin.pmap.difference_notes[k]})" if k in lin.pmap.difference_notes else "")
               for k, v in lin.pmap.methods.items()}
    return Sensitivity(lin.outputs, lin.inputs, matrix, lin.values, methods,
                       float(np.max(np.abs(r))), notes)


def finite_difference(solution, output, path: str, step: float, tolerance: float | None = None):
    """Central difference of summary ``output`` in input ``path`` on the solution's own discretisation, Richardson
    extrapolated from the steps ``step`` and ``step``/2 (truncation error O(step⁴)): the system re-solved by Newton from the solution at the parameter vectors of v ± step (the model's own
    ``parameter_values``, no shortcut), the output from the model's numeric evaluator.  The reference the
    exact sensitivities are tested against (tests/test_sensitivity.py).  ``output``: a key (a float is
    returned) or a list of keys (an array)."""
    from granmodel.solvers.newton import NewtonSolver

    names = _as_list(output)
    lin = Linearisation(solution, names, [path])
    v0 = lin.pmap.values0[0]
    lo, hi = lin.pmap.admissible_steps(path, v0, step)
    if lo == v0 or hi == v0:
        raise InputError(f"'{path}' = {v0:g}: v ± {step:g} is not admissible; no central difference")
    opts = solution.problem.solver
    solver = NewtonSolver(opts.tolerance if tolerance is None else tolerance, opts.max_iterations)

    def central(h):
        vals = []
        for v in (v0 - h, v0 + h):
            p = lin.pmap.numeric([v])
            res = solver.solve(lin.sim.compiled, lin.X0, ca.DM(p), fast=False)
            if not res.converged:
                raise RuntimeError(f"finite difference: Newton did not converge at {path} = {v:g}: {res.message}")
            summary = lin.summary_at(res.x, [v])
            vals.append(np.array([summary[n] for n in names], float))
        return (vals[1] - vals[0]) / (2.0 * h)

    d = (4.0 * central(0.5 * step) - central(step)) / 3.0  # Richardson: truncation O(step⁴)
    return float(d[0]) if isinstance(output, str) else d
