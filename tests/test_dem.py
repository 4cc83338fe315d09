"""granmodel.dem: the LAMMPS input built from a Problem (pure Python) and, where the optional ``dem``
extra is installed, a few hundred LAMMPS steps (head-on restitution, the moving floor)."""
from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

import numpy as np
import pytest

from granmodel import Problem
from granmodel.dem import INSTALL_HINT, available, build
from granmodel.dem.analysis import Accumulator, block_statistics
from granmodel.dem.builder import (
    OVERLAP_TARGET,
    PARTICLE_MASS,
    SPEED_FACTOR,
    STIFFNESS_MIN,
    calibrated_damping,
    contact_time,
    damping_for_restitution,
    default_stiffness,
    discrete_restitution,
    restitution_for_damping,
)
from granmodel.dem.engine import find_mpiexec
from granmodel.errors import InputError
from granmodel.geometry.lattice import BumpLattice

ROOT = Path(__file__).resolve().parents[1]
FIG51 = ROOT / "examples" / "fig5_1.yaml"
FAST = {"frequency": 5.0, "stiffness": 2.0e4}

needs_lammps = pytest.mark.skipif(not available(), reason=f"LAMMPS (optional dem extra) not installed: {INSTALL_HINT}")
needs_mpi = pytest.mark.skipif(not available() or find_mpiexec() is None,
                               reason=f"LAMMPS with the mpich wheel's mpiexec not installed: {INSTALL_HINT}")


def fig51(**changes) -> Problem:
    p = Problem.from_file(FIG51)
    for k, v in changes.items():
        p = p.replace(k, v)
    return p


def skew_problem() -> Problem:
    return fig51().model_copy(update={"boundary": Problem.model_validate({
        **fig51().model_dump(by_alias=True),
        "boundary": {"kind": "skew", "spacing_t": 0.1, "spacing_alpha": 0.2, "angle_deg": 60.0, "size_ratio": 1.25,
                     "restitution": 0.8}}).boundary})


def _wrap(points, Lx, Ly, xy):
    """Fractional coordinates of points in the (possibly tilted) periodic box, in [0, 1)."""
    v = points[:, 1] / Ly
    u = (points[:, 0] - v * xy) / Lx
    return np.column_stack([u % 1.0, v % 1.0])


@pytest.mark.parametrize("problem", [fig51(), skew_problem()], ids=["square", "skew"])
def test_bumps_sit_on_the_boundary_lattice_over_whole_cells(problem):
    s = build(problem, FAST)
    b = problem.boundary
    sa = b.spacing_t if b.kind == "square" else b.spacing_alpha
    ang = 90.0 if b.kind == "square" else b.angle_deg
    lat = BumpLattice.from_spacings(b.spacing_t, sa, math.radians(ang))
    d = 1.0 / b.size_ratio
    assert s.bump_diameter == pytest.approx(d)
    n1, n2 = s.cells
    Lx, Ly, xy = s.box
    assert min(Lx, Ly) >= 10.0 and len(s.bump_positions) == n1 * n2
    assert Lx == pytest.approx(n1 * lat.a[0] * d) and Ly == pytest.approx(n2 * lat.b[1] * d)
    assert s.area == pytest.approx(n1 * n2 * lat.cell_area * d * d)
    expected = np.array([(i * lat.a + j * lat.b) * d for j in range(n2) for i in range(n1)])
    got, want = _wrap(s.bump_positions[:, :2], Lx, Ly, xy), _wrap(expected, Lx, Ly, xy)
    key = lambda f: np.lexsort(np.round(f.T, 9))  # noqa: E731
    diff = np.abs(got[key(got)] - want[key(want)])
    assert np.minimum(diff, 1.0 - diff).max() < 1e-9
    assert np.allclose(s.bump_positions[:, 2], -0.5 * d)  # crowns at z = 0
    # every bump's nearest periodic neighbour is at the lattice's shortest vector
    shortest = min(np.linalg.norm(lat.a), np.linalg.norm(lat.b), np.linalg.norm(lat.a - lat.b),
                   np.linalg.norm(lat.a + lat.b)) * d
    images = [np.array([i * Lx + j * xy, j * Ly]) for i in (-1, 0, 1) for j in (-1, 0, 1)]
    p0 = s.bump_positions[0, :2]
    dist = min(np.linalg.norm(q - p0 + im) for q in s.bump_positions[1:, :2] for im in images)
    assert dist == pytest.approx(shortest)
    if ang != 90.0:
        assert xy != 0.0 and "prism" in s.create_commands()


@pytest.mark.parametrize("m_t", [0.7, 5.0, 23.3])
def test_particle_number_gives_the_mass_holdup(m_t):
    s = build(fig51(**{"bed.mass_holdup": m_t}), FAST)
    assert s.n_particles == round(m_t * s.area / (math.pi / 6))
    assert abs(s.mass_holdup - m_t) <= 0.5 * (math.pi / 6) / s.area + 1e-12
    assert s.create_commands().count("create_atoms 1 single") == s.n_particles


@pytest.mark.parametrize("e", [0.5, 0.8, 0.9, 0.99])
def test_damping_gives_the_restitution(e):
    k, m = 2.0e5, math.pi / 12
    g = damping_for_restitution(e, k, m)
    assert restitution_for_damping(g, k, m) == pytest.approx(e, rel=1e-13)
    assert g == pytest.approx(2 * math.sqrt(k / m) * -math.log(e) / math.sqrt(math.pi**2 + math.log(e) ** 2))
    dt = contact_time(e, k, m) / 50
    gc = calibrated_damping(e, k, m, dt)
    assert discrete_restitution(gc, k, m, dt) == pytest.approx(e, abs=1e-12)
    assert gc == pytest.approx(g, rel=0.02)  # the step's correction is small
    assert calibrated_damping(1.0, k, m, dt) == 0.0


@pytest.mark.parametrize("changes,frequency", [({}, 5.0), ({"vibration.energy": 9.0}, 5.0), ({}, 3.0),
                                               ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 0.0}, 8.0),
                                               ({"vibration.energy": 0.01}, 5.0)])
def test_default_stiffness_follows_the_floors_peak_speed(changes, frequency):
    p = fig51(**changes)
    s = build(p, {"frequency": frequency})
    v_floor = math.sqrt(2.0 * np.trace(p.beta()))  # Σ_i (A_i ω)² = 2 tr β for a statistical vibration (4.52)
    want = max(STIFFNESS_MIN, PARTICLE_MASS * (SPEED_FACTOR * v_floor / OVERLAP_TARGET) ** 2)
    assert s.stiffness == pytest.approx(want, rel=1e-12) == default_stiffness(s.motion)
    if p.vibration.energy > 1:
        # an undamped head-on bump collision at SPEED_FACTOR × the floor speed overlaps OVERLAP_TARGET σ
        assert SPEED_FACTOR * v_floor * math.sqrt(PARTICLE_MASS / s.stiffness) == pytest.approx(OVERLAP_TARGET)
    else:
        assert s.stiffness == STIFFNESS_MIN
    assert build(p, {"frequency": frequency, "stiffness": 1234.0}).stiffness == 1234.0  # an explicit k_n is kept
    assert f"hooke {s.stiffness!r}" in s.contact_commands()


def test_time_step_is_a_whole_fraction_of_the_period_and_of_the_contact():
    for opts in (FAST, {"frequency": 3.3, "stiffness": 1e5, "samples_per_period": 6}):
        s = build(fig51(), opts)
        assert isinstance(s.steps_per_period, int) and s.steps_per_period % s.options.samples_per_period == 0
        assert s.dt * s.steps_per_period == pytest.approx(s.motion.period, rel=1e-14)
        assert s.dt <= s.contact_time / s.options.steps_per_contact * (1 + 1e-12)
        assert f"timestep {s.dt!r}" in s.model_commands()


def _lammps_velocity(text: str):
    """The floor velocity (t, τ, n) as a function of time, read back from the LAMMPS variables."""
    forms = dict(re.findall(r"variable v([xyz]) equal (.+)", text))
    return lambda t: np.array([eval(forms[c], {"sin": np.sin, "cos": np.cos, "time": t}) for c in "xyz"])


@pytest.mark.parametrize("changes", [
    {"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 0.0},
    {"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 90.0},
    {"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": -90.0},
    {"vibration.theta_deg": 60.0, "vibration.phi_deg": 30.0, "vibration.phase_nt_deg": 40.0,
     "vibration.phase_ntau_deg": -70.0},
    {"vibration.theta_deg": 0.0},
], ids=["nt0", "nt90", "nt-90", "general", "normal"])
def test_base_motion_reproduces_beta_with_the_theorys_phases(changes):
    p = fig51(**changes)
    s = build(p, FAST)
    beta = p.beta()
    assert np.allclose(s.motion.B(), beta, atol=1e-12)
    # the time average of ẋ_i ẋ_j over a period, from the velocity LAMMPS is given, is β (4.52)
    vel = _lammps_velocity(s.model_commands())
    t = np.linspace(0.0, s.motion.period, 400, endpoint=False)
    v = np.array([vel(x) for x in t])
    assert np.allclose(v.T @ v / len(t), beta, atol=1e-9)
    assert np.allclose(v, s.motion.velocity(t), atol=1e-12)
    # phase signs: ξ_nt = ξ_n − ξ_t, ξ_nτ = ξ_n − ξ_τ; velocity is the time derivative of the displacement
    xi = s.motion.phase
    vib = p.vibration
    assert math.cos(xi[2] - xi[0]) == pytest.approx(math.cos(math.radians(vib.phase_nt_deg)))
    if vib.theta_deg > 0:
        assert xi[2] - xi[0] == pytest.approx(math.radians(vib.phase_nt_deg))
    h = 1e-6
    dx = (s.motion.displacement(t + h) - s.motion.displacement(t - h)) / (2 * h)
    assert np.allclose(dx, s.motion.velocity(t), atol=1e-5)


def test_harmonic_vibration_uses_its_own_frequency_and_amplitudes():
    data = fig51().model_dump(by_alias=True)
    data["particles"]["diameter_m"] = 1e-3
    data["vibration"] = {"kind": "harmonic", "frequency_hz": 150.0, "amplitude_n_m": 1e-4, "amplitude_t_m": 5e-5,
                         "phase_n_deg": 30.0, "phase_t_deg": 0.0}
    p = Problem.model_validate(data)
    s = build(p, {"stiffness": 2e4})
    assert s.motion.omega == pytest.approx(2 * math.pi * 150.0 * math.sqrt(1e-3 / 9.81))
    assert np.allclose(s.motion.amplitude, [0.05, 0.0, 0.1])
    assert np.allclose(s.motion.B(), p.beta(), rtol=1e-12, atol=1e-14)
    with pytest.raises(InputError, match="contradicts"):
        build(p, {"frequency": 1.0})


def test_no_particle_starts_below_the_crowns_or_overlapping():
    from scipy.spatial.distance import cdist, pdist

    s = build(fig51(), FAST)
    x = s.particle_positions
    assert (x[:, 2] - 0.5).min() >= s.motion.amplitude[2] + s.options.start_gap - 1e-12
    assert pdist(x).min() >= 1.0
    assert cdist(x, s.bump_positions).min() >= 0.5 + 0.5 * s.bump_diameter


def test_bad_input_is_a_clear_error():
    with pytest.raises(InputError, match="dem.frequency"):
        build(fig51(), {})
    with pytest.raises(InputError, match="too small"):
        build(fig51(), {**FAST, "cells": (1, 1)})
    flat = Problem.model_validate({**fig51().model_dump(by_alias=True), "boundary": {"kind": "flat",
                                                                                     "restitution": 0.9}})
    with pytest.raises(InputError, match="not supported"):
        build(flat, FAST)
    tensor = Problem.model_validate({**fig51().model_dump(by_alias=True),
                                     "vibration": {"kind": "tensor", "beta": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}})
    with pytest.raises(InputError, match="one frequency"):
        build(tensor, FAST)
    with pytest.raises(InputError, match="whole number"):
        build(fig51(), {**FAST, "averaging_periods": 7, "blocks": 5})


def test_the_run_function_is_not_shadowed_by_a_submodule():
    import importlib

    import granmodel.dem

    for name in ("builder", "analysis", "engine", "runner", "worker", "cli"):
        importlib.import_module(f"granmodel.dem.{name}")
    assert callable(granmodel.dem.run) and granmodel.dem.run.__module__ == "granmodel.dem"


def test_lammps_missing_is_a_clear_error_with_the_install_command(monkeypatch, tmp_path):
    import sys

    from granmodel.dem import LammpsUnavailableError, engine, run

    monkeypatch.setattr(engine, "_MODULE", None)
    monkeypatch.setitem(sys.modules, "lammps", None)  # 'import lammps' now fails as when it is not installed
    with pytest.raises(LammpsUnavailableError) as err:
        run(fig51(), FAST, out_dir=tmp_path / "run", progress=False)
    assert INSTALL_HINT in str(err.value) and "LAMMPS" in str(err.value)
    assert not available()
    assert not (tmp_path / "run" / "result.json").exists()


def test_mpi_needs_a_launcher_and_a_positive_rank_count(monkeypatch, tmp_path):
    from granmodel.dem import LammpsUnavailableError, engine
    from granmodel.dem import runner as run_module
    from granmodel.dem.cli import add_commands

    s = build(fig51(), FAST)
    with pytest.raises(InputError, match="ranks >= 1"):
        run_module.run_mpi(s, tmp_path, 0)
    ap = argparse.ArgumentParser()
    add_commands(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(["dem", str(FIG51), "--out", str(tmp_path), "--frequency", "5", "--mpi", "0"])
    with pytest.raises(InputError, match="--mpi"):
        args.func(args)
    monkeypatch.setattr(engine, "find_mpiexec", lambda: None)
    monkeypatch.setattr(engine, "new_instance", lambda log=None: type("L", (), {"has_mpi_support": True,
                                                                              "close": lambda self: None})())
    with pytest.raises(LammpsUnavailableError, match="mpiexec") as err:
        run_module.run_mpi(s, tmp_path, 2)
    assert INSTALL_HINT in str(err.value)
    monkeypatch.setattr(engine, "new_instance", lambda log=None: type("L", (), {"has_mpi_support": False,
                                                                              "close": lambda self: None})())
    with pytest.raises(LammpsUnavailableError, match="built with MPI"):
        run_module.run_mpi(s, tmp_path, 2)


def test_analysis_recovers_known_fields_with_block_errors():
    rng = np.random.default_rng(3)
    area, n = 50.0, 400
    blocks = []
    for _ in range(4):
        acc = Accumulator(0.5)
        for _ in range(30):
            z = rng.exponential(2.0, n)
            v = rng.normal(0.0, [1.0, 2.0, 3.0], size=(n, 3)) + [0.5, 0.0, 0.0]
            acc.add(z, v)
        blocks.append(acc)
    summary, profiles = block_statistics(blocks, area)
    assert summary["mass_holdup"]["value"] == pytest.approx(n * (math.pi / 6) / area)
    assert summary["T_t_base"]["value"] == pytest.approx(1.0, rel=0.1)
    assert summary["T_n_base"]["value"] == pytest.approx(9.0, rel=0.1)
    assert summary["T_base"]["value"] == pytest.approx(14 / 3, rel=0.1)
    assert summary["u_t"]["value"] == pytest.approx(0.5, abs=0.1)
    assert summary["mass_flow_t"]["value"] == pytest.approx(0.5 * n * (math.pi / 6) / area, rel=0.05)
    # exponential heights of mean 2: 99 % below 2 ln 100
    assert summary["beta"]["value"] == pytest.approx(2 * math.log(100), rel=0.05)
    assert 0 < summary["T_base"]["error"] < 0.5
    assert len(profiles["nu"]) == len(profiles["z"]) == len(profiles["nu_err"])
    restored = Accumulator.from_arrays(blocks[0].to_arrays())
    assert restored.summary(area) == blocks[0].summary(area)


def test_cli_registers_dem_and_compare(tmp_path):
    from granmodel.dem.cli import add_commands

    ap = argparse.ArgumentParser()
    add_commands(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(["dem", str(FIG51), "--out", str(tmp_path / "run"), "--frequency", "5"])
    assert args.func.__name__ == "cmd_dem" and args.frequency == 5.0
    assert args.mpi is None
    assert ap.parse_args(["dem", str(FIG51), "--out", "x", "--mpi", "2"]).mpi == 2
    args = ap.parse_args(["compare", str(FIG51), str(tmp_path)])
    with pytest.raises(InputError, match="not complete"):
        args.func(args)


# --- LAMMPS (the optional dem extra) --------------------------------------------------------------

@needs_lammps
def test_head_on_collisions_restitute_e_and_e_w():
    from granmodel.dem.runner import measure_restitution

    s = build(fig51(**{"particles.restitution": 0.85, "boundary.restitution": 0.7}), FAST)
    assert measure_restitution(s, "pp", speed=2.0) == pytest.approx(0.85, abs=1e-6)
    assert measure_restitution(s, "pw", speed=2.0) == pytest.approx(0.7, abs=1e-6)


@needs_lammps
def test_a_few_hundred_steps_move_the_floor_as_the_theory_says():
    from granmodel.dem.engine import new_instance

    p = fig51(**{"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": -90.0, "bed.mass_holdup": 1.0})
    s = build(p, FAST)
    lmp = new_instance()
    try:
        lmp.commands_string(s.input_text())
        steps = 300
        lmp.command(f"run {steps}")
        t = lmp.get_thermo("time")
        # copies: extract_atom returns views of LAMMPS's memory, freed by close()
        x = np.array(lmp.numpy.extract_atom("x"), float)
        v = np.array(lmp.numpy.extract_atom("v"), float)
        typ = np.array(lmp.numpy.extract_atom("type"))
        ids = np.array(lmp.numpy.extract_atom("id"))
        natoms = lmp.get_natoms()
    finally:
        lmp.close()
    assert t == pytest.approx(steps * s.dt)
    assert natoms == s.n_particles + len(s.bump_positions)
    bumps = typ == 2
    first = ids[bumps] - 1  # bumps were created first, in the order of bump_positions
    disp = x[bumps] - s.bump_positions[first]
    disp[:, :2] -= np.round(disp[:, :2] / np.array(s.box[:2])) * np.array(s.box[:2])
    assert np.allclose(disp, s.motion.displacement(t), atol=1e-9)
    assert np.allclose(v[bumps], s.motion.velocity(t), atol=1e-9)
    assert x[~bumps][:, 2].min() > -s.motion.amplitude[2] - 0.5


@needs_lammps
def test_an_interrupted_run_leaves_no_result_and_resumes(tmp_path, monkeypatch):
    from granmodel.dem import runner as run_module
    from granmodel.dem.analysis import Accumulator as Acc

    s = build(fig51(**{"bed.mass_holdup": 1.0}), {**FAST, "equilibration_periods": 2, "averaging_periods": 4,
                                                   "blocks": 2, "samples_per_period": 2})
    calls = {"n": 0}
    original = Acc.add

    def interrupted_add(self, z, v):
        calls["n"] += 1
        if calls["n"] > 5:  # inside the second block
            raise KeyboardInterrupt
        original(self, z, v)

    monkeypatch.setattr(run_module.Accumulator, "add", interrupted_add)
    (tmp_path / "result.json").write_text('{"kind": "granmodel-dem", "from": "an earlier run"}')
    with pytest.raises(KeyboardInterrupt):
        run_module.run_setup(s, tmp_path, progress=False)
    assert not (tmp_path / "result.json").exists()  # neither a new one nor the earlier run's
    assert (tmp_path / "checkpoint.json").exists() and (tmp_path / "in.lammps").exists()
    monkeypatch.setattr(run_module.Accumulator, "add", original)
    resumed = run_module.run_setup(s, tmp_path, progress=False)
    assert (tmp_path / "result.json").exists()
    assert resumed["checks"]["particles_lost"] == 0
    assert resumed["checks"]["mass_holdup_simulated"] == pytest.approx(s.mass_holdup)
    assert resumed["summary"]["mass_holdup"]["value"] == pytest.approx(s.mass_holdup)
    assert 0.0 < resumed["checks"]["max_overlap"] < 0.2


TINY = {**FAST, "equilibration_periods": 2, "averaging_periods": 4, "blocks": 2, "samples_per_period": 2}


@needs_mpi
def test_mpi_run_on_two_ranks_matches_the_serial_run(tmp_path):
    from granmodel.dem.runner import run_setup

    s = build(fig51(**{"bed.mass_holdup": 1.0}), TINY)
    serial = run_setup(s, tmp_path / "serial", progress=False)
    mpi = run_setup(s, tmp_path / "mpi", progress=False, ranks=2)
    assert (tmp_path / "mpi" / "result.json").exists() and serial["checks"]["mpi_ranks"] == 1
    assert mpi["checks"]["mpi_ranks"] == 2
    assert "2 procs" in (tmp_path / "mpi" / "log.lammps").read_text()
    # every particle is gathered from both ranks: the measured hold-up is the simulated one exactly
    assert mpi["summary"]["mass_holdup"]["value"] == pytest.approx(s.mass_holdup, rel=1e-12)
    assert mpi["checks"]["particles_lost"] == 0
    # the same trajectory up to summation order: over 1.2 time units round-off grows to ~1e-11 (measured)
    for key in ("T_sqrt_base", "beta", "nu_max", "T_n_base"):
        assert mpi["summary"][key]["value"] == pytest.approx(serial["summary"][key]["value"], rel=1e-6)
    assert mpi["checks"]["max_overlap"] == pytest.approx(serial["checks"]["max_overlap"], rel=1e-6)


@needs_mpi
def test_the_overlap_is_reduced_over_ranks_and_a_serial_checkpoint_resumes_on_two(tmp_path, monkeypatch):
    import os
    import subprocess
    import sys

    script = (
        "import numpy as np\n"
        "from granmodel.dem.engine import new_instance\n"
        "from granmodel.dem.runner import _OVERLAP, _reduced_max\n"
        "lmp = new_instance()\n"
        "lmp.commands_string('units lj\\natom_style sphere\\nprocessors * * 1\\n"
        "region b block 0 4 0 4 0 4\\ncreate_box 1 b\\ncreate_atoms 1 single 1 1 1\\n"
        "create_atoms 1 single 3 3 1\\n')\n"
        "lmp.commands_string(f'fix {_OVERLAP} all property/atom d_{_OVERLAP} ghost no\\n"
        "variable {_OVERLAP} atom d_{_OVERLAP}\\ncompute {_OVERLAP} all reduce max v_{_OVERLAP}\\nrun 0\\n')\n"
        "rank = lmp.extract_setting('world_rank')\n"
        "print('max', rank, _reduced_max(lmp, 0.5 + rank), lmp.extract_setting('nlocal'), flush=True)\n"
        "lmp.close()\n")
    mpiexec = find_mpiexec()
    env = {**os.environ, "PATH": os.path.dirname(mpiexec) + os.pathsep + os.environ.get("PATH", "")}
    proc = subprocess.run([mpiexec, "-n", "2", sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    lines = sorted(line.split() for line in proc.stdout.splitlines() if line.startswith("max"))
    assert [(r, float(v), int(n)) for _, r, v, n in lines] == [("0", 1.5, 1), ("1", 1.5, 1)]  # rank 1's value

    # a serial run cut off after its first block, finished on two ranks
    from granmodel.dem import runner as run_module
    from granmodel.dem.analysis import Accumulator as Acc

    s = build(fig51(**{"bed.mass_holdup": 1.0}), TINY)
    calls, original = {"n": 0}, Acc.add

    def interrupted_add(self, z, v):
        calls["n"] += 1
        if calls["n"] > 5:
            raise KeyboardInterrupt
        original(self, z, v)

    monkeypatch.setattr(run_module.Accumulator, "add", interrupted_add)
    with pytest.raises(KeyboardInterrupt):
        run_module.run_setup(s, tmp_path, progress=False)
    monkeypatch.setattr(run_module.Accumulator, "add", original)
    assert not (tmp_path / "result.json").exists()
    resumed = run_module.run_setup(s, tmp_path, progress=False, ranks=2)
    assert resumed["checks"]["mpi_ranks"] == 2 and resumed["checks"]["particles_lost"] == 0
    assert "read_restart" in (tmp_path / "log.lammps").read_text()


@needs_mpi
def test_a_failed_mpi_run_is_an_error_and_leaves_no_result(tmp_path, monkeypatch):
    import shutil

    from granmodel.dem import runner as run_module
    from granmodel.errors import GranmodelError

    s = build(fig51(**{"bed.mass_holdup": 1.0}), TINY)
    (tmp_path / "result.json").write_text('{"kind": "granmodel-dem", "from": "an earlier run"}')
    monkeypatch.setattr(run_module.sys, "executable", shutil.which("false"))  # every rank fails at once
    with pytest.raises(GranmodelError, match="MPI run on 2 ranks failed"):
        run_module.run_setup(s, tmp_path, progress=False, ranks=2)
    assert not (tmp_path / "result.json").exists()
