"""Instructions per full-API 50-point isotropic θ sweep, counted by valgrind's callgrind: a measure of the
pipeline's work that does not swing with this machine's speed (its wall-clock times do, by up to 2×).

Run:  python benchmarks/bench_instructions.py [sweeps]    (needs valgrind: apt install valgrind; ~1 min)

The sweeps run inside ``functools.reduce``, and callgrind counts only inside that C function
(``--collect-atstart=no --toggle-collect=functools_reduce``): the imports, the build and a first, untimed
sweep are not counted.  Prints the instructions per sweep; the same tree gives the same count to ~0.1 %.
"""
from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
import sys
import tempfile

import numpy as np

CONFIG = {  # the case of bench_isotropic.py (driven, E = 4, square array Δ = .22)
    "closure": "isotropic", "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0},
}


def sweeps(count: int) -> None:
    """The sweeps callgrind counts (run under valgrind by :func:`main`)."""
    from granmodel import Problem, sweep

    problem = Problem.model_validate(CONFIG)
    thetas = list(np.linspace(1.0, 89.0, 50))
    sweep(problem, "vibration.theta_deg", thetas, progress=False)  # builds and loads everything, not counted
    functools.reduce(lambda _, __: sweep(problem, "vibration.theta_deg", thetas, progress=False), range(count), None)


def main(count: int) -> int:
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        print("valgrind is not installed (apt install valgrind): nothing counted")
        return 1
    with tempfile.TemporaryDirectory() as work:
        run = subprocess.run([valgrind, "--tool=callgrind", "--collect-atstart=no", "--toggle-collect=functools_reduce",
                              f"--callgrind-out-file={os.path.join(work, 'out')}", sys.executable, __file__,
                              "--inside", str(count)], capture_output=True, text=True)
    found = re.search(r"Collected : (\d+)", run.stderr)
    if run.returncode != 0 or found is None:
        print(run.stderr[-2000:])
        return 1
    print(f"instructions per full-API 50-point isotropic sweep: {int(found.group(1)) / count / 1e6:.1f} M "
          f"({count} sweeps counted)")
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "--inside":
        sweeps(int(sys.argv[2]))
    else:
        sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 2))
