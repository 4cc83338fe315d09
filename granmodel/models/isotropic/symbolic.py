"""The isotropic model's summary outputs as CasADi expressions of the unknowns X and parameters p.

The same formulas as :class:`granmodel.models.isotropic.outputs.IsotropicOutputs.summary` (Chapter 5),
written symbolically so that they can be differentiated exactly (docs/design.md):

* floor and top values from the collocation polynomials at x = 0 and x = 1; ν(0) from λ solving
  p(ν, T) = m_t(1 − x) by the evaluator's four Newton steps from the interpolated λ;
* u from the base slip conditions (5.11)–(5.12) (``model.base_function``), the mass flows m_t u;
* β = z(0.99) (:data:`MASS_FRACTION_HEIGHT`) by the evaluator's Gauss rule per mesh interval (``HEIGHT_RULE``),
  with the log singularity at x = 1 subtracted;
* the density peak x* (a root of dν/dx, found by a search) linearised by one Newton step
  (:func:`granmodel.models.symbolic.newton_linearised`): ν_max = ν(x*) and β_d = z(x*) then have the
  evaluator's values and exact first derivatives.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from granmodel.models.isotropic.outputs import HEIGHT_RULE
from granmodel.models.outputs import MASS_FRACTION_HEIGHT
from granmodel.models.symbolic import SymbolicCollocation, gauss_sum, newton_linearised

REFINE_STEPS = 4  # as IsotropicModel.refine_logit in the evaluator


def _refine_function(model) -> ca.Function:
    """(λ, T, e, x, m_t) ↦ λ after REFINE_STEPS Newton steps on log p(ν(λ), T) = log(m_t(1 − x))."""
    lam, T, e, x, m_t = (ca.SX.sym(n) for n in ("lam", "T", "e", "x", "m_t"))
    val = ca.SX.sym("l")
    nu, free = model.packing(val)
    g = ca.log(model.closure.pressure(nu, T, e, free)) - ca.log(m_t * (1.0 - x))
    step = ca.Function("step", [val, T, e, x, m_t], [val - g / ca.jacobian(g, val)])
    out = lam
    for _ in range(REFINE_STEPS):
        out = step(out, T, e, x, m_t)
    return ca.Function("refine", [lam, T, e, x, m_t], [out])


def symbolic_summary(self, compiled, X, p, outputs, names) -> dict:
    """Expressions of the summary keys ``names`` in X and p (``outputs``: the numeric evaluator at the solved
    point, which locates the density peak).  Every summary key of the model is supported."""
    P = self.parameters.unpack(p)
    m_t, e = P["m_t"], P["e"]
    sc = SymbolicCollocation(compiled, X)
    refine = _refine_function(self)
    ln_w, q_w = self.states.slice("ln_w").start, self.states.slice("q_over_w").start

    def state(x, xv=None):
        y, a = sc.at(x, xv)
        w = ca.exp(y[ln_w])
        lam = refine(a[0], w * w, e, x, m_t)
        nu, free = self.packing(lam)
        return w, y[q_w] * w, nu, free, lam

    def h(x, xv=None):  # m_t(1 − x)/ν = T(1 + 4G) (the evaluator's _h)
        w, _, nu, free, _ = state(x, xv)
        return w * w * (1.0 + 4.0 * self.closure.radial.G(nu, free))

    w_top = ca.exp(sc.at(1.0)[0][ln_w])
    h_top = w_top * w_top
    g, wgl = HEIGHT_RULE
    mesh = sc.mesh

    def smooth(a, b, bv=None):
        return gauss_sum(lambda c, cv: (h(c, cv) - h_top) / (1.0 - c), a, b, g, wgl, bv)

    def height(x, xv=None):
        value = float(x) if xv is None else float(xv)
        if value == 0.0:
            return 0.0 * w_top
        i = sc.interval_of(value)
        full = sum((smooth(mesh[k], mesh[k + 1]) for k in range(i)), 0.0 * w_top)
        return full + smooth(mesh[i], x, value) - h_top * ca.log(1.0 - x)

    w0 = ca.exp(sc.node(0)[ln_w])
    u = self.base_function()(w0, p)[0]
    out = {}
    need = set(names)
    if need & {"T_sqrt_base", "T_base", "nu_base", "q_base", "nu_max", "beta_d"}:
        wb, qb, nub, _, _ = state(0.0)
        out.update(T_sqrt_base=wb, T_base=wb * wb, nu_base=nub, q_base=qb)
    out.update(T_sqrt_top=w_top, T_top=w_top * w_top, u_t=u[0], u_tau=u[1],
               slip=ca.sqrt(u[0] ** 2 + u[1] ** 2), slip_direction_deg=ca.atan2(u[1], u[0]) * 180.0 / np.pi,
               mass_flow_t=m_t * u[0], mass_flow_tau=m_t * u[1])
    if "beta" in need:
        out["beta"] = height(MASS_FRACTION_HEIGHT)
    if need & {"nu_max", "beta_d"}:
        x0 = float(outputs.density_peak())
        if x0 == 0.0:  # ν decreases from the floor: the peak is the floor
            out.update(nu_max=out["nu_base"], beta_d=0.0 * w_top)
        else:
            def slope(x):  # dν/dx, the evaluator's density_slope, symbolic in x
                w, q, nu, free, lam = state(x, x0)
                T = w * w
                ls = ca.SX.sym("lam")
                nl, fl = self.packing(ls)
                dlogp = ca.substitute(ca.jacobian(ca.log(self.closure.pressure(nl, T, e, fl)), ls), ls, lam)
                dT = -m_t * q / (nu * self.closure.conductivity(nu, T, e, free))
                return nu * free * (-1.0 / (1.0 - x) - dT / T) / dlogp

            xs = newton_linearised(slope, x0)
            out.update(nu_max=state(xs, x0)[2], beta_d=height(xs, x0))
    missing = [n for n in names if n not in out]
    if missing:
        raise KeyError(f"no symbolic form of {missing} in the {self.name} model")
    return {n: out[n] for n in names}
