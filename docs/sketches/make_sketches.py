"""Draw the sketches of docs/inputs.md: the bump array, the t, τ, n frame and the vibration phases.

    python docs/sketches/make_sketches.py            # writes the PNG files next to this script
    python docs/sketches/make_sketches.py --out DIR  # ... or into DIR

The bump positions and the Voronoi cell come from granmodel's own lattice
(:class:`granmodel.geometry.lattice.BumpLattice`), so the sketch shows the geometry the code uses.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a script: no display needed (library code never sets a backend)

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Arc, Circle, FancyArrowPatch, Polygon, Wedge  # noqa: E402

from granmodel.geometry.lattice import BumpLattice  # noqa: E402

HERE = Path(__file__).resolve().parent
NAMES = ("bump_array.png", "frame.png", "phases.png")
DPI = 110

# the array drawn: a skew array, gaps wide enough to read the labels
SPACING_T, SPACING_ALPHA, ANGLE_DEG = 0.6, 0.35, 60.0


def _arrow(ax, start, end, color="k", lw=1.4, style="-|>", scale=12, **kw):
    ax.add_patch(FancyArrowPatch(start, end, arrowstyle=style, mutation_scale=scale, color=color, lw=lw,
                                 shrinkA=0, shrinkB=0, **kw))


def _dimension(ax, p, q, text, offset, color="C3", text_offset=0.12):
    """A two-headed dimension line from p to q, displaced by ``offset`` (a 2-vector), with a label."""
    p, q, offset = np.asarray(p, float), np.asarray(q, float), np.asarray(offset, float)
    for end in (p, q):
        ax.plot(*np.transpose([end, end + 1.15 * offset]), color=color, lw=0.6)
    _arrow(ax, p + offset, q + offset, color=color, lw=1.0, style="<|-|>", scale=8)
    normal = offset / (np.linalg.norm(offset) or 1.0)
    mid = 0.5 * (p + q) + offset + text_offset * normal
    ax.text(*mid, text, color=color, ha="center", va="center", fontsize=10)


def bump_array(path: Path) -> None:
    """Top view of a skew array (Fig 3.3) with the Voronoi cell of one bump; side view of a row."""
    alpha = np.radians(ANGLE_DEG)
    lattice = BumpLattice.from_spacings(SPACING_T, SPACING_ALPHA, alpha)
    a, b = lattice.a, lattice.b
    ua, ub = a / np.linalg.norm(a), b / np.linalg.norm(b)

    fig, (top, side) = plt.subplots(1, 2, figsize=(11.5, 5.2), gridspec_kw={"width_ratios": [1.25, 1.0]})

    # --- top view -------------------------------------------------------------------------------
    for i in range(-4, 5):
        for j in range(-3, 4):
            c = i * a + j * b
            if -2.6 <= c[0] <= 3.4 and -1.9 <= c[1] <= 2.7:
                centre = (i, j) == (0, 0)
                top.add_patch(Circle(c, 0.5, facecolor="0.55" if centre else "0.82", edgecolor="0.25", lw=0.8))
    cell = lattice.voronoi_cell()
    top.add_patch(Polygon(cell.vertices, closed=True, fill=False, edgecolor="C0", lw=1.2, ls="--"))
    corner = cell.vertices[np.argmin(cell.vertices[:, 0] - cell.vertices[:, 1])]  # the upper-left vertex
    top.text(*(corner + np.array([-0.08, 0.05])), "Voronoi cell\nof bump A", color="C0", fontsize=8.5, ha="right",
             va="bottom")
    top.text(0.0, 0.0, "A", ha="center", va="center", fontsize=11, color="w", weight="bold")
    # diameter of one bump
    c = a
    _dimension(top, c - np.array([0.5, 0.0]), c + np.array([0.5, 0.0]), "d", np.array([0.0, 0.62]),
               color="k", text_offset=0.12)
    # gap along t: s_t = Δ_t d between the edges of A and its neighbour along t
    _dimension(top, 0.5 * ua, a - 0.5 * ua, r"$s_t=\Delta_t d$", np.array([0.0, -0.72]), text_offset=0.17)
    # gap along the α direction
    normal_b = np.array([-ub[1], ub[0]])
    _dimension(top, 0.5 * ub, b - 0.5 * ub, r"$s_\alpha=\Delta_\alpha d$", 0.7 * normal_b, text_offset=0.42)
    # the lattice vectors and the angle α
    _arrow(top, (0, 0), a, color="C2", lw=1.2, scale=10)
    _arrow(top, (0, 0), b, color="C2", lw=1.2, scale=10)
    top.text(*(a + np.array([0.55, -0.28])), r"$(1+\Delta_t)\,d$", color="C2", fontsize=9, ha="left")
    top.text(*(b + np.array([0.55, 0.12])), r"$(1+\Delta_\alpha)\,d$", color="C2", fontsize=9, ha="left")
    top.add_patch(Arc((0, 0), 1.5, 1.5, theta1=0, theta2=ANGLE_DEG, color="C1", lw=1.2))
    top.text(0.86 * np.cos(alpha / 2), 0.86 * np.sin(alpha / 2), r"$\alpha$", color="C1", fontsize=12)
    # the frame in the floor plane
    origin = np.array([-2.35, -1.65])
    _arrow(top, origin, origin + [0.9, 0.0], lw=1.6)
    _arrow(top, origin, origin + [0.0, 0.9], lw=1.6)
    top.text(*(origin + [1.0, -0.03]), r"$t$", fontsize=13, va="center")
    top.text(*(origin + [-0.04, 1.0]), r"$\tau$", fontsize=13, ha="center")
    top.add_patch(Circle(origin, 0.07, facecolor="w", edgecolor="k", lw=1.2))
    top.plot(*origin, "k.", ms=3)
    top.text(*(origin + [-0.12, -0.12]), r"$n$", fontsize=12, ha="right", va="top")
    top.set_title(rf"top view: $\alpha$ = {ANGLE_DEG:g}°, $\Delta_t$ = {SPACING_T:g}, $\Delta_\alpha$ = {SPACING_ALPHA:g}",
                  fontsize=10)
    top.set_xlim(-2.7, 3.5)
    top.set_ylim(-2.0, 2.4)

    # --- side view of one row along t -----------------------------------------------------------
    pitch, r = 1.0 + SPACING_T, 1.0  # r = σ/d
    side.axhline(0.0, color="0.25", lw=1.2)
    side.fill_between([-1.6, 3.9], -0.25, 0.0, color="0.9", hatch="///", edgecolor="0.6", lw=0.0)
    for k in range(-1, 4):
        side.add_patch(Wedge((k * pitch, 0.0), 0.5, 0, 180, facecolor="0.82", edgecolor="0.25", lw=0.8))
    # a flow sphere resting in the gap between two bumps: touching both hemispheres
    half = pitch / 2
    height = np.sqrt(max((0.5 + r / 2) ** 2 - half**2, 0.0))
    side.add_patch(Circle((half, height), r / 2, facecolor="#f2c14e", edgecolor="0.3", lw=0.8))
    side.text(half, height, "σ", ha="center", va="center", fontsize=12)
    side.add_patch(Circle((half + 1.25 * pitch, height + 0.95), r / 2, facecolor="#f2c14e", edgecolor="0.3", lw=0.8))
    side.text(half + 1.25 * pitch, height + 0.95, "σ", ha="center", va="center", fontsize=12)
    _dimension(side, (-0.5, 0.0), (0.5, 0.0), "d", (0.0, -0.55), color="k", text_offset=0.14)
    _dimension(side, (0.5, 0.0), (pitch - 0.5, 0.0), r"$\Delta_t d$", (0.0, -0.55), text_offset=0.14)
    side.text(1.2, 2.6, r"size ratio $r=\sigma/d$; an array is admissible only if no flow" + "\n"
              "particle can reach the flat floor between the bumps, (3.59)–(3.61)", fontsize=8.5, ha="center",
              va="top")
    origin = np.array([-1.35, 0.65])
    _arrow(side, origin, origin + [0.9, 0.0], lw=1.6)
    _arrow(side, origin, origin + [0.0, 0.9], lw=1.6)
    side.text(*(origin + [1.0, 0.0]), r"$t$", fontsize=13, va="center")
    side.text(*(origin + [0.0, 1.02]), r"$n$, z", fontsize=12, ha="center")
    _arrow(side, (3.6, 1.9), (3.6, 1.1), color="C0", lw=1.4)
    side.text(3.68, 1.5, "g", color="C0", fontsize=12, va="center")
    side.set_title(r"side view of a row along $t$ (here $r$ = 1)", fontsize=10)
    side.set_xlim(-1.7, 3.95)
    side.set_ylim(-1.0, 2.65)

    for ax in (top, side):
        ax.set_aspect("equal")
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def frame(path: Path) -> None:
    """The (t, τ, n) frame, the floor, gravity and the direction θ, φ of the vibration (4.53), (4.54)."""
    theta, phi = np.radians(50.0), np.radians(35.0)
    fig = plt.figure(figsize=(6.4, 5.4))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.view_init(elev=20, azim=-35)
    lo, hi = -0.25, 1.95
    ax.plot_surface(np.array([[lo, hi], [lo, hi]]), np.array([[lo, lo], [hi, hi]]), np.zeros((2, 2)), color="0.85",
                    alpha=0.6, edgecolor="none", zorder=0)
    u, v = np.linspace(0, 2 * np.pi, 28), np.linspace(0, np.pi / 2, 8)
    for i in range(3):
        for j in range(3):
            cx, cy = 0.55 + 0.6 * i, 0.55 + 0.6 * j
            ax.plot_surface(cx + 0.17 * np.outer(np.cos(u), np.cos(v)), cy + 0.17 * np.outer(np.sin(u), np.cos(v)),
                            0.17 * np.outer(np.ones_like(u), np.sin(v)), color="0.6", alpha=0.85, edgecolor="none",
                            zorder=1)
    for label, (x, y, z) in {"$t$": (1.7, 0, 0), r"$\tau$": (0, 1.7, 0), "$n$": (0, 0, 1.5)}.items():
        ax.quiver(0, 0, 0, x, y, z, color="k", lw=1.6, arrow_length_ratio=0.07, zorder=5)
        ax.text(1.07 * x, 1.07 * y, 1.07 * z + (0.04 if z else 0.0), label, fontsize=15, zorder=6)
    ax.quiver(-0.1, 1.8, 1.45, 0, 0, -0.6, color="C0", lw=1.6, arrow_length_ratio=0.2, zorder=5)
    ax.text(-0.1, 1.9, 1.1, "$g$", color="C0", fontsize=14, zorder=6)
    # the direction of the vibration: V_n ∝ cos θ, V_t ∝ sin θ cos φ, V_τ ∝ sin θ sin φ
    d = 1.35 * np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    ax.quiver(0, 0, 0, *d, color="C3", lw=2.2, arrow_length_ratio=0.09, zorder=7)
    ax.text(*(1.06 * d + np.array([0.0, 0.0, 0.05])), r"$(V_t, V_\tau, V_n)$", color="C3", fontsize=12, zorder=8)
    ax.plot([d[0], d[0]], [d[1], d[1]], [0, d[2]], color="C3", lw=0.8, ls=":", zorder=6)
    ax.plot([0, d[0]], [0, d[1]], [0, 0], color="C3", lw=1.0, ls="--", zorder=6)
    arc = np.linspace(0, theta, 30)
    ax.plot(0.55 * np.sin(arc) * np.cos(phi), 0.55 * np.sin(arc) * np.sin(phi), 0.55 * np.cos(arc), color="C1",
            lw=1.5, zorder=7)
    ax.text(0.62 * np.sin(theta / 2) * np.cos(phi), 0.62 * np.sin(theta / 2) * np.sin(phi),
            0.66 * np.cos(theta / 2), r"$\theta$", color="C1", fontsize=14, zorder=8)
    arc = np.linspace(0, phi, 30)
    ax.plot(0.6 * np.cos(arc), 0.6 * np.sin(arc), np.zeros_like(arc), color="C1", lw=1.5, zorder=7)
    ax.text(0.7 * np.cos(phi / 2), 0.7 * np.sin(phi / 2), 0.02, r"$\varphi$", color="C1", fontsize=14, zorder=8)
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.set_zlim(0.0, 1.6)
    ax.set_box_aspect((hi - lo, hi - lo, 1.6))
    ax.set_axis_off()
    ax.set_title(r"$t$ along the first row of bumps, $\tau$ in the floor, $n$ up; the drive's direction:" "\n"
                 r"$\theta$ from $n$ (0: vertical, 90°: in the floor), $\varphi$ from $t$ toward $\tau$",
                 fontsize=10)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.9)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def phases(path: Path) -> None:
    """The floor's path in the t–n plane for several phase differences ξ_nt (equal amplitudes)."""
    wt = np.linspace(0, 2 * np.pi, 400)
    fig, axes = plt.subplots(1, 5, figsize=(12.5, 3.6), sharey=True)
    for ax, xi in zip(axes, (0, 45, 90, 135, 180)):
        xi_n = np.radians(xi)  # ξ_t = 0, ξ_n = ξ_nt
        x_t, x_n = -np.cos(wt), -np.cos(wt + xi_n)  # x_i = −A_i cos(ωt + ξ_i): ẋ_i = A_i ω sin(ωt + ξ_i) (4.51)
        ax.plot(x_t, x_n, color="C0", lw=1.6)
        k = 40
        ax.annotate("", xy=(x_t[k + 8], x_n[k + 8]), xytext=(x_t[k], x_n[k]),
                    arrowprops={"arrowstyle": "-|>", "color": "C0", "lw": 1.4})
        ax.plot(x_t[0], x_n[0], "o", color="C3", ms=4)
        ax.axhline(0, color="0.8", lw=0.6, zorder=0)
        ax.axvline(0, color="0.8", lw=0.6, zorder=0)
        ax.set_title(rf"$\xi_{{nt}}$ = {xi}°,  $\beta_{{nt}}/(V_n V_t)$ = {np.cos(xi_n) + 0.0:+.2f}", fontsize=10)
        ax.set_xlabel(r"$x_t/A_t$")
        ax.set_aspect("equal")
        ax.set_xlim(-1.3, 1.3)
        ax.set_ylim(-1.3, 1.3)
    axes[0].set_ylabel(r"$x_n/A_n$")
    fig.suptitle(r"The floor's path in the $t$–$n$ plane, $x_i = -A_i\cos(\omega t + \xi_i)$, for phases "
                 r"$\xi_{nt} = \xi_n - \xi_t$ ($A_t = A_n$; dot: $\omega t = 0$, arrow: sense of motion)", fontsize=10.5)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def main(argv=None) -> list:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="folder for the PNG files (default: docs/sketches)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, draw in zip(NAMES, (bump_array, frame, phases)):
        draw(args.out / name)
        written.append(args.out / name)
        print(args.out / name)
    return written


if __name__ == "__main__":
    main()
