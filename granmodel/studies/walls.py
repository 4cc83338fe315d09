"""The finite-amplitude wall's floor gradients (docs/walls.md §3): κ = ∂ln(νχ)/∂z and λ = ∂ln T/∂z at the
floor of a solved bed, and a solve whose κ, λ equal its own (``boundary.amplitude: leading`` takes them as
inputs, :mod:`granmodel.boundaries.options`: the rate contract does not carry the floor's gradients)."""
from __future__ import annotations

import numpy as np

from granmodel.simulation import solve as _default_solve


def floor_gradients(solution, h: float = 1e-3) -> tuple[float, float]:
    """(κ, λ) = (∂ln(νχ)/∂z, ∂ln T/∂z) at the floor (1/σ) of a solved bed: νχ = G(ν) from the solution's local
    state at z = 0, h, 2h (second-order one-sided difference), ∂T/∂z from its ∇T at z = 0."""
    s0, s1, s2 = (solution.local_state(z) for z in (0.0, h, 2.0 * h))
    lnG = [np.log(s["G"]) for s in (s0, s1, s2)]
    kappa = (-3.0 * lnG[0] + 4.0 * lnG[1] - lnG[2]) / (2.0 * h)
    return float(kappa), float(s0["gradT"][2] / s0["T"])


def self_consistent_amplitude(problem, tol: float = 1e-6, max_iterations: int = 20, solve=None):
    """Solve ``problem`` (boundary.amplitude 'leading') with the floor gradients κ, λ equal to those of its own
    solution: fixed-point iteration κ_{i+1}, λ_{i+1} = floor_gradients(solve(problem with κ_i, λ_i)), started
    from the given values, until both change by less than ``tol``.

    Returns (solution, (κ, λ), iterations).  RuntimeError if a solve fails or the iteration does not settle;
    never returns an unsettled state as settled.  (In-BVP self-consistency would need the models to pass ν(0),
    ∂ν/∂z and ∂T/∂z through the rate contract, which they do not; docs/walls.md §3.)"""
    solve = _default_solve if solve is None else solve
    grads = (problem.boundary.density_gradient, problem.boundary.temperature_gradient)
    for i in range(1, max_iterations + 1):
        p = problem.replace("boundary.density_gradient", grads[0]).replace("boundary.temperature_gradient", grads[1])
        sol = solve(p)
        if not sol.converged:
            raise RuntimeError(f"self-consistent amplitude: the solve at κ = {grads[0]:.6g}, λ = {grads[1]:.6g} did "
                               f"not converge: {sol.solver.message}")
        new = floor_gradients(sol)
        if max(abs(new[0] - grads[0]), abs(new[1] - grads[1])) < tol:
            return sol, grads, i
        grads = new
    raise RuntimeError(f"self-consistent amplitude: κ, λ not settled to {tol:g} after {max_iterations} solves "
                       f"(last κ = {grads[0]:.6g}, λ = {grads[1]:.6g})")
