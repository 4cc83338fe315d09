"""Chapter 6 figures (anisotropic assemblies) from declarative specifications.

The base case is that of Figs 6.5–6.12: m_t = 5, e = e_w = .9, r = 1, E = 4, square
array Δ = .22 (as a skew array, so α and Δ_α can be swept), closure 'anisotropic'.
Driven flows (Figs 6.36 on) use ξ_nt = 0 and ξ_nτ = 90°.  Heights and "top" values
follow granmodel.models.anisotropic_outputs (β: 99 % of m_t; top: ν = 1e-6).
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from granmodel.closures.velocity_distribution import marginal_distribution
from granmodel.figures.chapter5 import BASE, SweepFigure, sweep_figures
from granmodel.parameters.problem import Problem
from granmodel.plotting import plot_profile_panels, plt
from granmodel.simulation import solve

DRIVEN = {"vibration.phase_nt_deg": 0.0}
THETAS = {f"θ = {t:g}°": {"vibration.theta_deg": t} for t in (0.0, 35.26, 54.74, 90.0)}
BASE_T = {"T_base": "--", "T_n_base": "-", "T_t_base": "-", "T_tau_base": "-"}
TOP_T = {"T_top": "--", "T_n_top": "-", "T_t_top": "-", "T_tau_top": "-"}
MOTION = {"u_t_base": "-", "u_t_top": "-", "mass_flow_t": "--"}
THETA = list(np.linspace(0.0, 90.0, 19))


def _config(overrides: dict) -> Problem:
    cfg = copy.deepcopy(BASE)
    cfg["closure"] = "anisotropic"
    for path, value in overrides.items():
        section, key = path.split(".")
        cfg[section][key] = value
    return Problem.model_validate(cfg)


SWEEPS = [
    SweepFigure("6.9", "T (dashed), T_n, T_t, T_τ at z = 0 vs θ; φ = 0, ξ = 90°", "vibration.theta_deg", THETA,
                {"": {}}, BASE_T, "θ (deg)", "temperature"),
    SweepFigure("6.10", "the same at the top (ν = 1e-6)", "vibration.theta_deg", THETA, {"": {}}, TOP_T, "θ (deg)",
                "temperature"),
    SweepFigure("6.11", "ν(β_d) (solid), ν(0) (dashed) vs θ", "vibration.theta_deg", THETA, {"": {}},
                {"nu_max": "-", "nu_base": "--"}, "θ (deg)", r"$\nu$"),
    SweepFigure("6.12", "β (solid), β_d (dashed) vs θ", "vibration.theta_deg", THETA, {"": {}},
                {"beta": "-", "beta_d": "--"}, "θ (deg)", "height"),
    SweepFigure("6.37", "u_t(0), u_t(h) (solid), mass flow (dashed) vs θ; ξnt = 0", "vibration.theta_deg",
                list(np.linspace(5.0, 85.0, 17)), {"": {}}, MOTION, "θ (deg)", "u, mass flow", DRIVEN),
    SweepFigure("6.44", "u_t(0), u_t(h), mass flow vs E; θ = 54.74°, ξnt = 0", "vibration.energy",
                list(np.linspace(0.5, 9.0, 18)), {"": {}}, MOTION, "E", "u, mass flow", DRIVEN),
    SweepFigure("6.46", "u_t(0), u_t(h), mass flow vs r; θ = 79.48°, α = 90°, Δ = −.15, ξnt = 0", "boundary.size_ratio",
                list(np.linspace(0.5, 2.0, 16)), {"": {}}, MOTION, "r", "u, mass flow",
                {**DRIVEN, "vibration.theta_deg": 79.48, "boundary.spacing_t": -0.15, "boundary.spacing_alpha": -0.15}),
]

PROFILES = [  # (numbers, profile keys, cases, common)
    (("6.5", "6.6", "6.7", "6.8"), ("T_sqrt", "nu", "T_n", "T_t", "T_tau"), THETAS, {}),
    (("6.36",), ("u_t", "T_sqrt"), {f"θ = {t:g}°": {"vibration.theta_deg": t} for t in (15.0, 30.0, 45.0, 60.0, 75.0)},
     DRIVEN),
]


def _profiles(out: Path, only) -> list:
    failures = []
    for numbers, keys, cases, common in PROFILES:
        if only is not None and not set(numbers) & set(only):
            continue
        sols = {label: solve(_config({**common, **o})) for label, o in cases.items()}
        stem = "fig" + "_".join(n.replace(".", "_") for n in numbers)
        plot_profile_panels(list(sols.values()), list(sols), keys, out / f"{stem}.png", "Figs " + ", ".join(numbers))
        (out / f"{stem}.json").write_text(json.dumps({k: s.summary for k, s in sols.items()}, indent=1))
        failures += [f"{'/'.join(numbers)} {k}" for k, s in sols.items() if not s.converged]
    return failures


def _distributions(out: Path, only) -> list:
    """Figs 6.1/6.3: P(C_n), P(C_t) at z = 3 for θ = 0 (dashed: the Gaussian)."""
    if only is not None and not {"6.1", "6.3"} & set(only):
        return []
    sol = solve(_config({"vibration.theta_deg": 0.0}))
    if not sol.converged:
        return ["6.1/6.3"]
    ls = sol._outputs.local_state(3.0)
    fig, axes = plt.subplots(1, 2, figsize=(7, 3.4))
    c = np.linspace(-4.0, 4.0, 401)
    for ax, (i, name) in zip(axes, ((2, "n"), (0, "t"))):
        C = c * np.sqrt(ls["T"])
        P = marginal_distribution(C, i, ls["T"], ls["Khat"], ls["gradT"], ls["G"], ls["e"])
        ax.plot(c, P, "-", c, np.exp(-C**2 / (2 * ls["T"])) / np.sqrt(2 * np.pi * ls["T"]), "--")
        ax.set_xlabel(f"C_{name}/T^1/2")
        ax.set_ylabel(f"P(C_{name})")
    fig.tight_layout()
    fig.savefig(out / "fig6_1_6_3.png", dpi=120)
    plt.close(fig)
    state = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in ls.items()}
    (out / "fig6_1_6_3.json").write_text(json.dumps(state, indent=1))
    return []


def make(out: Path, only=None, progress: bool = True) -> list:
    out.mkdir(parents=True, exist_ok=True)
    return _distributions(out, only) + _profiles(out, only) + sweep_figures(out, SWEEPS, _config, only, progress)
