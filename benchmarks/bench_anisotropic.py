"""Benchmark of the Chapter 4/6 (anisotropic) solver: cold build, warm re-solve, 50-point θ sweep.

Run:  python benchmarks/bench_anisotropic.py   (writes benchmarks/results_anisotropic.json)
Driven case of Figs 6.36–6.40 (θ = 54.74°, ξ_nt = 0), square array, default mesh.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from bench_isotropic import (
    CONFIG,
    cold_and_warm,
    cold_and_warm_report,
    first_solve_compiling,
    profile_table,
    timed,
    vm_sweep,
)

from granmodel import NewtonSolver, Problem, sweep
from granmodel.io import atomic_write_json


def main() -> dict:
    problem = Problem.model_validate({**CONFIG, "closure": "anisotropic"})
    build_s, sim, cold_s, sol, (warm_s, fresh_s), res, thetas, params = cold_and_warm(problem)

    def raw_sweep():
        solver = NewtonSolver(problem.solver.tolerance, problem.solver.max_iterations)
        start = solver.solve(sim.compiled, sol.state, params[25]).x
        for order in (params[25:], params[24::-1]):  # outward from the middle, chaining warm starts
            x = start
            for p in order:
                r = solver.solve(sim.compiled, x, p)
                if not r.converged:
                    return np.inf
                x = r.x
        return r.residual

    sweep_raw_s, worst = timed(raw_sweep, repeat=3)
    first_s, _ = timed(lambda: sweep(problem, "vibration.theta_deg", list(thetas), progress=False))
    api_s, api = timed(lambda: sweep(problem, "vibration.theta_deg", list(thetas), progress=False), repeat=3)
    return {
        **cold_and_warm_report(build_s, sim, cold_s, sol, warm_s, res),
        "cold_solve_method": sol.solver.method,
        "warm_resolve_fresh_factors_s": fresh_s,
        "warm_resolve_method": res.method,
        "sweep50_newton_only_s": sweep_raw_s,
        "sweep50_last_residual": worst,
        "sweep50_full_api_first_s": first_s,
        "sweep50_full_api_s": api_s,
        "sweep50_full_api_meshes": sorted({s.solver.mesh_intervals for s in api.solutions}),
        "sweep50_full_api_failures": len(api.failures),
        "full_api_profile": profile_table(problem, thetas),
        "sweep50_full_api_vm_only_s": (vm_s := vm_sweep(problem, thetas)),
        "ratio_vm_only_over_native": vm_s / api_s,
        **first_solve_compiling(problem),
        "notes": "warm re-solve: chord Newton from the previous solution, starting from the previous point's "
                 "LU factors as a sweep does (fresh_factors: factoring first); cold solve includes the "
                 "isotropic initial guess and the half-mesh error estimate (a second build); the full-API "
                 "sweep adds per point validation, summaries (heights, density peak, top at ν = 1e-6, "
                 "mass flow), the error estimate and mesh refinement where it exceeds the target (first: "
                 "includes building the refined-mesh problems; later runs reuse them)",
    }


if __name__ == "__main__":
    rep = main()
    for k, v in rep.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            print(f"{k}:")
            for row in v:
                print(f"    {row['cumulative_share']:6.1%}  {row['calls']:6d} calls  {row['function']}")
        else:
            print(f"{k:32s} {v}")
    atomic_write_json(Path(__file__).with_name("results_anisotropic.json"), rep)
