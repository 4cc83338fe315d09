"""Paths no other test executed: ``granmodel demo``, ``granmodel validate`` (also as the installed
console script, without the test extras), the anisotropic truncation deepening and the sweep's step
halving.  Public behaviour only (``granmodel.cli.main``, ``Problem``, ``solve``, ``sweep``, the Solution).
"""
import json
import os
import subprocess
import sys
from importlib.metadata import requires
from pathlib import Path

import pytest

from granmodel import Problem, solve, sweep
from granmodel.cli import main
from tests.conftest import FIG51

TOP_VOLUME_FRACTION = 1e-6  # the top of the bed (Chapter 6): deepen while ν at the truncation ζ_top exceeds it


def _anisotropic(**changes) -> Problem:
    p = Problem.model_validate({**FIG51, "closure": "anisotropic", "solver": {"error_estimate": False}})
    for path, value in changes.items():
        p = p.replace(path, value)
    return p


# --- granmodel demo -------------------------------------------------------------------------------
def test_demo_writes_converged_json_and_plot(tmp_path, capsys):
    out = tmp_path / "demo-out"
    assert main(["demo", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["demo.json", "demo.png"]
    data = json.loads((out / "demo.json").read_text())
    assert data["summary"]["converged"] is True and data["solver"]["converged"] is True
    assert data["solver"]["residual"] < 1e-9
    # it is the documented default case (θ = 54.74°, E = 4, m_t = 5 on the square array): the same numbers
    ref = solve(Problem.model_validate(FIG51)).summary
    for key in ("T_sqrt_base", "nu_base", "nu_max", "beta"):
        assert data["summary"][key] == pytest.approx(ref[key], rel=1e-9)
    assert (out / "demo.png").stat().st_size > 10_000
    text = capsys.readouterr().out
    assert "granmodel demo" in text and "T_sqrt_base" in text and f"wrote {out / 'demo.json'}" in text


# --- granmodel validate ---------------------------------------------------------------------------
def test_validate_command_reports_and_writes_json(tmp_path, capsys):
    out = tmp_path / "v.json"
    assert main(["validate", "--closures", "isotropic", "--boundaries", "square", "--examples", "5",
                 "--quiet", "--json", str(out)]) == 0
    reports = json.loads(out.read_text())["reports"]
    assert [(r["kind"], r["plugin"]) for r in reports] == [("closure", "isotropic"), ("boundary", "square")]
    assert all(r["passed"] and r["verdict"] == "PASSED" and not r["skipped"] for r in reports)
    assert all(res["status"] == "passed" for r in reports for res in r["results"])
    assert any(res["name"].startswith("solved problems") for r in reports for res in r["results"])
    assert "2 passed, 0 failed" in capsys.readouterr().out


def test_validate_command_fails_on_an_unknown_plugin(capsys):
    assert main(["validate", "--closures", "no_such_closure", "--boundaries", "", "--quiet"]) == 1
    assert "no_such_closure" in capsys.readouterr().err


def test_hypothesis_is_a_runtime_requirement():
    """``granmodel validate`` runs granmodel.testing, which needs Hypothesis: a plain install must have it."""
    reqs = requires("granmodel") or []
    runtime = [r for r in reqs if "extra ==" not in r]
    assert any(r.lower().startswith("hypothesis") for r in runtime), reqs
    assert not any(r.lower().startswith("pytest") for r in runtime)  # the test tooling stays an extra


BLOCK_TEST_EXTRAS = """
import sys
class _NoTestExtras:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"pytest", "_pytest", "tests"}:
            raise ImportError(f"{name} is a test extra, not available on a plain install")
sys.meta_path.insert(0, _NoTestExtras())
from granmodel.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _plain_env():
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "HYPOTHESIS"))}
    env.pop("PYTHONPATH", None)
    return env


def test_validate_runs_on_the_installed_package_without_test_extras(tmp_path):
    """In a fresh interpreter, outside the repository, with pytest and the test package made unimportable."""
    out = tmp_path / "v.json"
    proc = subprocess.run([sys.executable, "-c", BLOCK_TEST_EXTRAS, "validate", "--closures", "isotropic",
                           "--boundaries", "flat", "--examples", "3", "--quiet", "--json", str(out)],
                          cwd=tmp_path, env=_plain_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2 passed, 0 failed" in proc.stdout
    assert all(r["passed"] for r in json.loads(out.read_text())["reports"])


def test_installed_console_script_runs_validate(tmp_path):
    script = Path(sys.executable).with_name("granmodel")
    if not script.exists():  # pragma: no cover - e.g. a non-venv layout
        pytest.skip("no granmodel console script next to the interpreter")
    proc = subprocess.run([str(script), "validate", "--closures", "isotropic", "--boundaries", "flat", "--examples",
                           "3", "--quiet"], cwd=tmp_path, env=_plain_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "boundary 'flat': PASSED" in proc.stdout and "2 passed, 0 failed" in proc.stdout


# --- anisotropic truncation deepening -------------------------------------------------------------
@pytest.mark.parametrize("changes", [{"bed.mass_holdup": 11.0},
                                     {"particles.restitution,boundary.restitution": 0.65}],
                         ids=["deep bed m_t = 11", "dissipative e = e_w = 0.65"])
def test_truncation_deepens_until_the_top_is_dilute(changes):
    """At ζ_top = 25 these beds are still denser than ν = 1e-6: the solve is repeated with ζ_top = 35."""
    problem = _anisotropic(**changes)
    assert problem.solver.truncation_depth == 25.0
    sol = solve(problem)
    assert sol.converged and sol.flags == []
    assert sol.solver.message.startswith("truncation deepened from ζ = 25 (ν there ")
    assert sol.problem.solver.truncation_depth == 35.0
    nu_before = float(sol.solver.message.split("(ν there ")[1].split(" ")[0])
    assert nu_before > TOP_VOLUME_FRACTION  # the reason given is the rule's
    ids = sol.identities
    assert ids["base_normal_stress"] < 10 * problem.solver.tolerance and ids["energy_balance"] < 1e-7
    assert ids["mass_integral"] < 1e-5


def test_no_deepening_when_the_top_is_already_dilute():
    sol = solve(_anisotropic())
    assert sol.converged and "truncation deepened" not in sol.solver.message
    assert sol.problem.solver.truncation_depth == 25.0


# --- sweep step halving -----------------------------------------------------------------------------
def test_sweep_rescues_a_failed_step_through_midpoints():
    """A constructed case: with a Newton budget of 5 iterations the cold solve at E = 4 converges and so do
    warm steps of ΔE = 8, but not the warm step E = 4 → 20 (nor a cold solve at 20).  The sweep retries that
    step through its midpoint E = 12 and converges at E = 20 to the bed a full-budget solve finds."""
    tight = _anisotropic(**{"solver.max_iterations": 5})
    start = solve(tight)
    assert start.converged
    direct = solve(tight.replace("vibration.energy", 20.0), warm_start=start)
    assert not direct.converged, "the constructed step no longer fails directly: re-tune the Newton budget"
    result = sweep(tight, "vibration.energy", [4.0, 20.0], progress=False)
    assert result.failures == [] and all(s.converged for s in result.solutions)
    end = result.solutions[-1]
    assert end.problem.vibration.energy == 20.0 and end.problem.solver.max_iterations == 5
    ref = solve(_anisotropic(**{"vibration.energy": 20.0}))
    for key in ("T_sqrt_base", "T_n_base", "T_t_base", "nu_max", "beta"):
        assert end.summary[key] == pytest.approx(ref.summary[key], rel=1e-7)
    assert end.identities["energy_balance"] < 1e-7
