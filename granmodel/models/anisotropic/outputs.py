"""Profiles, summary quantities and conservation checks of a solved Chapter 4/6 problem."""
from __future__ import annotations

from functools import cached_property, lru_cache

import numpy as np

from granmodel.discretisation.meshes import interval_index
from granmodel.layout import deviator_from_pairs
from granmodel.models.base import Output
from granmodel.models.outputs import (
    COMMON_PROFILES,
    COMMON_SUMMARY,
    FLUX,
    MASS_FLOW,
    MASS_FRACTION_HEIGHT,
    TEMPERATURE,
    TOP_VOLUME_FRACTION,
    VELOCITY,
    Outputs,
    gauss_points,
    slip_direction_deg,
)

GAUSS_POINTS = 12  # Gauss–Legendre points per mesh interval of the heights and the mass flow (one rule: the
#                    summary evaluates the states at its nodes once for both)
_GL = np.polynomial.legendre.leggauss(GAUSS_POINTS)
CHEBYSHEV_POINTS = 16  # points of the Chebyshev fits of ln ν that locate the top and the density peak
KHAT = ("khat22", "khat33", "k12", "k13", "k23")  # K̂ components in DEVIATORIC_PAIRS order (the state a)
FLUXES = ("q_tt", "q_tautau", "q_nn", "q_ttau", "q_tn", "q_taun")  # q_ij = Q_3ij in SYMMETRIC_PAIRS order

SUMMARY = COMMON_SUMMARY + tuple(
    Output(f"{name}_{where}", f"{long} at the {place}", TEMPERATURE, at.format(sub))
    for where, place, at in (("base", "floor", "$T_{{{}}}(0)$"), ("top", "top", "$T_{{{},top}}$"))
    for name, long, sub in (("T_n", "normal temperature K_nn", "n"), ("T_t", "temperature K_tt along t", "t"),
                            ("T_tau", "temperature K_ττ along τ", r"\tau"))) + (
    Output("u_t_base", "mean velocity along t at the floor", VELOCITY, r"$u_t(0)$"),
    Output("u_t_top", "mean velocity along t at the top", VELOCITY, r"$u_{t,top}$"),
    Output("u_tau_base", "mean velocity along τ at the floor", VELOCITY, r"$u_\tau(0)$"),
    Output("u_tau_top", "mean velocity along τ at the top", VELOCITY, r"$u_{\tau,top}$"),
    Output("mass_flow_t", "mass flow along t, ∫ν u_t dz", MASS_FLOW, r"$\int\nu u_t\,dz$"),
    Output("mass_flow_tau", "mass flow along τ, ∫ν u_τ dz", MASS_FLOW, r"$\int\nu u_\tau\,dz$"),
    Output("nu_truncation", "volume fraction at the truncation ζ_top of the domain", symbol=r"$\nu(\zeta_{top})$"),
)
PROFILES = COMMON_PROFILES + (
    Output("T_n", "normal temperature K_nn", TEMPERATURE, r"$T_n$"),
    Output("T_t", "temperature K_tt along t", TEMPERATURE, r"$T_t$"),
    Output("T_tau", "temperature K_ττ along τ", TEMPERATURE, r"$T_\tau$"),
    Output("khat11", "deviatoric second moment K̂_tt", TEMPERATURE, r"$\hat K_{tt}$"),
    Output("khat22", "deviatoric second moment K̂_ττ", TEMPERATURE, r"$\hat K_{\tau\tau}$"),
    Output("khat33", "deviatoric second moment K̂_nn", TEMPERATURE, r"$\hat K_{nn}$"),
    Output("k12", "second moment K_tτ", TEMPERATURE, r"$K_{t\tau}$"),
    Output("k13", "second moment K_tn", TEMPERATURE, r"$K_{tn}$"),
    Output("k23", "second moment K_τn", TEMPERATURE, r"$K_{\tau n}$"),
    Output("dT_dz", "temperature gradient dT/dz", "(σg)/σ", r"$dT/dz$"),
) + tuple(Output(k, f"flux q_{k[2:]} = Q_n{k[2:]} of the second moment", FLUX,
                 "$q_{" + k[2:].replace("tau", r"\tau ").strip() + "}$") for k in FLUXES)


class AnisotropicOutputs(Outputs):
    """Evaluate a collocation solution X of AnisotropicFreeSurface at any ζ = −ln(1 − m/m_t)."""

    def __init__(self, model, compiled, X, p, setup):
        super().__init__(model, compiled, X, p, setup)
        P = model.parameters.unpack(np.asarray(p, float).ravel())
        self.cos_phi, self.sin_phi = float(P["cos_phi"]), float(P["sin_phi"])
        self._lp = np.array([float(P[n]) for n in model.LOCAL.names])  # model.local_parameters, numerically
        self._ends = model.end_algebraics.unpack(np.asarray(X, float)[compiled.positions["end_algebraic"]])["logit_nu"]
        self.zeta_top = float(compiled.mesh[-1])

    @cached_property
    def _cumulative_z(self) -> np.ndarray:
        """z at the mesh nodes (the 12-point Gauss rule on every interval)."""
        return self._node_heights()

    def _node_heights(self, h=None) -> np.ndarray:
        """z at the mesh nodes; ``h``: dz/dζ at the Gauss nodes of every interval, if already evaluated."""
        mesh = self.compiled.mesh
        return np.concatenate([[0.0], np.cumsum(self._segment_z(mesh[:-1], mesh[1:], h))])

    # --- local fields -----------------------------------------------------------------------
    def _local(self, zeta, y, lam):
        """du/dz (n, 2), gradients (n, 6), dq/dz (n, 6), h (n,) at many points at once."""
        zeta = np.atleast_1d(np.asarray(zeta, float))
        n = len(zeta)
        # mapped inputs and outputs are (size, n) matrices, column-major: point by point
        out = self.model.mapped_values("local", n)(zeta, np.asarray(y, float).ravel(), np.asarray(lam, float), self._lp)
        du, g, rate, h = (o.reshape(-1, n, order="F") for o in out)
        return du.T, g.T, rate.T, h.ravel()

    def _refined_logit(self, zeta, y, lam):
        """Two Newton steps on ln P_33(y, λ) = ln(m_t cos Φ) − ζ (4.6) from the interpolated λ."""
        with np.errstate(invalid="ignore", divide="ignore"):  # unconverged states may give P_33 <= 0 (NaN)
            fn = self.model.mapped_values("refine_logit", len(lam))
            return fn(zeta, np.asarray(y, float).ravel(), np.asarray(lam, float), self._lp)[0]

    def state(self, zeta):
        """States y (n, 14), λ (n,) at ζ (the end values of λ are unknowns of the solve)."""
        zeta = np.atleast_1d(np.asarray(zeta, float))
        y, a = self._interp(zeta)
        lam = self.model.algebraics.unpack(a)["logit_nu"].copy()
        lam[zeta <= self.compiled.mesh[0]] = self._ends[0]
        lam[zeta >= self.zeta_top] = self._ends[1]
        inner = (zeta > self.compiled.mesh[0]) & (zeta < self.zeta_top)
        if np.any(inner):
            lam[inner] = self._refined_logit(zeta[inner], y[inner], lam[inner])
        return y, lam

    def fields(self, zeta) -> dict:
        """ν, T, K̂ components, u, q and gradients at ζ (numpy arrays)."""
        zeta = np.atleast_1d(np.asarray(zeta, float))
        return self._fields(zeta, *self.state(zeta))

    def _second_moment(self, y) -> dict:
        """w, T, the K̂ entries (:data:`KHAT`, K̂ = T a; khat11 = −khat22 − khat33: K̂ is traceless) and the
        directional temperatures T_t, T_τ, T_n (the diagonal of T I + K̂) from the states y (points, n)."""
        Y = self.model.states.unpack(y)
        w = np.exp(Y["ln_w"])
        T = w**2
        k = {name: T * Y["a"][:, i] for i, name in enumerate(KHAT)}
        k["khat11"] = -k["khat22"] - k["khat33"]
        return {"w": w, "T": T, **k, "T_t": T + k["khat11"], "T_tau": T + k["khat22"], "T_n": T + k["khat33"]}

    def _fields(self, zeta, y, lam) -> dict:
        nu, free = self.model.packing(lam)
        Y = self.model.states.unpack(y)
        moment = self._second_moment(y)
        w = moment["w"]
        du, g, _, _ = self._local(zeta, y, lam)
        q = (w * np.exp(-2.0 * zeta))[:, None] * Y["f"]  # [tr, q̂22, q̂33, q12, q13, q23]
        out = {"nu": nu, "free": free, "u_t": Y["u"][:, 0], "u_tau": Y["u"][:, 1],
               "du_t_dz": du[:, 0], "du_tau_dz": du[:, 1],
               "dT_dz": 2.0 * w * self.model.GRADIENTS.unpack(g)["dw_dz"], "q": q[:, 0],
               "fluxes": q, **moment}
        tr = q[:, 0]
        q22, q33 = q[:, 1] + tr / 3.0, q[:, 2] + tr / 3.0
        out.update(zip(FLUXES, (tr - q22 - q33, q22, q33, q[:, 3], q[:, 4], q[:, 5])))
        return out

    def khat_matrix(self, f: dict, i: int) -> np.ndarray:
        """K̂ (3×3) at point ``i`` of the fields ``f`` (from :meth:`fields`)."""
        return deviator_from_pairs(*(f[n][i] for n in KHAT)).astype(float)

    def local_state_at(self, zeta: float) -> dict:
        """ν, G, T, K̂ (3×3), ∇T at ζ: the inputs of the velocity distributions (2.88)–(2.90)."""
        f = self.fields(np.array([zeta]))
        G = float(self.model.closure.radial.G(f["nu"][0], f["free"][0]))
        return {"nu": float(f["nu"][0]), "G": G, "T": float(f["T"][0]), "Khat": self.khat_matrix(f, 0),
                "gradT": np.array([0.0, 0.0, float(f["dT_dz"][0])]), "e": self.e}

    def fields_at_mass(self, x, names) -> dict:
        f = self.fields(-np.log1p(-np.asarray(x, float)))
        f["T_sqrt"] = f["w"]
        return {k: f[k] for k in names}

    def warm_start_fields(self, zeta):
        """(states, λ) at ζ; above this truncation the same states, dilute ν ∝ P_33 ∝ e^{−ζ}."""
        y, lam = self.state(np.minimum(zeta, self.zeta_top))
        return y, lam - np.maximum(zeta - self.zeta_top, 0.0)

    def pack_onto(self, compiled) -> np.ndarray:
        fine = self._interp

        def profile(zeta):
            y, a = fine(zeta)
            return y, self.model.algebraics.unpack(a)["logit_nu"]

        return self.model.pack_profile(compiled, profile)

    @property
    def coordinate_top(self) -> float:
        """ζ of the top, ν = TOP_VOLUME_FRACTION (:meth:`top_zeta`)."""
        return self.top_zeta()

    def top_volume_fraction(self) -> float:
        """ν at the truncation ζ_top."""
        return float(self.model.packing(self.state(np.array([self.zeta_top]))[1])[0][0])

    # --- heights -------------------------------------------------------------------------
    def _h(self, zeta):
        """dz/dζ = m_t e^{−ζ}/ν."""
        return self.m_t * np.exp(-np.asarray(zeta)) / self.model.packing(self.state(zeta)[1])[0]

    def _segment_z(self, a, b, h=None):
        """∫_a^b dz/dζ dζ by the 12-point Gauss rule (``h``: dz/dζ at its nodes, if already evaluated)."""
        g, wgl = _GL
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        nodes = _segment_nodes(a, b)
        h = self._h(nodes.ravel()) if h is None else h
        return 0.5 * (b - a) * (h.reshape(nodes.shape) @ wgl)

    def height(self, zeta):
        """z(ζ) = ∫_0^ζ m_t e^{−ζ'}/ν dζ'."""
        zeta = np.atleast_1d(np.asarray(zeta, float))
        mesh = self.compiled.mesh
        i = interval_index(mesh, zeta)
        return self._cumulative_z[i] + self._segment_z(mesh[i], zeta)

    def _dense_zeta(self, per_interval: int = 8) -> np.ndarray:
        mesh = self.compiled.mesh
        inner = mesh[:-1, None] + np.diff(mesh)[:, None] * (np.arange(per_interval) / per_interval)[None, :]
        return np.append(inner.ravel(), mesh[-1])

    def _log_nu(self, zeta):
        return np.log(self.model.packing(self.state(zeta)[1])[0])

    def _chebyshev(self, a: float, b: float, points: int = CHEBYSHEV_POINTS, log_nu=None):
        """ln ν on [a, b] inside one mesh interval, interpolated at Chebyshev points (one evaluation;
        ``log_nu``: its values at :func:`_chebyshev_nodes` if already evaluated); the states are polynomials
        there and λ a smooth function of them, so this is exact to round-off."""
        values = self._log_nu(_chebyshev_nodes(a, b, points)) if log_nu is None else np.asarray(log_nu, float)
        return np.polynomial.chebyshev.Chebyshev(_chebyshev_interpolation(points) @ values, domain=[a, b])

    @cached_property
    def _dense(self):
        """(ζ, y, λ, ν) at 8 points per mesh interval, shared by the top, peak and realisability scans."""
        zs = self._dense_zeta(8)
        y, lam = self.state(zs)
        return zs, y, lam, self.model.packing(lam)[0]

    def _top_bracket(self):
        """The scan interval (a, b) where ν first falls below TOP_VOLUME_FRACTION, or None (denser top)."""
        zs, _, _, nu = self._dense
        if nu[-1] >= TOP_VOLUME_FRACTION:
            return None
        k = int(np.nonzero(nu < TOP_VOLUME_FRACTION)[0][0])
        return zs[k - 1], zs[k]

    def top_zeta(self, log_nu=None) -> float:
        """ζ where ν = TOP_VOLUME_FRACTION (ζ_top if the truncated top is denser); ``log_nu``: ln ν at the
        Chebyshev nodes of :meth:`_top_bracket`, if already evaluated."""
        bracket = self._top_bracket()
        if bracket is None:
            return self.zeta_top
        fit = self._chebyshev(*bracket, log_nu=log_nu) - np.log(TOP_VOLUME_FRACTION)
        roots = _real_roots_in(fit, *bracket)
        return roots[0] if roots else np.nan  # no root: a non-finite (unconverged) state

    def least_second_moment(self) -> tuple[float, float]:
        """(min over the bed of the smallest eigenvalue of T I + K̂, the ζ where it occurs).

        The second moment ⟨C C⟩ = T I + K̂ must be positive definite; the closures are linear
        in K̂ (Section 2.4), so strongly driven beds can leave that range."""
        zs, y, _, _ = (a[::2] for a in self._dense)  # 4 points per interval
        f = self._second_moment(y)  # T I + K̂ only: not the local fluxes and gradients of _fields
        M = np.empty((len(zs), 3, 3))
        M[:, 0, 0], M[:, 1, 1], M[:, 2, 2] = f["T_t"], f["T_tau"], f["T_n"]
        M[:, 0, 1] = M[:, 1, 0] = f["k12"]
        M[:, 1, 2] = M[:, 2, 1] = f["k23"]
        M[:, 0, 2] = M[:, 2, 0] = f["k13"]
        low = np.linalg.eigvalsh(M)[:, 0] if np.all(np.isfinite(M)) else np.full(len(zs), np.nan)
        k = int(np.nanargmin(low)) if np.any(np.isfinite(low)) else 0
        return float(low[k]), float(zs[k])

    def _peak_brackets(self) -> list:
        """The pieces (a, b) of the scan intervals next to the densest sample, cut at mesh nodes (none if
        the densest sample is the floor)."""
        zs, _, _, nu = self._dense
        k = int(np.argmax(nu))
        if k == 0:
            return []
        mesh = self.compiled.mesh
        lo, hi = zs[max(k - 1, 0)], zs[min(k + 1, len(zs) - 1)]
        cuts = np.concatenate([[lo], mesh[(mesh > lo) & (mesh < hi)], [hi]])
        return list(zip(cuts[:-1], cuts[1:]))

    def density_peak(self, log_nu=None) -> float:
        """ζ of the maximum of ν (0 if ν decreases from the base): stationary points of the
        Chebyshev interpolant of ln ν in the mesh intervals next to the densest sample (``log_nu``: ln ν at
        the Chebyshev nodes of each of :meth:`_peak_brackets`, if already evaluated)."""
        brackets = self._peak_brackets()
        if not brackets:
            return 0.0
        zs, _, _, nu = self._dense
        k = int(np.argmax(nu))
        best, best_value = zs[k], np.log(nu[k])
        for j, (a, b) in enumerate(brackets):
            fit = self._chebyshev(a, b, log_nu=None if log_nu is None else log_nu[j])
            for z in _real_roots_in(fit.deriv(), a, b):
                if fit(z) > best_value:
                    best, best_value = z, fit(z)
        return float(best)

    def mass_flow(self, y_nodes=None, y_top=None) -> np.ndarray:
        """(∫ν u_t dz, ∫ν u_τ dz) = m_t ∫ u e^{−ζ} dζ, plus the uniform tail above ζ_top (``y_nodes``: the
        states at the 12-point Gauss nodes of every interval, ``y_top`` (1, n) at ζ_top, if already evaluated)."""
        nodes, weights = gauss_points(self.compiled.mesh, GAUSS_POINTS)
        y = self._interp(nodes)[0] if y_nodes is None else y_nodes
        u = self.model.states.unpack(y)["u"]
        y_top = self._interp(np.array([self.zeta_top]))[0] if y_top is None else y_top
        tail = self.model.states.unpack(y_top)["u"][0] * np.exp(-self.zeta_top)
        return self.m_t * ((weights * np.exp(-nodes)) @ u + tail)

    # --- results -------------------------------------------------------------------------
    def _summary_searches(self):
        """(ζ_top of ν = TOP_VOLUME_FRACTION, ζ of the density peak, y at the Gauss nodes): the scans, the
        height rule's nodes and every Chebyshev fit's nodes evaluated in two batches (:meth:`state` on many
        points at once); the same points and rules as :meth:`top_zeta`, :meth:`density_peak`, :meth:`height`."""
        mesh = self.compiled.mesh
        scan = self._dense_zeta(8)
        gauss = gauss_points(mesh, GAUSS_POINTS)[0]  # the heights' and the mass flow's nodes
        y, lam = self.state(np.concatenate([scan, gauss]))
        n = len(scan)
        nu = self.model.packing(lam)[0]
        self.__dict__["_dense"] = (scan, y[:n], lam[:n], nu[:n])  # the cached scan of _dense
        h = self.m_t * np.exp(-gauss) / nu[n:]
        self.__dict__["_cumulative_z"] = self._node_heights(h)  # the cached value of _cumulative_z
        top, peaks = self._top_bracket(), self._peak_brackets()
        brackets = ([] if top is None else [top]) + peaks
        if brackets:
            nodes = np.concatenate([_chebyshev_nodes(a, b, CHEBYSHEV_POINTS) for a, b in brackets])
            log_nu = self._log_nu(nodes).reshape(len(brackets), CHEBYSHEV_POINTS)
        z_top = self.top_zeta(None if top is None else log_nu[0])
        z_peak = self.density_peak(log_nu[len(brackets) - len(peaks):] if peaks else None)
        return z_top, z_peak, y[n:]

    def summary(self) -> dict:
        """The SUMMARY keys; "top" values where ν = TOP_VOLUME_FRACTION (:meth:`top_zeta`)."""
        z_top, z_peak, y_gauss = self._summary_searches()
        z99 = -np.log(1.0 - MASS_FRACTION_HEIGHT)
        # every point the rest needs in one state evaluation: the fields at the floor, the top and the peak,
        # the truncation ζ_top, and the Gauss nodes of the partial segments of height(z_peak), height(β)
        mesh = self.compiled.mesh
        ends = np.array([z_peak, z99])
        i = interval_index(mesh, ends)
        points = np.concatenate([[0.0, z_top, z_peak, self.zeta_top], _segment_nodes(mesh[i], ends).ravel()])
        y, lam = self.state(points)
        nu = self.model.packing(lam)[0]
        f = self._summary_fields(points[:3], y[:3], lam[:3])
        h = self.m_t * np.exp(-points[4:]) / nu[4:]  # dz/dζ, as _h
        heights = self._cumulative_z[i] + self._segment_z(mesh[i], ends, h)  # as height(ends)
        flow = self.mass_flow(y_gauss, y[3:4])
        out = {"T_sqrt_base": f["w"][0], "T_sqrt_top": f["w"][1], "T_base": f["T"][0], "T_top": f["T"][1],
               "nu_base": f["nu"][0], "nu_max": f["nu"][2], "beta_d": heights[0], "beta": heights[1],
               "u_t": f["u_t"][0], "u_tau": f["u_tau"][0], "slip": np.hypot(f["u_t"][0], f["u_tau"][0]),
               "slip_direction_deg": slip_direction_deg(f["u_t"][0], f["u_tau"][0], f["w"][0]),
               "q_base": f["q"][0], "mass_flow_t": flow[0], "mass_flow_tau": flow[1],
               "nu_truncation": nu[3]}  # as top_volume_fraction()
        for name in ("T_n", "T_t", "T_tau", "u_t", "u_tau"):
            out[f"{name}_base"], out[f"{name}_top"] = f[name][0], f[name][1]
        return {k: float(v) for k, v in out.items()}

    def _summary_fields(self, zeta, y=None, lam=None) -> dict:
        """The fields of :meth:`fields` that the summary reports (no gradients: no local solve); ``y``,
        ``lam``: :meth:`state` at ``zeta``, if already evaluated."""
        if y is None:
            y, lam = self.state(zeta)
        nu = self.model.packing(lam)[0]
        Y = self.model.states.unpack(y)
        m = self._second_moment(y)
        return {"nu": nu, "w": m["w"], "T": m["T"], "u_t": Y["u"][:, 0], "u_tau": Y["u"][:, 1],
                "q": m["w"] * np.exp(-2.0 * zeta) * Y["f"][:, 0], "T_t": m["T_t"], "T_tau": m["T_tau"], "T_n": m["T_n"]}

    def profile_fields(self, zeta) -> dict:
        zeta = np.atleast_1d(np.asarray(zeta, float))
        return self._profile_fields(zeta, *self.state(zeta))

    def _profile_fields(self, zs, y, lam) -> dict:
        f = self._fields(zs, y, lam)
        keys = ("nu", "T", "T_n", "T_t", "T_tau", "khat11", "khat22", "khat33", "k12", "k13", "k23",
                "u_t", "u_tau", "q", "dT_dz")
        out = {"z": self.height(zs), "m": self.m_t * (1.0 - np.exp(-zs))}
        out.update({k: f[k] for k in keys})
        out["T_sqrt"] = f["w"]
        out.update({k: f[k] for k in FLUXES})
        return out

    def profiles(self) -> dict:
        """The profile fields at 8 points per mesh interval, up to the top (:meth:`top_zeta`)."""
        zs, y, lam, _ = self._dense
        keep = zs <= self.top_zeta()
        return self._profile_fields(zs[keep], y[keep], lam[keep])

    def identities(self, profiles: dict) -> dict:
        """Relative residuals: P_nn(0) = m_t cos Φ, ∫ν dz = m, q_ii(0) = ∫ −(dq_ii/dz) dz, S = S(m)."""
        from scipy.integrate import simpson

        closure, e = self.model.closure, self.e
        f0 = self.fields(np.array([0.0]))
        Khat0 = self.khat_matrix(f0, 0)
        L0 = np.zeros((3, 3))
        L0[0, 2], L0[1, 2] = f0["du_t_dz"][0], f0["du_tau_dz"][0]
        P0 = closure.pressure_tensor(f0["nu"][0], f0["T"][0], Khat0, 0.5 * (L0 + L0.T), e, f0["free"][0])
        mass = simpson(profiles["nu"], x=profiles["z"])
        nodes, weights = gauss_points(self.compiled.mesh, 12)
        y, lam = self.state(nodes)
        _, _, rates, h = self._local(nodes, y, lam)
        loss = -float((weights * h) @ rates[:, 0])
        shear = 0.0
        fz = self.fields(nodes[::5])
        for i, z in enumerate(nodes[::5]):
            K = self.khat_matrix(fz, i)
            L = np.zeros((3, 3))
            L[0, 2], L[1, 2] = fz["du_t_dz"][i], fz["du_tau_dz"][i]
            P = closure.pressure_tensor(fz["nu"][i], fz["T"][i], K, 0.5 * (L + L.T), e, fz["free"][i])
            shear = max(shear, abs(P[2, 0] + self.sin_phi * self.m_t * np.exp(-z)), abs(P[2, 1]))
        q0 = float(f0["q"][0])
        return {
            "base_normal_stress": abs(P0[2, 2] - self.m_t * self.cos_phi) / self.m_t,
            "mass_integral": abs(mass - profiles["m"][-1]) / self.m_t,
            "energy_balance": abs(q0 - loss) / max(abs(q0), 1e-300),
            "shear_stress": shear / self.m_t,
        }


def _segment_nodes(a, b) -> np.ndarray:
    """The 12-point Gauss nodes of the intervals [a_i, b_i], shape (len(a), 12)."""
    g, _ = _GL
    a, b = np.atleast_1d(a), np.atleast_1d(b)
    return 0.5 * (b - a)[:, None] * (g[None, :] + 1.0) + a[:, None]


def _chebyshev_nodes(a: float, b: float, points: int) -> np.ndarray:
    """Chebyshev points of the first kind on [a, b]."""
    s = np.cos(np.pi * (np.arange(points) + 0.5) / points)
    return 0.5 * (b - a) * (s + 1.0) + a


@lru_cache(maxsize=None)
def _chebyshev_interpolation(points: int) -> np.ndarray:
    """The matrix from values at the ``points`` Chebyshev points of the first kind (:func:`_chebyshev_nodes`)
    to the coefficients of the Chebyshev series of degree points − 1 through them, by discrete
    orthogonality: c_k = (2 − δ_k0)/n Σ_j f_j cos(πk(j + ½)/n) (the interpolant a least-squares fit of that
    degree returns, without the fit)."""
    k, j = np.arange(points)[:, None], np.arange(points)[None, :]
    matrix = (2.0 / points) * np.cos(np.pi * k * (j + 0.5) / points)
    matrix[0] *= 0.5
    matrix.flags.writeable = False
    return matrix


def _real_roots_in(poly, a: float, b: float) -> list:
    """Real roots of a numpy polynomial series in [a, b], ascending (none if its coefficients are not finite)."""
    if not np.all(np.isfinite(poly.coef)):
        return []
    roots = poly.roots()
    span = 1e-9 * (b - a)
    real = roots[np.abs(roots.imag) <= span].real
    return sorted(float(np.clip(r, a, b)) for r in real if a - span <= r <= b + span)
