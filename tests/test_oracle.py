"""granmodel against independent oracles written from the thesis (tests/oracle, numpy/scipy only).

(a) Chapter 5 isotropic free-surface beds: the oracle re-derives the constitutive relations
    (2.41), (2.45), (2.47)–(2.49) at e = 1 but in 1 − e ((5.2)–(5.7)), the Lun–Savage g_0 with
    ν_m = 0.65, the floor conditions (5.11)–(5.13) and the corrected (5.14), its own quadrature
    of the accessible collision directions (Sections 3.1–3.3), and solves the BVP with
    scipy's solve_bvp in (w, q/P) on the mass coordinate.  granmodel is called through its
    public API only.  Summary values and profiles must agree to 1e-6 relative.
    Measured agreement (granmodel default solver options, largest relative difference over
    the summary keys): flat walls 9e-13 … 4e-11, and 5e-8 (T at the top of the cold, nearly
    packed bed, within granmodel's 1e-6 mesh target); square arrays 5e-11 (undriven) and
    1.4e-9, 1.5e-8 (driven), which is granmodel's own default collision-direction quadrature
    — the oracle's 32×32-per-edge rule is converged to ~1e-13, and refining granmodel's
    quadrature closes the gap (``test_square_gap_is_granmodel_quadrature``).  Profiles
    (ν, T) agree to 2e-11 … 3e-8.  The oracle's own BVP error, by refinement, is ≤ 1e-12
    (2e-9 for the nearly packed bed).
(b) The anisotropic floor balance (3.2) and the tangential momentum conditions (3.1), from
    their tensor forms, at the floor state of solved anisotropic beds (flat wall, square array).
"""
from __future__ import annotations

import numpy as np
import pytest

from granmodel import Problem, solve
from tests.oracle.common import array_rule, flat_rule, projected_area_identity, vibration_beta
from tests.oracle.floor_balance import floor_rates, floor_state_from_profiles
from tests.oracle.isotropic import base_flux, solve_isotropic

RTOL = 1e-6  # required agreement, relative
SUMMARY_KEYS = ("T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta", "q_base")
SQUARE = {"kind": "square", "spacing_t": 0.22, "spacing_alpha": 0.22, "angle_deg": 90, "size_ratio": 1}


def _config(closure="isotropic", E=4.0, theta=0.0, phi=0.0, xi_nt=90.0, xi_ntau=90.0, e=0.9, e_w=0.9, m_t=5.0,
            boundary=None, solver=None):
    bnd = dict(boundary or {"kind": "flat"})
    bnd["restitution"] = e_w
    cfg = {"closure": closure, "particles": {"restitution": e}, "bed": {"mass_holdup": m_t}, "boundary": bnd,
           "vibration": {"energy": E, "theta_deg": theta, "phi_deg": phi, "phase_nt_deg": xi_nt,
                         "phase_ntau_deg": xi_ntau}}
    if solver:
        cfg["solver"] = solver
    return cfg


def _oracle_args(cfg):
    v, b = cfg["vibration"], cfg["boundary"]
    beta = vibration_beta(v["energy"], v["theta_deg"], v["phi_deg"], v["phase_nt_deg"], v["phase_ntau_deg"])
    if b["kind"] == "flat":
        rule = flat_rule()
    else:
        rule = array_rule(b["spacing_t"], b["spacing_alpha"], b["angle_deg"], b["size_ratio"], 32, 32)
    return {"m_t": cfg["bed"]["mass_holdup"], "e": cfg["particles"]["restitution"],
            "e_w": b["restitution"], "beta": beta, "rule": rule}


# (id, config, oracle solve_bvp tolerance)
ISOTROPIC_CASES = [
    ("flat-E4", _config(), 1e-9),
    ("flat-E9-e.8-ew.95-mt3", _config(E=9.0, e=0.8, e_w=0.95, m_t=3.0), 1e-9),
    ("flat-E16-e.95-ew1-mt2.5", _config(E=16.0, e=0.95, e_w=1.0, m_t=2.5), 1e-9),
    # cold, nearly packed bed (ν_max = 0.6458): a thin dilute layer at the top, oracle at 1e-8
    ("flat-E2-theta54.74-ew.7-mt10", _config(E=2.0, theta=54.74, xi_nt=0.0, e_w=0.7, m_t=10.0), 1e-8),
    ("square-theta0", _config(boundary=SQUARE), 1e-9),
    ("square-theta54.74-driven", _config(theta=54.74, xi_nt=0.0, boundary=SQUARE), 1e-9),
    ("square-theta70-phi30-driven-t-tau", _config(theta=70.0, phi=30.0, xi_nt=0.0, xi_ntau=0.0, boundary=SQUARE),
     1e-9),
]


@pytest.fixture(scope="module")
def solved():
    """granmodel and oracle solutions of every isotropic case, solved once."""
    out = {}
    for name, cfg, tol in ISOTROPIC_CASES:
        sol = solve(Problem.model_validate(cfg))
        out[name] = (cfg, sol, solve_isotropic(**_oracle_args(cfg), tol=tol))
    return out


def _rel(a, b, floor=0.0):
    return abs(a - b) / max(abs(b), floor)


@pytest.mark.parametrize("name", [c[0] for c in ISOTROPIC_CASES])
def test_isotropic_summary_matches_oracle(solved, name):
    cfg, sol, oracle = solved[name]
    assert sol.converged
    ref = oracle.summary()
    errs = {k: _rel(float(sol.summary[k]), ref[k]) for k in SUMMARY_KEYS}
    assert max(errs.values()) <= RTOL, errs
    # slip: relative to the floor velocity scale (both are round-off zeros when not driven)
    floor = 1e-3 * ref["T_sqrt_base"]
    for k in ("u_t", "u_tau"):
        assert _rel(float(sol.summary[k]), ref[k], floor) <= RTOL, (k, sol.summary[k], ref[k])


@pytest.mark.parametrize("name", [c[0] for c in ISOTROPIC_CASES])
def test_isotropic_profiles_match_oracle(solved, name):
    """ν, T, q and z along the bed (up to 99 % of the mass, every 5th profile point)."""
    cfg, sol, oracle = solved[name]
    p = {k: np.asarray(v) for k, v in sol.profiles.items()}
    m_t = cfg["bed"]["mass_holdup"]
    x = p["m"] / m_t
    pick = np.nonzero(x <= 0.99)[0][::5]
    w, q, nu, _ = oracle.fields(x[pick])
    T0, q0 = w[0] ** 2, q[0]
    assert np.max(np.abs(p["nu"][pick] - nu) / nu) <= RTOL
    assert np.max(np.abs(p["T"][pick] - w**2) / w**2) <= RTOL
    assert np.max(np.abs(p["q"][pick] - q) / np.maximum(np.abs(q), 1e-3 * q0)) <= RTOL
    assert abs(p["T"][0] - T0) / T0 <= RTOL
    z_oracle = np.array([oracle.height(xi) for xi in x[pick][1::8]])
    assert np.max(np.abs(p["z"][pick][1::8] - z_oracle) / z_oracle) <= RTOL


def test_oracle_quadrature_converged():
    """The oracle's collision-direction rule, by refinement (32 vs 48 Gauss points per cell edge
    and in ξ): the floor flux q(0)(w0) changes by < 1e-13 for w0 ≥ 0.5 (the beds here have
    w(0) ≥ 1.4; at w0 = 0.3, where β ≫ T makes s strongly direction dependent, 32 points are
    good to 1e-10).  And the horizontal projection of the accessible cap is the Voronoi cell."""
    beta = vibration_beta(4.0, 70.0, 30.0, 0.0, 0.0)
    r32, r48 = array_rule(0.22, 0.22, 90, 1.0, 32, 32), array_rule(0.22, 0.22, 90, 1.0, 48, 48)
    for w0 in (0.5, 2.0, 5.0):
        assert _rel(base_flux(w0, 5.0, 0.9, beta, r32), base_flux(w0, 5.0, 0.9, beta, r48)) < 1e-13
    assert _rel(base_flux(0.3, 5.0, 0.9, beta, r32), base_flux(0.3, 5.0, 0.9, beta, r48)) < 1e-9
    assert projected_area_identity(r32, 0.22, 0.22, 90) < 1e-13
    assert projected_area_identity(array_rule(0.3, 0.1, 60, 1.0), 0.3, 0.1, 60) < 1e-13


def test_oracle_bvp_converged():
    """The oracle's BVP error, by refinement: solve_bvp tolerance 1e-9 vs 1e-10 (flat wall and
    square array; measured ≤ 6e-13) and, for the nearly packed bed solved at 1e-8, 1e-7 vs 1e-8
    (measured 2e-9) — all far below RTOL."""
    for i, (coarse, fine), bound in ((1, (1e-9, 1e-10), 1e-11), (5, (1e-9, 1e-10), 1e-11), (3, (1e-7, 1e-8), 1e-8)):
        args = _oracle_args(ISOTROPIC_CASES[i][1])
        a = solve_isotropic(**args, tol=coarse).summary()
        b = solve_isotropic(**args, tol=fine).summary()
        assert max(_rel(a[k], b[k]) for k in SUMMARY_KEYS) < bound, ISOTROPIC_CASES[i][0]


def test_square_gap_is_granmodel_quadrature(solved):
    """The 1e-9 … 1e-8 square-array differences are granmodel's default collision-direction
    quadrature: refining it (n_edge 8 → 16, n_xi 6 → 12) brings granmodel to the oracle."""
    cfg, coarse, oracle = solved["square-theta70-phi30-driven-t-tau"]
    ref = oracle.summary()
    cfg = dict(cfg, solver={"quadrature": {"n_edge": 16, "n_xi": 12}})
    fine = solve(Problem.model_validate(cfg)).summary
    err_c = max(_rel(float(coarse.summary[k]), ref[k]) for k in SUMMARY_KEYS)
    err_f = max(_rel(float(fine[k]), ref[k]) for k in SUMMARY_KEYS)
    assert err_f < 1e-9 and err_f < 0.1 * err_c, (err_c, err_f)


def test_oracle_discriminates(solved):
    """The comparison has power: the oracle with an elastic wall (e_w = 1, no wall dissipation
    in (5.14)) misses granmodel's e_w = 0.9 bed by far more than RTOL."""
    cfg, sol, _ = solved["flat-E4"]
    args = _oracle_args(cfg)
    args["e_w"] = 1.0
    wrong = solve_isotropic(**args, tol=1e-8).summary()
    assert _rel(float(sol.summary["T_sqrt_base"]), wrong["T_sqrt_base"]) > 1e3 * RTOL


# ------------------------------------------------------------------------- (b) anisotropic floor
ANISOTROPIC_CASES = [
    # flat wall: every rate in closed form (k = n) — no quadrature on either side
    ("flat", _config("anisotropic", E=4.0, theta=30.0, phi=20.0, xi_nt=0.0, xi_ntau=45.0, e=0.85, e_w=0.8)),
    # square array, driven along t (slip, velocity gradient, K̂_13 ≠ 0); granmodel's quadrature
    # refined so that its rates are exact to round-off (default: ~6e-9 relative)
    ("square-driven", _config("anisotropic", theta=54.74, xi_nt=0.0, boundary=SQUARE,
                              solver={"quadrature": {"n_edge": 16, "n_xi": 12}})),
]
# The floor balance is one of the discrete equations granmodel solves (Newton tolerance 1e-10 on
# scaled residuals), so at the solution it holds to ~1e-10 relative to the flux scale, provided the
# rates are computed the same way; measured residuals are 5e-17 (flat) and 3e-15 (square; 6e-9 with
# granmodel's default quadrature, whose rates then differ from the converged ones by that much).
FLOOR_TOL = 1e-10


@pytest.fixture(scope="module")
def anisotropic_solved():
    return {name: (cfg, solve(Problem.model_validate(cfg))) for name, cfg in ANISOTROPIC_CASES}


def _floor_check(cfg, sol, **override):
    e = cfg["particles"]["restitution"]
    st = floor_state_from_profiles(sol.profiles, e)
    args = _oracle_args(cfg)
    args.update(override)
    st.update({k: override[k] for k in ("Khat", "du_dz") if k in override})
    assert abs(st["z"]) < 1e-14
    r = floor_rates(st["T"], st["Khat"], st["u"], st["du_dz"], args["beta"], args["e_w"], args["m_t"], args["rule"])
    half_q = 0.5 * st["q"]
    scale = float(np.abs(half_q).max())
    balance = float(np.abs(r["rhs"] - half_q).max()) / scale
    momentum = float(np.abs(r["M"][:2]).max()) / args["m_t"]
    return balance, momentum, r, st


@pytest.mark.parametrize("name", [c[0] for c in ANISOTROPIC_CASES])
def test_anisotropic_floor_balance_3_2(anisotropic_solved, name):
    """½ q_ij = ½(M_i v_j + M_j v_i) + F_ij − D_ij and M_t = M_τ = 0 at the floor."""
    cfg, sol = anisotropic_solved[name]
    assert sol.converged
    balance, momentum, r, st = _floor_check(cfg, sol)
    assert balance <= FLOOR_TOL, (balance, r["rhs"], 0.5 * st["q"])
    assert momentum <= FLOOR_TOL, r["M"]


def test_anisotropic_floor_balance_detects_wrong_physics(anisotropic_solved):
    """Each of these changes to the floor physics violates the balance far beyond FLOOR_TOL."""
    cfg, sol = anisotropic_solved["square-driven"]
    args = _oracle_args(cfg)
    rule = args["rule"]
    st = floor_state_from_profiles(sol.profiles, cfg["particles"]["restitution"])
    variants = {
        "no K̂ in M": {"Khat": np.zeros((3, 3))},
        "no velocity-gradient term": {"du_dz": np.zeros(3)},
        "printed + sign of the gradient term": {"rule": type(rule)(k=rule.k, W=rule.W, lever=-rule.lever)},
        "lever arm doubled": {"rule": type(rule)(k=rule.k, W=rule.W, lever=2.0 * rule.lever)},
        "elastic wall": {"e_w": 1.0},
        "B from the wrong phase": {"beta": vibration_beta(4.0, 54.74, 0.0, 90.0, 90.0)},
    }
    assert np.abs(st["du_dz"]).max() > 0.1  # the gradient term is really exercised
    for label, change in variants.items():
        balance, momentum, *_ = _floor_check(cfg, sol, **change)
        assert max(balance, momentum) > 1e4 * FLOOR_TOL, label
