"""Benchmark of the Chapter 5 solver: cold build, warm re-solve, 50-point θ sweep.

Run:  python benchmarks/bench_isotropic.py   (writes benchmarks/results.json)
Times are wall-clock medians on this machine; each line states the achieved accuracy.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from granmodel import NewtonSolver, Problem, Simulation, sweep
from granmodel.discretisation import native
from granmodel.discretisation.cache import default_cache
from granmodel.io import atomic_write_json

CONFIG = {
    "closure": "isotropic",
    "particles": {"restitution": 0.9},
    "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0},
}


SWEEP_REPEATS = 7  # the full-API and solve_bvp sweeps, alternating: the ratio of each pair, run back to back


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


def first_solve_compiling(problem: Problem) -> dict:
    """A cold build and solve in a new process with an empty native-code cache (what the first solve of a
    model on a machine costs, compilation included) and the same with the cache filled by it."""
    import os
    import subprocess
    import tempfile

    script = ("import sys, time, json; from granmodel import Problem, solve; "
              "p = Problem.model_validate(json.loads(sys.argv[1])); t0 = time.perf_counter(); s = solve(p); "
              "print(time.perf_counter() - t0, s.converged)")
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "GRANMODEL_CACHE_DIR": cache}
        for name in ("empty_cache", "filled_cache"):
            run = subprocess.run([sys.executable, "-c", script, problem.model_dump_json()], env=env,
                                 capture_output=True, text=True, check=True)
            seconds, converged = run.stdout.split()
            out[f"first_solve_{name}_s"] = float(seconds) if converged == "True" else float("nan")
    return out


def vm_sweep(problem: Problem, thetas) -> float:
    """The full-API sweep with native code off (CasADi's VM only), timed after one untimed run that builds
    the VM's functions: the same run's comparison for the native code's speed-up."""
    with native.use("never"):
        sweep(problem, "vibration.theta_deg", list(thetas), progress=False)
        return timed(lambda: sweep(problem, "vibration.theta_deg", list(thetas), progress=False))[0]


def cold_and_warm_report(build_s, sim, cold_s, sol, warm_s, res) -> dict:
    """The report entries both benchmarks share: mesh, native code, cold build and solve, warm re-solve."""
    return {
        "native_code": f"mode {native.mode()}, native residual {sim.compiled.uses_native_code}, compiler "
                       f"{' '.join(native.compiler() or ['none'])} (libraries from the disk cache: the cold build "
                       "does not include a first compilation)",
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
    # the full-API and solve_bvp sweeps three times each, alternating (this machine's speed drifts within
    # minutes): medians and bests, and the ratio of each
    api_runs, bvp_runs = [], []
    for _ in range(SWEEP_REPEATS):
        api_runs.append(timed(lambda: sweep(problem, "vibration.theta_deg", list(thetas), progress=False)))
        bvp_runs.append(solve_bvp_sweep(problem, thetas, api_runs[-1][1]))
    api = api_runs[-1][1]
    api_times, bvp_times = [t for t, _ in api_runs], [run[0] for run in bvp_runs]
    api_s, bvp_s = float(np.median(api_times)), float(np.median(bvp_times))
    paired = [b / a for a, b in zip(api_times, bvp_times)]
    # the definition before 2026-12-25: solve_bvp's cold first point not timed (the full API's is)
    paired_first_untimed = [(run[0] - run[3]) / a for a, run in zip(api_times, bvp_runs)]
    _, bvp_failures, bvp_error, _ = bvp_runs[-1]
    profile = profile_table(problem, thetas)
    vm_s = vm_sweep(problem, thetas)
    report = {
        **cold_and_warm_report(build_s, sim, cold_s, sol, warm_s, res),
        "sweep50_newton_only_s": sweep_raw_s,
        "sweep50_worst_residual": worst,
        "sweep50_parameter_packing_s": pack_s,
        "sweep50_full_api_s": api_s,
        "sweep50_full_api_best_s": min(api_times),
        "sweep50_full_api_failures": len(api.failures),
        "sweep50_full_api_vm_only_s": vm_s,
        **first_solve_compiling(problem),
        "ratio_vm_only_over_native": vm_s / api_s,
        "sweep50_solve_bvp_tol1e-3_s": bvp_s,
        "sweep50_solve_bvp_tol1e-3_best_s": min(bvp_times),
        "sweep50_solve_bvp_failures": bvp_failures,
        "sweep50_solve_bvp_worst_relative_error": bvp_error,
        "ratio_solve_bvp_over_full_api": bvp_s / api_s,
        "ratio_solve_bvp_over_full_api_best": min(bvp_times) / min(api_times),
        "ratio_solve_bvp_over_full_api_paired_median": float(np.median(paired)),
        "ratio_solve_bvp_over_full_api_paired_range": [float(min(paired)), float(max(paired))],
        "sweep50_solve_bvp_first_point_cold_s": float(np.median([run[3] for run in bvp_runs])),
        "ratio_solve_bvp_first_point_untimed_over_full_api_paired_median": float(np.median(paired_first_untimed)),
        "ratio_solve_bvp_first_point_untimed_over_full_api_paired_range": [float(min(paired_first_untimed)),
                                                                           float(max(paired_first_untimed))],
        "sweep_repeats": f"full-API and solve_bvp sweeps {SWEEP_REPEATS} times each, alternating: medians, "
                         "bests (_best_s), and the ratio of each back-to-back pair (_paired_: its median and "
                         "range; the machine's speed drifts less within a pair than across the run). Both sweeps "
                         "solve their first point cold inside the timing; _first_point_untimed_: solve_bvp's cold "
                         "first point left out of its time, as this benchmark did before 2026-12-25",
        "full_api_profile": profile,
        "notes": "full-API sweep adds per point: Problem validation, collision-rule build, summary "
                 "(heights by quadrature, density peak by root finding) and the half-mesh error estimate",
    }
    return report


def solve_bvp_sweep(problem: Problem, thetas, reference, tol: float = 1e-3):
    """The same 50-point sweep with scipy's solve_bvp on the same equations (the independent implementation
    of tests/oracle, s = 1 − m/m_t): the first point cold (the oracle's solve), each other point warm-started
    from the previous point's mesh and values; the time (with the same summary per point), the failures, the
    worst relative error of the summary's temperatures, densities and heights against the full-API sweep
    (whose error estimate is ≤ 1e-6), and the time of the cold first point."""
    from scipy.integrate import solve_bvp

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tests.oracle
    from tests.oracle.common import array_rule, vibration_beta
    from tests.oracle.isotropic import S_SINGULAR, IsotropicSolution, _rhs, base_flux, slip_velocity, solve_isotropic

    b, v, m_t = problem.boundary, problem.vibration, problem.bed.mass_holdup
    e, e_w = problem.particles.restitution, b.restitution
    spacing_alpha = b.spacing_t if b.spacing_alpha is None else b.spacing_alpha  # a square array: Δ_α = Δ_t
    angle = 90.0 if b.angle_deg is None else b.angle_deg
    rule = array_rule(b.spacing_t, spacing_alpha, angle, b.size_ratio)
    failures, worst = 0, 0.0
    t0 = time.perf_counter()
    # the first point cold, as the full-API sweep's first point is (timed on both sides; until 2026-12-25 this
    # solve ran before the timing and the first point was then re-solved warm from it)
    first = solve_isotropic(m_t, e, e_w, vibration_beta(v.energy, thetas[0], v.phi_deg, v.phase_nt_deg,
                                                        v.phase_ntau_deg), rule, tol=tol)
    first_s = time.perf_counter() - t0
    x, y = first.bvp.x, first.bvp.y
    for k, (theta, ref) in enumerate(zip(thetas, reference.solutions)):
        beta = vibration_beta(v.energy, float(theta), v.phi_deg, v.phase_nt_deg, v.phase_ntau_deg)
        res = first.bvp if k == 0 else solve_bvp(lambda ss, yy: _rhs(ss, yy, m_t, e), lambda ya, yb: np.array(
            [ya[1], m_t * yb[1] - base_flux(yb[0], m_t, e_w, beta, rule)]), x, y, S=S_SINGULAR, tol=tol,
            max_nodes=100000)
        if not (res.success and np.all(res.y[0] > 0)):
            failures += 1
            continue
        x, y = res.x, res.y
        sol = IsotropicSolution(m_t, e, res, slip_velocity(float(res.sol(1.0)[0]) ** 2, beta, rule))
        got = sol.summary()  # the same summary as the API's (density peak, heights): the same sweep
        keys = ("T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta")
        worst = max(worst, max(abs(got[key] - ref.summary[key]) / abs(ref.summary[key]) for key in keys))
    return time.perf_counter() - t0, failures, worst, first_s


def profile_table(problem: Problem, thetas, rows: int = 12) -> list:
    """Where the full-API sweep's time goes: the granmodel functions with the most cumulative time."""
    import cProfile
    import pstats

    prof = cProfile.Profile()
    prof.enable()
    sweep(problem, "vibration.theta_deg", list(thetas), progress=False)
    prof.disable()
    stats = pstats.Stats(prof).stats
    total = max(ct for (_, _, _), (_, _, _, ct, _) in stats.items())
    out = []
    for (path, line, name), (_, calls, _, cum, _) in sorted(stats.items(), key=lambda kv: -kv[1][3]):
        if "granmodel" in path and name not in ("sweep", "solve_point", "_solve_with_halving"):
            out.append({"function": f"{Path(path).parent.name}/{Path(path).name}:{name}", "calls": calls,
                        "cumulative_share": round(cum / total, 3)})
        if len(out) >= rows:
            break
    return out


if __name__ == "__main__":
    rep = main()
    for k, v in rep.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            print(f"{k}:")
            for row in v:
                print(f"    {row['cumulative_share']:6.1%}  {row['calls']:6d} calls  {row['function']}")
        else:
            print(f"{k:32s} {v}")
    atomic_write_json(Path(__file__).with_name("results.json"), rep)
