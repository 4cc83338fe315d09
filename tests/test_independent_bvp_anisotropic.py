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
    y, y1 = ca.SX.sym("y", model.states.size), ca.SX.sym("y1", model.states.size)
    lam1 = ca.SX.sym("lam1")
    g = model.algebraic(zeta, y, lam, p)
    newton = ca.Function("newton", [zeta, y, lam], [lam - g / ca.jacobian(g, lam)])
    rhs = ca.Function("rhs", [zeta, y, lam], [model.rhs(zeta, y, lam, p)])
    base, top = model.boundary_residual(y, y1, p, lam, lam1)
    bc = ca.Function("bc", [y, y1, lam, lam1], [ca.vertcat(*base.values(), *top.values())])
    return newton, rhs, bc


def _logit(newton, zeta, y, lam):
    for _ in range(30):
        new = np.asarray(newton(zeta[None, :], y, lam[None, :])).ravel()
        if np.max(np.abs(new - lam)) < 1e-13:
            return new
        lam = new
    raise AssertionError("Newton on P_33 did not converge")


def test_solve_bvp_reproduces_the_driven_anisotropic_solution():
    problem = Problem.model_validate({**FIG51, "closure": "anisotropic"}).replace("vibration.phase_nt_deg", 0.0)
    sim = Simulation(problem)
    sol = sim.solve()
    assert sol.converged
    model, zeta_top = sim.model, float(sol.discrete.mesh[-1])
    newton, rhs, bc = _functions(model, sim.p)
    guess_lam = lambda zeta: sol.warm_start_fields(zeta)[1]  # noqa: E731 (Newton start only)

    def fun(zeta, y):
        lam = _logit(newton, zeta, y, guess_lam(zeta))
        return np.asarray(rhs(zeta[None, :], y, lam[None, :]))

    def boundary(ya, yb):
        ends = np.array([0.0, zeta_top])
        lam = _logit(newton, ends, np.stack([ya, yb], axis=1), guess_lam(ends))
        return np.asarray(bc(ya, yb, lam[0], lam[1])).ravel()

    zeta = zeta_top * np.linspace(0.0, 1.0, 400) ** 2  # fine near the floor
    S = model.states
    y0 = sol.warm_start_fields(zeta)[0].T.copy()
    y0[S.slice("ln_w")] += 0.06  # start 20 % away: w × 1.06, K̂/T × 0.8, u + 0.2
    y0[S.slice("a")] *= 0.8
    y0[S.slice("u")] += 0.2
    res = solve_bvp(fun, boundary, zeta, y0, tol=1e-8, bc_tol=1e-10, max_nodes=20000)
    assert res.success and res.niter > 2, res.message
    base, top = S.unpack(res.sol(0.0)), S.unpack(res.sol(zeta_top))
    ours_top = S.unpack(sol.warm_start_fields(np.array([zeta_top]))[0][0])
    T = np.exp(2.0 * base["ln_w"])
    assert np.exp(base["ln_w"]) == pytest.approx(sol.summary["T_sqrt_base"], rel=1e-8)
    assert T * (1.0 + base["a"][1]) == pytest.approx(sol.summary["T_n_base"], rel=1e-8)  # T_n = T + k̂33
    assert T * (1.0 + base["a"][0]) == pytest.approx(sol.summary["T_tau_base"], rel=1e-8)  # T_τ = T + k̂22
    assert base["u"][0] == pytest.approx(sol.summary["u_t_base"], rel=1e-8)
    assert top["u"][0] == pytest.approx(ours_top["u"][0], rel=1e-6)
    ours = sol.warm_start_fields(res.x)[0]  # ln w, K̂/T, u along scipy's mesh (its 4th-order error ~1e-6)
    fields = slice(0, S.slice("u").stop)
    assert np.max(np.abs(res.y[fields].T - ours[:, fields])) < 5e-6
