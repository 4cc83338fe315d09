"""Compose a problem in Python, solve it, sweep θ with warm starts, and plot."""
from granmodel import Problem, solve, sweep
from granmodel.plotting import plot_profiles, plot_sweep

problem = Problem.model_validate({
    "closure": "isotropic",
    "particles": {"restitution": 0.9},
    "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 45, "phase_nt_deg": 0},
})
solution = solve(problem)
print(solution.summary)
print("converged:", solution.converged, "error estimate:", solution.solver.error_estimate)
plot_profiles([solution], ["θ = 45°, ξnt = 0"], "profiles.png")

result = sweep(problem, "vibration.theta_deg", [5.0 * k for k in range(19)])
table = result.table()
plot_sweep(table["vibration.theta_deg"], {"u_t": table["u_t"]}, "θ (deg)", "slip u_t", "slip_vs_theta.png")
print("failed points:", result.failures)
