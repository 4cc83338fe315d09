"""Optimal vibration design as one NLP, against the 1-D Brent search and a grid search.

1. Fig 6.38 at Δ_t = .22 (anisotropic model, E = 4, ξ_nt = 0): the θ of largest mass flow along t, by
   ``granmodel.optimise`` and by ``granmodel.maximise`` (warm-started grid + bounded Brent).
2. Two parameters, (θ, ξ_nt) from (54.74°, 20°), with ν(0) >= 0.2: the NLP against a coarse 9 × 7 grid
   and a 0.1° × 0.5° grid around the optimum (``granmodel.grid_sweep``).
3. Sensitivities at the optimum (exact, implicit-function theorem): d(mass flow)/dθ vanishes there.

    python examples/optimise_vibration.py          (about 2 minutes on one core)
"""
import time

import numpy as np

import granmodel as gm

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


if __name__ == "__main__":
    main()
