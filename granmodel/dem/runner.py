"""Run a :class:`~granmodel.dem.builder.DEMSetup` through the lammps Python module (serial or MPI).

The run equilibrates for ``equilibration_periods`` whole periods, then averages over
``averaging_periods`` whole periods split into ``blocks`` equal blocks, sampling
``samples_per_period`` times per period at fixed phases.  After equilibration and after every block
it writes a LAMMPS restart file and the block sums (``checkpoint.json`` names both, replaced
atomically), so a run cut off is resumed from its last checkpoint; ``result.json`` is written
(atomically) only when every block is done; a result file left from an earlier run in the folder is
removed when a run starts.

``ranks`` > 1 (``granmodel dem --mpi N``) runs the same input on N MPI ranks: :func:`run_mpi` writes
the job (problem, options, fingerprint) to ``mpi_job.json`` and starts
``mpiexec -n N python -m granmodel.dem.worker DIR/mpi_job.json``; every rank rebuilds the setup, checks
the fingerprint and executes the same commands on ``MPI_COMM_WORLD`` (domains split in x and y only,
``processors * * 1``); snapshots are gathered by atom id on every rank (``gather_atoms``), so every rank
averages the same numbers, and only rank 0 writes files.  The largest overlap, known per rank, is
reduced over ranks by LAMMPS (``compute reduce max`` of a per-atom property) at every checkpoint.
Checkpoints are the same in both modes, so a run may be resumed with another number of ranks.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from granmodel.dem.analysis import Accumulator, block_statistics
from granmodel.dem.builder import BUMP, FLOW, DEMSetup, describe
from granmodel.dem.engine import mpi_launcher, new_instance
from granmodel.errors import GranmodelError, InputError
from granmodel.io import atomic_write_json, atomic_write_text

RESULT, CHECKPOINT, INPUT, MPI_JOB = "result.json", "checkpoint.json", "in.lammps", "mpi_job.json"
_OVERLAP = "gm_overlap"  # per-atom property and compute used to reduce the largest overlap over MPI ranks


def fingerprint(setup: DEMSetup) -> str:
    """Hash of the fresh input: a checkpoint is reused only by the same simulation."""
    return hashlib.sha256(setup.input_text().encode()).hexdigest()[:16]


def max_overlap(lmp, bump_diameter: float) -> float:
    """Largest overlap of any contacting pair now (σ), from ``compute pair/local``."""
    from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY, LMP_TYPE_VECTOR

    dist = lmp.numpy.extract_compute("pairdist", LMP_STYLE_LOCAL, LMP_TYPE_VECTOR)
    types = lmp.numpy.extract_compute("pairtype", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
    if dist is None or types is None or len(np.atleast_1d(dist)) == 0:
        return 0.0
    dist = np.atleast_1d(np.asarray(dist, float))
    types = np.asarray(types, float).reshape(len(dist), 2)
    radius = np.where(types == BUMP, 0.5 * bump_diameter, 0.5)
    return float(max(0.0, np.max(radius.sum(axis=1) - dist)))


def _snapshot(lmp):
    x = np.asarray(lmp.numpy.extract_atom("x"), float)
    v = np.asarray(lmp.numpy.extract_atom("v"), float)
    t = np.asarray(lmp.numpy.extract_atom("type"))
    n = lmp.extract_setting("nlocal")
    flow = t[:n] == FLOW
    return x[:n][flow], v[:n][flow]


def _gathered_snapshot(lmp, flow: np.ndarray):
    """Positions and velocities of all flow particles, ordered by atom id, on every rank (collective)."""
    x = np.array(np.ctypeslib.as_array(lmp.gather_atoms("x", 1, 3)), float).reshape(-1, 3)
    v = np.array(np.ctypeslib.as_array(lmp.gather_atoms("v", 1, 3)), float).reshape(-1, 3)
    return x[flow], v[flow]


def _reduced_max(lmp, value: float) -> float:
    """The largest of every rank's ``value`` (collective): each rank puts its value on one of its atoms."""
    from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR

    prop = lmp.numpy.extract_atom(f"d_{_OVERLAP}")
    n = lmp.extract_setting("nlocal")
    if prop is not None and n:
        prop[:n] = 0.0
        prop[0] = value
    return float(lmp.numpy.extract_compute(_OVERLAP, LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR))


def _load_checkpoint(out: Path, key: str):
    path = out / CHECKPOINT
    if not path.exists():
        return None
    data = json.loads(path.read_text())
    if data.get("fingerprint") != key or not (out / data["restart"]).exists():
        return None
    blocks = []
    if data.get("blocks_file"):
        with np.load(out / data["blocks_file"]) as z:
            for i in range(data["blocks_done"]):
                blocks.append(Accumulator.from_arrays({k[len(f"b{i}_"):]: z[k] for k in z.files
                                                       if k.startswith(f"b{i}_")}))
    return data, blocks


def _save_checkpoint(lmp, out: Path, key: str, periods_done: int, blocks: list, max_ov: float, old: dict | None,
                     writer: bool = True):
    """Restart file (collective) and block sums; only the ``writer`` rank writes the other files."""
    step = int(lmp.get_thermo("step"))
    restart = f"restart.{step}.bin"
    lmp.command(f"write_restart {out / restart}")
    blocks_file = f"blocks.{step}.npz" if blocks else None
    data = {"fingerprint": key, "restart": restart, "periods_done": periods_done, "blocks_done": len(blocks),
            "blocks_file": blocks_file, "max_overlap": max_ov, "step": step}
    if not writer:
        return data
    if blocks:
        arrays = {f"b{i}_{k}": v for i, b in enumerate(blocks) for k, v in b.to_arrays().items()}
        tmp = out / (blocks_file + ".tmp.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, out / blocks_file)
    atomic_write_json(out / CHECKPOINT, data)
    if old:
        for name in (old.get("restart"), old.get("blocks_file")):
            if name and name not in (restart, blocks_file) and (out / name).exists():
                (out / name).unlink()
    return data


def run_setup(setup: DEMSetup, out_dir, progress: bool = True, resume: bool = True, ranks: int = 1) -> dict:
    """Simulate, average and write ``result.json`` in ``out_dir``; returns the result dict.

    ``ranks`` > 1 runs on that many MPI ranks (:func:`run_mpi`)."""
    if ranks is None or ranks == 1:
        return simulate_setup(setup, out_dir, progress, resume)
    return run_mpi(setup, out_dir, ranks, progress=progress, resume=resume)


def simulate_setup(setup: DEMSetup, out_dir, progress: bool = True, resume: bool = True, expected_ranks: int = 1) -> dict:
    """The run itself, in this process (one rank of an MPI job when started by the worker)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    opts = setup.options
    key = fingerprint(setup)
    lmp = new_instance(log=str(out / "log.lammps"))
    rank, nprocs = int(lmp.extract_setting("world_rank")), int(lmp.extract_setting("world_size"))
    if nprocs != expected_ranks:
        lmp.close()
        raise GranmodelError(f"LAMMPS runs on {nprocs} MPI rank(s), {expected_ranks} expected (is this LAMMPS "
                             "built with the MPI library of the mpiexec that started it?)")
    writer = rank == 0
    if writer:
        (out / RESULT).unlink(missing_ok=True)  # an earlier run's result must not pass for this one's
        atomic_write_text(out / INPUT, setup.input_text())
    state = _load_checkpoint(out, key) if resume else None
    done = False
    try:
        split = "processors * * 1\n" if nprocs > 1 else ""  # a bed is layered in z: split the floor only
        if state:
            ck, blocks = state
            lmp.commands_string(f"units lj\natom_style sphere\natom_modify map array\n{split}"
                                f"read_restart {out / ck['restart']}\ncomm_modify vel yes\n")
            periods_done, max_ov = ck["periods_done"], ck["max_overlap"]
        else:
            ck, blocks = None, []
            text = setup.create_commands()
            if split:
                text = text.replace("region box", split + "region box", 1)
            lmp.commands_string(text)
            periods_done, max_ov = 0, 0.0
        lmp.commands_string(setup.model_commands())
        if nprocs > 1:
            lmp.commands_string(f"fix {_OVERLAP} all property/atom d_{_OVERLAP} ghost no\n"
                                f"variable {_OVERLAP} atom d_{_OVERLAP}\n"
                                f"compute {_OVERLAP} all reduce max v_{_OVERLAP}\n")
        lmp.command("run 0")
        flow = None
        if nprocs > 1:
            flow = np.array(np.ctypeslib.as_array(lmp.gather_atoms("type", 0, 1))) == FLOW

        spp, n_samp = setup.steps_per_period, opts.samples_per_period
        chunk = spp // n_samp
        per_block = opts.averaging_periods // opts.blocks
        total = opts.equilibration_periods + opts.averaging_periods
        bar = None
        if progress and writer:
            from tqdm import tqdm

            bar = tqdm(total=total, initial=periods_done, unit="period", desc="DEM", dynamic_ncols=True)
        acc = Accumulator(opts.bin_width)
        while periods_done < total:
            averaging = periods_done >= opts.equilibration_periods
            for _ in range(n_samp):
                lmp.command(f"run {chunk} pre no post no")
                if averaging:
                    x, v = _snapshot(lmp) if flow is None else _gathered_snapshot(lmp, flow)
                    acc.add(x[:, 2], v)
                    max_ov = max(max_ov, max_overlap(lmp, setup.bump_diameter))
            periods_done += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(t=f"{lmp.get_thermo('time'):.1f}", refresh=False)
            at_block = averaging and (periods_done - opts.equilibration_periods) % per_block == 0
            if (periods_done == opts.equilibration_periods and not averaging) or at_block:
                if at_block:
                    blocks.append(acc)
                    acc = Accumulator(opts.bin_width)
                if nprocs > 1:
                    max_ov = _reduced_max(lmp, max_ov)
                ck = _save_checkpoint(lmp, out, key, periods_done, blocks, max_ov, ck, writer)
        if bar is not None:
            bar.close()
        n_flow = int(lmp.get_natoms()) - len(setup.bump_positions)
        version = lmp.version()
        done = True
    finally:
        if done or nprocs == 1:  # after an error on one rank the others may wait in a collective: no close
            lmp.close()

    summary, profiles = block_statistics(blocks, setup.area)
    result = {
        "kind": "granmodel-dem",
        "problem": setup.problem.model_dump(mode="json", by_alias=True),
        "dem": opts.model_dump(mode="json"),
        "setup": describe(setup),
        "lammps_version": version,
        "summary": summary,
        "profiles": {k: [None if not math.isfinite(x) else float(x) for x in v] for k, v in profiles.items()},
        "checks": {"mass_holdup_simulated": float(setup.mass_holdup), "mass_holdup_requested": setup.problem.bed.mass_holdup,
                   "particles_at_end": n_flow, "particles_lost": setup.n_particles - n_flow,
                   "max_overlap": max_ov, "fraction_below_crowns": summary["fraction_below_crowns"]["value"],
                   "simulated_time": (opts.equilibration_periods + opts.averaging_periods) * setup.motion.period,
                   "mpi_ranks": nprocs},
    }
    if writer:
        atomic_write_json(out / RESULT, result)
    return result


def run_mpi(setup: DEMSetup, out_dir, ranks: int, progress: bool = True, resume: bool = True) -> dict:
    """Run ``setup`` on ``ranks`` MPI ranks with the mpich wheel's ``mpiexec`` (see the module doc)."""
    if not isinstance(ranks, int) or ranks < 1:
        raise InputError(f"--mpi takes a number of ranks >= 1, got {ranks!r}")
    mpiexec = mpi_launcher()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / RESULT).unlink(missing_ok=True)
    job = {"problem": setup.problem.model_dump(mode="json", by_alias=True), "dem": setup.options.model_dump(mode="json"),
           "fingerprint": fingerprint(setup), "ranks": ranks, "progress": bool(progress), "resume": bool(resume)}
    atomic_write_json(out / MPI_JOB, job)
    cmd = [mpiexec, "-n", str(ranks), sys.executable, "-m", "granmodel.dem.worker", str(out / MPI_JOB)]
    env = dict(os.environ)
    env["PATH"] = os.path.dirname(mpiexec) + os.pathsep + env.get("PATH", "")  # Hydra's proxy lives beside it
    proc = subprocess.Popen(cmd, env=env)
    try:
        rc = proc.wait()
    except KeyboardInterrupt:  # mpiexec got the same Ctrl-C and stops the ranks; let it finish
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise
    if rc in (130, -signal.SIGINT):  # the ranks were interrupted (a Ctrl-C this process did not see itself)
        raise KeyboardInterrupt
    if rc != 0 or not (out / RESULT).exists():
        raise GranmodelError(f"the MPI run on {ranks} ranks failed (mpiexec exit code {rc}); see the messages above "
                             f"and {out / 'log.lammps'}; rerunning resumes from the last checkpoint")
    return json.loads((out / RESULT).read_text())


def run(problem, options=None, out_dir="dem-out", progress: bool = True, resume: bool = True, ranks: int = 1) -> dict:
    """Build and run the DEM of ``problem`` (see :func:`granmodel.dem.builder.build`)."""
    from granmodel.dem.builder import build

    return run_setup(build(problem, options), out_dir, progress=progress, resume=resume, ranks=ranks)


def measure_restitution(setup: DEMSetup, kind: str, speed: float = 1.0, phases: int = 8) -> float:
    """Normal restitution of head-on collisions run in LAMMPS with the setup's contacts and time step,
    averaged over ``phases`` entry phases within a step (as :func:`~granmodel.dem.builder.calibrated_damping`).

    ``kind`` 'pp': a flow particle hits a resting free flow particle, e = (relative velocity after)/(before);
    'pw': a flow particle hits a rigid bump, e = (velocity after)/(velocity before).
    """
    out = []
    for j in range(phases):
        text, steps = setup.collision_input(kind, speed, phase=(j + 0.5) / phases)
        lmp = new_instance()
        try:
            lmp.commands_string(text)
            lmp.command(f"run {steps}")
            v = np.asarray(lmp.numpy.extract_atom("v"), float)
            ids = np.asarray(lmp.numpy.extract_atom("id"))
            n = lmp.extract_setting("nlocal")
            vz = {int(i): float(vv[2]) for i, vv in zip(ids[:n], v[:n])}
        finally:
            lmp.close()
        out.append((vz[2] - vz[1]) / speed if kind == "pp" else vz[2] / speed)
    return float(np.mean(out))
