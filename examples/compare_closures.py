"""Anisotropic (Chapters 4/6) vs isotropic (Chapter 5) closure on the same problems: a markdown table.

python examples/compare_closures.py   (about a minute; the table is in docs/reconstructions.md)
"""
from pathlib import Path

from granmodel import Problem, solve

BASE = Problem.from_file(Path(__file__).with_name("fig6_driven.yaml")).replace("vibration.phase_nt_deg", 90.0)
CASES = {  # label → changes of the base case (m_t = 5, e = e_w = .9, E = 4, square Δ = .22)
    "θ = 0": {"vibration.theta_deg": 0.0},
    "θ = 54.74°": {},
    "θ = 90°": {"vibration.theta_deg": 90.0},
    "θ = 0, E = 9": {"vibration.theta_deg": 0.0, "vibration.energy": 9.0},
    "θ = 0, m_t = 2.5": {"vibration.theta_deg": 0.0, "bed.mass_holdup": 2.5},
    "θ = 0, m_t = 20": {"vibration.theta_deg": 0.0, "bed.mass_holdup": 20.0},
    "θ = 0, e = e_w = .7": {"vibration.theta_deg": 0.0, "particles.restitution,boundary.restitution": 0.7},
    "θ = 90°, φ = 90°, Δ_α = −.5": {"vibration.theta_deg": 90.0, "vibration.phi_deg": 90.0,
                                    "boundary.kind": "skew", "boundary.spacing_alpha": -0.5},
    "driven θ = 54.74°, ξ_nt = 0": {"vibration.phase_nt_deg": 0.0},
    "driven θ = 79.48°, Δ = −.15, r = .5": {"vibration.phase_nt_deg": 0.0, "vibration.theta_deg": 79.48,
                                            "boundary.kind": "skew", "boundary.spacing_t": -0.15,
                                            "boundary.spacing_alpha": -0.15, "boundary.size_ratio": 0.5},
}


def problem(changes: dict, closure: str) -> Problem:
    p = BASE.replace("closure", closure)
    for path, value in changes.items():
        p = p.replace(path, value)
    return p


def main() -> None:
    print("| case | T^½(0) iso / aniso | T_n/T_t/T_τ(0) aniso | β iso / aniso | ν(0) iso / aniso | slip iso / u_t(0), mean u_t aniso |")
    print("|---|---|---|---|---|---|")
    for label, changes in CASES.items():
        iso, ani = (solve(problem(changes, c)) for c in ("isotropic", "anisotropic"))
        assert iso.converged and ani.converged, label
        a, i = ani.summary, iso.summary
        print(f"| {label} | {i['T_sqrt_base']:.4f} / {a['T_sqrt_base']:.4f} | {a['T_n_base']:.2f} / "
              f"{a['T_t_base']:.2f} / {a['T_tau_base']:.2f} | {i['beta']:.3f} / {a['beta']:.3f} | "
              f"{i['nu_base']:.4f} / {a['nu_base']:.4f} | {i['u_t']:.4f} / {a['u_t_base']:.4f}, "
              f"{a['mass_flow_t'] / ani.problem.bed.mass_holdup:.4f} |")


if __name__ == "__main__":
    main()
