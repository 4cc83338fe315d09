"""Figures 2.1–2.15: relaxation to equipartition and homogeneous shear (Chapter 2).

Solid lines are the exact (numerical) solutions, dashed the closed forms (2.57)–(2.59)
or the truncated series (2.66)–(2.69).  The simulation points of Walton (1989), Walton &
Broun (1986b) and Campbell (1989) shown in the thesis are not in the text and are left out.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from granmodel.closures.radial import LunSavage
from granmodel.figures._progress import made
from granmodel.homogeneous.relaxation import relax
from granmodel.homogeneous.shear import ShearState, series_coefficients, series_state, shear_curve
from granmodel.io import atomic_write_json
from granmodel.plotting import save

log = logging.getLogger(__name__)

RESTITUTIONS_RELAX = (1.0, 0.8, 0.5, 0.0)
RESTITUTIONS_SHEAR = (0.95, 0.8, 0.6, 0.4)
NU = np.linspace(0.02, 0.62, 61)
NUMBERS = tuple(f"2.{k}" for k in range(1, 16))  # the figures this module draws

# Axis labels: the thesis's s, τ, κ are t, T, K in the scales of the initial state (Section 2.4), its
# p_ij the pressures P_ij in ρ_p σ² u'² (2.81)–(2.84); R = σu'/T^½ is a pure number.
TIME_LABEL = r"$t$ [$\sigma\sqrt{\pi}/(G\,T_0^{1/2})$]"
NOTATION = "thesis notation: s = G T_0^½ t/(σ√π), τ = T/T_0, κ = K/T_0"
SHEAR_NOTATION = "thesis notation: p_ij = P_ij/(ρ_p σ² u′²)"
PRESSURE_SCALE = r" [$\rho_p\,\sigma^2 u'^2$]"
SECOND_MOMENT_LABEL = r"$T$, $K_{ij}$ [$T_0$]"  # the relaxation of T and the components of K
NU_LABEL = r"$\nu$"
R_LABEL = r"$R = \sigma u'/T^{1/2}$"
TITLES = {
    **{n: f"relaxation of T, K_11, K_22 = K_33 from K_11(0) = 3 T_0, e = {e:g}"
       for n, e in zip(("2.1", "2.2", "2.3", "2.4"), RESTITUTIONS_RELAX)},
    "2.5": "relaxation of T from K_12(0) = T_0, e = 1, .8, .5, 0",
    "2.6": "relaxation of K_12 from K_12(0) = T_0",
    "2.7": "relaxation of K̂_11 = K̂_22 from K_12(0) = T_0",
    "2.8": "relaxation of K̂_33 from K_12(0) = T_0",
    "2.9": "homogeneous shear: R = σu′/T^½ vs ν, e = .95, .8, .6, .4",
    "2.10": "homogeneous shear: p_11 vs ν",
    "2.11": "homogeneous shear: p_22 vs ν",
    "2.12": "homogeneous shear: p_33 vs ν",
    "2.13": "homogeneous shear: −p_12 vs ν",
    "2.14": "homogeneous shear: p_11/p_22 vs ν",
    "2.15": "homogeneous shear: p_33/p_22 vs ν",
}


def _figure() -> tuple:
    fig = Figure(figsize=(5.5, 4.4), layout="constrained")
    return fig, fig.subplots()


def _save(fig, out: Path, stem: str, data: dict, written: list):
    save(fig, out / f"{stem}.png")
    atomic_write_json(out / f"{stem}.json", data)
    written += [out / f"{stem}.png", out / f"{stem}.json"]


def _wanted(only, numbers) -> bool:
    return only is None or bool(set(only) & set(numbers))


def _legend(ax, solid: str, dashed: str | None):
    """Legend of the curves plus one entry per line style."""
    handles = list(ax.get_legend_handles_labels()[0])
    handles.append(ax.plot([], [], "-", color="0.3", label=solid)[0])
    if dashed:
        handles.append(ax.plot([], [], "--", color="0.3", label=dashed)[0])
    ax.legend(handles=handles, fontsize=7)


def _relaxation_figures(out: Path, only) -> None:
    diag0 = np.diag([3.0, 0.0, 0.0])
    for number, e in zip(("2.1", "2.2", "2.3", "2.4"), RESTITUTIONS_RELAX):
        if not _wanted(only, [number]):
            continue
        with made(log, f"Fig {number}") as written:
            r = relax(e, diag0)
            fig, ax = _figure()
            for label, exact, closed, color in (
                (r"$T$ ($\tau$)", r.tau, r.tau_closed, "C0"),
                (r"$K_{11}$ ($\kappa_{11}$)", r.kappa[:, 0, 0], r.kappa_closed[:, 0, 0], "C1"),
                (r"$K_{22} = K_{33}$ ($\kappa_{22} = \kappa_{33}$)", r.kappa[:, 1, 1], r.kappa_closed[:, 1, 1], "C2"),
            ):
                ax.plot(r.s, exact, "-", color=color, label=label)
                ax.plot(r.s, closed, "--", color=color)
            ax.set(xlabel=TIME_LABEL, ylabel=r"$T$, $K_{11}$, $K_{22}$ [$T_0$]")
            _legend(ax, "exact", "(2.57)–(2.59)")
            fig.suptitle(f"Fig {number}: homogeneous relaxation, $e$ = {e:g}, $K_{{11}}(0) = 3 T_0$, "
                         f"$K_{{22}}(0) = K_{{33}}(0) = 0$\n{NOTATION}", fontsize=8)
            _save(fig, out, f"fig{number.replace('.', '_')}", r.to_dict(), written)
    if not _wanted(only, ["2.5", "2.6", "2.7", "2.8"]):
        return
    k0 = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    runs = {e: relax(e, k0) for e in RESTITUTIONS_RELAX}
    panels = {
        "2.5": (r"$T$ [$T_0$]", lambda r: r.tau, lambda r: r.tau_closed),
        "2.6": (r"$K_{12}$ [$T_0$]", lambda r: r.kappa[:, 0, 1], lambda r: r.kappa_closed[:, 0, 1]),
        "2.7": (r"$\hat K_{11} = \hat K_{22}$ [$T_0$]", lambda r: r.kappa[:, 0, 0] - r.tau, None),
        "2.8": (r"$\hat K_{33}$ [$T_0$]", lambda r: r.kappa[:, 2, 2] - r.tau, None),
    }
    for number, (ylabel, exact, closed) in panels.items():
        if not _wanted(only, [number]):
            continue
        with made(log, f"Fig {number}") as written:
            fig, ax = _figure()
            for i, (e, r) in enumerate(runs.items()):
                ax.plot(r.s, exact(r), "-", color=f"C{i}", label=f"$e$ = {e:g}")
                if closed is not None:
                    ax.plot(r.s, closed(r), "--", color=f"C{i}")
            ax.set(xlabel=TIME_LABEL, ylabel=ylabel)
            _legend(ax, "exact", "(2.57)–(2.59)" if closed is not None else None)
            fig.suptitle(f"Fig {number}: homogeneous relaxation from $K_{{12}}(0) = T_0$, "
                         f"$K_{{ii}}(0) = T_0$\n{NOTATION}", fontsize=8)
            _save(fig, out, f"fig{number.replace('.', '_')}", {str(e): r.to_dict() for e, r in runs.items()}, written)


SHEAR_PANELS = {
    "2.9": (R_LABEL, lambda s, p: s.R),
    "2.10": (r"$P_{11}$" + PRESSURE_SCALE, lambda s, p: p["p11"]),
    "2.11": (r"$P_{22}$" + PRESSURE_SCALE, lambda s, p: p["p22"]),
    "2.12": (r"$P_{33}$" + PRESSURE_SCALE, lambda s, p: p["p33"]),
    "2.13": (r"$-P_{12}$" + PRESSURE_SCALE, lambda s, p: -p["p12"]),
    "2.14": (r"$P_{11}/P_{22}$", lambda s, p: p["p11"] / p["p22"]),
    "2.15": (r"$P_{33}/P_{22}$", lambda s, p: p["p33"] / p["p22"]),
}


def _shear_figures(out: Path, only) -> list:
    if not _wanted(only, list(SHEAR_PANELS)):
        return []
    radial = LunSavage()
    G = np.array([float(radial.G(nu)) for nu in NU])
    coeffs = [series_coefficients(g) for g in G]
    exact = {e: shear_curve(e, NU, radial) for e in RESTITUTIONS_SHEAR}
    series = {e: [ShearState(nu, e, *series_state(g, e, c), converged=True, residual=np.nan)
                  for nu, g, c in zip(NU, G, coeffs)] for e in RESTITUTIONS_SHEAR}
    failures = [f"2.9–2.15 e={e:g} ν={s.nu:.3f}" for e, states in exact.items() for s in states if not s.converged]
    for number, (ylabel, value) in SHEAR_PANELS.items():
        if not _wanted(only, [number]):
            continue
        with made(log, f"Fig {number}") as written:
            fig, ax = _figure()
            data = {}
            for i, e in enumerate(RESTITUTIONS_SHEAR):
                y_exact = [value(s, s.pressures(g)) if s.converged else np.nan for s, g in zip(exact[e], G)]
                y_series = [value(s, s.pressures(g)) for s, g in zip(series[e], G)]
                ax.plot(NU, y_exact, "-", color=f"C{i}", label=f"$e$ = {e:g}")
                ax.plot(NU, y_series, "--", color=f"C{i}")
                data[str(e)] = {"nu": NU.tolist(), "exact": y_exact, "series": y_series}
            ax.set(xlabel=NU_LABEL, ylabel=ylabel)
            if number in ("2.10", "2.11", "2.12", "2.13"):
                ax.set_yscale("log")
            _legend(ax, "exact", "series (2.66)–(2.69)")
            notation = f"\n{SHEAR_NOTATION}" if number not in ("2.9", "2.14", "2.15") else ""
            fig.suptitle(f"Fig {number}: homogeneous simple shear, Lun–Savage $G(\\nu)${notation}", fontsize=8)
            _save(fig, out, f"fig{number.replace('.', '_')}", data, written)
    return failures


def make(out: Path, only=None) -> list:
    _relaxation_figures(out, only)
    return _shear_figures(out, only)
