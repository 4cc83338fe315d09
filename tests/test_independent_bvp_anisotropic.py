"""An independent discretisation of the Chapter 4/6 problem: scipy's ``solve_bvp``.

The same field equations and wall conditions (the model's CasADi expressions, themselves
checked against the printed (4.1)–(4.24) and the exact transfer integrand) are handed to
scipy's 4th-order Lobatto collocation with its own adaptive mesh, finite-difference
Jacobians and its own Newton; ν is eliminated by Newton on P_33 = m_t e^{−ζ} at every point.
Mesh, unknowns, Jacobian and solver of granmodel's collocation are not used (its solution
is only the initial guess).
"""
import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_bvp

from granmodel.parameters.problem import Problem
from granmodel.simulation import Simulation
from tests.conftest import FIG51


def _functions(model, p):
    zeta, lam = ca.SX.sym("zeta"), ca.SX.sym("lam")
    y, y1 = ca.SX.sym("y", model.n_states), ca.SX.sym("y1", model.n_states)
    lam1 = ca.SX.sym("lam1")
    g = model.algebraic(zeta, y, lam, p)
    newton = ca.Function("newton", [zeta, y, lam], [lam - g / ca.jacobian(g, lam)])
    rhs = ca.Function("rhs", [zeta, y, lam], [model.rhs(zeta, y, lam, p)])
    base, top = model.boundary_residual(y, y1, p, lam, lam1)
    bc = ca.Function("bc", [y, y1, lam, lam1], [ca.vertcat(base, top)])
    return newton, rhs, bc


def _logit(newton, zeta, y, lam):
    for _ in range(30):
        new = np.asarray(newton(zeta[None, :], y, lam[None, :])).ravel()
        if np.max(np.abs(new - lam)) < 1e-13:
            return new
        lam = new
    raise AssertionError("Newton on P_33 did not converge")


@pytest.mark.slow
def test_solve_bvp_reproduces_the_driven_anisotropic_solution():
    problem = Problem.model_validate({**FIG51, "closure": "anisotropic"}).replace("vibration.phase_nt_deg", 0.0)
    sim = Simulation(problem)
    sol = sim.solve()
    assert sol.converged
    out, model = sol._outputs, sim.model
    newton, rhs, bc = _functions(model, sim.p)
    guess_lam = lambda zeta: out.state(np.minimum(zeta, out.zeta_top))[1]  # noqa: E731 (Newton start only)

    def fun(zeta, y):
        lam = _logit(newton, zeta, y, guess_lam(zeta))
        return np.asarray(rhs(zeta[None, :], y, lam[None, :]))

    def boundary(ya, yb):
        ends = np.array([0.0, out.zeta_top])
        lam = _logit(newton, ends, np.stack([ya, yb], axis=1), guess_lam(ends))
        return np.asarray(bc(ya, yb, lam[0], lam[1])).ravel()

    zeta = out.zeta_top * np.linspace(0.0, 1.0, 400) ** 2  # fine near the floor
    y0 = out.state(zeta)[0].T.copy()
    y0[0] += 0.06  # start 20 % away: w × 1.06, K̂/T × 0.8, u + 0.2
    y0[1:6] *= 0.8
    y0[6:8] += 0.2
    res = solve_bvp(fun, boundary, zeta, y0, tol=1e-8, bc_tol=1e-10, max_nodes=20000)
    assert res.success and res.niter > 2, res.message
    base, top = res.sol(0.0), res.sol(out.zeta_top)
    T = np.exp(2.0 * base[0])
    assert np.exp(base[0]) == pytest.approx(sol.summary["T_sqrt_base"], rel=1e-8)
    assert T * (1.0 + base[2]) == pytest.approx(sol.summary["T_n_base"], rel=1e-8)  # T_n = T + k̂33
    assert T * (1.0 + base[1]) == pytest.approx(sol.summary["T_tau_base"], rel=1e-8)  # T_τ = T + k̂22
    assert base[6] == pytest.approx(sol.summary["u_t_base"], rel=1e-8)
    assert top[6] == pytest.approx(out.state(np.array([out.zeta_top]))[0][0, 6], rel=1e-6)
    ours = out.state(res.x)[0]  # ln w, K̂/T, u along scipy's mesh (its 4th-order error ~1e-6)
    assert np.max(np.abs(res.y[:8].T - ours[:, :8])) < 5e-6
