"""Optimal vibration design as one NLP, against the 1-D Brent search and a grid search.

1. Fig 6.38 at Δ_t = .22 (anisotropic model, E = 4, ξ_nt = 0): the θ of largest mass flow along t, by
   ``granmodel.optimise`` and by ``granmodel.maximise`` (warm-started grid + bounded Brent).
2. Two parameters, (θ, ξ_nt) from (54.74°, 20°), with ν(0) >= 0.2: the NLP against a coarse 9 × 7 grid
   and a 0.1° × 0.5° grid around the optimum (``granmodel.grid_sweep``).
3. Sensitivities at the optimum (exact, implicit-function theorem): d(mass flow)/dθ vanishes there.

    python examples/optimise_vibration.py          (about 2 minutes on one core)
    python examples/optimise_vibration.py --gallery docs/gallery/optimise.png
        (only the figure: a 21 × 19 map of the mass flow over (θ, ξ_nt) with the IPOPT path of case 2 and
        its optimum; about 1.5 minutes)
"""
import argparse
import logging
import time

import numpy as np

import granmodel as gm
from granmodel.plotting import plot_grid

CASE = {"closure": "anisotropic", "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 5},
        "boundary": {"kind": "skew", "spacing_t": 0.22, "spacing_alpha": 0.22, "angle_deg": 90, "size_ratio": 1,
                     "restitution": 0.9},
        "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0, "phase_ntau_deg": 90}}


def timed(f, *args, **kwargs):
    t0 = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - t0


def main():
    problem = gm.Problem.model_validate(CASE)
    r, t_nlp = timed(gm.optimise, problem, "mass_flow_t", {"vibration.theta_deg": (5.0, 89.0)})
    best, t_brent = timed(gm.maximise, problem, "vibration.theta_deg", "mass_flow_t", 5.0, 89.0)
    print("Fig 6.38, Δ_t = .22 (thesis: θ = 61.18°, mass flow 5.2445)")
    print(f"  optimise: θ = {r.values['vibration.theta_deg']:.4f}°, flow {r.objective_value:.6f} "
          f"(plain solve {r.verified_objective:.6f}); IPOPT {r.status}, {r.iterations} iterations, "
          f"{r.evaluations['plain_solves']} plain solves, {t_nlp:.1f} s")
    print(f"  maximise: θ = {best.value:.4f}°, flow {best.objective:.6f}; {best.evaluations} solves, {t_brent:.1f} s")

    start = problem.replace("vibration.phase_nt_deg", 20.0)
    vary = {"vibration.theta_deg": (5.0, 89.0), "vibration.phase_nt_deg": (-90.0, 90.0)}
    r2, t2 = timed(gm.optimise, start, "mass_flow_t", vary, constraints={"nu_base": (0.2, None)})
    coarse, tc = timed(gm.grid_sweep, start, {"vibration.theta_deg": list(np.linspace(40, 80, 9)),
                                              "vibration.phase_nt_deg": list(np.linspace(-60, 60, 7))},
                       progress=False)
    theta = list(np.round(np.arange(-5, 6) * 0.1 + r2.values["vibration.theta_deg"], 1))
    xi = [-1.0, -0.5, 0.0, 0.5, 1.0]
    fine, tf = timed(gm.grid_sweep, start, {"vibration.theta_deg": theta, "vibration.phase_nt_deg": xi},
                     progress=False)
    f = np.where(fine.array("nu_base") >= 0.2, fine.array("mass_flow_t"), np.nan)
    a, b = np.unravel_index(np.nanargmax(f), f.shape)
    print("(θ, ξ_nt) with ν(0) >= 0.2, from (54.74°, 20°)")
    print(f"  optimise: θ = {r2.values['vibration.theta_deg']:.4f}°, ξ_nt = {r2.values['vibration.phase_nt_deg']:.2e}°, "
          f"flow {r2.objective_value:.6f}; ν(0) = {r2.outputs['nu_base']:.4f} (binds: "
          f"{r2.active['constraints']['nu_base']}); {r2.iterations} IPOPT iterations, {t2:.1f} s")
    print(f"  grids: coarse 9 × 7 best {np.nanmax(coarse.array('mass_flow_t')):.6f} ({tc:.1f} s), fine 11 × 5 best "
          f"θ = {theta[a]}°, ξ_nt = {xi[b]}°, flow {f[a, b]:.6f} ({tf:.1f} s); {9 * 7 + 11 * 5} solves")

    s = r2.solution.sensitivity(["mass_flow_t", "nu_base"], ["vibration.theta_deg", "vibration.energy"])
    print("sensitivities at the optimum (per degree, per unit E):")
    for out, row in s.as_dict().items():
        print(f"  {out}: " + ", ".join(f"d/d{k.split('.')[-1]} = {v:.3e}" for k, v in row.items()))


class _Path(logging.Handler):
    """Collects the design inputs of every IPOPT iteration from optimise's progress records."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.points = []

    def emit(self, record):
        if hasattr(record, "design"):
            self.points.append((record.round, record.design))


def gallery(path):
    problem = gm.Problem.model_validate(CASE)
    start = problem.replace("vibration.phase_nt_deg", 20.0)
    vary = {"vibration.theta_deg": (5.0, 89.0), "vibration.phase_nt_deg": (-90.0, 90.0)}
    logger = logging.getLogger("granmodel.studies.design")
    handler, level = _Path(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        r, t_nlp = timed(gm.optimise, start, "mass_flow_t", vary, constraints={"nu_base": (0.2, None)})
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    thetas, xis = np.linspace(35, 85, 21), np.linspace(-90, 90, 19)
    grid, t_grid = timed(gm.grid_sweep, start, {"vibration.theta_deg": list(thetas),
                                                "vibration.phase_nt_deg": list(xis)}, progress=False)
    xi = np.array([d["vibration.phase_nt_deg"] for _, d in handler.points])
    th = np.array([d["vibration.theta_deg"] for _, d in handler.points])
    outside = int(np.sum((th < thetas[0] - 1.25) | (th > thetas[-1] + 1.25)))
    nu = grid.array("nu_base")
    above = nu[-1, len(xis) // 2] >= 0.2  # which side of the contour meets ν(0) >= 0.2
    fig = plot_grid(grid, "mass_flow_t", title=(
        "mass flow along t over (θ, ξ_nt): anisotropic, E = 4, Δ_t = Δ_α = .22, ξ_nτ = 90°, φ = 0\n"
        f"white: the {len(th)} IPOPT iterates from (54.74°, 20°) ({r.iterations} iterations"
        + (f", {outside} outside the map" if outside else "") + ")\n"
        f"red: ν(0) = 0.2 (ν(0) ≥ 0.2 {'above' if above else 'below'}); star: the optimum θ = "
        f"{r.values['vibration.theta_deg']:.2f}°, ξ_nt = {abs(r.values['vibration.phase_nt_deg']):.0f}°, "
        f"flow {r.objective_value:.4f}"))
    ax = fig.axes[0]
    if np.nanmin(nu) < 0.2 < np.nanmax(nu):
        cs = ax.contour(xis, thetas, nu, levels=[0.2], colors="red", linewidths=0.8)
        ax.clabel(cs, fmt="ν(0) = 0.2", fontsize=6)
    ax.plot(xi, th, "-o", color="white", markersize=2.5, linewidth=0.8)
    ax.plot([r.values["vibration.phase_nt_deg"]], [r.values["vibration.theta_deg"]], "*", color="red", markersize=11,
            markeredgecolor="white")
    ax.set_xlim(xis[0] - 5, xis[-1] + 5)
    ax.set_ylim(thetas[0] - 1.25, thetas[-1] + 1.25)
    fig.savefig(path, dpi=130)
    print(f"{path}: optimise {r.iterations} iterations, {len(handler.points)} iterates drawn, {t_nlp:.1f} s; "
          f"grid {grid.array('mass_flow_t').size} solves, {t_grid:.1f} s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gallery", metavar="PNG", help="only draw the gallery figure to PNG")
    args = parser.parse_args()
    if args.gallery:
        gallery(args.gallery)
    else:
        main()
