"""The framework's contract (issue: first-class models): registry, one pipeline, owned solver state,
the boundary hook honoured by every model, the public Solution, no import cycles."""
from __future__ import annotations

import ast
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

import granmodel
from granmodel import ModelMismatchError, NewtonSolver, Problem, Simulation, registry, solve
from granmodel.boundaries.builtin import SquareArray, SquareParameters
from granmodel.boundaries.transfer import TransferRates
from tests.conftest import FIG51

PACKAGE = Path(granmodel.__file__).parent


def _driven(closure: str, **bed) -> Problem:
    cfg = {**FIG51, "closure": closure, "bed": {**FIG51["bed"], **bed}}
    return Problem.model_validate(cfg).replace("vibration.phase_nt_deg", 0.0)


def test_models_are_registered_and_self_describing():
    assert {"isotropic", "anisotropic"} <= set(registry.models)
    for name in ("isotropic", "anisotropic"):
        model = registry.models[name]
        assert model.name == name and model.requires
        names = [o.name for o in model.summary_outputs]
        assert len(names) == len(set(names)) and {"T_sqrt_base", "beta", "u_t"} <= set(names)
        assert all(o.long_name and o.scale for o in model.summary_outputs + model.profile_outputs)
        assert model.states.size > 0 and model.algebraics.size > 0


def test_model_follows_from_the_closure_and_a_mismatch_is_a_clear_error():
    assert registry.model_name(_driven("isotropic")) == "isotropic"
    assert registry.model_name(_driven("dense")) == "anisotropic"
    wrong = _driven("isotropic").replace("model", "anisotropic")
    with pytest.raises(ModelMismatchError, match="model 'anisotropic' needs a closure with \\['second_moment'\\]"):
        Simulation(wrong)
    with pytest.raises(ValueError, match="unknown model 'nope'"):
        _driven("isotropic").replace("model", "nope")


def test_solve_a_then_b_then_a_is_identical():
    """Two simulations never share mutable solver state: A, B, A gives the same iterations and numbers."""
    a = _driven("anisotropic")
    b = a.replace("vibration.theta_deg", 30.0)
    first = solve(a)
    solve(b)
    again = solve(a)
    assert first.solver.iterations == again.solver.iterations and first.solver.method == again.solver.method
    assert first.summary == again.summary
    np.testing.assert_array_equal(first.state, again.state)


def test_a_shared_solver_is_explicit():
    """Sharing factorisations is opt-in: a solver handed to a second simulation starts from its factors."""
    a = _driven("anisotropic")
    solver = NewtonSolver(a.solver.tolerance, a.solver.max_iterations)
    sol = Simulation(a, solver).solve()
    first = Simulation(a.replace("vibration.theta_deg", 55.24), solver).solve(warm_start=sol)  # factors kept
    near = Simulation(a.replace("vibration.theta_deg", 55.74), solver).solve(warm_start=first)
    fresh = Simulation(a.replace("vibration.theta_deg", 55.74)).solve(warm_start=first)
    assert first.converged and near.converged and fresh.converged
    assert "(0 factorisations)" in near.solver.method  # reused the shared solver's factors
    assert "(0 factorisations)" not in fresh.solver.method
    assert near.summary["T_sqrt_base"] == pytest.approx(fresh.summary["T_sqrt_base"], rel=1e-9)


class DoubledParameters(SquareParameters):
    kind: Literal["doubled_momentum"] = "doubled_momentum"


class DoubledMomentum(SquareArray):
    """A square array whose walls transmit twice the momentum of (3.29): a stand-in for other collision
    dynamics, overriding only the documented hook."""

    kind = "doubled_momentum"
    Parameters = DoubledParameters

    @classmethod
    def transfer_rates(cls, rule, nu_chi, T, beta, slip, e_w, Khat=None, velocity_gradient=None,
                       contact_distance=1.0):
        r = super().transfer_rates(rule, nu_chi, T, beta, slip, e_w, Khat, velocity_gradient, contact_distance)
        return TransferRates(2.0 * r.M, r.F, r.D)


@pytest.fixture
def doubled():
    registry.boundaries.register("doubled_momentum", DoubledMomentum)
    yield
    registry.boundaries.unregister("doubled_momentum")


@pytest.mark.parametrize("closure", ["isotropic", "anisotropic"])
def test_every_model_uses_the_boundary_rate_hook(doubled, closure):
    """Doubling M halves νχ (M_n = P_nn(0)) and so the energy supplied: every model must see it."""
    plain = solve(_driven(closure))
    cfg = _driven(closure).model_dump()
    cfg["boundary"]["kind"] = "doubled_momentum"
    changed = solve(Problem.model_validate(cfg))
    assert plain.converged and changed.converged
    assert changed.summary["T_sqrt_base"] < 0.9 * plain.summary["T_sqrt_base"]


def test_public_solution():
    sol = solve(_driven("anisotropic"))
    assert "anisotropic" in repr(sol) and "converged" in repr(sol)
    prof = sol.profiles
    z = prof["z"][[3, 40]]
    np.testing.assert_allclose(sol.evaluate("u_t", z), prof["u_t"][[3, 40]], rtol=1e-9)
    np.testing.assert_allclose(sol.interpolant("T_n")(z), prof["T_n"][[3, 40]], rtol=1e-9)
    ls = sol.local_state(float(z[1]))
    assert ls["T"] == pytest.approx(prof["T"][40], rel=1e-9) and ls["Khat"].shape == (3, 3)
    assert np.trace(ls["Khat"]) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="outside the solved bed"):
        sol.evaluate("nu", [-1.0])
    with pytest.raises(KeyError, match="no profile field 'nope'"):
        sol.evaluate("nope", [1.0])
    iso = solve(_driven("isotropic"))
    assert iso.evaluate("nu", [0.0])[0] == pytest.approx(iso.summary["nu_base"], rel=1e-12)


def test_public_api_names():
    for name in ("Problem", "solve", "sweep", "maximise", "Solution", "Simulation", "registry", "Model",
                 "NewtonSolver", "CompiledCache"):
        assert hasattr(granmodel, name), name


# --- architecture -------------------------------------------------------------------------------------
def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(path: Path, modules: dict) -> set[str]:
    """granmodel modules imported anywhere in the file (module level and inside functions), except under
    ``if TYPE_CHECKING:`` (annotations only, never executed)."""
    found = set()
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and isinstance(block.test, ast.Name) and block.test.id == "TYPE_CHECKING"
                   for stmt in block.body for n in ast.walk(stmt)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("granmodel")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("granmodel") \
                and node.level == 0:
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                found.add(sub if sub in modules else node.module)
    return {m for m in found if m in modules}


def test_no_import_cycles():
    modules = _modules()
    graph = {m: _imports(p, modules) - {m} for m, p in modules.items()}
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph[m]):
            if n == "granmodel":
                continue  # importing the package itself: checked below against what __init__ imports
            if state.get(n) == "open":
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    reached, todo = set(), ["granmodel"]  # what importing the package itself imports
    while todo:
        for n in graph[todo.pop()]:
            if n not in reached:
                reached.add(n)
                todo.append(n)
    inside = sorted(m for m in reached if "granmodel" in graph[m])
    assert not inside, f"imported by granmodel/__init__ and importing it back (a cycle): {inside}"


#: Documented public functions of the standard library whose names start with an underscore.
STDLIB_UNDERSCORE_API = {("os", "_exit")}


def test_no_private_attribute_used_across_modules():
    """Attributes starting with one underscore are read only on self/cls (or the module's own names)."""
    offenders = []
    for m, path in _modules().items():
        tree = ast.parse(path.read_text())
        own = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                base = node.value
                if isinstance(base, ast.Name) and (base.id in ("self", "cls") or base.id in own
                                                   or (base.id, node.attr) in STDLIB_UNDERSCORE_API):
                    continue
                offenders.append(f"{m}:{node.lineno} .{node.attr}")
    assert not offenders, offenders


@pytest.mark.parametrize("name,examples", [("isotropic", 3), ("anisotropic", 1)])
def test_builtin_models_pass_check_model(name, examples):
    from granmodel.testing import check_model

    report = check_model(name, examples=examples, random_seed=1)
    assert report.passed, str(report)
    assert not report.skipped()


def test_check_model_catches_a_broken_model():
    """A model declaring an output it never computes fails validation."""
    from granmodel.models.base import Output
    from granmodel.models.isotropic import IsotropicFreeSurface
    from granmodel.testing import check_model

    class Broken(IsotropicFreeSurface):
        name = "broken_isotropic"
        summary_outputs = IsotropicFreeSurface.summary_outputs + (Output("never", "a key never computed", "1"),)

    registry.models.register("broken_isotropic", Broken)
    try:
        report = check_model("broken_isotropic", examples=1)
    finally:
        registry.models.unregister("broken_isotropic")
    assert not report.passed and "summary lacks finite 'never'" in str(report)


FORBIDDEN = {  # docs/architecture.md, "Folders and their rules"
    "granmodel.layout": ("granmodel.",),
    "granmodel.parameters": ("granmodel.models", "granmodel.discretisation", "granmodel.solvers",
                             "granmodel.simulation"),
    "granmodel.geometry": ("granmodel.models", "granmodel.discretisation", "granmodel.solvers", "granmodel.simulation"),
    "granmodel.closures": ("granmodel.models", "granmodel.discretisation", "granmodel.solvers", "granmodel.simulation"),
    "granmodel.boundaries": ("granmodel.models", "granmodel.discretisation", "granmodel.solvers",
                             "granmodel.simulation"),
    "granmodel.models": ("granmodel.simulation", "granmodel.studies", "granmodel.cli", "granmodel.figures"),
    "granmodel.discretisation": ("granmodel.models.isotropic", "granmodel.models.anisotropic", "granmodel.simulation"),
    "granmodel.solvers": ("granmodel.models", "granmodel.simulation"),
    "granmodel.simulation": ("granmodel.studies", "granmodel.cli", "granmodel.figures",
                             "granmodel.models.isotropic", "granmodel.models.anisotropic"),
    "granmodel.solution": ("granmodel.studies", "granmodel.cli", "granmodel.figures", "granmodel.models"),
    "granmodel.studies": ("granmodel.cli", "granmodel.figures"),
    "granmodel.testing": ("granmodel.cli", "granmodel.figures"),
}


def test_folders_respect_the_architecture():
    modules = _modules()
    broken = []
    for m, path in modules.items():
        for owner, banned in FORBIDDEN.items():
            if m == owner or m.startswith(owner + "."):
                broken += [f"{m} imports {dep}" for dep in _imports(path, modules)
                           if any(dep == b or dep.startswith(b.rstrip(".") + ".") or (b.endswith(".") and
                                  dep.startswith(b)) for b in banned) and not dep.startswith(owner)]
    assert not broken, broken
