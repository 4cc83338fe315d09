"""Vibration and floor geometry designed together: the largest mass flow over (θ, Δ_t, r) with ν(0) >= 0.2.

Case examples/fig6_driven.yaml (anisotropic closure, square bump array, E = 4, ξ_nt = 0, ξ_nτ = 90°, φ = 0),
design box θ ∈ [5°, 89°], Δ_t ∈ [-0.5, 0.5], r ∈ [1, 2] (spacing over bump diameter, particle over bump
diameter), from the configuration's (54.74°, 0.22, 1).  The geometry enters through the collision rule, so
``granmodel.optimise`` uses its reduced-space method (a warm-started solve per design point, gradients by
the implicit-function theorem with the geometry's part differenced, IPOPT with a limited-memory Hessian).
The admissible geometry is not a box: the no-touch condition (3.59)–(3.61) limits the spacing of a square
array to Δ_t < √(r + 1/2) − 1 (0.2247 at r = 1), and the optimiser carries it as a constraint.

Against a grid search over the same admissible set: θ × r × Δ_t with, for each r, Δ_t from -0.5 to the
no-touch limit (the limit itself included, 1e-9 inside), a coarse 9 × 5 × 6 grid, then 21 × 2 × 2 around its
best point (0.5° in θ over ±5°, 0.025 in r, 0.001 in Δ_t up to the limit), refined along θ (along r and Δ_t the
best point sits on the bound r = 1 and on the limit; it stays there): by a parabola through the best point and
its neighbours, or, where a neighbour has ν(0) < 0.2, where ν(0) = 0.2 by linear interpolation.  Points with
ν(0) < 0.2 are left out of the grid's maximum.  Two beds: m_t = 5 (the configuration; ν(0) >= 0.2 does not
bind) and m_t = 4 (it binds).

    python examples/optimise_geometry.py          (about 3 minutes on one core)
    python examples/optimise_geometry.py --gallery docs/gallery/optimise_geometry.png
        (only the figure: the mass flow over (θ, Δ_t) at r = 1 with the optimiser's path; about 1 minute)
"""
import argparse
import logging
import time
from pathlib import Path

import numpy as np
import yaml

import granmodel as gm
from granmodel.plotting import plot_grid
from granmodel.sensitivity import replace_all

CONFIG = Path(__file__).with_name("fig6_driven.yaml")
TH, DT, R = "vibration.theta_deg", "boundary.spacing_t", "boundary.size_ratio"
VARY = {TH: (5.0, 89.0), DT: (-0.5, 0.5), R: (1.0, 2.0)}
NU_MIN = 0.2


def base_problem() -> gm.Problem:
    # a square array has spacing_alpha = spacing_t: leave it implied so that spacing_t alone can vary
    return gm.Problem.model_validate(yaml.safe_load(CONFIG.read_text())).replace("boundary.spacing_alpha", None)


def spacing_limit(r):
    """The no-touch limit of a square array's spacing: (1 + Δ)/√2 < √((1 + 2r))/2."""
    return np.sqrt(r + 0.5) - 1.0


def timed(f, *args, **kwargs):
    t0 = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - t0


def grid(problem, thetas, ratios, spacings_of):
    """Flow and ν(0) on θ × r × Δ_t(r) (serpentine order, each point warm-started from the previous one)."""
    flow = np.full((len(thetas), len(ratios), len(spacings_of(ratios[0]))), np.nan)
    nu = flow.copy()
    spacing = np.full(flow.shape[1:], np.nan)
    prev, count = None, 0
    for j, r in enumerate(ratios):
        ds = spacings_of(r)
        spacing[j] = ds
        for k, d in enumerate(ds):
            order = range(len(thetas)) if (j * len(ds) + k) % 2 == 0 else range(len(thetas) - 1, -1, -1)
            for i in order:
                s = gm.solve(replace_all(problem, {R: r, DT: d, TH: thetas[i]}), warm_start=prev)
                count += 1
                if s.converged:
                    prev = s
                    flow[i, j, k], nu[i, j, k] = s.summary["mass_flow_t"], s.summary["nu_base"]
    return flow, nu, spacing, count


def best_of(flow, nu):
    f = np.where(nu >= NU_MIN, flow, np.nan)
    return np.unravel_index(np.nanargmax(f), f.shape), f


def case(mass_holdup: float):
    """optimise against the grid search for the bed of ``mass_holdup`` (the module docstring)."""
    problem = base_problem().replace("bed.mass_holdup", mass_holdup)
    r, t_opt = timed(gm.optimise, problem, "mass_flow_t", VARY, constraints={"nu_base": (NU_MIN, None)})
    if not r.success:
        raise SystemExit(f"optimise failed: {r.message}")
    v = r.values
    print(f"m_t = {mass_holdup:g}: max mass_flow_t over (θ, Δ_t, r) ∈ [5°, 89°] × [-0.5, 0.5] × [1, 2] with "
          f"ν(0) >= {NU_MIN:g}, E = 4, from (54.74°, 0.22, 1)")
    print(f"  optimise ({r.method}): θ = {v[TH]:.4f}°, Δ_t = {v[DT]:.6f} (no-touch limit {spacing_limit(v[R]):.6f}), "
          f"r = {v[R]:.6f}; flow {r.objective_value:.6f} (plain solve {r.verified_objective:.6f}, error estimate "
          f"{r.solution.solver.error_estimate:.1e}); ν(0) = {r.outputs['nu_base']:.6f}")
    print(f"    binding: bounds {({k: s for k, s in r.active['bounds'].items() if s})}, constraints "
          f"{({k: s for k, s in r.active['constraints'].items() if s})}, geometry {r.active['geometry']}")
    print(f"    IPOPT {r.status}, {r.iterations} iterations; {r.evaluations['plain_solves']} plain solves "
          f"({r.evaluations['design_points']} design points, {r.evaluations['failed_points']} inadmissible or "
          f"unsolved), {r.evaluations['sensitivities']} sensitivities, {t_opt:.1f} s")

    thetas = list(np.linspace(40.0, 80.0, 9))
    ratios = list(np.linspace(1.0, 2.0, 5))
    (flow, nu, spacing, n1), t1 = timed(grid, problem, thetas, ratios,
                                        lambda x: np.linspace(-0.5, min(spacing_limit(x) - 1e-9, 0.5), 6))
    (i, j, k), _ = best_of(flow, nu)
    print(f"  grid 9 × 5 × 6: best θ = {thetas[i]:g}°, r = {ratios[j]:g}, Δ_t = {spacing[j, k]:.6f}, "
          f"flow {flow[i, j, k]:.6f}; {n1} solves, {t1:.1f} s")
    thetas2 = list(thetas[i] + 0.5 * np.arange(-10, 11))
    ratios2 = [ratios[j] + 0.025 * q for q in ((0, 1) if j == 0 else (-1, 0, 1))]
    (flow2, nu2, spacing2, n2), t2 = timed(grid, problem, thetas2, ratios2,
                                           lambda x: min(spacing_limit(x) - 1e-9, 0.5) - np.array([0.001, 0.0]))
    (a, b, c), f2 = best_of(flow2, nu2)
    if not (0 < a < len(thetas2) - 1 and b == 0 and ratios2[0] == VARY[R][0] and c == 1):
        raise RuntimeError("the fine grid's best point is not interior in θ, on r = 1 and on the no-touch limit")
    h = thetas2[1] - thetas2[0]
    y0, y1, y2 = flow2[a - 1:a + 2, b, c]
    n0, n1_, n2_ = nu2[a - 1:a + 2, b, c]
    if min(n0, n2_) >= NU_MIN:  # the constraint does not bind: the vertex of the parabola through the three
        dx = 0.5 * h * (y0 - y2) / (y0 - 2 * y1 + y2)
        how = "the flow's parabola"
    else:  # ν(0) = 0.2 between the best feasible point and its infeasible neighbour: linear in ν
        q = -1 if n0 < NU_MIN else 1
        nq = n0 if q < 0 else n2_
        dx = q * h * (n1_ - NU_MIN) / (n1_ - nq)
        how = "ν(0) = 0.2 (linear between the bracketing points), the flow's parabola there"
    theta_ref = thetas2[a] + dx
    flow_ref = y1 + (y2 - y0) * dx / (2 * h) + (y0 - 2 * y1 + y2) * dx * dx / (2 * h * h)
    print(f"  grid 21 × {len(ratios2)} × 2 (0.5° × 0.025 × 0.001): best feasible θ = {thetas2[a]:g}°, "
          f"r = {ratios2[b]:g}, Δ_t = {spacing2[b, c]:.6f}, flow {flow2[a, b, c]:.6f}; {n2} solves, {t2:.1f} s")
    print(f"  refined along θ by {how}: θ = {theta_ref:.4f}°, flow {flow_ref:.6f}; {n1 + n2} grid solves, "
          f"{t1 + t2:.1f} s")
    print(f"  optimise − grid: Δθ = {v[TH] - theta_ref:.1e}°, ΔΔ_t = {v[DT] - spacing2[b, c]:.1e}, "
          f"Δr = {v[R] - ratios2[b]:.1e}, flow {(r.objective_value - flow_ref) / flow_ref:.1e} relative")
    return r


def main():
    case(5.0)  # examples/fig6_driven.yaml: ν(0) >= 0.2 does not bind
    case(4.0)  # the same with a shallower bed: ν(0) >= 0.2 binds


class _Path(logging.Handler):
    """Collects the design inputs of every IPOPT iterate from optimise's progress records."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.points = []

    def emit(self, record):
        if hasattr(record, "design"):
            self.points.append(record.design)


def gallery(path):
    problem = base_problem()
    logger = logging.getLogger("granmodel.studies.design")
    handler, level = _Path(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        r, t_opt = timed(gm.optimise, problem, "mass_flow_t", VARY, constraints={"nu_base": (NU_MIN, None)})
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    if not r.success:
        raise SystemExit(f"optimise failed: {r.message}")
    thetas = np.linspace(35.0, 85.0, 21)
    spacings = np.linspace(-0.5, spacing_limit(1.0) - 1e-9, 13)
    g, t_grid = timed(gm.grid_sweep, problem, {TH: list(thetas), DT: list(spacings)}, progress=False)
    th = np.array([d[TH] for d in handler.points])
    dt = np.array([d[DT] for d in handler.points])
    rr = np.array([d[R] for d in handler.points])
    fig = plot_grid(g, "mass_flow_t", title=(
        "mass flow along t over (θ, Δ_t) at r = 1: anisotropic, E = 4, square array, ξ_nt = 0, φ = 0\n"
        f"white: the {len(th)} IPOPT iterates over (θ, Δ_t, r) from (54.74°, 0.22, 1) (r from {rr.min():.3f} to "
        f"{rr.max():.3f})\nright edge: the no-touch limit Δ_t = {spacing_limit(1.0):.4f} at r = 1; red: ν(0) = 0.2 "
        f"(ν(0) ≥ 0.2 above)\nstar: the optimum θ = {r.values[TH]:.2f}°, Δ_t = {r.values[DT]:.4f}, r = "
        f"{r.values[R]:.0f}, flow {r.objective_value:.4f} (ν(0) = {r.outputs['nu_base']:.3f} does not bind)"))
    ax = fig.axes[0]
    nu = g.array("nu_base")
    if np.nanmin(nu) < NU_MIN < np.nanmax(nu):
        cs = ax.contour(spacings, thetas, nu, levels=[NU_MIN], colors="red", linewidths=0.8)
        ax.clabel(cs, fmt="ν(0) = 0.2", fontsize=6)
    ax.plot(dt, th, "-o", color="white", markersize=2.5, linewidth=0.8)
    ax.plot([r.values[DT]], [r.values[TH]], "*", color="red", markersize=11, markeredgecolor="white")
    fig.savefig(path, dpi=130)
    print(f"{path}: optimise {r.iterations} iterations, {r.evaluations['plain_solves']} plain solves, {t_opt:.1f} s; "
          f"grid {g.array('mass_flow_t').size} solves, {t_grid:.1f} s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gallery", metavar="PNG", help="only draw the gallery figure to PNG")
    args = parser.parse_args()
    if args.gallery:
        gallery(args.gallery)
    else:
        main()
