"""Shared fixtures and the Hypothesis budgets.

Profiles (``HYPOTHESIS_PROFILE=deep pytest`` or ``pytest --hypothesis-profile=deep``):

* ``default``: fast, 20 examples for unit properties, 6 for properties that solve beds from a warm
  start or in the fast isotropic model, 2 for those whose every example is a cold anisotropic solve
  (the plugin checker on the second-moment closures);
* ``deep``: 300 examples for unit properties, 30 for every solved-problem property.

Tests take their budget from :func:`budget` / :func:`unit_settings` / :func:`solved_settings`, so the
profile governs every property (a fixed ``@settings(max_examples=...)`` in a test file would ignore it).

Seeds: every session runs the Hypothesis properties with a fresh random seed, printed in the session
header and again after a failure; ``pytest --hypothesis-seed=N`` replays session N exactly (a failing
example is also stored in Hypothesis's example database, ``.hypothesis/``, and replayed first next run).
"""
import copy
import os
import random
from importlib.resources import files
from pathlib import Path

import pytest
from hypothesis import settings

from granmodel.parameters.problem import load_mapping

BUDGETS = {"default": {"unit": 20, "solved": 6, "cold": 2}, "deep": {"unit": 300, "solved": 30, "cold": 30}}
# derandomize=False by name: Hypothesis loads its own "ci" profile (derandomize=True) when it sees a CI
# environment variable, and a profile registered here inherits from the loaded one; derandomized, the
# session seed below would be ignored with a HypothesisWarning, which filterwarnings=error makes a failure
for _name, _budget in BUDGETS.items():
    settings.register_profile(_name, max_examples=_budget["unit"], deadline=None, derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

FIG51 = load_mapping(Path(str(files("granmodel") / "data" / "default.yaml")))  # the Fig 5.1/5.2 case
# the benchmarks' driven case (θ = 54.74°, E = 4, square array Δ = .22, ξ_nt = 0: the floor conveys along t)
DRIVEN = {
    "closure": "isotropic",
    "particles": {"restitution": 0.9},
    "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0},
}


def budget(kind: str) -> int:
    """Examples per property under the active profile: ``kind`` "unit" (cheap), "solved" (solves beds)
    or "cold" (cold anisotropic solves)."""
    name = settings.get_current_profile_name()
    if name in BUDGETS:
        return BUDGETS[name][kind]
    n = settings.default.max_examples  # another profile: its max_examples, a tenth of it for solves
    return n if kind == "unit" else max(2, n // (10 if kind == "solved" else 30))


def unit_settings(**kwargs) -> settings:
    return settings(max_examples=budget("unit"), deadline=None, **kwargs)


def solved_settings(**kwargs) -> settings:
    return settings(max_examples=budget("solved"), deadline=None, **kwargs)


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config):
    """Draw the session's Hypothesis seed unless ``--hypothesis-seed`` gives one (before the Hypothesis
    plugin reads the option, which then forces it on every property without an explicit ``@seed``)."""
    if config.getoption("hypothesis_seed", None) is None and hasattr(config.option, "hypothesis_seed"):
        config.option.hypothesis_seed = str(random.SystemRandom().randrange(2**32))


def _seed_note(config) -> str:
    seed = config.getoption("hypothesis_seed", None)
    return f"hypothesis seed {seed} (replay with: pytest --hypothesis-seed={seed})"


def pytest_report_header(config):
    return [_seed_note(config) + f"; budgets unit={budget('unit')}, solved={budget('solved')}, cold={budget('cold')}"]


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if terminalreporter.stats.get("failed"):
        terminalreporter.write_line(_seed_note(config))


@pytest.fixture
def fig51():
    """Config dict of the Fig 5.1/5.2 cases (θ to be set by the test)."""
    return copy.deepcopy(FIG51)
