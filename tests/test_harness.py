"""The test harness itself: the properties run seeded wherever the suite runs.

Hypothesis loads its own "ci" profile (``derandomize=True``) when it finds a CI environment variable
(``CI``, ``GITHUB_ACTIONS``, ...). Inheriting it, tests/conftest.py's profiles would ignore the session
seed with a HypothesisWarning, an error under ``filterwarnings = error``: every property then fails
on a CI machine while passing on a desk. This runs one property in a child pytest as a CI machine would.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROPERTY = "tests/test_closure.py::test_energy_flux_coefficient_is_trace_of_Q"


@pytest.mark.parametrize("extra", [[], ["--hypothesis-seed=12345"]], ids=["drawn seed", "given seed"])
def test_properties_are_seeded_under_a_ci_environment(extra):
    env = {**os.environ, "CI": "true", "GITHUB_ACTIONS": "true"}
    env.pop("HYPOTHESIS_PROFILE", None)
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", PROPERTY, *extra],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "1 passed" in run.stdout
    seed = extra[0].split("=")[1] if extra else None
    header = next(line for line in run.stdout.splitlines() if line.startswith("hypothesis seed"))
    if seed is not None:
        assert header.startswith(f"hypothesis seed {seed} ")
