"""Reproduce the Chapter 5 figures (5.1–5.13) from declarative specifications.

Each figure is a base config, a swept field and a few series that override fields.
Captions of Figs 5.8/5.9 print ξ_nt = 90°, which by (5.8) gives β_nt = 0 and no
motion at any θ, contradicting the text ("away from these extreme cases, slip is
induced"); they are drawn with ξ_nt = 0 (vibrations in phase) and the choice is
recorded in docs/reconstructions.md.
"""
from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

import numpy as np

from granmodel.figures._progress import made
from granmodel.io import atomic_write_json
from granmodel.parameters.problem import Problem, load_mapping
from granmodel.plotting import case_title, field_label, plot_curves, plot_profiles, save, summary_output
from granmodel.simulation import solve
from granmodel.studies.sweep import sweep

log = logging.getLogger(__name__)


def _base() -> dict:
    """The Fig 5.1 case of the built-in default (granmodel/data/default.yaml) on a skew array,
    so that α and Δ_α can be swept."""
    cfg = load_mapping(Path(str(files("granmodel") / "data" / "default.yaml")))
    cfg["boundary"]["kind"] = "skew"
    return cfg


BASE = _base()


def _config(overrides: dict) -> Problem:
    cfg = copy.deepcopy(BASE)
    for path, value in overrides.items():
        for one in path.split(","):  # tied fields, e.g. e = e_w
            section, key = one.split(".")
            cfg[section][key] = value
    if cfg["boundary"]["kind"] == "flat":
        cfg["boundary"] = {"kind": "flat", "restitution": cfg["boundary"]["restitution"]}
    return Problem.model_validate(cfg)


@dataclass
class SweepFigure:
    """One swept field, several series; ``outputs`` maps summary key → line style.

    The axes are labelled from the swept field (:func:`granmodel.plotting.field_label`) and the
    declared outputs (symbol and scale; a second scale on a twin axis); ``xlabel``/``ylabel``, when
    given, replace those labels."""

    number: str
    caption: str
    path: str
    values: list
    series: dict
    outputs: dict
    xlabel: str | None = None
    ylabel: str | None = None
    common: dict = field(default_factory=dict)


PHI = list(np.linspace(0.0, 90.0, 19))
THETA = list(np.linspace(0.0, 90.0, 31))
ALPHA = list(np.linspace(0.0, 90.0, 31))
SPACING_SERIES = {f"Δα = {d:g}": {"boundary.spacing_alpha": d} for d in (0.22, -0.5, -1.0)}
ENERGY_SERIES = {f"E = {E:g}": {"vibration.energy": E} for E in (9.0, 4.0, 1.0)}
PHASE_SERIES = {f"ξnτ = {x:g}°": {"vibration.phase_ntau_deg": x} for x in (0.0, 45.0, 75.0, 90.0)}
FIG55_COMMON = {"vibration.theta_deg": 90.0}
SLIP_COMMON = {"vibration.phase_nt_deg": 0.0}

SWEEP_FIGURES = [
    SweepFigure("5.5", "T^1/2 at z = 0 (solid) and at the top (dashed) vs φ; Δt = .22, θ = 90°, α = 90°, E = 4",
                "vibration.phi_deg", PHI, SPACING_SERIES, {"T_sqrt_base": "-", "T_sqrt_top": "--"},
                common=FIG55_COMMON),
    SweepFigure("5.6", "ν(β_d) (solid) and ν(0) (dashed) vs φ", "vibration.phi_deg", PHI, SPACING_SERIES,
                {"nu_max": "-", "nu_base": "--"}, common=FIG55_COMMON),
    SweepFigure("5.7", "β_d (solid) and β (dashed) vs φ", "vibration.phi_deg", PHI, SPACING_SERIES,
                {"beta_d": "-", "beta": "--"}, common=FIG55_COMMON),
    SweepFigure("5.8", "slip u vs θ; φ = 0, ξnt = 0 (see module note), square Δ = .22", "vibration.theta_deg",
                THETA, ENERGY_SERIES, {"slip": "-"}, common=SLIP_COMMON),
    SweepFigure("5.9", "T^1/2(0) vs θ; φ = 0, ξnt = 0, square Δ = .22", "vibration.theta_deg", THETA,
                ENERGY_SERIES, {"T_sqrt_base": "-"}, common=SLIP_COMMON),
    SweepFigure("5.10", "slip u vs φ; θ = 54.74°, ξnt = 0, E = 4, square Δ = .22", "vibration.phi_deg", PHI,
                PHASE_SERIES, {"slip": "-"}, common=SLIP_COMMON),
    SweepFigure("5.11", "direction of motion η = atan(uτ/ut) vs φ", "vibration.phi_deg", PHI, PHASE_SERIES,
                {"slip_direction_deg": "-"}, common=SLIP_COMMON),
    SweepFigure("5.12", "slip u vs α; θ = 45°, φ = 0, ξnt = 0, Δt = Δα = .22", "boundary.angle_deg", ALPHA,
                ENERGY_SERIES, {"slip": "-"}, common={**SLIP_COMMON, "vibration.theta_deg": 45.0}),
    SweepFigure("5.13", "direction of motion η vs α", "boundary.angle_deg", ALPHA, ENERGY_SERIES,
                {"slip_direction_deg": "-"}, common={**SLIP_COMMON, "vibration.theta_deg": 45.0}),
]


@dataclass
class ProfileFigure:
    """Profiles T^{1/2}(z) and ν(z) of several cases side by side (dots at β)."""

    numbers: tuple
    title: str
    cases: dict  # label → overrides
    common: dict = field(default_factory=dict)


FLAT = {"boundary.kind": "flat"}
PROFILE_FIGURES = [
    ProfileFigure(("5.1", "5.2"), "Figs 5.1/5.2: φ = 0, ξ = 90°, E = 4, α = 90°, Δ = .22",
                  {f"θ = {t:g}°": {"vibration.theta_deg": t} for t in (90.0, 54.74, 35.26, 0.0)}),
    ProfileFigure(("5.3", "5.4"), "Figs 5.3/5.4: flat boundary, θ = 54.74°, φ = 45°, ξ = 90° (theory only: the "
                  "simulation points of Lan & Rosato (1995) are not in the text)",
                  {f"E = {E:g}": {"vibration.energy": E} for E in (25.0, 4.0, 0.0625)},
                  {"vibration.phi_deg": 45.0, **FLAT}),
]


def _profile_figures(out: Path, only) -> list:
    failures = []
    for fig in PROFILE_FIGURES:
        if only is not None and not set(fig.numbers) & set(only):
            continue
        with made(log, "Figs " + "/".join(fig.numbers)) as written:
            sols = [solve(_config({**fig.common, **overrides})) for overrides in fig.cases.values()]
            labels = list(fig.cases)
            stem = "fig" + "_".join(n.replace(".", "_") for n in fig.numbers)
            plot_profiles(sols, labels, out / f"{stem}.png", fig.title)
            atomic_write_json(out / f"{stem}.json",
                              {lab: {**s.summary, "status": s.status} for lab, s in zip(labels, sols)})
            written += [out / f"{stem}.png", out / f"{stem}.json"]
        failures += [f"{'/'.join(fig.numbers)} {lab}" for lab, s in zip(labels, sols) if not s.converged]
    return failures


def make(out: Path, only=None, progress: bool = True) -> list:
    """Write PNG + JSON per figure into ``out``; return the list of failed points."""
    out.mkdir(parents=True, exist_ok=True)
    return _profile_figures(out, only) + sweep_figures(out, SWEEP_FIGURES, _config, only, progress)


def sweep_groups(figures, config) -> list:
    """The numbers of ``figures`` (SweepFigures) in groups that share a sweep (drawn by one run of
    :func:`sweep_figures`, which solves a shared sweep once), in the figures' order."""
    groups = []  # [(numbers, sweep keys)]
    for fig in figures:
        keys = {(config({**fig.common, **o}).model_dump_json(), fig.path, tuple(fig.values)) for o in fig.series.values()}
        joined = [g for g in groups if g[1] & keys]
        numbers = [n for g in joined for n in g[0]] + [fig.number]
        for g in joined:
            keys |= g[1]
            groups.remove(g)
        groups.append((numbers, keys))
    return [tuple(numbers) for numbers, _ in groups]


def jobs() -> list:
    """This chapter's figures in groups drawn together (a profile figure pair, figures sharing a sweep)."""
    return [tuple(fig.numbers) for fig in PROFILE_FIGURES] + sweep_groups(SWEEP_FIGURES, _config)


def sweep_figures(out: Path, figures, config, only=None, progress: bool = True) -> list:
    """Draw each :class:`SweepFigure` (series of sweeps of ``config(overrides)``); return failed points."""
    failures, done = [], {}  # figures drawing the same sweep (e.g. 6.15–6.17) share one run
    for fig in figures:
        if only is not None and fig.number not in only:
            continue
        with made(log, f"Fig {fig.number}") as written:
            failures += _sweep_figure(out, fig, config, progress, done, written)
    return failures


def _sweep_figure(out: Path, fig: SweepFigure, config, progress: bool, done: dict, written: list) -> list:
    curves, data, problems, failures = [], {}, [], []
    for index, (label, overrides) in enumerate(fig.series.items()):
        problem = config({**fig.common, **overrides})
        problems.append(problem)
        key = (problem.model_dump_json(), fig.path, tuple(fig.values))
        if key not in done:
            done[key] = sweep(problem, fig.path, fig.values, progress=progress)
        result = done[key]
        table = result.table()
        failures += [f"{fig.number} {label} {fig.path}={v:g}" for v in result.failures]
        ok = table["converged"].astype(bool)
        for j, (key, style) in enumerate(fig.outputs.items()):
            output = summary_output(result.solutions, key, problem)
            symbol = output.symbol or output.name
            name = f"{label} {symbol}".strip() if len(fig.outputs) > 1 else (label or symbol)
            curves.append({"y": np.where(ok, table[key], np.nan), "output": output, "label": name, "style": style,
                           "color": f"C{index if len(fig.series) > 1 else j}"})
        data[label] = {**{k: v.tolist() for k, v in table.items()},
                       "flags": [s.reported_flags for s in result.solutions]}
        if result.interrupted:
            raise KeyboardInterrupt
    stem = f"fig{fig.number.replace('.', '_')}"
    vary = [fig.path] + [p for overrides in fig.series.values() for p in overrides]
    title = f"Fig {fig.number}: {fig.caption}\n{case_title(problems, vary=vary)}"
    figure = plot_curves(np.asarray(fig.values, float), curves, field_label(fig.path), title=title)
    if fig.xlabel is not None:
        figure.axes[0].set_xlabel(fig.xlabel)
    if fig.ylabel is not None:
        figure.axes[0].set_ylabel(fig.ylabel)
    save(figure, out / f"{stem}.png")
    atomic_write_json(out / f"{stem}.json", data)
    written += [out / f"{stem}.png", out / f"{stem}.json"]
    return failures
