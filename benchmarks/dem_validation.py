"""Slow DEM validation (issue 13): LAMMPS runs of the Fig 5.1 bed against the kinetic theory.

    python benchmarks/dem_validation.py                 # every case, serial, one run at a time (~1.5-2 h)
    python benchmarks/dem_validation.py --extra         # and the ξ_nt = 0, ±90° frequency series
    python benchmarks/dem_validation.py --only theta0_E4_f5 --only theta0_E1_f5
    python benchmarks/dem_validation.py --list

Needs the optional extra (``pip install ".[dem]"``).  All cases are m_t = 5, e = e_w = .9, square Δ = .22,
r = 1 (``examples/fig5_1.yaml``), default stiffness and box (``granmodel.dem.DEMOptions``), 30 time units
(σ/g)^½ of equilibration and 100 of averaging in 5 blocks, whatever the frequency (so the number of
periods scales with it).  Each case runs in ``--work/NAME`` (input, log, restart, result.json; a run cut
off resumes from its checkpoint, a finished one with the same input is reused) and is compared with every
applicable theory by ``granmodel.dem.cli.compare`` (the code behind ``granmodel compare``).  The table is
written to ``benchmarks/dem_validation.json`` and ``benchmarks/dem_validation.md`` after every case;
``docs/dem.md`` quotes it.  Not part of the test suite.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from granmodel import Problem  # noqa: E402
from granmodel.dem import build  # noqa: E402
from granmodel.dem.analysis import Accumulator  # noqa: E402
from granmodel.dem.cli import compare  # noqa: E402
from granmodel.io import atomic_write_json, atomic_write_text  # noqa: E402

CONFIG = ROOT / "examples" / "fig5_1.yaml"
EQUILIBRATION_TIME, AVERAGING_TIME, BLOCKS = 30.0, 100.0, 5
NT = "vibration.phase_nt_deg"
TILTED = {"vibration.theta_deg": 54.74}

# name, what it tests, problem changes from examples/fig5_1.yaml, dem options (besides the run lengths)
CASES = [
    ("theta0_E4_f5", "θ = 0, E = 4 (Fig 5.1)", {}, {"frequency": 5.0}),
    ("theta0_E1_f5", "θ = 0, E = 1", {"vibration.energy": 1.0}, {"frequency": 5.0}),
    ("theta0_E9_f5", "θ = 0, E = 9", {"vibration.energy": 9.0}, {"frequency": 5.0}),
    ("theta54_nt0_f5", "θ = 54.74°, ξ_nt = 0 (driven)", {**TILTED, NT: 0.0}, {"frequency": 5.0}),
    ("theta54_nt+90_f5", "θ = 54.74°, ξ_nt = +90°", {**TILTED, NT: 90.0}, {"frequency": 5.0}),
    ("theta54_nt-90_f5", "θ = 54.74°, ξ_nt = −90°", {**TILTED, NT: -90.0}, {"frequency": 5.0}),
    ("theta0_E4_f3", "θ = 0, E = 4, frequency 3 (A_n × 5/3)", {}, {"frequency": 3.0}),
    ("theta0_E4_f8", "θ = 0, E = 4, frequency 8 (A_n × 5/8)", {}, {"frequency": 8.0}),
    ("theta0_E4_f5_soft4", "θ = 0, E = 4, stiffness ÷ 4", {}, {"frequency": 5.0, "stiffness_factor": 0.25}),
    ("theta0_E4_f5_stiff4", "θ = 0, E = 4, stiffness × 4", {}, {"frequency": 5.0, "stiffness_factor": 4.0}),
    # the driven bed was still speeding up in its first blocks: 100 more time units, started from the end of
    # that run (its 130 time units become the equilibration)
    ("theta54_nt0_f5_cont", "θ = 54.74°, ξ_nt = 0, continued", {**TILTED, NT: 0.0},
     {"frequency": 5.0, "continue_from": "theta54_nt0_f5"}),
]
# the frequency series (driven ξ_nt = 0 and elliptical ξ_nt = ±90° at the same β); run with --extra
EXTRA = [
    ("theta54_nt0_f3", "θ = 54.74°, ξ_nt = 0, frequency 3", {**TILTED, NT: 0.0}, {"frequency": 3.0}),
    ("theta54_nt0_f8", "θ = 54.74°, ξ_nt = 0, frequency 8", {**TILTED, NT: 0.0}, {"frequency": 8.0}),
    # the elliptical orbit at the same β and two more frequencies (amplitudes × 5/3 and × 5/8): the issue's
    # orbit-sense conveying against the amplitude; the reversed orbit at frequency 8 checks the sign there
    ("theta54_nt+90_f3", "θ = 54.74°, ξ_nt = +90°, frequency 3", {**TILTED, NT: 90.0}, {"frequency": 3.0}),
    ("theta54_nt+90_f8", "θ = 54.74°, ξ_nt = +90°, frequency 8", {**TILTED, NT: 90.0}, {"frequency": 8.0}),
    ("theta54_nt-90_f8", "θ = 54.74°, ξ_nt = −90°, frequency 8", {**TILTED, NT: -90.0}, {"frequency": 8.0}),
    # at frequency 3 (both orbits) and 8 (driven) the flows were still rising through the five blocks: 100 more
    # time units, as for f = 5
    ("theta54_nt0_f3_cont", "θ = 54.74°, ξ_nt = 0, frequency 3, continued", {**TILTED, NT: 0.0},
     {"frequency": 3.0, "continue_from": "theta54_nt0_f3"}),
    ("theta54_nt+90_f3_cont", "θ = 54.74°, ξ_nt = +90°, frequency 3, continued", {**TILTED, NT: 90.0},
     {"frequency": 3.0, "continue_from": "theta54_nt+90_f3"}),
    ("theta54_nt0_f8_cont", "θ = 54.74°, ξ_nt = 0, frequency 8, continued", {**TILTED, NT: 0.0},
     {"frequency": 8.0, "continue_from": "theta54_nt0_f8"}),
]

# (key, label, theories that define it) for the tables
TEMPERATURES = [("T_sqrt_base", "T^½(0)", ("isotropic", "anisotropic")), ("T_n_base", "T_n(0)", ("anisotropic",)),
                ("T_t_base", "T_t(0)", ("anisotropic",)), ("T_sqrt_base_layer", "T^½ over [0, 1σ)", ())]
DENSITIES = [("nu_base", "ν(0)", ("isotropic", "anisotropic")), ("nu_base_layer", "ν over [0, 1σ)", ()),
             ("nu_max", "ν_max", ("isotropic", "anisotropic")), ("beta_d", "β_d", ("isotropic", "anisotropic")),
             ("beta", "β", ("isotropic", "anisotropic"))]
FLOWS = [("mass_flow_t", "mass flow along t", ("isotropic", "anisotropic")),
         ("u_t", "u_t(0)", ("isotropic", "anisotropic")), ("u_t_base_layer", "u_t over [0, 1σ)", ())]
EXTRA_KEYS = ("T_sqrt_base_layer", "nu_base_layer")
BLOCK_KEYS = ("T_sqrt_base", "beta", "nu_max", "mass_flow_t", "u_t")


def problem_of(changes: dict) -> Problem:
    p = Problem.from_file(CONFIG)
    for k, v in changes.items():
        p = p.replace(k, v)
    return p


def options_of(problem: Problem, dem: dict, quick: bool) -> dict:
    """Run lengths from the fixed simulated times; a stiffness factor applies to the default stiffness."""
    dem = dict(dem)
    factor = dem.pop("stiffness_factor", None)
    dem.pop("continue_from", None)
    f = dem["frequency"]
    if quick:
        dem.update(equilibration_periods=2, averaging_periods=4, blocks=2, samples_per_period=2, stiffness=2.0e4)
    else:
        dem.update(equilibration_periods=round(EQUILIBRATION_TIME * f),
                   averaging_periods=BLOCKS * round(AVERAGING_TIME * f / BLOCKS), blocks=BLOCKS)
    if factor is not None:
        dem["stiffness"] = factor * build(problem, dem).stiffness
    return dem


def block_values(run_dir: Path, area: float) -> dict:
    """Each block's value of a few keys (to see drift), from the run's last checkpoint."""
    ck = json.loads((run_dir / "checkpoint.json").read_text())
    out = {k: [] for k in BLOCK_KEYS}
    with np.load(run_dir / ck["blocks_file"]) as z:
        for i in range(ck["blocks_done"]):
            acc = Accumulator.from_arrays({k[len(f"b{i}_"):]: z[k] for k in z.files if k.startswith(f"b{i}_")})
            s = acc.summary(area)
            for k in BLOCK_KEYS:
                out[k].append(s[k])
    return out


def run_case(name: str, label: str, changes: dict, dem: dict, work: Path, quick: bool) -> dict:
    from granmodel.dem.runner import INPUT, RESULT, run_setup

    problem = problem_of(changes)
    opts = options_of(problem, dem, quick)
    run_dir = work / name
    source = dem.get("continue_from")
    if source:  # equilibrated = the whole earlier run: start from its last restart, average as many periods again
        src = json.loads((work / source / "checkpoint.json").read_text())
        opts["equilibration_periods"] = src["periods_done"]
        if not (run_dir / "checkpoint.json").exists():
            run_dir.mkdir(parents=True, exist_ok=True)
            shutil.copy(work / source / src["restart"], run_dir / src["restart"])
            atomic_write_json(run_dir / "checkpoint.json", {**src, "blocks_done": 0, "blocks_file": None,
                                                            "max_overlap": 0.0})
    setup = build(problem, opts)
    timing = run_dir / "runtime.json"
    done = (run_dir / RESULT).exists() and (run_dir / INPUT).exists() \
        and (run_dir / INPUT).read_text() == setup.input_text()
    if done:
        result = json.loads((run_dir / RESULT).read_text())
        runtime = json.loads(timing.read_text())["seconds"] if timing.exists() else None
        print(f"{name}: reusing the finished run in {run_dir}", flush=True)
    else:
        print(f"{name}: {label}: N = {setup.n_particles}, k_n = {setup.stiffness:.3g}, dt = {setup.dt:.3g}, "
              f"{opts['equilibration_periods']} + {opts['averaging_periods']} periods ...", flush=True)
        t0 = time.perf_counter()
        result = run_setup(setup, run_dir, progress=False, resume=True)
        runtime = time.perf_counter() - t0
        atomic_write_json(timing, {"seconds": runtime})
        print(f"{name}: done in {runtime / 60:.1f} min", flush=True)
    comp = compare(problem, result)
    theory = {c: {k: th.get("summary", {}).get(k) for k in [r[0] for r in TEMPERATURES + DENSITIES + FLOWS]}
              | {"converged": th.get("converged"), "error": th.get("error")}
              for c, th in comp["theories"].items()}
    dem_values = {k: result["summary"][k] for k in [r[0] for r in TEMPERATURES + DENSITIES + FLOWS]
                  if k in result["summary"]}
    s = result["setup"]
    return {"name": name, "label": label, "problem_changes": changes, "dem_options": opts,
            "setup": {k: s[k] for k in ("n_particles", "cells", "area", "mass_holdup_simulated", "omega", "period",
                                        "amplitude_t_tau_n", "phase_deg_t_tau_n", "stiffness", "dt",
                                        "steps_per_period", "contact_time")},
            "checks": result["checks"], "runtime_s": runtime, "lammps_version": result.get("lammps_version"),
            "theory": theory, "dem": dem_values, "compare_table": comp["table"],
            "blocks": block_values(run_dir, s["area"])}


# --- markdown -----------------------------------------------------------------------------------

def _num(x: float, digits: int = 4) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    if abs(x) < 1e-10:  # a symmetric drive's flow: round-off
        return "0"
    return f"{x:.{digits}g}" if abs(x) >= 1e-3 else f"{x:.2e}"


def _pm(d: dict | None) -> str:
    """value ± error, the value rounded to the error's second significant digit."""
    if not d:
        return "—"
    v, e = d["value"], d["error"]
    if e is None or not math.isfinite(e) or e <= 0:
        return f"{_num(v)} ± ?"
    dec = max(0, 1 - math.floor(math.log10(e)))
    return f"{v:.{dec}f} ± {e:.{dec}f}"


def _rel(dem: dict | None, t) -> str:
    if not dem or t is None or abs(t) < 1e-8:
        return ""
    r = (dem["value"] - t) / abs(t)
    return f"{r:+.1%}" if abs(r) < 0.1 else f"{r:+.0%}"


def _cell(case: dict, key: str, closures) -> str:
    d = case["dem"].get(key)
    parts = []
    for c in closures:
        t = case["theory"].get(c, {}).get(key)
        parts.append(_num(t) if t is not None else "—")
    dem = _pm(d)
    rels = [_rel(d, case["theory"].get(c, {}).get(key)) for c in closures]
    rels = [r for r in rels if r]
    tail = f" ({' / '.join(rels)})" if rels else ""
    return " / ".join(parts + [f"**{dem}**"]) + tail


def markdown(cases: list[dict]) -> str:
    out = ["<!-- written by: python benchmarks/dem_validation.py -->",
           "Cells: isotropic theory / anisotropic theory / **DEM ± standard error of the block means** "
           "(DEM relative to each theory); a theory that does not define a key is left out of its cell.", ""]
    for title, rows in (("Temperatures at the floor", TEMPERATURES), ("Density and heights", DENSITIES),
                        ("Flow", FLOWS)):
        out += [f"**{title}**", "", "| case | " + " | ".join(f"{lab} ({'/'.join(c[:3] for c in cl) or 'DEM'})"
                                                              for _, lab, cl in rows) + " |",
                "| --- |" + " --- |" * len(rows)]
        for case in cases:
            out.append(f"| {case['label']} | " + " | ".join(_cell(case, k, cl) for k, _, cl in rows) + " |")
        out.append("")
    out += ["**Runs**", "", "| case | N | k_n | dt | periods (eq. + avg.) | largest overlap (σ) | m_t simulated | "
            "particles lost | centres below crowns | wall time (min) |", "| --- |" + " --- |" * 9]
    for case in cases:
        c, s, o = case["checks"], case["setup"], case["dem_options"]
        rt = f"{case['runtime_s'] / 60:.1f}" if case.get("runtime_s") else "—"
        out.append(f"| {case['label']} | {s['n_particles']} | {s['stiffness']:.3g} | {s['dt']:.3g} | "
                   f"{o['equilibration_periods']} + {o['averaging_periods']} | {c['max_overlap']:.4f} | "
                   f"{c['mass_holdup_simulated']:.5f} | {c['particles_lost']} | {c['fraction_below_crowns']:.1e} | "
                   f"{rt} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", help="run only this case (repeatable); see --list")
    ap.add_argument("--extra", action="store_true", help="also the ξ_nt = 0 and ±90° frequency series")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--work", default=str(ROOT / "benchmarks" / "dem_runs"), help="run folders (default %(default)s)")
    ap.add_argument("--output", default=str(ROOT / "benchmarks" / "dem_validation"),
                    help="writes OUTPUT.json and OUTPUT.md (default %(default)s)")
    ap.add_argument("--quick", action="store_true", help="a smoke test: a few periods, soft contacts (meaningless numbers)")
    ap.add_argument("--render", action="store_true", help="only rewrite OUTPUT.md from OUTPUT.json (no run)")
    args = ap.parse_args(argv)
    if args.render:
        data = json.loads(Path(args.output + ".json").read_text())
        atomic_write_text(Path(args.output + ".md"), markdown(data["cases"]))
        return 0
    cases = CASES + (EXTRA if args.extra else [])
    if args.list:
        for name, label, changes, dem in CASES + EXTRA:
            print(f"{name:20s} {label}  {changes} {dem}")
        return 0
    if args.only:
        known = {c[0] for c in CASES + EXTRA}
        unknown = [n for n in args.only if n not in known]
        if unknown:
            ap.error(f"unknown case(s) {unknown}; see --list")
        cases = [c for c in CASES + EXTRA if c[0] in args.only]
    from granmodel.dem.engine import import_lammps

    import_lammps()  # fails early, with the install command, when the extra is missing
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if not (work / ".gitignore").exists():  # restart files and logs: never to be committed
        (work / ".gitignore").write_text("*\n")
    out_json, out_md = Path(args.output + ".json"), Path(args.output + ".md")
    previous = {}
    if out_json.exists():
        previous = {c["name"]: c for c in json.loads(out_json.read_text()).get("cases", [])}
    order = [c[0] for c in CASES + EXTRA]
    for name, label, changes, dem in cases:
        previous[name] = run_case(name, label, changes, dem, Path(args.work), args.quick)
        table = sorted(previous.values(), key=lambda c: order.index(c["name"]) if c["name"] in order else 99)
        atomic_write_json(out_json, {"generated_by": "python benchmarks/dem_validation.py", "quick": args.quick,
                                     "config": "examples/fig5_1.yaml", "equilibration_time": EQUILIBRATION_TIME,
                                     "averaging_time": AVERAGING_TIME, "blocks": BLOCKS, "cases": table})
        atomic_write_text(out_md, markdown(table))
    print(f"wrote {out_json} and {out_md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
