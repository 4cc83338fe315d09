"""The isotropic and anisotropic 50-point θ sweeps through the full API, timed once each (compiled outside
the timing); prints one JSON line with the times and each sweep's β, so that two trees can be compared
in the same time window on a noisy machine:

    git worktree add ../before <commit>
    for i in 1 2 3; do PYTHONPATH=../before python benchmarks/bench_sweeps.py; python benchmarks/bench_sweeps.py; done

Run:  python benchmarks/bench_sweeps.py [isotropic] [anisotropic]
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np

import granmodel
from granmodel import Problem, sweep

CONFIG = {  # the case of bench_isotropic.py (driven, E = 4, square array Δ = .22)
    "closure": "isotropic", "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0},
}


def main(closures) -> dict:
    thetas = list(np.linspace(1.0, 89.0, 50))
    out = {"granmodel": granmodel.__file__}
    for closure in closures:
        problem = Problem.model_validate({**CONFIG, "closure": closure})
        sweep(problem, "vibration.theta_deg", thetas, progress=False)  # builds every mesh outside the timing
        t0 = time.perf_counter()
        result = sweep(problem, "vibration.theta_deg", thetas, progress=False)
        out[f"{closure}_s"] = time.perf_counter() - t0
        out[f"{closure}_failures"] = len(result.failures)
        out[f"{closure}_beta"] = [s.summary["beta"] for s in result.solutions]
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:] or ["isotropic", "anisotropic"])))
