"""Pin new cases: ``python -m tests.pins.make_pins`` solves the cases of tests/pins/cases.py that
pins.json does not hold yet and adds them, leaving every existing pin as it is; ``--all`` re-solves
and rewrites every pin.  Use ``--all`` only when a change to the numbers is intended, and say why in
the commit.
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from granmodel import solve
from tests.pins.cases import cases, problem

PINS = Path(__file__).with_name("pins.json")
PROFILE_STRIDE = 7  # every 7th point of the dense profile grid


def record(name: str) -> dict:
    sol = solve(problem(name))
    if not sol.converged:
        raise RuntimeError(f"pin case {name} did not converge: {sol.solver.message}")
    summary = {k: float(v) for k, v in sol.summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    profiles = {k: np.asarray(v, float)[::PROFILE_STRIDE].tolist() for k, v in sol.profiles.items()}
    return {"summary": summary, "profiles": profiles, "mesh_intervals": sol.solver.mesh_intervals,
            "flags": [f.split(":")[0] for f in sol.flags]}


def main(argv=None) -> None:
    everything = "--all" in (sys.argv[1:] if argv is None else argv)
    data = {} if everything or not PINS.exists() else json.loads(PINS.read_text())
    for name in cases():
        if name not in data:
            data[name] = record(name)
            print(f"pinned {name}")
    with tempfile.NamedTemporaryFile("w", dir=PINS.parent, delete=False, suffix=".tmp") as fh:
        json.dump(data, fh, indent=1)
    Path(fh.name).chmod(0o644)
    Path(fh.name).replace(PINS)
    print(f"wrote {PINS} ({len(data)} cases)")


if __name__ == "__main__":
    main()
