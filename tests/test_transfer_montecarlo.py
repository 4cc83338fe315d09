"""Independent Monte Carlo check of the wall transfer rates M, F, D (thesis Section 3.2).

For one fixed collision direction k (a rule with the single node k and weight 1, and
nu_chi = 1) the code's rates are E[(g.k)_+ X] for X the change per collision, the
expectation being over the flow Maxwellian c = u + C, C ~ N(0, T I), and the boundary
Maxwellian (3.24) psi = U + Psi, Psi ~ N(0, B); g = psi - c, and the slip is v = U - u.

Collisions are sampled directly and the rule (3.16), c* = c + (1 + e_w)(g.k) k, is applied:

* (a) momentum:  E[(g.k)_+ (c* - c)]  must equal M  (exact at v = 0, to O(v^2) at v != 0);
* (b) balance:   E[(g.k)_+ 1/2 ((c*-u)(c*-u) - (c-u)(c-u))]  must equal
      1/2 (M v + v M) + F - D   (the wall balance (3.2)), and its trace M.v + tr F - tr D.

Exact Gaussian reference (Y = g.k ~ N(mu, s^2), mu = v.k, s^2 = k.(T I + B).k, a = mu/s,
phi/Phi the standard normal pdf/cdf; Stein's lemma E[Z h(Y)] = Cov(Z, Y) E[h'(Y)] for
jointly Gaussian Z, with Cov(Psi, Y) = B k, Cov(C, Y) = -T k, Cov(g, Y) = (T I + B) k):

    E[Y_+]   = mu Phi(a) + s phi(a)
    E[Y_+^2] = (mu^2 + s^2) Phi(a) + mu s phi(a)
    E[Y_+^3] = (mu^3 + 3 mu s^2) Phi(a) + (mu^2 s + 2 s^3) phi(a)
    M        = (1+e) E[Y_+^2] k                                                      (3.26)
    F        = (1+e) E[Y_+] ((k.B) k + k (k.B))                                      (3.27)
    D        = (1+e)/2 [ -(1+e) E[Y_+^3] kk + 2 E[Y_+] ((k.(TI+B)) k + k (k.(TI+B)))
                         + E[Y_+^2] (v k + k v) ]                                     (3.28)
    1/2 (Mv + vM) + F - D = (1+e) kk [ (1+e)/2 E[Y_+^3] - 2 T E[Y_+] ]   (all orders in v)

At mu = 0 these reduce to the code's (3.29), (3.33), (3.34).  The code's F and D are
the Phi = 0 truncation; the last line of (3.28), (1+e)/4 s^2 (v k + k v) + O(v^2), is first
order in v, as is the slip work 1/2 (Mv + vM) that the balance keeps.  The two cancel in
the exact balance, so with the truncated F, D the balance has an O(v) error:

    exact odd part:  (1+e) (v.k) [3 (1+e) s^2 / 4 - T] kk
    code odd part:   (1+e) s^2 / 4 (v k + k v)

``test_balance_with_slip_odd_part`` checks (b) at v != 0 against the code: a strict xfail for the
thesis's rates (``boundary.rates: thesis``, the stated approximation, granmodel's default) and a pass
for ``boundary.rates: exact`` (granmodel.boundaries.exact, docs/walls.md), which are the forms above;
``test_exact_*`` check the Monte Carlo against the exact forms above.
"""
from __future__ import annotations

from functools import lru_cache
from math import erf, exp, pi, sqrt

import numpy as np
import pytest

from granmodel.boundaries.exact import exact_transfer_rates
from granmodel.boundaries.transfer import transfer_rates
from granmodel.geometry.quadrature import CollisionRule

T = 1.3
E_W = 0.8
N_SAMPLES = 2_000_000
CHUNK = 500_000
NSIG = 5.0  # Monte Carlo standard errors allowed
ATOL = 1e-9  # absolute slack (components that vanish sample by sample)
U_FLOW = np.array([0.31, -0.17, 0.06])  # flow mean velocity u (only v = U - u matters)
V_SLIP = 0.02 * sqrt(T) * np.array([0.8, -0.5, 0.33]) / np.linalg.norm([0.8, -0.5, 0.33])


def _unit(x):
    x = np.asarray(x, float)
    return x / np.linalg.norm(x)


KS = {
    "n": np.array([0.0, 0.0, 1.0]),
    "oblique1": _unit([0.45, -0.30, 0.84]),
    "oblique2": _unit([-0.70, 0.50, 0.50]),
}


def _random_B():
    rng = np.random.default_rng(20240611)
    A = rng.standard_normal((3, 3))
    B = A @ A.T
    return 0.6 * T * B / np.trace(B)  # PSD, full off-diagonal terms, tr B = 0.6 T


BS = {"rand": _random_B(), "zero": np.zeros((3, 3))}


def _sqrt_psd(B):
    w, V = np.linalg.eigh(B)
    return V @ np.diag(np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _per_sample(C, Psi, k, v, e):
    """(g.k)_+ [m(c* - c), 1/2 ((c*-u)(c*-u) - (c-u)(c-u))] per sample, shape (n, 3 + 9)."""
    c = U_FLOW + C
    psi = (U_FLOW + v) + Psi
    g = psi - c
    y = g @ k
    hit = y > 0  # impending collisions; the others contribute zero
    out = np.zeros((len(y), 12))
    c, y = c[hit], y[hit]
    dc = (1.0 + e) * y[:, None] * k  # (3.16)
    c_star = c + dc
    Cs, C0 = c_star - U_FLOW, c - U_FLOW
    half_dCC = 0.5 * (Cs[:, :, None] * Cs[:, None, :] - C0[:, :, None] * C0[:, None, :])
    out[hit, :3] = y[:, None] * dc  # weight (g.k)_+ of the collision frequency (3.20)
    out[hit, 3:] = y[:, None] * half_dCC.reshape(-1, 9)
    return out


@lru_cache(maxsize=None)
def _mc(kname, bname, e, slip):
    """Means and standard errors of the per-sample rates at +v, -v and of the odd part.

    ``slip`` False: v = 0 only.  Common random numbers are used for +v and -v.
    Returns {key: (M_mean, M_se, S_mean, S_se, tr_mean, tr_se)} for keys "+", "-", "odd".
    """
    k, B = KS[kname], BS[bname]
    L = _sqrt_psd(B)
    seed = np.random.SeedSequence([7, list(KS).index(kname), list(BS).index(bname), int(1000 * e), int(slip)])
    keys = ("+", "-", "odd") if slip else ("+",)
    acc = {key: [np.zeros(13), np.zeros(13)] for key in keys}
    n_done = 0
    for child in seed.spawn(N_SAMPLES // CHUNK):
        rng = np.random.default_rng(child)
        C = sqrt(T) * rng.standard_normal((CHUNK, 3))
        Psi = rng.standard_normal((CHUNK, 3)) @ L.T
        Xp = _per_sample(C, Psi, k, V_SLIP if slip else np.zeros(3), e)
        vals = {"+": Xp}
        if slip:
            Xm = _per_sample(C, Psi, k, -V_SLIP, e)
            vals.update({"-": Xm, "odd": 0.5 * (Xp - Xm)})
        for key, X in vals.items():
            X = np.concatenate([X, X[:, [3, 7, 11]].sum(axis=1, keepdims=True)], axis=1)  # + trace
            acc[key][0] += X.sum(axis=0)
            acc[key][1] += (X * X).sum(axis=0)
        n_done += CHUNK
    out = {}
    for key, (s1, s2) in acc.items():
        mean = s1 / n_done
        se = np.sqrt(np.clip(s2 / n_done - mean**2, 0.0, None) / (n_done - 1))
        out[key] = (mean[:3], se[:3], mean[3:12].reshape(3, 3), se[3:12].reshape(3, 3), mean[12], se[12])
    return out


def _code(k, B, v, e, rates="thesis"):
    rule = CollisionRule(np.array([k]), np.array([1.0]))
    r = (transfer_rates if rates == "thesis" else exact_transfer_rates)(rule, 1.0, T, B, v, e)
    M = np.asarray(r.M, float).reshape(3)
    F = np.asarray(r.F, float)
    D = np.asarray(r.D, float)
    balance = 0.5 * (np.outer(M, v) + np.outer(v, M)) + F - D
    return M, F, D, balance


def _exact(k, B, v, e):
    """Closed-form Gaussian rates to all orders in v (see module docstring)."""
    s = sqrt(k @ (T * np.eye(3) + B) @ k)
    mu = v @ k
    a = mu / s
    pdf, cdf = exp(-0.5 * a * a) / sqrt(2 * pi), 0.5 * (1 + erf(a / sqrt(2)))
    ey1 = mu * cdf + s * pdf
    ey2 = (mu**2 + s**2) * cdf + mu * s * pdf
    ey3 = (mu**3 + 3 * mu * s**2) * cdf + (mu**2 * s + 2 * s**3) * pdf
    kk = np.outer(k, k)
    kB, kG = B @ k, (T * np.eye(3) + B) @ k
    M = (1 + e) * ey2 * k
    F = (1 + e) * ey1 * (np.outer(kB, k) + np.outer(k, kB))
    D = 0.5 * (1 + e) * (-(1 + e) * ey3 * kk + 2 * ey1 * (np.outer(kG, k) + np.outer(k, kG))
                         + ey2 * (np.outer(v, k) + np.outer(k, v)))
    balance = (1 + e) * kk * (0.5 * (1 + e) * ey3 - 2 * T * ey1)
    return M, F, D, balance


def _check(name, mc, se, ref, slack=0.0):
    """Assert |mc - ref| <= NSIG se + ATOL + slack componentwise; report deviations in se."""
    mc, se, ref = np.atleast_1d(mc), np.atleast_1d(se), np.atleast_1d(ref)
    dev = np.abs(mc - ref)
    tol = NSIG * se + ATOL + slack
    z = np.where(se > 0, dev / np.where(se > 0, se, 1.0), 0.0)
    assert np.all(dev <= tol), (
        f"{name}: max |MC - ref| = {dev.max():.3e} (tol {tol.flat[np.argmax(dev - tol)]:.3e}), "
        f"max z = {z.max():.1f}\nMC =\n{mc}\nref =\n{ref}\nse =\n{se}"
    )
    return z.max()


CASES_V0 = [(kn, "rand", E_W) for kn in KS] + [("n", "rand", 1.0), ("oblique1", "zero", E_W), ("n", "zero", 1.0)]


# ---------------------------------------------------------------------------------------
# (a) momentum
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kname,bname,e", CASES_V0)
def test_momentum_no_slip(kname, bname, e):
    k, B = KS[kname], BS[bname]
    M_mc, M_se, *_ = _mc(kname, bname, e, False)["+"]
    M_code = _code(k, B, np.zeros(3), e)[0]
    _check("M (v = 0)", M_mc, M_se, M_code)


@pytest.mark.parametrize("kname", list(KS))
def test_momentum_with_slip(kname):
    k, B, e, v = KS[kname], BS["rand"], E_W, V_SLIP
    res = _mc(kname, "rand", e, True)
    mu = v @ k
    s = sqrt(k @ (T * np.eye(3) + B) @ k)
    # exact E[Y_+^2] = s^2/2 + sqrt(2/pi) s mu + mu^2/2 + mu^3/(3 sqrt(2 pi) s) + O(mu^5)
    slack2 = (1 + e) * np.abs(k) * mu**2  # twice the O(v^2) term the code drops
    slack3 = (1 + e) * np.abs(k) * abs(mu) ** 3 / s
    for sign, key in ((1, "+"), (-1, "-")):
        M_mc, M_se, *_ = res[key]
        _check(f"M ({key}v)", M_mc, M_se, _code(k, B, sign * v, e)[0], slack2)
    # odd part in v (derivative), common random numbers: only O(v^3) left
    M_mc, M_se, *_ = res["odd"]
    M_odd = 0.5 * (_code(k, B, v, e)[0] - _code(k, B, -v, e)[0])
    _check("M odd part in v", M_mc, M_se, M_odd, slack3)


# ---------------------------------------------------------------------------------------
# (b) second-moment balance 1/2 (Mv + vM) + F - D and its trace
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kname,bname,e", CASES_V0)
def test_balance_no_slip(kname, bname, e):
    k, B = KS[kname], BS[bname]
    _, _, S_mc, S_se, tr_mc, tr_se = _mc(kname, bname, e, False)["+"]
    M, F, D, bal = _code(k, B, np.zeros(3), e)
    _check("1/2 Delta(CC) vs F - D (v = 0)", S_mc, S_se, bal)
    _check("trace (v = 0)", tr_mc, tr_se, np.trace(F) - np.trace(D))


@pytest.mark.parametrize("e", [E_W, 1.0])
def test_trace_dissipation_no_slip_rigid_wall(e):
    """v = 0, B = 0: tr = -(1+e)(1-e)/sqrt(2 pi) s^3; zero (energy conserved) for e = 1."""
    kname = "n"
    k, B = KS[kname], BS["zero"]
    _, _, _, _, tr_mc, tr_se = _mc(kname, "zero", e, False)["+"]
    s = sqrt(T)
    expected = -(1 + e) * (1 - e) / sqrt(2 * pi) * s**3
    M, F, D, _ = _code(k, B, np.zeros(3), e)
    assert np.trace(F) - np.trace(D) == pytest.approx(expected, rel=1e-12, abs=1e-14)
    _check("trace (v = 0, B = 0)", tr_mc, tr_se, expected)
    if e == 1.0:  # elastic reflection off a rigid wall: |C*| = |C| sample by sample
        assert abs(tr_mc) < 1e-12 and tr_se < 1e-12


THESIS_TRUNCATION = pytest.mark.xfail(strict=True, reason=(
    "the thesis truncates F, D at Phi = 0 ((3.29), (3.33), (3.34)) while the balance keeps the O(v) slip work; "
    "documented in docs/reconstructions.md"))


@pytest.mark.parametrize("rates", [pytest.param("thesis", marks=THESIS_TRUNCATION), "exact"])
@pytest.mark.parametrize("kname", list(KS))
def test_balance_with_slip_odd_part(kname, rates):
    """(b), derivative in v: odd part of the MC balance vs odd part of the code's balance."""
    k, B, e, v = KS[kname], BS["rand"], E_W, V_SLIP
    _, _, S_mc, S_se, tr_mc, tr_se = _mc(kname, "rand", e, True)["odd"]
    s = sqrt(k @ (T * np.eye(3) + B) @ k)
    slack3 = 4 * (1 + e) ** 2 * np.linalg.norm(v) ** 3 / s
    Mp, Fp, Dp, bp = _code(k, B, v, e, rates)
    Mm, Fm, Dm, bm = _code(k, B, -v, e, rates)
    tr_code = 0.5 * ((Mp @ v + np.trace(Fp - Dp)) - (Mm @ -v + np.trace(Fm - Dm)))
    errors = []
    for args in (("1/2 Delta(CC) odd part in v", S_mc, S_se, 0.5 * (bp - bm), slack3),
                 ("trace odd part in v", tr_mc, tr_se, tr_code, slack3)):
        try:
            _check(*args)
        except AssertionError as exc:
            errors.append(str(exc))
    assert not errors, "\n\n".join(errors)


# ---------------------------------------------------------------------------------------
# reference: the Monte Carlo against the exact Gaussian forms of (3.26)-(3.28)
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kname", list(KS))
def test_exact_forms_with_slip(kname):
    """The exact forms against the Monte Carlo (the reference), then the code's rates against them:
    M exact in its even part and to O(v^3) in its odd part, and the O(v) error of the balance is
    exactly the documented (1+e) s^2/4 (v k + k v) from the Phi = 0 truncation of F, D."""
    k, B, e, v = KS[kname], BS["rand"], E_W, V_SLIP
    res = _mc(kname, "rand", e, True)
    for sign, key in ((1, "+"), (-1, "-")):
        M_mc, M_se, S_mc, S_se, tr_mc, tr_se = res[key]
        M, F, D, bal = _exact(k, B, sign * v, e)
        _check(f"exact M ({key}v)", M_mc, M_se, M)
        _check(f"exact balance ({key}v)", S_mc, S_se, bal)
        _check(f"exact trace ({key}v)", tr_mc, tr_se, np.trace(bal))
    _, _, S_mc, S_se, _, _ = res["odd"]
    mu = v @ k
    s2 = k @ (T * np.eye(3) + B) @ k
    s = sqrt(s2)
    odd1 = (1 + e) * mu * (0.75 * (1 + e) * s2 - T) * np.outer(k, k)  # first order in v
    _check("exact balance odd part, O(v)", S_mc, S_se, odd1, (1 + e) ** 2 * abs(mu) ** 3 / s)
    # the code: E[Y_+^2] = s^2/2 + mu^2/2 (even part, exact) + sqrt(2/pi) s mu + mu^3/(3 sqrt(2 pi) s) + O(mu^5);
    # the code keeps s^2/2 + sqrt(2/pi) s mu, so exact - code = (1+e) k (mu^2/2 + mu^3/(3 sqrt(2 pi) s)) + O(mu^5)
    for sign in (1, -1):
        m = sign * mu
        M_code, _, _, bal_code = _code(k, B, sign * v, e)
        M_ex = _exact(k, B, sign * v, e)[0]
        dropped = (1 + e) * k * (0.5 * m**2 + m**3 / (3 * sqrt(2 * pi) * s))
        np.testing.assert_allclose(M_ex - M_code, dropped, rtol=0, atol=(1 + e) * abs(m) ** 5 / s**3 + 1e-14)
    code_odd = 0.5 * (_code(k, B, v, e)[3] - _code(k, B, -v, e)[3])
    np.testing.assert_allclose(code_odd, 0.25 * (1 + e) * s2 * (np.outer(v, k) + np.outer(k, v)),
                               rtol=1e-12, atol=1e-15)
    code_even = 0.5 * (_code(k, B, v, e)[3] + _code(k, B, -v, e)[3])
    np.testing.assert_allclose(code_even, _exact(k, B, np.zeros(3), e)[3], rtol=0,
                               atol=2 * (1 + e) ** 2 * mu**2 * s)  # the v = 0 balance, to O(v^2)


@pytest.mark.parametrize("kname", list(KS))
def test_exact_forms_reduce_to_code_at_zero_slip(kname):
    k, B = KS[kname], BS["rand"]
    for a, b in zip(_exact(k, B, np.zeros(3), E_W), _code(k, B, np.zeros(3), E_W)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("kname", list(KS))
def test_exact_rates_with_slip_no_slack(kname):
    """``rates: exact`` against the Monte Carlo at +v and -v with no slack: M and the full balance (3.2)
    (not only their odd parts), and against the closed forms above to round-off."""
    k, B, e, v = KS[kname], BS["rand"], E_W, V_SLIP
    res = _mc(kname, "rand", e, True)
    for sign, key in ((1, "+"), (-1, "-")):
        M_mc, M_se, S_mc, S_se, tr_mc, tr_se = res[key]
        M, F, D, bal = _code(k, B, sign * v, e, "exact")
        _check(f"exact-rate M ({key}v)", M_mc, M_se, M)
        _check(f"exact-rate balance ({key}v)", S_mc, S_se, bal)
        _check(f"exact-rate trace ({key}v)", tr_mc, tr_se, M @ (sign * v) + np.trace(F - D))
        for a, b in zip((M, F, D, bal), _exact(k, B, sign * v, e)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
