"""``granmodel dem CONFIG --out DIR`` and ``granmodel compare CONFIG DEM_DIR``.

The integrating CLI calls :func:`add_commands` with its sub-parsers; each command sets ``func``
(returning an exit code) like the built-in ones.  A config file for ``dem`` is a problem config with
an optional ``dem:`` section (:class:`~granmodel.dem.builder.DEMOptions`), e.g.::

    dem: {frequency: 5, equilibration_periods: 150, averaging_periods: 500}
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from granmodel import Problem
from granmodel.errors import InputError

COMPARE_KEYS = ("T_sqrt_base", "T_n_base", "T_t_base", "T_tau_base", "nu_base", "nu_max", "beta_d", "beta",
                "u_t", "u_tau", "mass_flow_t", "mass_flow_tau")
THEORY_CLOSURES = ("isotropic", "anisotropic")
COLORS = {"isotropic": "tab:blue", "anisotropic": "tab:orange"}


def load_config(path) -> tuple[Problem, dict]:
    """The problem and the ``dem`` options of a config file."""
    from granmodel.parameters.problem import load_mapping

    data = dict(load_mapping(path))
    dem = data.pop("dem", None) or {}
    if not isinstance(dem, dict):
        raise InputError(f"the 'dem' section of {path} must be a mapping, got {type(dem).__name__}")
    return Problem.model_validate(data), dem


def cmd_dem(args) -> int:
    from granmodel.dem.builder import build
    from granmodel.dem.runner import run_setup

    ranks = getattr(args, "mpi", None)
    if ranks is not None and ranks < 1:
        raise InputError(f"--mpi takes a number of MPI ranks >= 1, got {ranks}")
    problem, dem = load_config(args.config)
    for key in ("frequency", "stiffness"):
        if getattr(args, key, None) is not None:
            dem[key] = getattr(args, key)
    setup = build(problem, dem)
    result = run_setup(setup, args.out, progress=not args.quiet, resume=not args.fresh, ranks=ranks or 1)
    if not args.quiet:
        for key in COMPARE_KEYS:
            s = result["summary"].get(key)
            if s:
                print(f"  {key:13s} {s['value']:.6g} ± {s['error']:.2g}")
        c = result["checks"]
        print(f"  m_t simulated {c['mass_holdup_simulated']:.4f} (asked {c['mass_holdup_requested']:g}); "
              f"largest overlap {c['max_overlap']:.3g} σ; particles lost {c['particles_lost']}; "
              f"MPI ranks {c.get('mpi_ranks', 1)}")
        print(f"  wrote {Path(args.out) / 'result.json'}")
    return 0


def _mass_flows(prof: dict, summary: dict) -> dict:
    """mass_flow_t/τ = ∫ν u dz (as the anisotropic model defines them, models/anisotropic/outputs.py) for a
    model that reports velocity profiles but not the flows (the isotropic model's plug flow: m_t u_t)."""
    import numpy as np

    out = {}
    for comp in ("t", "tau"):
        key, u = f"mass_flow_{comp}", prof.get(f"u_{comp}")
        if key not in summary and u is not None and "nu" in prof:
            f, z = np.asarray(prof["nu"]) * np.asarray(u), np.asarray(prof["z"])
            out[key] = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(z)))  # trapezoid rule on the solution mesh
    return out


def compare(problem: Problem, result: dict) -> dict:
    """Theory (every applicable closure's default model) against a DEM result: values and relative differences."""
    from granmodel import solve

    theories = {}
    for closure in THEORY_CLOSURES:
        try:
            sol = solve(problem.replace("closure", closure))
        except Exception as exc:  # noqa: BLE001 - a closure that does not apply is reported, not fatal
            theories[closure] = {"error": str(exc)}
            continue
        prof = {k: [float(x) for x in v] for k, v in sol.profiles.items()
                if k in ("z", "nu", "T", "T_n", "T_t", "T_tau", "u_t", "u_tau")}
        summ = {k: float(v) for k, v in sol.summary.items() if isinstance(v, (int, float))}
        summ.update(_mass_flows(prof, summ))
        theories[closure] = {"converged": bool(sol.converged), "summary": summ, "profiles": prof}
    rows = []
    for key in COMPARE_KEYS:
        d = result["summary"].get(key)
        if d is None:
            continue
        row = {"key": key, "dem": d["value"], "dem_error": d["error"]}
        for closure, th in theories.items():
            t = th.get("summary", {}).get(key)
            row[closure] = t
            row[f"{closure}_diff"] = d["value"] - t if t is not None else None
            # relative only where the theory's value is not zero (a symmetric drive's slip is round-off)
            row[f"{closure}_rel_diff"] = (d["value"] - t) / abs(t) if t is not None and abs(t) > 1e-8 else None
        rows.append(row)
    return {"theories": theories, "table": rows, "dem_checks": result.get("checks", {})}


def _plot(comparison: dict, result: dict, path) -> None:
    from matplotlib.figure import Figure  # no pyplot: the user's backend is left alone

    from granmodel.io import atomic_savefig

    prof = result["profiles"]
    z = [x for x in prof["z"]]
    fields = (("nu", r"$\nu$"), ("T", r"$T$ [$\sigma g$]"), ("T_n", r"$T_n$ [$\sigma g$]"),
              ("T_t", r"$T_t$ [$\sigma g$]"))
    fig = Figure(figsize=(4 * len(fields), 4))
    axes = fig.subplots(1, len(fields), sharey=True)
    for ax, (key, label) in zip(axes, fields):
        vals, errs = prof.get(key), prof.get(key + "_err")
        if vals:
            pts = [(zz, v, e or 0.0) for zz, v, e in zip(z, vals, errs or [0] * len(vals)) if v is not None]
            if pts:
                zz, v, e = zip(*pts)
                ax.errorbar(v, zz, xerr=e, fmt=".", ms=3, color="k", label="DEM")
        for closure, th in comparison["theories"].items():
            p = th.get("profiles", {})
            if key in p:
                ax.plot(p[key], p["z"], label=closure, color=COLORS.get(closure))
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(r"$z$ [$\sigma$] (above the bump crowns)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)


def cmd_compare(args) -> int:
    from granmodel.io import atomic_write_json

    problem, _ = load_config(args.config)
    dem_dir = Path(args.dem_dir)
    path = dem_dir / "result.json"
    if not path.exists():
        raise InputError(f"{path} does not exist: the DEM run in {dem_dir} is not complete "
                         "(run 'granmodel dem CONFIG --out DIR' to finish or resume it)")
    result = json.loads(path.read_text())
    comp = compare(problem, result)
    out_json = Path(args.json) if args.json else dem_dir / "compare.json"
    out_png = Path(args.plot) if args.plot else dem_dir / "compare.png"
    atomic_write_json(out_json, comp)
    _plot(comp, result, out_png)
    head = f"  {'key':13s} {'DEM':>22s}" + "".join(f" {c:>12s} {'rel.diff':>9s}" for c in comp["theories"])
    print(head)
    for row in comp["table"]:
        line = f"  {row['key']:13s} {row['dem']:12.5g} ± {row['dem_error']:<8.2g}"
        for c in comp["theories"]:
            t, r = row.get(c), row.get(f"{c}_rel_diff")
            line += f" {t:12.5g}" if t is not None else f" {'-':>12s}"
            line += f" {r:+9.1%}" if r is not None and math.isfinite(r) else f" {'-':>9s}"
        print(line)
    print(f"  wrote {out_json} and {out_png}")
    return 0


def add_commands(subparsers) -> None:
    """Register ``dem`` and ``compare`` on the CLI's sub-parsers."""
    p = subparsers.add_parser("dem", help="DEM (LAMMPS) simulation of a problem; needs pip install \"granmodel[dem]\"")
    p.add_argument("config", help="problem config, optionally with a 'dem:' section")
    p.add_argument("--out", required=True, help="output folder (input, log, restarts, result.json)")
    p.add_argument("--frequency", type=float, help="dem.frequency: ω/2π in (g/σ)^½")
    p.add_argument("--stiffness", type=float, help="dem.stiffness: k_n in ρ_p σ² g")
    p.add_argument("--fresh", action="store_true", help="ignore a checkpoint in --out and start again")
    p.add_argument("--mpi", type=int, metavar="N", help="run on N MPI ranks (the mpich wheel's mpiexec; default serial)")
    p.set_defaults(func=cmd_dem)
    p = subparsers.add_parser("compare", help="theory against a finished DEM run: table, JSON and PNG")
    p.add_argument("config")
    p.add_argument("dem_dir")
    p.add_argument("--json", help="default DEM_DIR/compare.json")
    p.add_argument("--plot", help="default DEM_DIR/compare.png")
    p.set_defaults(func=cmd_compare)
