"""The anisotropic model's summary outputs as CasADi expressions of the unknowns X and parameters p.

The same formulas as :class:`granmodel.models.anisotropic.outputs.AnisotropicOutputs.summary`
(Chapters 4/6), written symbolically so that they can be differentiated exactly (docs/design.md):

* fields at ζ from the collocation polynomials; ν from the end unknowns at ζ = 0 and ζ_top and, inside,
  from the evaluator's two Newton steps on P_33 = m_t cos Φ e^{−ζ} (``model.mapped("refine_logit", 1)``);
* T = w², K̂ = T a, T_t = T + K̂_11, T_τ = T + K̂_22, T_n = T + K̂_33, q = w e^{−2ζ} f_ii;
* mass flows m_t ∫ u e^{−ζ} dζ (12-point Gauss rule per interval) plus the uniform tail above ζ_top;
* β = z(ζ_99), z(ζ) = ∫_0^ζ m_t e^{−ζ'}/ν dζ' (12-point Gauss rule per interval);
* the coordinates found by a search, the top (ν = 1e-6) and the density peak (d ln ν/dζ = 0), linearised
  by one Newton step (:func:`granmodel.models.symbolic.newton_linearised`): the top and peak values and
  β_d then have the evaluator's values and exact first derivatives.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from granmodel.models.anisotropic.outputs import GAUSS_POINTS
from granmodel.models.outputs import MASS_FRACTION_HEIGHT, TOP_VOLUME_FRACTION, gauss_points
from granmodel.models.symbolic import SymbolicCollocation, gauss_sum, newton_linearised

_GL = np.polynomial.legendre.leggauss(GAUSS_POINTS)  # the evaluator's rule (AnisotropicOutputs)
BASE_KEYS = ("T_sqrt_base", "T_base", "nu_base", "u_t", "u_tau", "slip", "slip_direction_deg", "q_base",
             "T_n_base", "T_t_base", "T_tau_base", "u_t_base", "u_tau_base")


def symbolic_summary(self, compiled, X, p, outputs, names) -> dict:
    """Expressions of the summary keys ``names`` in X and p (``outputs``: the numeric evaluator at the solved
    point, which locates the top and the density peak).  Every summary key of the model is supported."""
    P = self.parameters.unpack(p)
    m_t = P["m_t"]
    lp = self.local_parameters(p)
    sc = SymbolicCollocation(compiled, X)
    mesh = sc.mesh
    zeta_top = float(mesh[-1])
    ends = (sc.end_algebraic(0)[0], sc.end_algebraic(1)[0])
    refine = self.mapped("refine_logit", 1)
    S = {n: self.states.slice(n) for n in ("ln_w", "a", "u", "f")}

    def state(z, zv=None):
        value = float(z) if zv is None else float(zv)
        y, a = sc.at(z, zv)
        if value <= mesh[0]:
            lam = ends[0]
        elif value >= zeta_top:
            lam = ends[1]
        else:
            lam = refine(z, y, a[0], lp)
        return y, lam

    def fields(z, zv=None) -> dict:
        y, lam = state(z, zv)
        nu, _ = self.packing(lam)
        w = ca.exp(y[S["ln_w"]])
        T = w * w
        a = y[S["a"]]
        k22, k33 = T * a[0], T * a[1]
        u = y[S["u"]]
        return {"nu": nu, "w": w, "T": T, "T_t": T - k22 - k33, "T_tau": T + k22, "T_n": T + k33,
                "u_t": u[0], "u_tau": u[1], "q": w * ca.exp(-2.0 * z) * y[S["f"]][0]}

    def log_nu(z, zv):
        return ca.log(self.packing(state(z, zv)[1])[0])

    g, wgl = _GL

    def segment(a, b, bv=None):
        return gauss_sum(lambda c, cv: m_t * ca.exp(-c) / self.packing(state(c, cv)[1])[0], a, b, g, wgl, bv)

    def height(z, zv=None):
        value = float(z) if zv is None else float(zv)
        if value == 0.0:
            return 0.0 * m_t
        i = sc.interval_of(value)
        return sum((segment(mesh[k], mesh[k + 1]) for k in range(i)), 0.0 * m_t) + segment(mesh[i], z, value)

    out, need = {}, set(names)
    if need & set(BASE_KEYS):
        f0 = fields(0.0)
        u_t, u_tau = f0["u_t"], f0["u_tau"]
        out.update(T_sqrt_base=f0["w"], T_base=f0["T"], nu_base=f0["nu"], u_t=u_t, u_tau=u_tau, u_t_base=u_t,
                   u_tau_base=u_tau, slip=ca.sqrt(u_t ** 2 + u_tau ** 2),
                   slip_direction_deg=ca.atan2(u_tau, u_t) * 180.0 / np.pi, q_base=f0["q"],
                   T_n_base=f0["T_n"], T_t_base=f0["T_t"], T_tau_base=f0["T_tau"])
    if need & {"T_sqrt_top", "T_top", "T_n_top", "T_t_top", "T_tau_top", "u_t_top", "u_tau_top"}:
        z0 = float(outputs.top_zeta())
        if z0 >= zeta_top:
            ft = fields(zeta_top)
        else:
            zt = newton_linearised(lambda z: log_nu(z, z0) - np.log(TOP_VOLUME_FRACTION), z0)
            ft = fields(zt, z0)
        out.update(T_sqrt_top=ft["w"], T_top=ft["T"], T_n_top=ft["T_n"], T_t_top=ft["T_t"], T_tau_top=ft["T_tau"],
                   u_t_top=ft["u_t"], u_tau_top=ft["u_tau"])
    if need & {"nu_max", "beta_d"}:
        z0 = float(outputs.density_peak())
        if z0 == 0.0:
            out.update(nu_max=fields(0.0)["nu"], beta_d=0.0 * m_t)
        else:
            def slope(z):  # d ln ν/dζ at z in the interval of z0
                zs = ca.SX.sym("zs")
                return ca.substitute(ca.jacobian(log_nu(zs, z0), zs), zs, z)

            zp = newton_linearised(slope, z0)
            out.update(nu_max=fields(zp, z0)["nu"], beta_d=height(zp, z0))
    if "beta" in need:
        out["beta"] = height(-np.log(1.0 - MASS_FRACTION_HEIGHT))
    if need & {"mass_flow_t", "mass_flow_tau"}:
        nodes, weights = gauss_points(mesh, GAUSS_POINTS)
        flow = 0.0
        for z, w in zip(nodes, weights):
            flow = flow + w * np.exp(-z) * sc.at(float(z))[0][S["u"]]
        flow = m_t * (flow + sc.at(zeta_top)[0][S["u"]] * np.exp(-zeta_top))
        out.update(mass_flow_t=flow[0], mass_flow_tau=flow[1])
    if "nu_truncation" in need:
        out["nu_truncation"] = fields(zeta_top)["nu"]
    missing = [n for n in names if n not in out]
    if missing:
        raise KeyError(f"no symbolic form of {missing} in the {self.name} model")
    return {n: out[n] for n in names}
