"""Benchmark of grid maps on one machine and on Dask: a θ × ξ_nt map of the driven Fig 6.36 case
(isotropic model, E = 4, square array), serial vs a local process pool vs a Dask LocalCluster.

Run:  python benchmarks/bench_scale_out.py [--side 50] [--workers 2]   (writes benchmarks/results_scale_out.json)
All three runs in one process, one after the other, so the ratios are measured under the same load;
the results must be identical (checked).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from granmodel import Problem, grid_sweep
from granmodel.io import atomic_write_json

CONFIG = {
    "closure": "isotropic",
    "particles": {"restitution": 0.9},
    "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "spacing_alpha": 0.22, "angle_deg": 90, "size_ratio": 1,
                 "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0, "phase_ntau_deg": 90},
}


def _warm(problem, axes) -> int:
    """A small map on a worker, so that its compiled problem is cached before the timing."""
    return len(grid_sweep(problem, axes, progress=False).solutions)


def main(side: int, workers: int) -> dict:
    from dask.distributed import Client, LocalCluster

    problem = Problem.model_validate(CONFIG)
    axes = {"vibration.theta_deg": list(np.linspace(1.0, 89.0, side)),
            "vibration.phase_nt_deg": list(np.linspace(-90.0, 90.0, side))}
    grid_sweep(problem, {k: v[:2] for k, v in axes.items()}, progress=False)  # compile outside the timing
    runs = {}
    t0 = time.perf_counter()
    runs["serial"] = grid_sweep(problem, axes, progress=False)
    times = {"serial": time.perf_counter() - t0}
    t0 = time.perf_counter()
    runs["pool"] = grid_sweep(problem, axes, progress=False, workers=workers)
    times["pool"] = time.perf_counter() - t0
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.run(_warm, problem, {k: v[:2] for k, v in axes.items()})  # compile on every worker first
        t0 = time.perf_counter()
        runs["dask"] = grid_sweep(problem, axes, progress=False, executor=client)
        times["dask"] = time.perf_counter() - t0
    same = all(np.array_equal(runs["serial"].array(k), r.array(k), equal_nan=True)
               for r in runs.values() for k in ("T_sqrt_base", "beta", "u_t"))
    points = side * side
    report = {"points": points, "workers": workers, "identical_to_serial": bool(same),
              "failures": len(runs["serial"].failures)}
    for name, t in times.items():
        report[f"{name}_s"] = t
        report[f"{name}_points_per_s"] = points / t
        report[f"{name}_speedup"] = times["serial"] / t
    report["note"] = ("pool: spawn-started processes (start-up and per-process CasADi compile included); "
                      "dask: workers warmed by one small map before the timing")
    return report


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--side", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    rep = main(a.side, a.workers)
    for k, v in rep.items():
        print(f"{k:28s} {v}")
    atomic_write_json(Path(__file__).with_name("results_scale_out.json"), rep)
