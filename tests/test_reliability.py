"""Nothing lost, nothing nonsensical (outputs): atomic strict-JSON writes, sweeps that keep what they
solved, one CLI error path with documented exit codes.

* interrupts: SIGINT at random moments while a result is written over and over to one target, and
  while ``granmodel solve --json`` runs over an existing good file: the target always parses with a
  strict parser and no temporary file is left; SIGINT during ``granmodel sweep``: exit 130, the
  finished points printed and written;
* faults: a write failing part-way (disk full) or interrupted: old file intact, OutputError (or the
  interrupt) raised, no temporary file;
* strict JSON of every output shape (solve, sweep, relax, shear, validate, figures), including
  unconverged and non-finite values (null, with a note);
* sweeps: a point that raises becomes a failed point and the others are solved; values validated
  before the first solve; Ctrl-C returns the finished points;
* CLI misuse: one line and a hint, never a traceback, and the documented exit code.
"""
from __future__ import annotations

import json
import os
import queue
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import granmodel.io as gio
from granmodel import Problem, solve
from granmodel.cli import main
from granmodel.errors import InputError, NoSteadyStateError, OutputError
from granmodel.solution import Solution, SolverReport
from granmodel.studies import sweep as sweep_module
from granmodel.studies.sweep import sweep
from tests.conftest import FIG51

ROOT = Path(__file__).resolve().parents[1]
E_EW = "particles.restitution,boundary.restitution"


def strict_loads(text: str):
    """A strict JSON parser: NaN, Infinity and -Infinity are rejected."""
    def reject(constant):
        raise ValueError(f"non-standard JSON constant {constant}")
    return json.loads(text, parse_constant=reject)


def _no_temp_files(folder: Path) -> list:
    return [p.name for p in Path(folder).iterdir() if p.name.endswith(".tmp")]


@pytest.fixture(scope="module")
def solved():
    return solve(Problem.model_validate(FIG51))


@pytest.fixture
def config(tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(FIG51))
    return cfg


def _child_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


# --- atomic writes: faults ----------------------------------------------------------------------
def test_a_write_failing_part_way_leaves_the_old_file_and_no_temp_file(tmp_path, monkeypatch, solved):
    target = tmp_path / "good.json"
    solved.to_json(target)
    before = target.read_bytes()

    def half_then_disk_full(fh, data):
        fh.write(data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(gio, "_write", half_then_disk_full)
    with pytest.raises(OutputError, match="No space left on device"):
        solved.to_json(target)
    with pytest.raises(OutputError):
        gio.atomic_write_json(target, {"x": list(range(1000))})
    assert target.read_bytes() == before and strict_loads(target.read_text())["status"] == "converged"
    assert _no_temp_files(tmp_path) == []


def test_an_interrupted_write_leaves_the_old_file_and_no_temp_file(tmp_path, monkeypatch):
    target = tmp_path / "good.json"
    gio.atomic_write_json(target, {"good": True})

    def half_then_interrupt(fh, data):
        fh.write(data[: len(data) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr(gio, "_write", half_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        gio.atomic_write_text(target, "x" * 100_000)
    assert strict_loads(target.read_text()) == {"good": True} and _no_temp_files(tmp_path) == []


def test_a_figure_failing_part_way_leaves_the_old_png(tmp_path):
    import matplotlib.pyplot as plt

    target = tmp_path / "f.png"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    gio.atomic_savefig(fig, target, dpi=50)
    before = target.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"

    class Broken:
        def savefig(self, fh, **kwargs):
            fh.write(b"\x89PNG partial")
            raise OSError(28, "No space left on device")

    with pytest.raises(OutputError):
        gio.atomic_savefig(Broken(), target)
    plt.close(fig)
    assert target.read_bytes() == before and _no_temp_files(tmp_path) == []


def test_unwritable_targets_are_output_errors(tmp_path):
    with pytest.raises(OutputError, match="folder"):
        gio.atomic_write_json(tmp_path / "missing" / "o.json", {})
    with pytest.raises(OutputError, match="directory"):
        gio.atomic_write_json(tmp_path, {})
    with pytest.raises(OutputError, match="JSON"):
        gio.atomic_write_json(tmp_path / "o.json", {"x": object()})
    assert not (tmp_path / "o.json").exists() and _no_temp_files(tmp_path) == []


def test_an_existing_file_keeps_its_permissions(tmp_path):
    target = tmp_path / "o.json"
    target.write_text("{}")
    os.chmod(target, 0o640)
    gio.atomic_write_json(target, {"a": 1})
    assert (target.stat().st_mode & 0o777) == 0o640 and strict_loads(target.read_text()) == {"a": 1}


# --- atomic writes: SIGINT ------------------------------------------------------------------------
WRITER = r"""
import os
import sys
from granmodel import Problem, solve
from granmodel.io import atomic_write_json
from tests.conftest import FIG51

target = sys.argv[1]
sol = solve(Problem.model_validate(FIG51))
big = sol.to_dict()
big["padding"] = [[0.1 * i + j for i in range(1000)] for j in range(40)]  # a write of about 1 MB
sol.to_json(target)
print("ready", flush=True)
n, resumed = 0, False
while True:
    try:
        if resumed:  # inside the try: the parent sends the next interrupt only after this line
            print("running", flush=True)
            resumed = False
        while True:
            if n % 2:
                atomic_write_json(target, big)
            else:
                sol.to_json(target)
            n += 1
    except KeyboardInterrupt as exc:  # where did it land: inside the atomic write or between writes?
        tb, inside = exc.__traceback__, False
        while tb is not None:
            inside |= tb.tb_frame.f_code.co_filename.endswith(os.path.join("granmodel", "io.py"))
            tb = tb.tb_next
        print(f"interrupted {n} {'inside' if inside else 'between'}", flush=True)
    if sys.stdin.readline().strip() != "go":
        break
    resumed = True
atomic_write_json(target, big)  # the big shape once to completion (an interrupt mostly lands inside one)
print("final", flush=True)
"""


def _lines(proc) -> queue.Queue:
    """The child's stdout lines, read by a thread, so that waiting for one can time out (a blocking
    readline on a child that never answers would hang the suite)."""
    if not hasattr(proc, "lines"):
        proc.lines = queue.Queue()

        def pump():
            for line in proc.stdout:
                proc.lines.put(line)
            proc.lines.put(None)

        threading.Thread(target=pump, daemon=True).start()
    return proc.lines


def _wait_line(proc, prefix: str, timeout: float = 120.0, nudge=None) -> str:
    """The next line starting with ``prefix``; ``nudge()`` is called when none came for 90 s (a SIGINT
    that the child did not act on is sent again: counted by the caller), at most ``timeout`` in all."""
    start, last = time.monotonic(), time.monotonic()
    lines = _lines(proc)
    while time.monotonic() - start < timeout:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            if nudge is not None and time.monotonic() - last > 90.0:
                nudge()
                last = time.monotonic()
            continue
        if line is None:
            raise AssertionError(f"child ended: {proc.stderr.read()}")
        if line.startswith(prefix):
            return line
    raise AssertionError(f"no '{prefix}' from the child within {timeout:g} s")


def _stop(proc) -> str:
    """End a child started here (it reads 'stop' after its last trial; else kill it by its handle);
    its stderr."""
    try:
        if proc.stdin is not None:
            proc.stdin.close()
        proc.wait(timeout=60)
    except (OSError, ValueError, subprocess.TimeoutExpired):
        proc.kill()
        proc.wait(timeout=60)
    return _close(proc)


def _close(proc) -> str:
    """Drain the stdout reader, close the child's pipes; its stderr."""
    if hasattr(proc, "lines"):
        try:
            while proc.lines.get(timeout=30) is not None:
                pass
        except queue.Empty:
            pass
    err = proc.stderr.read() or ""
    for pipe in (proc.stdout, proc.stderr):
        pipe.close()
    return err


def _finish(proc, timeout: float = 120.0) -> tuple[str, str]:
    """Wait for a child to end; (the stdout lines not yet read, stderr)."""
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=60)
        raise AssertionError(f"child did not end within {timeout:g} s") from None
    rest, lines = [], _lines(proc)
    while (line := lines.get(timeout=30)) is not None:
        rest.append(line)
    if proc.stdin is not None:
        proc.stdin.close()
    return "".join(rest), _close(proc)


TRIALS = 30


def test_sigint_during_repeated_writes_never_damages_the_target(tmp_path):
    target = tmp_path / "result.json"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=_child_env())
    rng = random.Random(11)
    shapes, writes, inside, resent = set(), [], 0, []
    try:
        _wait_line(proc, "ready")
        last = TRIALS - 1
        for trial in range(TRIALS):
            time.sleep(rng.uniform(0.0, 0.25))
            proc.send_signal(signal.SIGINT)
            _, n, where = _wait_line(proc, "interrupted", nudge=lambda: (resent.append(1),
                                                                         proc.send_signal(signal.SIGINT))).split()
            writes.append(int(n))
            inside += where == "inside"
            data = strict_loads(target.read_text())  # a complete, strict file every time
            assert data["status"] == "converged" and data["summary"]["converged"] is True
            shapes.add("padding" in data)
            assert _no_temp_files(tmp_path) == []
            proc.stdin.write("go\n" if trial < last else "stop\n")
            proc.stdin.flush()
            if trial < last:  # the child has left its wait for 'go' (else, on a loaded machine, the next
                _wait_line(proc, "running")  # interrupt could land in that wait, outside the loop's try)
        # the big write takes most of the loop's time, so on a loaded machine the interrupts may all land
        # inside big writes (the target then holds the small shape every time: 0.95^30 ≈ 20 % of runs when
        # the big write is 95 % of the time); the big shape is read back complete from a last, whole write
        _wait_line(proc, "final")
        final = strict_loads(target.read_text())
        assert final["status"] == "converged" and len(final["padding"]) == 40
    finally:
        _stop(proc)
    assert writes[-1] >= 1 and len(shapes) >= 1  # complete strict files were read back after every interrupt
    assert inside >= TRIALS // 3, f"only {inside} of {TRIALS} interrupts landed inside a write"
    # An interrupt the child never acted on was seen once in ~200 trials while this was built (cause
    # not found); it is re-sent after 90 s (a loaded machine can take 20 s for one solve) so the test cannot
    # hang, and must stay rare:
    assert len(resent) <= 2, f"{len(resent)} of {TRIALS} interrupts were lost and sent again"


SOLVER_LOOP = r"""
import sys
from granmodel.cli import main
import granmodel.plotting, granmodel.simulation  # noqa: F401 - imported once: a real CLI run is one-shot,
# and an import interrupted half-way would stay broken in this long-lived child

cfg, target = sys.argv[1:3]
print("ready", flush=True)
resumed = False
while True:
    try:
        if resumed:  # inside the try: the parent sends the next interrupt only after this line
            print("running", flush=True)
            resumed = False
        rc = main(["solve", cfg, "--json", target])
        if rc == 0:
            continue
        print(f"interrupted {rc}", flush=True)
    except KeyboardInterrupt:  # outside main (between two runs)
        print("interrupted outside", flush=True)
    if sys.stdin.readline().strip() != "go":
        break
    resumed = True
"""


def test_sigint_during_solve_json_keeps_the_good_file_and_exits_130(tmp_path, config, solved):
    """The reported defect: Ctrl-C during `solve --json` emptied an existing good file (22 of 32)."""
    target = tmp_path / "out.json"
    solved.to_json(target)
    proc = subprocess.Popen([sys.executable, "-c", SOLVER_LOOP, str(config), str(target)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=_child_env())
    rng = random.Random(7)
    codes, resent = [], []
    try:
        _wait_line(proc, "ready")
        last = 11
        for trial in range(12):
            time.sleep(rng.uniform(0.2, 1.0))
            proc.send_signal(signal.SIGINT)
            codes.append(_wait_line(proc, "interrupted", nudge=lambda: (resent.append(1),
                                                                        proc.send_signal(signal.SIGINT))).split()[1])
            assert strict_loads(target.read_text())["summary"]["converged"] is True
            assert _no_temp_files(tmp_path) == []
            proc.stdin.write("go\n" if trial < last else "stop\n")
            proc.stdin.flush()
            if trial < last:  # the child has left its wait for 'go' (else, on a loaded machine, the next
                _wait_line(proc, "running")  # interrupt could land in that wait, outside the loop's try)
    finally:
        err = _stop(proc)
    assert set(codes) <= {"130", "outside"} and codes.count("130") >= 6  # inside main: exit 130
    assert len(resent) <= 1, f"{len(resent)} of 12 interrupts were lost and sent again"
    assert "Traceback" not in err


SWEEPER = r"""
import sys
from granmodel.cli import main
import granmodel.studies.sweep as sw

original = sw.solve_point


def counted(*args, **kwargs):
    sol = original(*args, **kwargs)
    print("done", flush=True)
    return sol


sw.solve_point = counted
sys.exit(main(sys.argv[1:]))
"""


def test_sigint_during_a_sweep_saves_the_finished_points_and_exits_130(tmp_path, config):
    out = tmp_path / "sweep.json"
    proc = subprocess.Popen([sys.executable, "-c", SWEEPER, "sweep", str(config), "--field", "vibration.theta_deg",
                             "--values", "0:90:61", "--quiet", "--json", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=_child_env())
    for _ in range(3):
        _wait_line(proc, "done")
    proc.send_signal(signal.SIGINT)
    stdout, stderr = _finish(proc)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    data = strict_loads(out.read_text())
    n = len(data["points"])
    assert data["interrupted"] is True and data["complete"] is False and 2 <= n < 61
    assert len(data["table"]["T_sqrt_base"]) == n and all(p["status"] == "converged" for p in data["points"])
    assert data["problem"]["bed"]["mass_holdup"] == FIG51["bed"]["mass_holdup"]
    assert f"wrote {out} ({n} of 61 points)" in stdout
    assert sum(1 for line in stdout.splitlines() if line.rstrip().endswith("converged")) == n  # printed too


# --- sweeps keep what they solved -----------------------------------------------------------------
def test_a_point_that_raises_becomes_a_failed_point_and_the_sweep_goes_on():
    problem = Problem.model_validate(FIG51)
    result = sweep(problem, E_EW, [0.9, 1.0, 0.8], progress=False)  # e = e_w = 1: no steady state
    assert result.complete and not result.interrupted
    assert result.statuses == ["converged", "not_converged", "converged"] and result.failures == [1.0]
    failed = result.solutions[1]
    assert failed.summary["state"] == "failed" and "NoSteadyStateError" in failed.solver.message
    assert failed.flags[0].startswith("failed: NoSteadyStateError")
    table = result.table()
    assert np.isnan(table["T_sqrt_base"][1]) and np.all(np.isfinite(table["T_sqrt_base"][[0, 2]]))
    assert table["converged"].tolist() == [True, False, True] and table["status"][1] == "not_converged"
    alone = solve(problem.replace(E_EW, 0.8))
    assert result.solutions[2].summary["T_sqrt_base"] == pytest.approx(alone.summary["T_sqrt_base"], rel=1e-8)
    data = strict_loads(gio.dumps_strict(result.to_dict()))
    assert data["table"]["T_sqrt_base"][1] is None and "table.T_sqrt_base" in data["non_finite"]["where"]
    assert data["table"]["converged"] == [True, False, True]
    assert data["points"][1]["status"] == "not_converged" and "no steady state" in data["points"][1]["solver"]["message"]


def test_a_raising_model_and_stop_on_error(monkeypatch):
    problem = Problem.model_validate(FIG51)
    original = sweep_module.Simulation.solve

    def flaky(self, warm_start=None, predicted=None):
        if self.problem.vibration.theta_deg == 30.0:
            raise RuntimeError("isotropic initial guess did not converge")
        return original(self, warm_start, predicted)

    monkeypatch.setattr(sweep_module.Simulation, "solve", flaky)
    values = [0.0, 30.0, 60.0]
    result = sweep(problem, "vibration.theta_deg", values, progress=False)
    assert result.statuses == ["converged", "not_converged", "converged"]
    assert "RuntimeError: isotropic initial guess" in result.solutions[1].solver.message
    stopped = sweep(problem, "vibration.theta_deg", values, progress=False, stop_on_error=True)
    assert stopped.statuses == ["converged", "not_converged"] and "stopped at" in stopped.stopped
    assert not stopped.complete and stopped.done == [0.0, 30.0]


def test_values_are_validated_before_the_first_solve(monkeypatch):
    calls = []
    monkeypatch.setattr(sweep_module.Simulation, "solve", lambda self, warm_start=None: calls.append(1))
    problem = Problem.model_validate(FIG51)
    with pytest.raises(InputError, match="95"):
        sweep(problem, "vibration.theta_deg", [80.0, 85.0, 90.0, 95.0], progress=False)
    with pytest.raises(InputError, match="no field"):
        sweep(problem, "vibration.nothing", [1.0], progress=False)
    with pytest.raises(InputError, match="no values"):
        sweep(problem, "vibration.theta_deg", [], progress=False)
    assert calls == []


def test_ctrl_c_in_a_sweep_returns_the_finished_points(monkeypatch, config, tmp_path, capsys):
    original = sweep_module.solve_point
    count = []

    def interrupt_third(*args, **kwargs):
        count.append(1)
        if len(count) == 3:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(sweep_module, "solve_point", interrupt_third)
    result = sweep(Problem.model_validate(FIG51), "vibration.theta_deg", [0.0, 10.0, 20.0, 30.0], progress=False)
    assert result.interrupted and result.done == [0.0, 10.0] and result.statuses == ["converged"] * 2
    count.clear()
    out = tmp_path / "s.json"
    assert main(["sweep", str(config), "--field", "vibration.theta_deg", "--values", "0,10,20,30", "--quiet",
                 "--json", str(out)]) == 130
    data = strict_loads(out.read_text())
    assert data["interrupted"] and data["values"] == [0.0, 10.0, 20.0, 30.0] and len(data["points"]) == 2
    assert "interrupted" in capsys.readouterr().err


def test_cli_sweep_with_a_failed_point_writes_all_points_and_exits_2(config, tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["sweep", str(config), "--field", E_EW, "--values", "0.9,1.0,0.8", "--quiet", "--json",
                 str(out)]) == 2
    captured = capsys.readouterr()
    assert "no steady state" in captured.err and "Traceback" not in captured.err
    data = strict_loads(out.read_text())
    assert [p["status"] for p in data["points"]] == ["converged", "not_converged", "converged"]
    assert data["failures"] == [1.0] and data["table"]["status"][1] == "not_converged"


# --- status -------------------------------------------------------------------------------------
def _copy(sol, **changes):
    report = SolverReport(**{**sol.solver.__dict__, **changes.pop("solver", {})})
    return Solution(sol.problem, sol.model, dict(sol.summary), report, list(changes.pop("flags", sol.flags)),
                    profiles=dict(sol.profiles), identities=dict(sol.identities))


def test_status_separates_clean_flagged_unconverged_and_compact(solved):
    assert solved.status == "converged" and solved.limit_notes == []
    target = solved.problem.solver.target_error
    coarse = _copy(solved, solver={"error_estimate": 1000 * target})
    assert coarse.status == "flagged" and coarse.limit_notes[0].startswith("error_estimate_above_target")
    unknown = _copy(solved, solver={"error_estimate": float("inf")})
    assert unknown.status == "flagged" and unknown.limit_notes[0].startswith("error_estimate_unavailable")
    moment = _copy(solved, flags=["non_realisable_second_moment: T I + K̂ has eigenvalue -0.1 <= 0 at z = 1"])
    assert moment.status == "flagged"
    assert _copy(solved, flags=["inclined_truncated_top: documented domain"]).status == "converged"
    assert _copy(solved, solver={"converged": False}).status == "not_converged"
    compact = solve(Problem.model_validate(FIG51).replace("vibration.energy", 0.0))
    assert compact.status == "compact" and compact.to_dict()["status"] == "compact"


def test_cli_exits_2_for_a_flagged_result(config, monkeypatch, capsys, solved):
    import granmodel.simulation as simulation

    flagged = _copy(solved, solver={"error_estimate": 1.0})
    monkeypatch.setattr(simulation, "solve", lambda problem, warm_start=None: flagged)
    assert main(["solve", str(config)]) == 2
    text = capsys.readouterr().out
    assert "status: flagged" in text and "error_estimate_above_target" in text


# --- strict JSON of every output shape --------------------------------------------------------------
def test_non_finite_results_are_written_as_null_with_a_note(tmp_path, solved):
    summary = {**solved.summary, "T_sqrt_base": float("nan"), "converged": False}
    report = SolverReport(**{**solved.solver.__dict__, "converged": False, "residual": float("inf"),
                             "error_estimate": float("inf")})
    profiles = {k: np.asarray(v, float).copy() for k, v in solved.profiles.items()}
    profiles["nu"][3] = np.nan
    broken = Solution(solved.problem, solved.model, summary, report, ["not converged: stopped"], profiles=profiles,
                      identities={**solved.identities, "energy_balance": float("nan")})
    broken.to_json(tmp_path / "b.json")
    data = strict_loads((tmp_path / "b.json").read_text())
    assert data["status"] == "not_converged" and data["summary"]["T_sqrt_base"] is None
    assert data["solver"]["error_estimate"] is None and data["solver"]["residual"] is None
    assert data["profiles"]["nu"][3] is None and data["profiles"]["nu"][2] is not None
    note = [f for f in data["flags"] if f.startswith("non_finite")]
    assert len(note) == 1 and "summary.T_sqrt_base" in note[0] and "did not converge" in note[0]
    gio.atomic_write_json(tmp_path / "rows.json", [{"a": 1.0}, {"a": float("-inf")}])
    rows = strict_loads((tmp_path / "rows.json").read_text())
    assert rows[1]["a"] is None and rows[1]["non_finite"]["where"] == ["a"] and "non_finite" not in rows[0]


def test_an_unavailable_error_estimate_is_null_and_flagged(solved):
    data = strict_loads(json.dumps(_copy(solved, solver={"error_estimate": float("inf")}).to_dict(), allow_nan=False))
    assert data["solver"]["error_estimate"] is None and data["status"] == "flagged"
    assert any(f.startswith("error_estimate_unavailable") for f in data["flags"])
    assert any(f.startswith("non_finite: solver.error_estimate") for f in data["flags"])


def test_every_cli_output_is_strict_json(tmp_path, config):
    files = {}
    files["solve"] = tmp_path / "solve.json"
    assert main(["solve", str(config), "--json", str(files["solve"])]) == 0
    files["sweep"] = tmp_path / "sweep.json"
    assert main(["sweep", str(config), "--field", E_EW, "--values", "0.9,1.0", "--quiet", "--json",
                 str(files["sweep"]), "--plot", str(tmp_path / "sweep.png")]) == 2
    files["relax"] = tmp_path / "relax.json"
    assert main(["relax", "--restitution", "0.8", "--json", str(files["relax"])]) == 0
    files["shear"] = tmp_path / "shear.json"
    assert main(["shear", "--restitution", "0.8", "--nu", "0.1,0.3", "--json", str(files["shear"])]) == 0
    files["validate"] = tmp_path / "validate.json"
    assert main(["validate", "--boundaries", "flat", "--examples", "1", "--quiet", "--json",
                 str(files["validate"])]) == 0
    figures = tmp_path / "figures"
    assert main(["figures", "--out", str(figures), "--only", "2.1,2.5,2.9", "--quiet"]) == 0
    files.update({p.name: p for p in figures.glob("*.json")})
    assert {"fig2_1.json", "fig2_5.json", "fig2_9.json"} <= set(files)
    for name, path in files.items():
        text = path.read_text()
        strict_loads(text)  # NaN / Infinity rejected
    assert strict_loads(files["solve"].read_text())["status"] == "converged"
    assert strict_loads(files["sweep"].read_text())["table"]["status"] == ["converged", "not_converged"]
    assert _no_temp_files(tmp_path) == [] and _no_temp_files(figures) == []


def test_figure_sweep_json_is_strict(tmp_path):
    """A figure drawn from a sweep (NaN where a point failed) writes strict JSON with the statuses."""
    from granmodel.figures.chapter5 import SweepFigure, _config, sweep_figures

    fig = SweepFigure("9.1", "test", E_EW, [0.9, 1.0], {"base": {}}, {"T_sqrt_base": "-"}, "e", "T")
    failures = sweep_figures(tmp_path, [fig], _config, None, progress=False)
    assert failures == ["9.1 base particles.restitution,boundary.restitution=1"]
    data = strict_loads((tmp_path / "fig9_1.json").read_text())
    assert data["base"]["T_sqrt_base"][1] is None and data["base"]["status"] == ["converged", "not_converged"]
    assert (tmp_path / "fig9_1.png").stat().st_size > 1000


# --- the CLI's one error path ---------------------------------------------------------------------
MISUSE = [  # (argv with {cfg}, {bad}, {tmp}; exit code; a phrase of the message)
    (["solve", "{tmp}/missing.yaml"], 1, "cannot read config"),
    (["solve", "{bad}"], 1, "bad.yaml"),
    (["solve", "{cfg}", "--json", "{tmp}/no/such/dir/o.json"], 3, "cannot write"),
    (["solve", "{cfg}", "--json", "{tmp}"], 3, "is a directory"),
    (["figures", "--only", "9.9", "--out", "{tmp}/figs"], 1, "valid: 2.1, 2.2"),
    (["figures", "--only", "", "--out", "{tmp}/figs"], 1, "no figure number"),
    (["sweep", "{cfg}", "--field", "vibration.theta_deg", "--values", "80,85,90,95"], 1, "value 95"),
    (["sweep", "{cfg}", "--field", "vibration.nothing", "--values", "1,2"], 1, "no field"),
    (["relax", "--restitution", "0.8", "--kappa0", "1,2"], 1, "six"),
    (["nonsense"], 1, "invalid choice"),
    (["solve"], 1, "required"),
    (["sweep", "{cfg}", "--values", "1,2"], 1, "--field"),
]


@pytest.mark.parametrize("argv,code,phrase", MISUSE, ids=[" ".join(m[0])[:40] for m in MISUSE])
def test_cli_misuse_gives_one_line_a_hint_and_the_exit_code(argv, code, phrase, tmp_path, config, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("bed: {mass_holdup: [1\n")
    argv = [a.format(cfg=config, bad=bad, tmp=tmp_path) for a in argv]
    assert main(argv) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err and phrase in err
    assert any(line.startswith("error: ") for line in err.splitlines())
    assert any(line.startswith("hint: ") for line in err.splitlines())
    assert not (tmp_path / "figs").exists() or not any((tmp_path / "figs").iterdir())  # nothing made
    assert not list(tmp_path.rglob("*.tmp"))


def test_debug_shows_the_traceback(tmp_path, capsys):
    assert main(["--debug", "solve", str(tmp_path / "missing.yaml")]) == 1
    assert "Traceback" in capsys.readouterr().err
    assert main(["solve", str(tmp_path / "missing.yaml"), "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_no_steady_state_is_an_input_error_without_traceback(tmp_path, capsys):
    cfg = tmp_path / "elastic.yaml"
    cfg.write_text(yaml.safe_dump({**FIG51, "particles": {**FIG51["particles"], "restitution": 1.0},
                                   "boundary": {**FIG51["boundary"], "restitution": 1.0}}))
    with pytest.raises(NoSteadyStateError):
        solve(Problem.from_file(cfg))
    assert main(["solve", str(cfg), "--json", str(tmp_path / "o.json")]) == 1
    err = capsys.readouterr().err
    assert "no steady state" in err and "restitution" in err and "Traceback" not in err
    assert not (tmp_path / "o.json").exists()


def test_the_console_script_prints_no_traceback_and_documents_exit_codes(tmp_path):
    run = subprocess.run([sys.executable, "-m", "granmodel.cli", "solve", str(tmp_path / "missing.yaml")],
                         capture_output=True, text=True, cwd=ROOT, env=_child_env(), timeout=120)
    assert run.returncode == 1 and "Traceback" not in run.stderr and run.stderr.startswith("error: ")
    helped = subprocess.run([sys.executable, "-m", "granmodel.cli", "--help"], capture_output=True, text=True,
                            cwd=ROOT, env=_child_env(), timeout=120)
    assert helped.returncode == 0
    for code in ("0", "1", "2", "3", "130"):
        assert f"\n  {code} " in helped.stdout


def test_the_deep_isotropic_bed_with_an_infinite_error_estimate_is_flagged_and_strict(tmp_path, monkeypatch):
    """The reported case: m_t = 200 was 'converged' with error_estimate: Infinity in its JSON.

    Since the half-mesh start is packed from the fine collocation polynomials, the half-mesh solve of this
    bed converges and its estimate is finite and below target (checked first); the unavailable estimate
    (a half-mesh solve that fails) is then forced, to check that it is still flagged and written strictly."""
    from granmodel.simulation import Simulation

    deep = Problem.model_validate({**FIG51, "bed": {**FIG51["bed"], "mass_holdup": 200}})
    sol = solve(deep)
    assert sol.status == "converged" and sol.solver.error_estimate <= deep.solver.target_error
    assert sol.solver.mesh_intervals > 128 and "mesh refined from" in sol.solver.message  # refined, to the
    # meshes its error model predicts (docs/solver.md; 184 intervals, where doubling reached 256)
    monkeypatch.setattr(Simulation, "_error_estimate", lambda self, out, summary, *starts: (float("inf"), None))
    sol = solve(deep)
    assert sol.converged and sol.status == "flagged"
    # an unavailable estimate predicts no mesh: doubled each time (32 -> 64 -> 128 -> 256), not grown by one
    assert sol.solver.mesh_intervals == deep.solver.max_mesh_intervals == 256
    assert sol.solver.message.count("mesh refined from") == 3, sol.solver.message
    sol.to_json(tmp_path / "deep.json")
    data = strict_loads((tmp_path / "deep.json").read_text())
    assert data["status"] == "flagged" and data["solver"]["error_estimate"] is None
    assert any(f.startswith(("error_estimate_unavailable", "error_estimate_above_target")) for f in data["flags"])
