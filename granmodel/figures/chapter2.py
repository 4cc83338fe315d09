"""Figures 2.1–2.15: relaxation to equipartition and homogeneous shear (Chapter 2).

Solid lines are the exact (numerical) solutions, dashed the closed forms (2.57)–(2.59)
or the truncated series (2.66)–(2.69).  The simulation points of Walton (1989), Walton &
Broun (1986b) and Campbell (1989) shown in the thesis are not in the text and are left out.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granmodel.closures.radial import LunSavage  # noqa: E402
from granmodel.homogeneous.relaxation import relax  # noqa: E402
from granmodel.homogeneous.shear import ShearState, series_coefficients, series_state, shear_curve  # noqa: E402
from granmodel.io import atomic_write_json  # noqa: E402
from granmodel.plotting import save  # noqa: E402

RESTITUTIONS_RELAX = (1.0, 0.8, 0.5, 0.0)
RESTITUTIONS_SHEAR = (0.95, 0.8, 0.6, 0.4)
NU = np.linspace(0.02, 0.62, 61)
NUMBERS = tuple(f"2.{k}" for k in range(1, 16))  # the figures this module draws


def _save(fig, out: Path, stem: str, data: dict):
    fig.tight_layout()
    save(fig, out / f"{stem}.png")
    atomic_write_json(out / f"{stem}.json", data)


def _wanted(only, numbers) -> bool:
    return only is None or bool(set(only) & set(numbers))


def _relaxation_figures(out: Path, only) -> None:
    diag0 = np.diag([3.0, 0.0, 0.0])
    for number, e in zip(("2.1", "2.2", "2.3", "2.4"), RESTITUTIONS_RELAX):
        if not _wanted(only, [number]):
            continue
        r = relax(e, diag0)
        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        for label, exact, closed, color in (
            ("τ", r.tau, r.tau_closed, "C0"),
            ("κ11", r.kappa[:, 0, 0], r.kappa_closed[:, 0, 0], "C1"),
            ("κ22 = κ33", r.kappa[:, 1, 1], r.kappa_closed[:, 1, 1], "C2"),
        ):
            ax.plot(r.s, exact, "-", color=color, label=label)
            ax.plot(r.s, closed, "--", color=color)
        ax.set(xlabel="s", ylabel="κ", title=f"Fig {number}: e = {e:g}, κ11(0) = 3 (solid exact, dashed (2.57)–(2.59))")
        ax.title.set_fontsize(8)
        ax.legend(fontsize=8)
        _save(fig, out, f"fig{number.replace('.', '_')}", r.to_dict())
    if not _wanted(only, ["2.5", "2.6", "2.7", "2.8"]):
        return
    k0 = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    runs = {e: relax(e, k0) for e in RESTITUTIONS_RELAX}
    panels = {
        "2.5": ("τ", lambda r: r.tau, lambda r: r.tau_closed),
        "2.6": ("κ12", lambda r: r.kappa[:, 0, 1], lambda r: r.kappa_closed[:, 0, 1]),
        "2.7": ("κ̂11 = κ̂22", lambda r: r.kappa[:, 0, 0] - r.tau, None),
        "2.8": ("κ̂33", lambda r: r.kappa[:, 2, 2] - r.tau, None),
    }
    for number, (ylabel, exact, closed) in panels.items():
        if not _wanted(only, [number]):
            continue
        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        for i, (e, r) in enumerate(runs.items()):
            ax.plot(r.s, exact(r), "-", color=f"C{i}", label=f"e = {e:g}")
            if closed is not None:
                ax.plot(r.s, closed(r), "--", color=f"C{i}")
        ax.set(xlabel="s", ylabel=ylabel, title=f"Fig {number}: κ12(0) = 1, κii(0) = 1")
        ax.title.set_fontsize(9)
        ax.legend(fontsize=8)
        _save(fig, out, f"fig{number.replace('.', '_')}", {str(e): r.to_dict() for e, r in runs.items()})


SHEAR_PANELS = {
    "2.9": ("R = σu'/T^1/2", lambda s, p: s.R),
    "2.10": ("p11", lambda s, p: p["p11"]),
    "2.11": ("p22", lambda s, p: p["p22"]),
    "2.12": ("p33", lambda s, p: p["p33"]),
    "2.13": ("−p12", lambda s, p: -p["p12"]),
    "2.14": ("p11/p22", lambda s, p: p["p11"] / p["p22"]),
    "2.15": ("p33/p22", lambda s, p: p["p33"] / p["p22"]),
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
        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        data = {}
        for i, e in enumerate(RESTITUTIONS_SHEAR):
            y_exact = [value(s, s.pressures(g)) if s.converged else np.nan for s, g in zip(exact[e], G)]
            y_series = [value(s, s.pressures(g)) for s, g in zip(series[e], G)]
            ax.plot(NU, y_exact, "-", color=f"C{i}", label=f"e = {e:g}")
            ax.plot(NU, y_series, "--", color=f"C{i}")
            data[str(e)] = {"nu": NU.tolist(), "exact": y_exact, "series": y_series}
        ax.set(xlabel="ν", ylabel=ylabel, title=f"Fig {number}: homogeneous shear (solid exact, dashed series)")
        ax.title.set_fontsize(9)
        if number in ("2.10", "2.11", "2.12", "2.13"):
            ax.set_yscale("log")
        ax.legend(fontsize=8)
        _save(fig, out, f"fig{number.replace('.', '_')}", data)
    return failures


def make(out: Path, only=None) -> list:
    _relaxation_figures(out, only)
    return _shear_figures(out, only)
