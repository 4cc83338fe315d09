"""Chapter 6 figures (anisotropic assemblies) from declarative specifications.

The base case is that of Figs 6.5–6.12: m_t = 5, e = e_w = .9, r = 1, E = 4, square
array Δ = .22 (as a skew array, so α and Δ_α can be swept), closure 'anisotropic'.
Driven flows (Figs 6.36 on) use ξ_nt = 0 and ξ_nτ = 90°.  Heights and "top" values
follow granmodel.models.anisotropic.outputs (β: 99 % of m_t; top: ν = 1e-6).

Where captions and text disagree the text is followed (docs/reconstructions.md, "Chapter 6
figures"): the captions of Figs 6.42 and 6.43 are swapped (6.42 is the τ-motion, 6.43 the
t-motion vs α), Fig 6.44 uses ξ_nt = 0 (its caption's 90° gives no motion), Figs 6.39/6.40 use
θ = 60° with V_n² = .75 (the text's 2.25 contradicts θ).  The swept ranges are ours.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from tqdm.auto import tqdm

from granmodel.closures.velocity_distribution import marginal_distribution
from granmodel.figures._progress import made
from granmodel.figures.chapter5 import SweepFigure, sweep_figures, sweep_groups
from granmodel.figures.chapter5 import _config as chapter5_config
from granmodel.io import atomic_write_json
from granmodel.models.base import Output
from granmodel.parameters.problem import Problem
from granmodel.plotting import case_title, field_label, plot_curves, plot_profile_panels, save
from granmodel.simulation import solve
from granmodel.studies.sweep import maximise
from granmodel.units import DEGREE

log = logging.getLogger(__name__)

DRIVEN = {"vibration.phase_nt_deg": 0.0}
TAU_DRIVEN = {"vibration.theta_deg": 54.74, "vibration.phi_deg": 90.0, "vibration.phase_ntau_deg": 0.0}
E_EW = "particles.restitution,boundary.restitution"
BASE_T = {"T_base": "--", "T_n_base": "-", "T_t_base": "-", "T_tau_base": "-"}
TOP_T = {"T_top": "--", "T_n_top": "-", "T_t_top": "-", "T_tau_top": "-"}
DENSITY = {"nu_max": "-", "nu_base": "--"}
HEIGHTS = {"beta": "-", "beta_d": "--"}
MOTION = {"u_t_base": "-", "u_t_top": "-", "mass_flow_t": "--"}
MOTION_TAU = {"u_tau_base": "-", "u_tau_top": "-", "mass_flow_tau": "--"}
THETA = list(np.linspace(0.0, 90.0, 19))
PHI = list(np.linspace(0.0, 90.0, 19))
SPACING = list(np.linspace(-1.0, 0.22, 21))
ALPHA = list(np.linspace(0.0, 90.0, 19))
ENERGY = list(np.linspace(0.0, 16.0, 17))  # T_τ(0) rises, then falls (Fig 6.21 text): peak at E ≈ 13
MASS = list(np.linspace(2.5, 20.0, 15))
RESTITUTION = list(np.linspace(0.6, 0.95, 15))
SIZE_RATIO = list(np.linspace(0.5, 2.0, 16))
PHASE = list(np.linspace(0.0, 90.0, 19))
NORMAL = {"vibration.theta_deg": 0.0}
TAU_ONLY = {"vibration.theta_deg": 90.0, "vibration.phi_deg": 90.0}
OBLIQUE = {"vibration.theta_deg": 54.74}
SMALL_BUMPS = {**DRIVEN, "vibration.theta_deg": 79.48, "boundary.spacing_t": -0.15, "boundary.spacing_alpha": -0.15}
ONE = {"": {}}


def _config(overrides: dict) -> Problem:
    return chapter5_config(overrides).replace("closure", "anisotropic")


def _trio(n: int, swept: str, values, common: dict, label: str) -> list:
    """Figs 6.n, 6.n+1, 6.n+2 of one swept field: base temperatures, ν(0) and ν(β_d), β and β_d."""
    return [SweepFigure(f"6.{n}", f"T (dashed), T_n, T_t, T_τ at z = 0 vs {label}", swept, values, ONE, BASE_T,
                        common=common),
            SweepFigure(f"6.{n + 1}", f"ν(β_d) (solid), ν(0) (dashed) vs {label}", swept, values, ONE, DENSITY,
                        common=common),
            SweepFigure(f"6.{n + 2}", f"β (solid), β_d (dashed) vs {label}", swept, values, ONE, HEIGHTS,
                        common=common)]


def _motion(number: str, caption: str, swept: str, values, common: dict, outputs=MOTION):
    """Floor and top velocities (left axis) and the mass flow (dashed, right axis) against one field."""
    return SweepFigure(number, caption, swept, values, ONE, outputs, common=common)


SWEEPS = [
    SweepFigure("6.9", "T (dashed), T_n, T_t, T_τ at z = 0 vs θ", "vibration.theta_deg", THETA, ONE, BASE_T),
    SweepFigure("6.10", "T (dashed), T_n, T_t, T_τ at the top (ν = 1e-6) vs θ", "vibration.theta_deg", THETA, ONE,
                TOP_T),
    *_trio(10, "vibration.theta_deg", THETA, {}, "θ")[1:],
    SweepFigure("6.13", "T, T_n, T_t, T_τ at z = 0 vs φ; θ = 90°, Δ_t = Δ_α = .22", "vibration.phi_deg", PHI, ONE,
                BASE_T, common={"vibration.theta_deg": 90.0}),
    SweepFigure("6.14", "T, T_n, T_t, T_τ at z = 0 vs φ; θ = 90°, Δ_t = .22, Δ_α = .11", "vibration.phi_deg", PHI,
                ONE, BASE_T, common={"vibration.theta_deg": 90.0, "boundary.spacing_alpha": 0.11}),
    *_trio(15, "boundary.spacing_alpha", SPACING, TAU_ONLY, "Δ_α"),
    *_trio(18, "boundary.angle_deg", ALPHA, TAU_ONLY, "α"),
    *_trio(21, "vibration.energy", ENERGY, OBLIQUE, "E"),
    *_trio(27, "bed.mass_holdup", MASS, NORMAL, "m_t"),
    *_trio(33, E_EW, RESTITUTION, NORMAL, "e = e_w"),
    _motion("6.37", "u_t(0), u_t(h) (solid), mass flow (dashed) vs θ; ξnt = 0", "vibration.theta_deg",
            list(np.linspace(5.0, 85.0, 17)), DRIVEN),
    _motion("6.39", "u_t(0), u_t(h), mass flow vs ξnt; θ = 60°", "vibration.phase_nt_deg", PHASE,
            {"vibration.theta_deg": 60.0}),
    SweepFigure("6.40", "T, T_n, T_t, T_τ at z = 0 vs ξnt; θ = 60° (JSON: β, β_d, ν(0), ν(β_d))",
                "vibration.phase_nt_deg", PHASE, ONE, BASE_T, common={"vibration.theta_deg": 60.0}),
    _motion("6.41", "u_τ(0), u_τ(h), mass flow in τ vs Δ_α; θ = 54.74°, φ = 90°, ξnτ = 0", "boundary.spacing_alpha",
            SPACING, TAU_DRIVEN, MOTION_TAU),
    _motion("6.42", "u_τ(0), u_τ(h), mass flow in τ vs α; θ = 54.74°, φ = 90°, ξnτ = 0 (captions of 6.42/6.43 "
            "swapped: see module note)", "boundary.angle_deg", ALPHA, TAU_DRIVEN, MOTION_TAU),
    _motion("6.43", "u_t(0), u_t(h), mass flow in t vs α; same case: no t motion at α = 0, 60°, 90°",
            "boundary.angle_deg", ALPHA, TAU_DRIVEN),
    _motion("6.44", "u_t(0), u_t(h), mass flow vs E; θ = 54.74°, ξnt = 0", "vibration.energy", ENERGY,
            {**DRIVEN, **OBLIQUE}),
    _motion("6.46", "u_t(0), u_t(h), mass flow vs r; θ = 79.48°, Δ = −.15, ξnt = 0", "boundary.size_ratio",
            SIZE_RATIO, SMALL_BUMPS),
    *_trio(47, "boundary.size_ratio", SIZE_RATIO, SMALL_BUMPS, "r"),
    _motion("6.51", "u_t(0), u_t(h), mass flow vs e = e_w; θ = 54.74°, ξnt = 0", E_EW, RESTITUTION,
            {**DRIVEN, **OBLIQUE}),
    _motion("6.52", "u_t(0), u_t(h), mass flow vs e_w; e = .9, θ = 54.74°, ξnt = 0", "boundary.restitution",
            list(np.linspace(0.6, 1.0, 17)), {**DRIVEN, **OBLIQUE}),
    _motion("6.54", "u_t(0), u_t(h), mass flow vs m_t; θ = 54.74°, ξnt = 0", "bed.mass_holdup", MASS,
            {**DRIVEN, **OBLIQUE}),
]


def _cases(path: str, values, fmt: str) -> dict:
    return {fmt.format(v): {path: v} for v in values}


PROFILES = [  # (numbers, profile keys, cases, common)
    (("6.5", "6.6", "6.7", "6.8"), ("T_sqrt", "nu", "T_n", "T_t", "T_tau"),
     _cases("vibration.theta_deg", (0.0, 35.26, 54.74, 90.0), "θ = {:g}°"), {}),
    (("6.24", "6.25", "6.26"), ("T_sqrt", "nu", "T_n", "T_t"), _cases("bed.mass_holdup", (2.5, 5.0, 10.0, 20.0),
                                                                      "m_t = {:g}"), NORMAL),
    (("6.30", "6.31", "6.32"), ("T_sqrt", "nu", "T_n", "T_t"), _cases(E_EW, (0.9, 0.8, 0.7, 0.6), "e = e_w = {:g}"),
     NORMAL),
    (("6.36",), ("u_t", "T_sqrt"), _cases("vibration.theta_deg", (15.0, 30.0, 45.0, 60.0, 75.0), "θ = {:g}°"),
     DRIVEN),
    (("6.45",), ("u_t", "T_sqrt"), _cases("boundary.size_ratio", (0.5, 0.75, 1.0, 1.5, 2.0), "r = {:g}"),
     SMALL_BUMPS),
    (("6.50",), ("u_t", "T_sqrt"), _cases(E_EW, (0.6, 0.7, 0.8, 0.9), "e = e_w = {:g}"), {**DRIVEN, **OBLIQUE}),
    (("6.53",), ("u_t", "T_sqrt"), _cases("bed.mass_holdup", (2.5, 5.0, 10.0, 20.0), "m_t = {:g}"),
     {**DRIVEN, **OBLIQUE}),
]


def _profiles(out: Path, only) -> list:
    failures = []
    for numbers, keys, cases, common in PROFILES:
        if only is not None and not set(numbers) & set(only):
            continue
        with made(log, "Figs " + "/".join(numbers)) as written:
            sols = {label: solve(_config({**common, **o})) for label, o in cases.items()}
            stem = "fig" + "_".join(n.replace(".", "_") for n in numbers)
            plot_profile_panels(list(sols.values()), list(sols), keys, out / f"{stem}.png",
                                "Figs " + ", ".join(numbers) + ": profiles (temperatures as square roots)")
            atomic_write_json(out / f"{stem}.json", {k: {**s.summary, "status": s.status} for k, s in sols.items()})
            written += [out / f"{stem}.png", out / f"{stem}.json"]
        failures += [f"{'/'.join(numbers)} {k}" for k, s in sols.items() if not s.converged]
    return failures


DISTRIBUTION_HEIGHT = 3.0  # z of Figs 6.1/6.3 (σ)
DISTRIBUTION_RANGE = 5.0  # |C_i|/T^½ drawn: the Gaussian's mass outside is 6e-7
DISTRIBUTION_CASE = {"vibration.theta_deg": 0.0}


def distribution_figure(sol, z: float = DISTRIBUTION_HEIGHT, points: int = 1001):
    """Figs 6.1 (n) and 6.3 (t): the marginal velocity distributions (2.88)–(2.90) at height ``z`` as
    probability densities in the plotted variable c = C_i/T^½, i.e. T^½ P(C_i = c T^½), so that each
    curve integrates to 1 over c; dashed: the Gaussian of the same T.  Returns (figure, data)."""
    ls = sol.local_state(z)
    c = np.linspace(-DISTRIBUTION_RANGE, DISTRIBUTION_RANGE, points)
    root = float(np.sqrt(ls["T"]))
    fig = Figure(figsize=(7.6, 3.9), layout="constrained")
    axes = fig.subplots(1, 2)
    data = {"c": c.tolist()}
    for ax, (i, name, tex) in zip(axes, ((2, "n", "n"), (0, "t", "t"))):
        density = root * marginal_distribution(c * root, i, ls["T"], ls["Khat"], ls["gradT"], ls["G"], ls["e"])
        gauss = np.exp(-c**2 / 2.0) / np.sqrt(2.0 * np.pi)
        ax.plot(c, density, "-", color="C0", label="theory (2.88)–(2.90)")
        ax.plot(c, gauss, "--", color="C1", label="Gaussian")
        ax.set_xlabel(f"$C_{tex}/T^{{1/2}}$")
        ax.set_ylabel(f"$T^{{1/2}}P(C_{tex})$")
        ax.set_title(f"Fig {'6.1' if name == 'n' else '6.3'}: $C_{tex}$", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        data[f"density_{name}"] = density.tolist()
    data["gaussian"] = gauss.tolist()
    fig.suptitle(f"velocity distributions at $z$ = {z:g} σ, as densities in $C_i/T^{{1/2}}$ ($T^{{1/2}}$ = "
                 f"{root:.4g} $(\\sigma g)^{{1/2}}$)\n{case_title(sol.problem)}", fontsize=8)
    state = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in ls.items()}
    return fig, {"z": z, "local_state": state, **data}


def _distributions(out: Path, only) -> list:
    """Figs 6.1/6.3: P(C_n), P(C_t) at z = 3 for θ = 0 (dashed: the Gaussian)."""
    if only is not None and not {"6.1", "6.3"} & set(only):
        return []
    with made(log, "Figs 6.1/6.3") as written:
        sol = solve(_config(DISTRIBUTION_CASE))
        if not sol.converged:
            return ["6.1/6.3"]
        fig, data = distribution_figure(sol)
        save(fig, out / "fig6_1_6_3.png")
        atomic_write_json(out / "fig6_1_6_3.json", data)
        written += [out / "fig6_1_6_3.png", out / "fig6_1_6_3.json"]
    return []


THETA_OPT = Output("theta_opt", "vibration angle θ of the largest mass flow along t", DEGREE, r"$\theta_{opt}$")


def _optimum_theta(out: Path, only, progress: bool) -> list:
    """Fig 6.38: the θ of largest mass flow vs Δ_t (φ = 0, ξnt = 0, α = 90°, Δ_α = .22)."""
    if only is not None and "6.38" not in only:
        return []
    with made(log, "Fig 6.38") as written:
        spacings = list(np.linspace(-1.0, 0.22, 9))
        rows = []
        for d in tqdm(spacings, desc="Fig 6.38 Δ_t", disable=not progress, leave=False):
            best = maximise(_config({**DRIVEN, "boundary.spacing_t": d}), "vibration.theta_deg", "mass_flow_t",
                            5.0, 89.0)
            rows.append({"spacing_t": d, "theta_opt": best.value, "mass_flow_t": best.objective,
                         "converged": best.converged, "evaluations": best.evaluations, "message": best.message})
        theta = np.array([r["theta_opt"] if r["converged"] else np.nan for r in rows])
        title = ("Fig 6.38: the θ of largest mass flow along t vs Δ_t\n"
                 + case_title(_config(DRIVEN), vary=["boundary.spacing_t", "vibration.theta_deg"]))
        plot_curves(np.array(spacings), [{"y": theta, "output": THETA_OPT, "label": "optimum θ", "marker": "o"}],
                    field_label("boundary.spacing_t"), out / "fig6_38.png", title)
        atomic_write_json(out / "fig6_38.json", rows)
        written += [out / "fig6_38.png", out / "fig6_38.json"]
    return [f"6.38 Δ_t={r['spacing_t']:g}: {r['message']}" for r in rows if not r["converged"]]


def jobs() -> list:
    """This chapter's figures in groups drawn together (6.1 with 6.3, profile sets, figures sharing a sweep)."""
    return ([("6.1", "6.3")] + [tuple(spec[0]) for spec in PROFILES] + sweep_groups(SWEEPS, _config)
            + [("6.38",)])


def make(out: Path, only=None, progress: bool = True) -> list:
    out.mkdir(parents=True, exist_ok=True)
    return (_distributions(out, only) + _profiles(out, only) + sweep_figures(out, SWEEPS, _config, only, progress)
            + _optimum_theta(out, only, progress))
