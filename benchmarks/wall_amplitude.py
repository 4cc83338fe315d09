"""The finite-amplitude wall (boundary.amplitude 'leading', docs/walls.md §3) against the DEM table.

    python benchmarks/wall_amplitude.py                     # every case, both models (~15-30 min, one core)
    python benchmarks/wall_amplitude.py --closure isotropic --only theta54_nt+90_f5
    python benchmarks/wall_amplitude.py --render            # the markdown tables of docs/walls.md §4

Each DEM case of ``benchmarks/dem_validation.json`` (examples/fig5_1.yaml with the case's changes) is given
the harmonic floor the DEM drives at the case's frequency (``granmodel.boundaries.options.harmonic_equivalent``:
same β, the DEM's amplitudes and phases, so the orbit's sense is the DEM's) and solved with

* ``thesis``, ``exact``: the thesis's rates and the exact Gaussian rates (§1; β only, so any frequency);
* ``harmonic``: rates 'exact', wall_motion 'harmonic' (the phase-averaged wall of §2; it depends on β only);
* ``leading``: the same with amplitude 'leading' and the floor gradients κ = ∂ln(νχ)/∂z, λ = ∂ln T/∂z equal to
  those of its own solution (``self_consistent_amplitude``, fixed point started from the harmonic solution's);
* ``density only`` (diagnostic, elliptical cases): amplitude 'leading' with λ = 0 and κ from the harmonic solution,
  to separate the density mechanism from the temperature one.

Writes ``benchmarks/wall_amplitude.json`` and prints the markdown rows quoted in docs/walls.md §4.  Every solve
must converge without flags; a case that does not is recorded with its message and no value.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import granmodel  # noqa: E402
from granmodel import Problem  # noqa: E402
from granmodel.boundaries.options import harmonic_equivalent  # noqa: E402
from granmodel.io import atomic_write_json  # noqa: E402
from granmodel.studies.walls import floor_gradients, self_consistent_amplitude  # noqa: E402

CONFIG = ROOT / "examples" / "fig5_1.yaml"
KEYS = ("T_sqrt_base", "T_n_base", "T_t_base", "beta", "nu_max", "mass_flow_t", "u_t")
ELLIPTICAL = ("theta54_nt+90_f3", "theta54_nt+90_f5", "theta54_nt-90_f5", "theta54_nt+90_f8", "theta54_nt-90_f8")
# the DEM cases judged here (name -> problem changes, frequency); the DEM values are read from the validation table
CASES = {
    "theta0_E4_f5": ({}, 5.0),
    "theta54_nt0_f5_cont": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 0.0}, 5.0),
    "theta54_nt0_f3": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 0.0}, 3.0),
    "theta54_nt0_f8": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 0.0}, 8.0),
    "theta54_nt+90_f3": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 90.0}, 3.0),
    "theta54_nt+90_f5": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 90.0}, 5.0),
    "theta54_nt-90_f5": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": -90.0}, 5.0),
    "theta54_nt+90_f8": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": 90.0}, 8.0),
    "theta54_nt-90_f8": ({"vibration.theta_deg": 54.74, "vibration.phase_nt_deg": -90.0}, 8.0),
}


def problem_of(changes: dict, frequency: float, closure: str) -> Problem:
    p = Problem.from_file(CONFIG)
    for k, v in changes.items():
        p = p.replace(k, v)
    p = p.model_copy(update={"closure": p.closure.model_copy(update={"name": closure})})
    return harmonic_equivalent(p, frequency)


def with_wall(p: Problem, **fields) -> Problem:
    b = p.boundary.model_dump()
    b.update({"rates": "exact", "wall_motion": "harmonic", **fields})
    return p.replace("boundary", b)


def record(sol, extra: dict | None = None) -> dict:
    ok = bool(sol.converged and not sol.flags)
    out = {"converged": bool(sol.converged), "flags": list(sol.flags), **(extra or {})}
    if ok:
        out["summary"] = {k: float(sol.summary[k]) for k in KEYS if k in sol.summary}
    else:
        out["message"] = sol.solver.message
    return out


def run(name: str, closure: str) -> dict:
    changes, f = CASES[name]
    p = problem_of(changes, f, closure)
    t0 = time.perf_counter()
    out = {"thesis": record(granmodel.solve(p))}
    b = p.boundary.model_dump()
    b.update(rates="exact")
    out["exact"] = record(granmodel.solve(p.replace("boundary", b)))
    harm = granmodel.solve(with_wall(p))
    out["harmonic"] = record(harm)
    if not harm.converged:
        return out
    k0, l0 = floor_gradients(harm)
    out["harmonic"]["floor_gradients"] = [k0, l0]
    start = with_wall(p, amplitude="leading", density_gradient=k0, temperature_gradient=l0)
    try:
        sol, grads, its = self_consistent_amplitude(start)
        out["leading"] = record(sol, {"floor_gradients": list(grads), "iterations": its})
    except RuntimeError as exc:
        out["leading"] = {"converged": False, "message": str(exc)}
    if name in ELLIPTICAL:
        dens = granmodel.solve(with_wall(p, amplitude="leading", density_gradient=k0, temperature_gradient=0.0))
        out["density_only"] = record(dens, {"floor_gradients": [k0, 0.0]})
    out["seconds"] = time.perf_counter() - t0
    return out


LABELS = {"theta0_E4_f5": "θ = 0, E = 4, f = 5", "theta54_nt0_f5_cont": "ξ_nt = 0, f = 5 (continued run)",
          "theta54_nt0_f3": "ξ_nt = 0, f = 3", "theta54_nt0_f8": "ξ_nt = 0, f = 8",
          "theta54_nt+90_f3": "ξ_nt = +90°, f = 3", "theta54_nt+90_f5": "ξ_nt = +90°, f = 5",
          "theta54_nt-90_f5": "ξ_nt = −90°, f = 5", "theta54_nt+90_f8": "ξ_nt = +90°, f = 8",
          "theta54_nt-90_f8": "ξ_nt = −90°, f = 8"}
ROWS = {"isotropic": [("T_sqrt_base", "T^½(0)"), ("beta", "β"), ("mass_flow_t", "mass flow")],
        "anisotropic": [("T_sqrt_base", "T^½(0)"), ("T_n_base", "T_n(0)"), ("T_t_base", "T_t(0)"), ("beta", "β"),
                        ("mass_flow_t", "mass flow")]}


def _pm(d: dict) -> str:
    import math
    v, e = d["value"], d["error"]
    dec = max(0, 1 - math.floor(math.log10(e)))
    return f"{v:.{dec}f} ± {e:.{dec}f}"


def _cell(value, dem) -> str:
    if value is None:
        return "—"
    text = "0" if abs(value) < 1e-8 else f"{value:.3g}"
    if dem is None or abs(dem["value"]) < 3.0 * dem["error"] or abs(value) < 1e-8:
        return text
    return f"{text} ({(value - dem['value']) / dem['value']:+.0%})"


def render(data: dict, dem_path: Path) -> str:
    """Markdown tables (model × case × key: DEM first slab, harmonic, leading, density only)."""
    dem = {c["name"]: c["dem"] for c in json.loads(dem_path.read_text())["cases"]}
    out = []
    for closure, rows in ROWS.items():
        out += [f"**{closure.capitalize()} model** — theory (theory − DEM)/DEM", "",
                "| case | key | DEM (first slab) | thesis | exact | harmonic | leading | density only | κ, λ (1/σ) |",
                "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for name in CASES:
            res = data["cases"].get(name, {}).get(closure)
            if res is None:
                continue
            cont = name + "_cont" in dem  # a continued DEM run (equilibrated longer) replaces its first run
            d = dem.get(name + "_cont") or dem.get(name, {})
            lead = res.get("leading", {})
            grads = lead.get("floor_gradients")
            for key, label in rows:
                vals = [res.get(v, {}).get("summary", {}).get(key)
                        for v in ("thesis", "exact", "harmonic", "leading", "density_only")]
                cells = [_cell(v, d.get(key)) for v in vals]
                g = f"{grads[0]:.3f}, {grads[1]:.3f}" if grads and key == rows[0][0] else ""
                demv = _pm(d[key]) if key in d else "not run"
                lab = LABELS[name] + (" (continued run)" if cont else "")
                out.append(f"| {lab} | {label} | {demv} | " + " | ".join(cells) + f" | {g} |")
        out.append("")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", help="a case name (repeatable)")
    ap.add_argument("--closure", action="append", choices=["isotropic", "anisotropic"])
    ap.add_argument("--output", default=str(ROOT / "benchmarks" / "wall_amplitude.json"))
    ap.add_argument("--render", action="store_true", help="print the markdown tables from OUTPUT and the DEM table")
    args = ap.parse_args(argv)
    out_path = Path(args.output)
    if args.render:
        print(render(json.loads(out_path.read_text()), ROOT / "benchmarks" / "dem_validation.json"))
        return 0
    data = json.loads(out_path.read_text()) if out_path.exists() else {"cases": {}}
    for closure in args.closure or ["isotropic", "anisotropic"]:
        for name in args.only or list(CASES):
            res = run(name, closure)
            data["cases"].setdefault(name, {})[closure] = res
            data["generated_by"] = "python benchmarks/wall_amplitude.py"
            atomic_write_json(out_path, data)
            lead = res.get("leading", {}).get("summary", {})
            print(f"{closure:11s} {name:20s} harmonic {res['harmonic'].get('summary', {}).get('mass_flow_t')} "
                  f"leading {lead.get('mass_flow_t')} T½ {lead.get('T_sqrt_base')} "
                  f"grads {res.get('leading', {}).get('floor_gradients')} ({res.get('seconds', 0):.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
