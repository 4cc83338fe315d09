"""Optimal vibration design as one NLP against dense grid searches over the same space.

(a) The largest anisotropic mass flow along t over (θ, ξ_nt, φ) at E = 4 (examples/fig6_driven.yaml's case),
    θ ∈ [5°, 89°], ξ_nt ∈ [-90°, 90°], φ ∈ [-90°, 90°], from (54.74°, 20°, 20°), by ``granmodel.optimise``.
    The configuration accepts φ ∈ [0°, 90°] only, but the NLP uses φ through V = √(3E)(sin θ cos φ,
    sin θ sin φ, cos θ), smooth through φ = 0 (φ < 0 is the mirror image, (θ, ξ_nt, -φ) ≡ (θ, -ξ_nt, φ) on
    this square array); with φ ∈ [0°, 90°] the optimum, φ = 0 with zero slope, sits on the bound with a zero
    multiplier and IPOPT stops at Solved_To_Acceptable_Level (reported as a failure; docs/design.md); against a 9 × 7 × 7 grid over θ ∈ [40°, 80°],
    ξ_nt ∈ [-60°, 60°], φ ∈ [0°, 60°] and an 11 × 5 × 5 grid (0.5° × 2.5° × 2.5°) around its best point,
    refined by a parabola through the best fine point and its two neighbours along each axis (a
    coordinate on the edge φ = 0 of the configuration's range stays there).
(b) The least vibration energy E that gives a required mass flow, mass_flow_t >= 3, at θ = 61.18°, ξ_nt = 0,
    for the anisotropic and the isotropic closure.  ``optimise``'s objective must be a summary output and E
    is an input, so the least E is posed as: minimise mass_flow_t over E ∈ [0.25, 4] subject to
    mass_flow_t >= 3.  The flow rises monotonically with E (the grid shows it), so the feasible set is
    [E*, 4] and the minimiser is E*, where the constraint binds.  Against a 0.05-step grid in E, refined by
    linear interpolation between the two grid points that bracket the required flow.

    python examples/optimise_three_parameters.py          (about 3 minutes on one core)
"""
import time
from pathlib import Path

import numpy as np
import yaml

import granmodel as gm

CONFIG = Path(__file__).with_name("fig6_driven.yaml")
PATHS = ("vibration.theta_deg", "vibration.phase_nt_deg", "vibration.phi_deg")
REQUIRED = 3.0


def timed(f, *args, **kwargs):
    t0 = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - t0


def base_problem() -> gm.Problem:
    return gm.Problem.model_validate(yaml.safe_load(CONFIG.read_text()))


def parabola_peak(x, y):
    """The vertex of the parabola through three equally spaced points (x[1] the middle)."""
    h = x[1] - x[0]
    den = y[0] - 2.0 * y[1] + y[2]
    dx = 0.5 * h * (y[0] - y[2]) / den
    return x[1] + dx, y[1] - 0.25 * (y[0] - y[2]) * dx / h


def refine(grid, key="mass_flow_t", bounds=None):
    """The best point of a grid, refined by a parabola along each axis; along an axis where it lies on the
    grid's domain (``bounds``: {path: (lo, hi)}) it stays there."""
    f = grid.array(key)
    idx = np.unravel_index(np.nanargmax(f), f.shape)
    best, value = [], []
    for axis, path in enumerate(grid.paths):
        xs = np.asarray(grid.axes[path], float)
        i = idx[axis]
        if not 0 < i < len(xs) - 1:
            if bounds is None or xs[i] not in bounds[path]:
                raise RuntimeError(f"the best grid point lies on the edge of {path}: widen the grid")
            best.append(float(xs[i]))
            value.append(float(f[idx]))
            continue
        sl = list(idx)
        sl[axis] = slice(i - 1, i + 2)
        x, v = parabola_peak(xs[i - 1:i + 2], f[tuple(sl)])
        best.append(x)
        value.append(v)
    return idx, [float(grid.axes[p][i]) for p, i in zip(grid.paths, idx)], float(f[idx]), best, max(value)


def around(centre, step, n, bounds):
    """2n + 1 points at ``step`` about ``centre``, shifted inside ``bounds`` (lo, hi) if they cross one."""
    xs = centre + step * np.arange(-n, n + 1)
    xs = xs + max(bounds[0] - xs[0], 0.0) - max(xs[-1] - bounds[1], 0.0)
    return [float(x) for x in xs]


def three_parameters():
    problem = base_problem()
    start = problem.replace("vibration.phase_nt_deg", 20.0).replace("vibration.phi_deg", 20.0)
    vary = {PATHS[0]: (5.0, 89.0), PATHS[1]: (-90.0, 90.0), PATHS[2]: (-90.0, 90.0)}
    domain = {**vary, PATHS[2]: (0.0, 90.0)}  # the grid's: what the configuration accepts
    r, t_nlp = timed(gm.optimise, start, "mass_flow_t", vary)
    print("(a) max mass_flow_t over (θ, ξ_nt, φ) at E = 4, from (54.74°, 20°, 20°)")
    print(f"  optimise: θ = {r.values[PATHS[0]]:.4f}°, ξ_nt = {r.values[PATHS[1]]:.1e}°, φ = {r.values[PATHS[2]]:.1e}°, "
          f"flow {r.objective_value:.6f} (plain solve {r.verified_objective:.6f}); IPOPT {r.status}, "
          f"{r.iterations} iterations, {r.evaluations['nlp_hess_l']} Hessians, "
          f"{r.evaluations['plain_solves']} plain solves, {t_nlp:.1f} s")
    coarse_axes = {PATHS[0]: list(np.linspace(40, 80, 9)), PATHS[1]: list(np.linspace(-60, 60, 7)),
                   PATHS[2]: list(np.linspace(0, 60, 7))}
    coarse, tc = timed(gm.grid_sweep, problem, coarse_axes, progress=False)
    _, c_best, c_val, _, _ = refine(coarse, bounds=domain)
    fine_axes = {p: around(c, step, n, domain[p]) for p, c, step, n in zip(PATHS, c_best, (0.5, 2.5, 2.5), (5, 2, 2))}
    fine, tf = timed(gm.grid_sweep, problem, fine_axes, progress=False)
    _, f_best, f_val, refined, r_val = refine(fine, bounds=domain)
    n_grid = coarse.array("mass_flow_t").size + fine.array("mass_flow_t").size
    print(f"  grid 9 × 7 × 7: best ({c_best[0]:g}°, {c_best[1]:g}°, {c_best[2]:g}°), flow {c_val:.6f}, {tc:.1f} s")
    print(f"  grid 11 × 5 × 5 (0.5° × 2.5° × 2.5°): best ({f_best[0]:g}°, {f_best[1]:g}°, {f_best[2]:g}°), "
          f"flow {f_val:.6f}, {tf:.1f} s")
    print(f"  refined: θ = {refined[0]:.4f}°, ξ_nt = {refined[1]:.4f}°, φ = {refined[2]:.4f}°, flow {r_val:.6f}; "
          f"{n_grid} grid solves, {tc + tf:.1f} s")
    d = [refined[i] - r.values[p] for i, p in enumerate(PATHS)]
    print(f"  optimise − refined grid: Δθ = {d[0]:.1e}°, Δξ_nt = {d[1]:.1e}°, Δφ = {d[2]:.1e}°, "
          f"flow {(r.objective_value - r_val) / r_val:.1e} relative")
    return r


def least_energy(closure: str):
    problem = base_problem().replace("closure", closure).replace("vibration.theta_deg", 61.18)
    r, t_nlp = timed(gm.optimise, problem, "mass_flow_t", {"vibration.energy": (0.25, 4.0)},
                     constraints={"mass_flow_t": (REQUIRED, None)}, maximise=False)
    energies = list(np.round(np.arange(4.0, 0.2, -0.05), 2))
    grid, tg = timed(gm.grid_sweep, problem, {"vibration.energy": energies}, progress=False)
    E, flow = np.asarray(energies)[::-1], grid.array("mass_flow_t")[::-1]
    if not np.all(np.diff(flow) > 0):
        raise RuntimeError(f"{closure}: the mass flow is not increasing in E on the grid")
    i = int(np.argmax(flow >= REQUIRED))  # the least grid E that meets the requirement
    E_interp = E[i - 1] + (REQUIRED - flow[i - 1]) * (E[i] - E[i - 1]) / (flow[i] - flow[i - 1])
    E_opt = r.values["vibration.energy"]
    print(f"(b) least E with mass_flow_t >= {REQUIRED:g} at θ = 61.18°, ξ_nt = 0, closure {closure}")
    print(f"  optimise: E = {E_opt:.6f}, flow {r.objective_value:.6f} (plain solve {r.verified_objective:.6f}), "
          f"constraint binds: {r.active['constraints']['mass_flow_t']}; IPOPT {r.status}, {r.iterations} iterations, "
          f"{r.evaluations['plain_solves']} plain solves, {t_nlp:.1f} s")
    print(f"  grid ({len(energies)} solves, step 0.05, {tg:.1f} s): least grid E = {E[i]:.2f} (flow {flow[i]:.6f}), "
          f"interpolated E = {E_interp:.6f}; optimise − grid {(E_opt - E_interp) / E_interp:.1e} relative")
    return r


def main():
    three_parameters()
    least_energy("anisotropic")
    least_energy("isotropic")


if __name__ == "__main__":
    main()
