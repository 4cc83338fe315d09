"""The compiled-discretisation cache: one model instance per structure, shared by its meshes, and answers
that do not depend on what the cache already held."""
from __future__ import annotations

import numpy as np
import pytest

from granmodel import CompiledCache, Problem, Simulation, registry
from tests.conftest import FIG51


def _problem(closure: str) -> Problem:
    return Problem.model_validate({**FIG51, "closure": closure})


@pytest.mark.parametrize("closure", ["isotropic", "anisotropic"])
def test_every_mesh_of_a_structure_shares_one_model_and_gives_a_fresh_caches_answer(closure):
    """A refinement and the error estimate's half mesh use the model instance of the first build (its
    CasADi functions built once); solved through a cache that already holds other meshes of the structure,
    the 40-interval answer is the one a fresh cache gives, bit for bit."""
    shared = CompiledCache()
    base = _problem(closure)
    sim32 = Simulation(base, cache=shared)
    first = sim32.solve()
    assert first.converged
    fine = base.replace("solver.mesh_intervals", 40)
    sim40 = Simulation(fine, cache=shared)
    assert sim40.model is sim32.model and sim40.compiled is not sim32.compiled
    assert sim40.coarse()[0] is sim32.model  # the half mesh's build, too
    warm = sim40.solve(warm_start=first)
    fresh = Simulation(fine, cache=CompiledCache()).solve(warm_start=first)
    assert warm.converged and fresh.converged
    for key, value in fresh.summary.items():
        assert warm.summary[key] == value, key
    assert warm.solver.error_estimate == fresh.solver.error_estimate


def test_another_structure_gets_another_model():
    shared = CompiledCache()
    model_cls = registry.models["isotropic"]
    a = _problem("isotropic")
    b = Problem.model_validate({**FIG51, "boundary": {"kind": "flat", "restitution": 0.9}})
    one, _ = shared.get(model_cls, a, 64)
    other, _ = shared.get(model_cls, b, 64)
    again, _ = shared.get(model_cls, a, 64, 16)
    assert other is not one and again is one
    shared.clear()
    assert shared.get(model_cls, a, 64)[0] is not one  # cleared: built anew


def test_the_isotropic_compiled_summary_follows_the_mesh_it_is_asked_for():
    """The shared model keeps one compiled summary per mesh: asked for the fine, the half and the fine mesh
    in turn (as the pipeline does at every point), each is bound to the mesh asked for."""
    sim = Simulation(_problem("isotropic"), cache=CompiledCache())
    model, coarse = sim.coarse()
    fine_summary = model.compiled_summary(sim.compiled)
    assert model.compiled_summary(coarse).compiled is coarse
    assert model.compiled_summary(sim.compiled) is fine_summary and fine_summary.compiled is sim.compiled
    x = np.asarray(sim.solve().discrete.unknowns)
    assert model.compiled_summary(sim.compiled)(x, sim.p, lambda: None)["beta"] > 0


@pytest.mark.parametrize("change", [("solver.degree", 4), ("solver.degree", 6), ("solver.mesh_grading", 1.5)])
def test_another_degree_or_grading_on_a_shared_model_gives_a_fresh_caches_answer(change):
    """The model key holds neither the collocation degree nor the mesh grading: on a model already built for
    degree 5 (its rows, its summary's peak function), a solve at another degree or grading is the one a fresh
    cache gives, bit for bit (the rows and the peak function are keyed by degree)."""
    shared = CompiledCache()
    base = _problem("isotropic")
    Simulation(base, cache=shared).solve()
    other = base.replace(*change)
    sim = Simulation(other, cache=shared)
    assert sim.model is shared.get(registry.models["isotropic"], base, sim.setup.n_nodes)[0]
    warm, fresh = sim.solve(), Simulation(other, cache=CompiledCache()).solve()
    assert warm.converged and fresh.converged and warm.solver.degree == other.solver.degree
    for key, value in fresh.summary.items():
        assert warm.summary[key] == value, key
    assert warm.solver.error_estimate == fresh.solver.error_estimate


def test_a_used_isotropic_build_pickles_with_its_models_compiled_functions():
    """After a solve the model of a build holds its compiled summaries and packings (built per native-code
    mode); the build still pickles (CasADi's pickle context, as CollocationProblem supports) and the copy gives
    the same residual, summary and packing."""
    import pickle

    import casadi as ca

    sim = Simulation(_problem("isotropic"), cache=CompiledCache())
    sol = sim.solve()
    assert sol.converged and sol.solver.error_estimate > 0.0  # the summary and the half-mesh packing were used
    X = sol.discrete.unknowns
    _, coarse = sim.coarse()
    with ca.global_pickle_context():
        blob = pickle.dumps((sim.compiled, coarse))
    with ca.global_unpickle_context():
        compiled, coarse_copy = pickle.loads(blob)
    np.testing.assert_array_equal(compiled.residual_values(X, sim.p), sim.compiled.residual_values(X, sim.p))
    summary = compiled.model.compiled_summary(compiled)(X, sim.p, lambda: None)
    assert summary == sim.model.compiled_summary(sim.compiled)(X, sim.p, lambda: None)
    np.testing.assert_array_equal(compiled.model.packing_function(compiled, coarse_copy)(X, 5.0, 0.9)[0],
                                  sim.model.packing_function(sim.compiled, coarse)(X, 5.0, 0.9)[0])
