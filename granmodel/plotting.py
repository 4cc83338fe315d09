"""Figures in the style of the thesis: profiles T^{1/2}(z), ν(z) and swept summaries."""
from __future__ import annotations

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granmodel.io import atomic_savefig  # noqa: E402
from granmodel.models.outputs import MASS_FRACTION_HEIGHT  # noqa: E402


def save(fig, path, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` atomically (an existing file is replaced only by a complete one) and
    close it, also when the write fails (:class:`~granmodel.errors.OutputError`)."""
    try:
        atomic_savefig(fig, path, dpi=dpi)
    finally:
        plt.close(fig)


def _profile_axis(ax, solutions, labels, key, xlabel, z_max):
    for sol, label in zip(solutions, labels):
        prof = sol.profiles
        z = np.asarray(prof["z"])
        keep = z <= z_max
        line, = ax.plot(np.asarray(prof[key])[keep], z[keep], label=label)
        beta = sol.summary["beta"]
        value = np.interp(beta, z, np.asarray(prof[key]))
        ax.plot([value], [beta], "o", color=line.get_color())
    ax.set_xlabel(xlabel)
    ax.set_ylabel("z")
    ax.set_ylim(0, z_max)
    ax.grid(alpha=0.3)


def plot_profiles(solutions, labels, path=None, title: str = ""):
    """T^{1/2}(z) and ν(z) side by side; dots at β, below which 99 % of m_t lies (Fig 5.1)."""
    z_max = 1.5 * max(s.summary["beta"] for s in solutions)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.5), sharey=True)
    _profile_axis(axes[0], solutions, labels, "T_sqrt", r"$\mathcal{T}^{1/2}$", z_max)
    _profile_axis(axes[1], solutions, labels, "nu", r"$\nu$", z_max)
    axes[0].legend(fontsize=8)
    fig.suptitle(textwrap.fill(title or f"dots: {int(100 * MASS_FRACTION_HEIGHT)} % of the mass below", 110),
                 fontsize=9)
    fig.tight_layout()
    if path:
        save(fig, path)
    return fig


def plot_profile_panels(solutions, labels, keys, path=None, title: str = ""):
    """One panel per profile key against z (temperatures T_n, T_t, T_τ drawn as square roots, Figs 6.6–6.8)."""
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.6), sharey=True)
    for ax, key in zip(np.atleast_1d(axes), keys):
        root = key.startswith("T_") and key != "T_sqrt"
        for sol, label in zip(solutions, labels):
            prof = sol.profiles
            ax.plot(np.sqrt(prof[key]) if root else prof[key], prof["z"], label=label)
        ax.set_xlabel(key + ("^1/2" if root else ""))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("z")
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    if path:
        save(fig, path)
    return fig


def plot_sweep(x, curves: dict, xlabel: str, ylabel: str, path=None, title: str = "", styles: dict | None = None,
               colors: dict | None = None):
    """Curves y(x); ``curves`` maps label → y array (NaN where a point failed)."""
    fig, ax = plt.subplots(figsize=(6.0, 4.4))
    for label, y in curves.items():
        ax.plot(x, y, (styles or {}).get(label, "-"), color=(colors or {}).get(label), label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(textwrap.fill(title, 70), fontsize=8)
    fig.tight_layout()
    if path:
        save(fig, path)
    return fig
