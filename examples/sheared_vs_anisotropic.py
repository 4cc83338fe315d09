"""Inclined bed: the sheared isotropic model (plugin granmodel-sheared-bed) vs the anisotropic model.

The driven case of examples/fig6_driven.yaml (θ = 54.74°, ξ_nt = 0, square array Δ = .22, m_t = 5,
e = e_w = .9, E = 4) on a floor inclined by Φ = 5°, solved with

* ``model: sheared_isotropic`` and ``closure: isotropic`` (isotropic nearly elastic closure with its
  shear stress, (2.43)–(2.46); plugins/granmodel-sheared-bed/README.md), and
* ``closure: anisotropic`` (the full second-moment model of Chapters 4/6),

plus granmodel's isotropic model at Φ = 0 (one uniform slip) for reference.  Writes
docs/gallery/sheared_vs_anisotropic.png and prints the numbers of docs/gallery.md.

python examples/sheared_vs_anisotropic.py   (about 15 s)
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from granmodel import Problem, solve  # noqa: E402

INCLINATION_DEG = 5.0  # the anisotropic model converges up to Φ ≈ 9°
ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "gallery" / "sheared_vs_anisotropic.png"


def main() -> None:
    driven = Problem.from_file(Path(__file__).with_name("fig6_driven.yaml"))
    inclined = driven.replace("bed.inclination_deg", INCLINATION_DEG)
    sheared = solve(inclined.replace("closure", "isotropic").replace("model", "sheared_isotropic"))
    anisotropic = solve(inclined)
    flat = solve(driven.replace("closure", "isotropic"))  # granmodel's isotropic model, Φ = 0
    for label, s in (("sheared isotropic", sheared), ("anisotropic", anisotropic), ("isotropic Φ = 0", flat)):
        if not s.converged:
            raise SystemExit(f"{label} did not converge: {s.solver.message}")

    rows = [("sheared_isotropic, Φ = 5°", sheared.summary), ("anisotropic, Φ = 5°", anisotropic.summary)]
    print("| model | u_t(0) | u_t(top) | mass flow ∫ν u_t dz | T^½(0) | β |")
    print("|---|---|---|---|---|---|")
    for label, s in rows:
        print(f"| {label} | {s['u_t_base']:.4f} | {s['u_t_top']:.4f} | {s['mass_flow_t']:.3f} | "
              f"{s['T_sqrt_base']:.4f} | {s['beta']:.3f} |")
    f = flat.summary
    print(f"| isotropic, Φ = 0 (uniform slip) | {f['u_t']:.4f} | {f['u_t']:.4f} | "
          f"{driven.bed.mass_holdup * f['u_t']:.3f} | {f['T_sqrt_base']:.4f} | {f['beta']:.3f} |")

    fig, ax = plt.subplots(figsize=(5.5, 5.0))
    for label, s, style in ((f"sheared isotropic, Φ = {INCLINATION_DEG:g}°", sheared, "-"),
                            (f"anisotropic, Φ = {INCLINATION_DEG:g}°", anisotropic, "--")):
        ax.plot(s.profiles["u_t"], s.profiles["z"], style, label=label)
    z_top = max(sheared.profiles["z"][-1], anisotropic.profiles["z"][-1])
    ax.plot([f["u_t"], f["u_t"]], [0.0, z_top], ":", color="k", label="isotropic, Φ = 0 (uniform slip)")
    ax.set_xlabel("u_t  [(σg)^½]")
    ax.set_ylabel("z  [σ]")
    ax.set_ylim(0.0, z_top)
    ax.set_title("Driven bed (θ = 54.74°, ξ_nt = 0) on an inclined floor", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=130)
    print(f"wrote {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
