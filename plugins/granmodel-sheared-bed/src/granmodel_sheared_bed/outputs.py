"""Profiles, summary quantities and conservation checks of a solved sheared isotropic bed.

Built on granmodel's isotropic outputs (the height integration z(x) with the logarithmic free
surface, the density peak, the common summary); what changes is the tilt (P_nn = m_t cos Φ (1 − x)),
the velocity (a state, not one slip) and the energy balance, which gains the viscous work.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.integrate import simpson

from granmodel.layout import symmetric_from_pairs
from granmodel.models.base import Output
from granmodel.models.isotropic.outputs import COMMON_PROFILES, COMMON_SUMMARY, IsotropicOutputs
from granmodel.models.outputs import SIGMA, VELOCITY, Outputs, gauss_points

VELOCITY_KEYS = ("u_t_base", "u_t_top", "u_tau_base", "u_tau_top", "mass_flow_t", "mass_flow_tau")
SUMMARY = COMMON_SUMMARY + (  # the velocity keys of granmodel's anisotropic model, so that the two compare
    Output("u_t_base", "mean velocity along t at the floor", VELOCITY),
    Output("u_t_top", "mean velocity along t at the top (free surface)", VELOCITY),
    Output("u_tau_base", "mean velocity along τ at the floor", VELOCITY),
    Output("u_tau_top", "mean velocity along τ at the top (free surface)", VELOCITY),
    Output("mass_flow_t", "mass flow along t, ∫ν u_t dz", "ρ_p σ (σg)^½"),
    Output("mass_flow_tau", "mass flow along τ, ∫ν u_τ dz", "ρ_p σ (σg)^½"),
)
PROFILES = COMMON_PROFILES + (
    Output("du_t_dz", "shear rate du_t/dz", f"{VELOCITY}/{SIGMA}"),
    Output("du_tau_dz", "shear rate du_τ/dz", f"{VELOCITY}/{SIGMA}"),
    Output("S_nt", "shear stress P_nt = −m_t sin Φ (1 − m/m_t)", "ρ_p σ g"),
)
__all__ = ["PROFILES", "SUMMARY", "VELOCITY_KEYS", "ShearedOutputs"]


class ShearedOutputs(IsotropicOutputs):
    """Evaluate a collocation solution X of ShearedIsotropic at any mass fraction x."""

    def __init__(self, model, compiled, X, p, setup):
        Outputs.__init__(self, model, compiled, X, p, setup)  # the floor state differs from the isotropic one
        P = model.parameters.unpack(np.asarray(p, float).ravel())
        self.cos_phi, self.sin_phi = float(P["cos_phi"]), float(P["sin_phi"])
        self._lp = np.asarray(model.local_parameters(ca.DM(p))).ravel()
        parts = compiled.unpack(X)
        self._y0, self._lam0 = parts["nodes"][0], float(parts["end_algebraic"][0, 0])
        u, q0, M, F, D, du = model.base_function()(self._y0, self._lam0, p)
        self.base = {"u": np.asarray(u).ravel(), "q0": float(q0), "M": np.asarray(M).ravel(), "F": np.asarray(F),
                     "D": np.asarray(D), "du": np.asarray(du).ravel()}

    # --- local fields ----------------------------------------------------------------------
    def state(self, x):
        """w, q, ν, 1 − ν/ν_m and λ at x < 1, λ solving p(ν, w²) = m_t cos Φ (1 − x) exactly."""
        x = np.asarray(x, float)
        y, a = self._interp(x)
        w, q = self.model.from_states(y)
        lam = self.model.refine_logit(self.model.algebraics.unpack(a)["logit_nu"],
                                      self.m_t * self.cos_phi * (1.0 - x), w**2, self.e)
        nu, free = self.model.packing(lam)
        return w, q, nu, free, lam

    def velocity(self, x) -> np.ndarray:
        """(u_t, u_τ) at x ∈ [0, 1], shape (n, 2)."""
        return self.model.velocity(self._interp(np.atleast_1d(np.asarray(x, float)))[0])

    def local(self, x) -> dict:
        """du/dz (n, 2), Γ_ii (n,), viscous work (n,), K̂ pairs (n, 6) at x (zero at the free surface)."""
        x = np.atleast_1d(np.asarray(x, float))
        out = {"du": np.zeros((len(x), 2)), "dissipation": np.zeros(len(x)), "work": np.zeros(len(x)),
               "khat": np.zeros((len(x), 6))}
        inside = x < 1.0
        if np.any(inside):
            xi = x[inside]
            lam = self.state(xi)[4]
            y = self._interp(xi)[0]
            du, diss, work, khat = (np.asarray(v) for v in self.model.mapped_local(len(xi))(
                xi[None, :], y.T, lam[None, :], self._lp))
            out["du"][inside], out["khat"][inside] = du.T, khat.T
            out["dissipation"][inside], out["work"][inside] = diss.ravel(), work.ravel()
        return out

    def _h(self, x):
        """h = m_t(1 − x)/ν = p/(ν cos Φ): dz/dx = h/(1 − x); h(1) = T/cos Φ at the free surface (p → νT)."""
        x = np.asarray(x, float)
        out = np.empty_like(x)
        top = x >= 1.0
        out[top] = self.model.from_states(self._interp(x[top])[0])[0] ** 2 / self.cos_phi
        w, _, nu, free, _ = self.state(x[~top])
        out[~top] = self.model.closure.pressure(nu, w**2, self.e, free) / (nu * self.cos_phi)
        return out

    def mass_flow(self) -> np.ndarray:
        """(∫ν u_t dz, ∫ν u_τ dz) = m_t ∫_0^1 u dx (Gauss–Legendre, exact for the collocation polynomials)."""
        nodes, weights = gauss_points(self.compiled.mesh, 16)
        return self.m_t * (weights @ self.velocity(nodes))

    # --- results ----------------------------------------------------------------------------
    def summary(self) -> dict:
        out = super().summary()  # common keys; u_t, u_τ, slip are the floor velocity u(0)
        u = self.velocity(np.array([0.0, 1.0]))
        flow = self.mass_flow()
        out.update({"u_t_base": u[0, 0], "u_t_top": u[1, 0], "u_tau_base": u[0, 1], "u_tau_top": u[1, 1],
                    "mass_flow_t": flow[0], "mass_flow_tau": flow[1]})
        return {k: float(v) for k, v in out.items()}

    def profile_fields(self, x) -> dict:
        x = np.asarray(x, float)
        out = super().profile_fields(x)
        u, loc = self.velocity(x), self.local(x)
        out.update({"u_t": u[:, 0], "u_tau": u[:, 1], "du_t_dz": loc["du"][:, 0], "du_tau_dz": loc["du"][:, 1],
                    "S_nt": -self.m_t * self.sin_phi * (1.0 - x)})
        return out

    def local_state_at(self, x: float) -> dict:
        """ν, G, T, K̂ of (2.43) (3×3), ∇T = (0, 0, dT/dz) at mass fraction x (dT/dz = −q/κ (2.47))."""
        w, q, nu, free, _ = self.state(np.array([x]))
        T = w**2
        G = float(self.model.closure.radial.G(nu, free)[0])
        dT_dz = -q / self.model.closure.conductivity(nu, T, self.e, free)
        Khat = np.asarray(symmetric_from_pairs(list(self.local(np.array([x]))["khat"][0])), float)
        return {"nu": float(nu[0]), "G": G, "T": float(T[0]), "Khat": Khat,
                "gradT": np.array([0.0, 0.0, float(dT_dz[0])]), "e": self.e}

    def fields_at_mass(self, x, names) -> dict:
        x = np.asarray(x, float)
        w, q, nu, free, _ = self.state(x)
        u = self.velocity(x)
        all_ = {"T_sqrt": w, "T": w**2, "q": q, "nu": nu, "free": free, "u_t": u[:, 0], "u_tau": u[:, 1]}
        return {k: all_[k] for k in names}

    def warm_start_fields(self, x):
        """(w, q, u) at mass fractions x ∈ [0, 1]."""
        x = np.atleast_1d(np.asarray(x, float))
        w, q = self.fields(x)[:2]
        return w, q, self.velocity(x)

    def pack_onto(self, compiled) -> np.ndarray:
        fine = self._interp

        def profile(x):
            y = fine(x)[0]
            return (*self.model.from_states(y), self.model.velocity(y))

        return self.model.pack_profile(compiled, profile, self.m_t, self.e, self.cos_phi)

    def least_second_moment(self) -> tuple[float, float]:
        """(min over the bed of the smallest eigenvalue of T I + K̂ with K̂ of (2.43), the height there)."""
        x = self._dense_x(4)
        x = x[x < 1.0]
        T = self.fields(x)[0] ** 2
        K = np.array([np.asarray(symmetric_from_pairs(list(k)), float) for k in self.local(x)["khat"]])
        low = np.linalg.eigvalsh(K + T[:, None, None] * np.eye(3))[:, 0]
        k = int(np.argmin(low))
        return float(low[k]), float(self.height(x[k:k + 1])[0])

    def identities(self, profiles: dict) -> dict:
        """Relative residuals: P_nn(0) = m_t cos Φ, ∫ν dz = m, the energy balance with the viscous work
        q(0) = ∫(−Γ_ii − 2 P_i3 du_i/dz) dz, the floor momentum M_t = S_nt(0), M_τ = 0, and the mechanical
        power: ½∫(−2 P_i3 du_i/dz) dz + m_t sin Φ u_t(0) = sin Φ ∫ν u_t dz (gravity's work)."""
        nu0, free0 = self.model.packing(self._lam0)
        T0 = float(np.exp(2.0 * self.model.states.unpack(self._y0)["ln_w"]))
        p0 = float(self.model.closure.pressure(nu0, T0, self.e, free0))
        mass = simpson(profiles["nu"], x=profiles["z"])
        nodes, weights = gauss_points(self.compiled.mesh, 16)
        nu = self.state(nodes)[2]
        loc = self.local(nodes)
        dz_dx = self.m_t / nu
        loss = -float(weights @ (loc["dissipation"] * dz_dx))
        heating = float(weights @ (loc["work"] * dz_dx))
        q0 = float(self.fields(np.array([0.0]))[1][0])
        M = self.base["M"]
        out = {
            "base_normal_stress": abs(p0 - self.m_t * self.cos_phi) / self.m_t,
            "mass_integral": abs(mass - profiles["m"][-1]) / self.m_t,
            "energy_balance": abs(q0 + heating - loss) / max(abs(q0), 1e-300),
            "base_shear_stress": max(abs(M[0] + self.m_t * self.sin_phi), abs(M[1])) / self.m_t,
        }
        if self.sin_phi != 0.0:
            flow = self.mass_flow()[0]
            power = 0.5 * heating + self.m_t * self.sin_phi * self.base["u"][0] - self.sin_phi * flow
            out["mechanical_power"] = abs(power) / (self.sin_phi * max(abs(flow), 1e-300))
        return out
