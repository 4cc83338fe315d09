"""An independent calculation of the Chapter 5 problem: the thesis's shooting method.

As in Section 5.1 the ODEs are integrated from (just below) the free surface down to the
floor with an adaptive Runge–Kutta/Radau integrator (scipy), and the top temperature is
iterated until the floor condition holds.  Only the closure functions and the floor flux
q(0)(w0) are shared with the collocation solver; mesh, unknowns and Newton are not.
"""
from math import pi, sqrt

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from tests.conftest import FIG51

DELTA = 1e-7  # start below the free surface at mass fraction 1 − δ


def shoot(sim: Simulation, w_top: float):
    model, e, m_t = sim.model, sim.problem.particles.restitution, sim.problem.bed.mass_holdup
    closure = model.closure

    last = {}

    def packing(x, w):
        P, T = np.array([m_t * (1.0 - x)]), np.array([w * w])
        if "lam" in last:  # Newton from the previous point, bisection when it strays
            lam = model.refine_logit(last["lam"], P, T, e, steps=6)
            if not abs(model.log_pressure(lam, T, e)[0] - np.log(P[0])) < 1e-13:
                lam = model.logit_from_pressure(P, T, e)
        else:
            lam = model.logit_from_pressure(P, T, e)
        last["lam"] = lam
        nu, free = model.packing(lam)
        return nu[0], free[0]

    def rhs(x, y):
        w, q, _ = y
        nu, free = packing(x, w)
        T = w * w
        return [-m_t * q / (2 * w * nu * closure.conductivity(nu, T, e, free)),
                m_t * closure.dissipation(nu, T, e, free) / nu,
                m_t / nu]  # dz/dx

    # asymptotics at the top: ν ≈ P/w², q ≈ 24(1−e) m_t² w δ²/√π, z(1 − δ) − z(x) ≈ w² ln(·) handled by z0 = 0
    y0 = [w_top, 24 * (1 - e) * m_t**2 * w_top * DELTA**2 / sqrt(pi), 0.0]
    sol = solve_ivp(rhs, (1 - DELTA, 0.0), y0, method="DOP853", rtol=1e-12, atol=1e-15, dense_output=True)
    assert sol.success, sol.message
    return sol


def floor_mismatch(sim, w_top):
    sol = shoot(sim, w_top)
    w0, q0 = sol.y[0, -1], sol.y[1, -1]
    return q0 - float(sim.model.base_function()(w0, sim.p)[1]), sol


@pytest.mark.slow
@pytest.mark.parametrize("theta", [54.74])
def test_shooting_reproduces_the_collocation_solution(theta):
    cfg = dict(FIG51, vibration=dict(FIG51["vibration"], theta_deg=theta))
    sim = Simulation(Problem.model_validate(cfg))
    colloc = sim.solve().summary
    guess = colloc["T_sqrt_top"]
    w_top = brentq(lambda w: floor_mismatch(sim, w)[0], 0.8 * guess, 1.25 * guess, xtol=1e-13, rtol=1e-12)
    _, sol = floor_mismatch(sim, w_top)
    w0 = sol.y[0, -1]
    assert w_top == pytest.approx(colloc["T_sqrt_top"], rel=1e-7)
    assert w0 == pytest.approx(colloc["T_sqrt_base"], rel=1e-7)
    # heights: z is integrated downward from 1 − δ, so β = z(0.99) − z(0) up to the start
    z_at = lambda x: sol.sol(x)[2]  # noqa: E731
    assert z_at(0.99) - z_at(0.0) == pytest.approx(colloc["beta"], rel=1e-6)
    nu0 = sim.model.packing(sim.model.logit_from_pressure(
        np.array([sim.problem.bed.mass_holdup]), np.array([w0**2]), sim.problem.particles.restitution))[0][0]
    assert nu0 == pytest.approx(colloc["nu_base"], rel=1e-7)
