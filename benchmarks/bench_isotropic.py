"""Benchmark of the Chapter 5 solver: cold build, warm re-solve, 50-point θ sweep.

Run:  python benchmarks/bench_isotropic.py   (writes benchmarks/results.json)
Times are wall-clock medians on this machine; each line states the achieved accuracy.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from granmodel import NewtonSolver, Problem, Simulation, sweep
from granmodel.discretisation.cache import default_cache

CONFIG = {
    "closure": "isotropic",
    "particles": {"restitution": 0.9},
    "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0},
}


def timed(fn, repeat=1):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def cold_and_warm(problem: Problem):
    """Timed cold build (an empty compiled cache) and solve, then a warm re-solve at θ + 1° (Newton from
    the previous solution; parameters are CasADi inputs; a solver holding the previous point's chord
    factors, as in a sweep, and a fresh solver), and the packed parameters of a 50-point θ sweep."""
    opts = problem.solver
    cache = default_cache  # emptied: the cold build is a real build; the sweeps below reuse it
    cache.clear()
    build_s, sim = timed(lambda: Simulation(problem, cache=cache))
    cold_s, sol = timed(lambda: sim.solve())
    p_new = Simulation(problem.replace("vibration.theta_deg", 55.74), cache=cache).p

    def warm(with_factors: bool):
        solver = NewtonSolver(opts.tolerance, opts.max_iterations)
        if with_factors and sim.compiled.fast_method == "chord":  # the previous point's factors, as in a sweep
            solver.prime(sim.compiled, sol.state, sim.p)
        t0 = time.perf_counter()
        res = solver.solve(sim.compiled, sol.state, p_new)
        return res, time.perf_counter() - t0

    warm(True)  # first call outside the timing (allocations)
    runs = [warm(True) for _ in range(20)]
    res, warm_s = runs[0][0], float(np.median([t for _, t in runs]))
    cold_factors_s = float(np.median([warm(False)[1] for _ in range(20)]))
    thetas = np.linspace(1.0, 89.0, 50)
    params = [Simulation(problem.replace("vibration.theta_deg", float(t)), cache=cache).p for t in thetas]
    return build_s, sim, cold_s, sol, (warm_s, cold_factors_s), res, thetas, params


def cold_and_warm_report(build_s, sim, cold_s, sol, warm_s, res) -> dict:
    """The report entries both benchmarks share: mesh, cold build and solve, warm re-solve."""
    return {
        "mesh": f"{sim.compiled.n_intervals} intervals x {sim.compiled.degree} Legendre points, "
                f"{sim.compiled.n_unknowns} unknowns, Jacobian nnz {sim.compiled.jacobian_nnz}, "
                f"{sim.setup.n_nodes} boundary quadrature nodes",
        "cold_build_s": build_s,
        "cold_build_casadi_s": sim.compiled.build_time,
        "cold_solve_s": cold_s,
        "cold_solve_residual": sol.solver.residual,
        "cold_solve_error_estimate": sol.solver.error_estimate,
        "warm_resolve_s": warm_s,
        "warm_resolve_iterations": res.iterations,
        "warm_resolve_residual": res.residual,
    }


def main() -> dict:
    problem = Problem.model_validate(CONFIG)
    build_s, sim, cold_s, sol, (warm_s, fresh_s), res, thetas, params = cold_and_warm(problem)

    # 50-point θ sweep on the compiled problem: Newton, chaining warm starts

    def raw_sweep():
        x, worst = sol.state, 0.0
        solver = NewtonSolver(problem.solver.tolerance, problem.solver.max_iterations)
        for p in params:
            r = solver.solve(sim.compiled, x, p)
            worst = max(worst, r.residual if r.converged else np.inf)
            x = r.x
        return worst

    sweep_raw_s, worst = timed(raw_sweep, repeat=3)
    pack_s, _ = timed(lambda: [Simulation(problem.replace("vibration.theta_deg", float(t))).p for t in thetas])
    api_s, api = timed(lambda: sweep(problem, "vibration.theta_deg", list(thetas), progress=False))

    report = {
        **cold_and_warm_report(build_s, sim, cold_s, sol, warm_s, res),
        "sweep50_newton_only_s": sweep_raw_s,
        "sweep50_worst_residual": worst,
        "sweep50_parameter_packing_s": pack_s,
        "sweep50_full_api_s": api_s,
        "sweep50_full_api_failures": len(api.failures),
        "notes": "full-API sweep adds per point: Problem validation, collision-rule build, summary "
                 "(heights by quadrature, density peak by root finding) and the half-mesh error estimate",
    }
    return report


if __name__ == "__main__":
    rep = main()
    for k, v in rep.items():
        print(f"{k:32s} {v}")
    Path(__file__).with_name("results.json").write_text(json.dumps(rep, indent=1))
