"""Validation of model plugins: ``check_model`` (the model counterpart of ``check_closure``).

Checked for a registered model (or a :class:`~granmodel.models.base.Model` subclass registered under
its name):

* the declaration: name, closure requirements, named layouts, declared outputs (unique keys, each with
  a long name and a scale);
* the contract with closures: every registered closure whose capabilities meet ``requires`` is
  accepted, every other one is refused with :class:`~granmodel.models.base.ModelMismatchError`;
* solved problems (drawn by Hypothesis from the input models, for a compatible closure on a square
  array): converged; every declared summary and profile key present and finite; the normal-stress and
  mass identities (P_nn(0) = m_t cos Φ, ∫ν dz = m_t) to 1e-5; boundary rows at the Newton tolerance;
  T > 0 and 0 < ν <= ν_m; heights increasing;
* determinism and warm starts: solving A, then B, then A gives identical numbers; a warm start from
  its own solution reproduces it.
"""
from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from granmodel import registry
from granmodel.models.base import Model, ModelMismatchError
from granmodel.simulation import Simulation, solve
from granmodel.testing import strategies as gst
from granmodel.testing.checks import PropertyResult, Report, run_property


def _compatible_closures(model_cls) -> tuple[list, list]:
    ok, other = [], []
    for name in registry.closures:
        caps = frozenset(getattr(registry.closures[name], "capabilities", ()))
        (ok if model_cls.requires <= caps else other).append(name)
    return ok, other


def _declaration(model_cls) -> list:
    problems = []
    if not getattr(model_cls, "name", None):
        problems.append("no name")
    for attr in ("states", "algebraics", "end_algebraics"):
        layout = getattr(model_cls, attr, None)
        if layout is None or not hasattr(layout, "names"):
            problems.append(f"{attr} is not a NamedLayout")
    for attr in ("summary_outputs", "profile_outputs"):
        outputs = getattr(model_cls, attr, ())
        names = [o.name for o in outputs]
        if not names:
            problems.append(f"{attr} declares nothing")
        if len(names) != len(set(names)):
            problems.append(f"{attr} repeats keys")
        problems += [f"{attr}: '{o.name}' lacks a long name or scale" for o in outputs if not (o.long_name and o.scale)]
    return problems


def check_model(cls_or_name, examples: int = 6, random_seed: int = 0) -> Report:
    """Run the model invariants; ``examples`` solved problems per solved property."""
    if isinstance(cls_or_name, str):
        name, cls = cls_or_name, registry.models[cls_or_name]
    else:
        cls = cls_or_name
        name = getattr(cls, "name", cls.__name__)
    report = Report(name, "model")
    if not (isinstance(cls, type) and issubclass(cls, Model)):
        report.results.append(PropertyResult("interface", "failed", f"{cls!r} is not a granmodel.models.base.Model"))
        return report
    problems = _declaration(cls)
    report.results.append(PropertyResult("declaration (layouts, outputs with long names and scales)",
                                         "failed" if problems else "passed", "; ".join(problems)))
    compatible, others = _compatible_closures(cls)
    if name not in registry.models:
        report.results.append(PropertyResult("solved problems", "skipped", "model is not registered by name"))
        return report
    if not compatible:
        report.results.append(PropertyResult("solved problems", "skipped",
                                             f"no registered closure provides {sorted(cls.requires)}"))
        return report
    closure = "isotropic" if "isotropic" in compatible else compatible[0]

    def refuses_incompatible(_):
        for other in compatible:
            Simulation(_base_config(other, name))  # accepted (raises otherwise)
        for other in others:
            cfg = _base_config(other, name)
            try:
                Simulation(cfg)
            except ModelMismatchError:
                continue
            raise AssertionError(f"closure '{other}' lacks {sorted(cls.requires)} but was accepted")

    report.results.append(run_property("closure capabilities: compatible accepted, others refused",
                                       st.just(None), refuses_incompatible, 1, random_seed))
    strategy = gst.problems(closure, "square").map(lambda p: p.replace("model", name))

    def solved(p):
        sol = solve(p)
        assert sol.converged, f"not converged: {sol.solver.message}"
        for key in (o.name for o in cls.summary_outputs):
            assert key in sol.summary and np.isfinite(sol.summary[key]), f"summary lacks finite '{key}'"
        prof = sol.profiles
        for key in (o.name for o in cls.profile_outputs):
            assert key in prof and np.all(np.isfinite(prof[key])), f"profile lacks finite '{key}'"
        ids = sol.identities
        assert ids["base_normal_stress"] < 1e-5 and ids["mass_integral"] < 1e-5, ids
        tol = p.solver.tolerance
        bad = {k: v for k, v in sol.solver.boundary_residuals.items() if not v <= 100 * tol}
        assert not bad, f"boundary residuals above 100 × tolerance: {bad}"
        nu_m = p.closure.packing_limit
        assert np.all(prof["T"] > 0) and np.all(prof["nu"] > 0) and np.all(prof["nu"] <= nu_m * (1 + 1e-12))
        assert np.all(np.diff(prof["z"]) > 0), "heights not increasing"

    def deterministic(p):
        other = p.replace("vibration.theta_deg", (p.vibration.theta_deg + 30.0) % 90.0)
        first = solve(p)
        solve(other)
        again = solve(p)
        assert first.summary == again.summary, "solving another problem in between changed the result"
        if first.converged:
            warm = Simulation(p).solve(warm_start=first)
            rel = max(abs(warm.summary[k] - first.summary[k]) / max(abs(first.summary[k]), 1e-9)
                      for k in ("T_sqrt_base", "nu_base", "beta"))
            assert warm.converged and rel < 1e-8, f"warm start from its own solution moved the summary by {rel:.2e}"

    report.results.append(run_property("solved problems: converged, declared outputs, identities, bounds",
                                       strategy, solved, examples, random_seed, shrink=False))
    report.results.append(run_property("solved problems: A, B, A identical; warm start reproduces",
                                       strategy, deterministic, max(1, examples // 3), random_seed, shrink=False))
    return report


def _base_config(closure: str, model: str):
    from granmodel.parameters.problem import Problem

    return Problem.model_validate({
        "model": model, "closure": closure, "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 5},
        "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
        "vibration": {"energy": 4, "theta_deg": 54.74},
    })
