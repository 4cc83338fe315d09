"""The isotropic model's summary outputs as CasADi expressions of the unknowns X and parameters p.

The same formulas as :class:`granmodel.models.isotropic.outputs.IsotropicOutputs.summary` (Chapter 5),
written symbolically so that they can be differentiated exactly (docs/design.md):

* floor and top values from the collocation polynomials at x = 0 and x = 1; ν(0) from λ solving
  p(ν, T) = m_t(1 − x) by the evaluator's four Newton steps from the interpolated λ (the local formulas of
  :func:`granmodel.models.isotropic.compiled_summary.point_function`, shared with the compiled summary);
* u from the base slip conditions (5.11)–(5.12) (``model.base_function``), the mass flows m_t u;
* β = z(0.99) (:data:`MASS_FRACTION_HEIGHT`) by the evaluator's rules (whole mesh intervals by
  ``interval_rule``; the part of an interval by ``HEIGHT_RULE``), with the log singularity at x = 1 subtracted;
* the density peak x* (a root of dν/dx, found by a search) linearised by one Newton step
  (:func:`granmodel.models.symbolic.newton_linearised`): ν_max = ν(x*) and β_d = z(x*) then have the
  evaluator's values and exact first derivatives.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from granmodel.models.isotropic.compiled_summary import FIELD
from granmodel.models.isotropic.outputs import HEIGHT_RULE, interval_rule
from granmodel.models.outputs import MASS_FRACTION_HEIGHT
from granmodel.models.symbolic import SymbolicCollocation, gauss_sum, newton_linearised


def symbolic_summary(self, compiled, X, p, outputs, names) -> dict:
    """Expressions of the summary keys ``names`` in X and p (``outputs``: the numeric evaluator at the solved
    point, which locates the density peak).  Every summary key of the model is supported."""
    P = self.parameters.unpack(p)
    m_t, e = P["m_t"], P["e"]
    sc = SymbolicCollocation(compiled, X)
    point = self.local_function()  # the local formulas, once: λ refined as the evaluator, ν, h, dν/dx
    ln_w = self.states.slice("ln_w").start

    def local(x, xv=None) -> dict:
        y, a = sc.at(x, xv)
        column = point(y, a, x, m_t, e)
        return {name: column[row] for name, row in FIELD.items()}

    def h(x, xv=None):  # m_t(1 − x)/ν = T(1 + 4G) (the evaluator's _h)
        return local(x, xv)["h"]

    w_top = ca.exp(sc.at(1.0)[0][ln_w])
    h_top = w_top * w_top
    mesh = sc.mesh
    xc, wc, _ = interval_rule(compiled)

    def smooth(a, b, bv=None):  # a part of a mesh interval: the evaluator's HEIGHT_RULE
        return gauss_sum(lambda c, cv: (h(c, cv) - h_top) / (1.0 - c), a, b, *HEIGHT_RULE, bv)

    def whole(k):  # a whole mesh interval (interval_rule)
        return sum(float(wk) * (h(float(ck)) - h_top) / (1.0 - float(ck)) for ck, wk in zip(xc[k], wc[k]))

    def height(x, xv=None):
        value = float(x) if xv is None else float(xv)
        if value == 0.0:
            return 0.0 * w_top
        i = sc.interval_of(value)
        full = sum((whole(k) for k in range(i)), 0.0 * w_top)
        return full + smooth(mesh[i], x, value) - h_top * ca.log(1.0 - x)

    w0 = ca.exp(sc.node(0)[ln_w])
    u = self.base_function()(w0, p)[0]
    out = {}
    need = set(names)
    if need & {"T_sqrt_base", "T_base", "nu_base", "q_base", "nu_max", "beta_d"}:
        floor = local(0.0)
        wb = floor["w"]
        out.update(T_sqrt_base=wb, T_base=wb * wb, nu_base=floor["nu"], q_base=floor["q"])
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
            xs = newton_linearised(lambda x: local(x, x0)["slope"], x0)  # dν/dx, the evaluator's density_slope
            out.update(nu_max=local(xs, x0)["nu"], beta_d=height(xs, x0))
    missing = [n for n in names if n not in out]
    if missing:
        raise KeyError(f"no symbolic form of {missing} in the {self.name} model")
    return {n: out[n] for n in names}
