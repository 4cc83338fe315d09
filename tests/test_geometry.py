"""Independent checks of the bump-lattice geometry (``granmodel.geometry``).

The package builds the accessible area of a bump from the Voronoi cell of the
bump lattice instead of the printed construction of thesis Sections 3.1 and 3.3.
These tests check that construction against brute-force nearest-neighbour
geometry and Monte Carlo, check the collision quadrature, and re-implement the
printed formulas (3.12)-(3.15), (3.39)-(3.47), (3.51)-(3.58) and (3.60) so that
they can be compared with the Voronoi cell.  Findings are summarised in
``docs/geometry-check.md``.

Lengths are in bump diameters d, r = sigma/d and R = (1 + r)/2.

The Hypothesis properties (``FAST``) are randomised: each session draws new cases with a seed
printed in the pytest header ("hypothesis seed N") and again after a failure.  Replay a session
with ``pytest tests/test_geometry.py --hypothesis-seed=N``; a failing case is also stored in the
Hypothesis example database (``.hypothesis/``) and tried first on the next run.  The number of
cases follows the Hypothesis profile (tests/conftest.py: 20 by default, 300 with ``deep``); the
``@example`` cases always run.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from scipy.optimize import fsolve

from granmodel.boundaries.builtin import reach
from granmodel.geometry.lattice import BumpLattice, gauss_reduce, no_touch_radius, ridge_geometry
from granmodel.geometry.quadrature import flat_rule, lattice_rule, ridge_rule
from tests.conftest import unit_settings

FAST = unit_settings()  # the profile's budget; random, seed recorded (module docstring)

angles_deg = st.floats(2.0, 90.0)
spacings = st.floats(-0.9, 1.0)


def lattice(dt: float, da: float, alpha_deg: float) -> BumpLattice:
    return BumpLattice.from_spacings(dt, da, math.radians(alpha_deg))


def no_touch(lat: BumpLattice, r: float) -> bool:
    return lat.voronoi_cell().vertex_radius < no_touch_radius(r)


# --------------------------------------------------------------------------------------
# brute-force nearest-neighbour geometry (uses only the raw a, b)
# --------------------------------------------------------------------------------------


def lattice_points_within(a: np.ndarray, b: np.ndarray, radius: float, min_window: int = 6) -> np.ndarray:
    """All lattice points p = i a + j b != 0 with |p| < radius.

    i = (p x b)/(a x b) and j = (a x p)/(a x b), so |p| < radius implies
    |i| < radius |b| / |a x b| and |j| < radius |a| / |a x b|.  The window is at
    least |i|, |j| <= min_window and otherwise as wide as that bound requires
    (a fixed |i|, |j| <= 6 is not enough for very skew arrays, see
    ``test_fixed_window_of_six_misses_neighbours_of_skew_arrays``).
    """
    cross = abs(a[0] * b[1] - a[1] * b[0])
    ni = max(min_window, math.ceil(radius * np.linalg.norm(b) / cross) + 1)
    nj = max(min_window, math.ceil(radius * np.linalg.norm(a) / cross) + 1)
    i, j = np.meshgrid(np.arange(-ni, ni + 1), np.arange(-nj, nj + 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    pts = i[:, None] * a[None, :] + j[:, None] * b[None, :]
    keep = ((i != 0) | (j != 0)) & (np.hypot(*pts.T) < radius)
    return pts[keep]


def origin_is_nearest(x: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """True where the origin is (one of) the nearest lattice points to x (shape (..., 2))."""
    d0 = np.sum(x**2, axis=-1)
    dp = np.sum((x[..., None, :] - pts) ** 2, axis=-1)
    return d0 <= dp.min(axis=-1)


def brute_force_l(a: np.ndarray, b: np.ndarray, eta: np.ndarray, n_bisect: int = 60,
                  min_window: int = 6) -> np.ndarray:
    """l(eta) by bisection along the ray for the last point whose nearest lattice point is 0.

    Every point is within (|a| + |b|)/2 of a lattice point (round both coordinates
    in the basis a, b), so l(eta) <= hi; a lattice point p can only beat the origin
    at t e if |p| < 2 t <= 2 hi.
    """
    hi0 = 0.5 * (np.linalg.norm(a) + np.linalg.norm(b)) + 1e-9
    pts = lattice_points_within(a, b, 2.0 * hi0, min_window)
    e = np.stack([np.cos(eta), np.sin(eta)], axis=-1)
    lo, hi = np.zeros_like(eta), np.full_like(eta, hi0)
    for _ in range(n_bisect):
        mid = 0.5 * (lo + hi)
        inside = origin_is_nearest(mid[:, None] * e, pts)
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return lo


# --------------------------------------------------------------------------------------
# 1. cell area
# --------------------------------------------------------------------------------------


@FAST
@example(2.0, -0.9, 1.0)
@example(90.0, 0.22, 0.22)
@given(angles_deg, spacings, spacings)
def test_voronoi_area_equals_unit_cell_area(alpha_deg, dt, da):
    lat = lattice(dt, da, alpha_deg)
    cell = lat.voronoi_cell()
    assert len(cell.vertices) in (4, 6)
    assert cell.area > 0  # counter-clockwise
    assert cell.area == pytest.approx(lat.cell_area, rel=1e-9)


# --------------------------------------------------------------------------------------
# 2. l(eta) against brute force
# --------------------------------------------------------------------------------------


@FAST
@example(2.0, -0.9, 1.0, 0.3)
@example(2.0, -0.5, -0.2, 0.0)
@example(90.0, 0.22, 0.22, 0.0)
@given(angles_deg, spacings, spacings, st.floats(0.0, 2 * math.pi))
def test_distance_to_boundary_matches_brute_force(alpha_deg, dt, da, eta0):
    lat = lattice(dt, da, alpha_deg)
    eta = eta0 + np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
    expected = brute_force_l(lat.a, lat.b, eta)
    got = lat.voronoi_cell().distance_to_boundary(eta)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_fixed_window_of_six_misses_neighbours_of_skew_arrays():
    """|i|, |j| <= 6 in the raw basis is not a sufficient brute-force window.

    For alpha = 2 deg, Delta_t = -0.9, Delta_alpha = 1 the shortest vector is
    b - 20 a, so along tau a window of 6 finds l = 14.05 instead of 0.0349; the
    window derived from |p| < 2 l_max agrees with the Voronoi cell.
    """
    lat = lattice(-0.9, 1.0, 2.0)
    u, _ = gauss_reduce(lat.a, lat.b)
    assert min(np.linalg.norm(u - (lat.b - 20 * lat.a)), np.linalg.norm(u + (lat.b - 20 * lat.a))) < 1e-14
    eta = np.array([np.pi / 2])
    voronoi = lat.voronoi_cell().distance_to_boundary(eta)[0]
    pts6 = np.array([i * lat.a + j * lat.b for i in range(-6, 7) for j in range(-6, 7) if (i, j) != (0, 0)])
    proj = pts6[:, 1]  # e = tau
    l6 = np.min(0.5 * np.sum(pts6[proj > 0] ** 2, axis=1) / proj[proj > 0])
    assert voronoi == pytest.approx(0.0349101, abs=1e-7)  # bisector of b - 20 a
    assert l6 == pytest.approx(14.0508, abs=1e-4)          # window of six: bisector of b - 6 a
    assert brute_force_l(lat.a, lat.b, eta)[0] == pytest.approx(voronoi, rel=1e-12)


# --------------------------------------------------------------------------------------
# 3. Monte Carlo moments, normal flux and centrosymmetry
# --------------------------------------------------------------------------------------

MC_CASES = [
    # (Delta_t, Delta_alpha, alpha_deg, r)
    (0.22, 0.22, 90.0, 1.0),   # square, close to the no-touch limit
    (0.0, 0.0, 60.0, 1.0),     # hexagonal close packing
    (0.5, 0.2, 60.0, 1.0),     # oblique, shorter side along alpha
    (0.3, -0.2, 35.0, 0.5),    # oblique, small flow particles
    (0.5, 0.6, 8.0, 2.0),      # very skew raw basis
    (0.1, 0.4, 90.0, 1.5),     # rectangular
]


def _monte_carlo_moments(lat: BumpLattice, r: float, n_samples: int, seed: int):
    """Means and standard errors of (R^2/A) 2 pi 1[accessible] k_i..k_j for orders 1, 2, 3."""
    radius = 0.5 * (1.0 + r)
    rng = np.random.default_rng(seed)
    cos_xi = rng.random(n_samples)  # uniform on the upper hemisphere
    eta = 2 * np.pi * rng.random(n_samples)
    sin_xi = np.sqrt(1.0 - cos_xi**2)
    k = np.stack([sin_xi * np.cos(eta), sin_xi * np.sin(eta), cos_xi], axis=-1)
    x = radius * k[:, :2]
    pts = lattice_points_within(lat.a, lat.b, 2.0 * radius)  # |p| >= 2|x| cannot be nearer
    inside = np.concatenate([origin_is_nearest(x[s:s + 50_000], pts) for s in range(0, n_samples, 50_000)])
    scale = radius**2 / lat.cell_area * 2 * np.pi
    out = {}
    for order in (1, 2, 3):
        mean = np.zeros((3,) * order)
        se = np.zeros((3,) * order)
        for idx in itertools.product(range(3), repeat=order):
            f = inside * np.prod(k[:, list(idx)], axis=1)
            mean[idx] = scale * f.mean()
            se[idx] = scale * f.std(ddof=1) / math.sqrt(n_samples)
        out[order] = (mean, se)
    return out


@pytest.mark.parametrize("dt, da, alpha_deg, r", MC_CASES)
def test_moments_match_monte_carlo(dt, da, alpha_deg, r):
    lat = lattice(dt, da, alpha_deg)
    assert no_touch(lat, r)
    rule = lattice_rule(lat, r)
    mc = _monte_carlo_moments(lat, r, n_samples=400_000, seed=20240613)
    for order, (mean, se) in mc.items():
        diff = np.abs(rule.moment(order) - mean)
        assert np.all(diff < 5 * se + 1e-12), (order, diff / np.maximum(se, 1e-300))
    # the MC is sensitive: its relative standard error on I_nnn is below 1 %
    mean3, se3 = mc[3]
    assert se3[2, 2, 2] < 1e-2 * mean3[2, 2, 2]


def _odd_tangential(idx) -> bool:
    return sum(1 for i in idx if i < 2) % 2 == 1


def _assert_centrosymmetric_and_unit_flux(rule, tol=1e-12):
    m1 = rule.moment(1)
    assert abs(m1[2] - 1.0) < tol
    assert np.all(np.abs(m1[:2]) < tol)
    for order in (2, 3):
        m = rule.moment(order)
        for idx in itertools.product(range(3), repeat=order):
            if _odd_tangential(idx):
                assert abs(m[idx]) < tol, (order, idx, m[idx])
    # components with an even number of tangential indices do not all vanish
    assert rule.moment(3)[2, 2, 2] > 0 and rule.moment(2)[2, 2] > 0


@FAST
@given(angles_deg, spacings, spacings, st.floats(1.0, 3.0))
def test_lattice_rule_unit_normal_flux_and_centrosymmetry(alpha_deg, dt, da, r):
    lat = lattice(dt, da, alpha_deg)
    assume(no_touch(lat, r))
    rule = lattice_rule(lat, r)
    _assert_centrosymmetric_and_unit_flux(rule)
    assert rule.moment(3)[0, 0, 2] > 0 and rule.moment(3)[1, 1, 2] > 0


@FAST
@given(angles_deg, spacings, spacings, st.floats(0.05, 1.0))
def test_unit_normal_flux_for_small_flow_particles_with_more_xi_nodes(alpha_deg, dt, da, r):
    """For r < 1 near the no-touch limit theta -> 90 deg and n_xi = 6 leaves ~3e-11 in sum W k_n."""
    lat = lattice(dt, da, alpha_deg)
    assume(no_touch(lat, r))
    _assert_centrosymmetric_and_unit_flux(lattice_rule(lat, r, n_edge=8, n_xi=12))
    # with the default rule the normal flux is still 1 to better than 1e-10
    assert abs(lattice_rule(lat, r).moment(1)[2] - 1.0) < 1e-10


@FAST
@given(st.floats(0.0, 2 * math.pi), st.floats(0.05, 1.0), st.floats(0.05, 3.0))
def test_ridge_and_flat_rules_unit_normal_flux(phi, frac, r):
    spacing = frac * (1.0 + r)  # spacing / 2R = frac <= 1
    rule = ridge_rule(np.array([np.cos(phi), np.sin(phi)]), spacing, r)
    _assert_centrosymmetric_and_unit_flux(rule)
    flat = flat_rule()
    np.testing.assert_array_equal(flat.moment(1), [0.0, 0.0, 1.0])
    assert flat.moment(3)[2, 2, 2] == 1.0


# --------------------------------------------------------------------------------------
# 4. quadrature convergence
# --------------------------------------------------------------------------------------


def _s_cubed(rule, temperature, beta):
    kbk = np.einsum("qi,ij,qj->q", rule.directions, beta, rule.directions)
    return rule.integrate((temperature + kbk) ** 1.5)


psd_factors = st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9)


def _unit_psd(g):
    """β = g gᵀ scaled to largest eigenvalue 1 (draws with a vanishing β are rejected)."""
    gm = np.array(g).reshape(3, 3)
    beta = gm @ gm.T
    lam = np.linalg.eigvalsh(beta).max()
    assume(lam > 1e-6)
    return beta / lam


@FAST
@given(angles_deg, spacings, spacings, st.floats(1.0, 3.0), psd_factors, st.floats(1.0, 5.0))
def test_default_rule_converged(alpha_deg, dt, da, r, g, t_over_beta):
    """Default (8, 6) rule vs (24, 16): 1e-8 relative for r >= 1 and T >= max eig(beta)."""
    lat = lattice(dt, da, alpha_deg)
    assume(no_touch(lat, r))
    beta = _unit_psd(g)
    temperature = t_over_beta
    coarse, fine = lattice_rule(lat, r, n_edge=8, n_xi=6), lattice_rule(lat, r, n_edge=24, n_xi=16)
    m3c, m3f = coarse.moment(3), fine.moment(3)
    assert np.max(np.abs(m3c - m3f)) <= 1e-8 * np.max(np.abs(m3f))
    sc, sf = _s_cubed(coarse, temperature, beta), _s_cubed(fine, temperature, beta)
    assert abs(sc - sf) <= 1e-8 * abs(sf)


@FAST
@given(angles_deg, spacings, spacings, st.floats(0.5, 3.0), psd_factors, st.floats(0.01, 1.0))
def test_default_rule_accuracy_in_hard_regimes(alpha_deg, dt, da, r, g, t_over_beta):
    """Smaller particles (theta near 90 deg) and T << |beta| converge more slowly.

    Measured worst cases: moment(3) 5e-9 at r = 0.5; sum W s^3 1e-5 at r = 0.5,
    T = 0.01 max eig(beta).  The (24, 16) reference is itself converged to 1e-11 here.
    """
    lat = lattice(dt, da, alpha_deg)
    assume(no_touch(lat, r))
    beta = _unit_psd(g)
    coarse, fine = lattice_rule(lat, r, 8, 6), lattice_rule(lat, r, 24, 16)
    finer = lattice_rule(lat, r, 40, 24)
    m3f = fine.moment(3)
    assert np.max(np.abs(coarse.moment(3) - m3f)) <= 2e-8 * np.max(np.abs(m3f))
    sc, sf, sff = (_s_cubed(q, t_over_beta, beta) for q in (coarse, fine, finer))
    assert abs(sc - sf) <= 1e-4 * abs(sf)
    assert abs(sf - sff) <= 1e-11 * abs(sff)


# --------------------------------------------------------------------------------------
# 5. ridge limit
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha_deg", [90.0, 60.0])
def test_lattice_rule_tends_to_ridge_rule(alpha_deg):
    r = 1.0
    alpha = math.radians(alpha_deg)
    direction, spacing = ridge_geometry(0.22, -1.0, alpha)
    np.testing.assert_allclose(direction, [math.cos(alpha), math.sin(alpha)])
    assert spacing == pytest.approx(1.22 * math.sin(alpha))
    ridge = ridge_rule(direction, spacing, r)
    errors = {2: [], 3: []}
    for eps in (1e-2, 1e-3, 1e-4):
        lat = BumpLattice.from_spacings(0.22, -1.0 + eps, alpha)
        rule = lattice_rule(lat, r)
        for order in (2, 3):
            ref = ridge.moment(order)
            errors[order].append(np.max(np.abs(rule.moment(order) - ref)) / np.max(np.abs(ref)))
    for order, err in errors.items():
        assert err[0] > err[1] > err[2], (order, err)
        assert err[2] < 1e-6, (order, err)  # O(eps^2): ~1e-5, 1e-7, 1e-8


# --------------------------------------------------------------------------------------
# 6. the printed thesis construction
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Transformed:
    beta: float
    dmin: float
    dmax: float
    n: float       # integer part of (3.12)
    lam: float     # fractional part lambda of (3.12)
    delta: float   # (3.14)
    small: float   # min(Delta_t, Delta_alpha)
    h: float       # (1 + max) sin(alpha): row spacing perpendicular to the short vector


def thesis_transform(alpha, dt, da, corrected=True, literal_312=False) -> Transformed:
    """(3.12)-(3.15).  ``corrected`` uses lambda (1 + min) in (3.13)/(3.14).

    (3.12) is read as [1 + max] cos(alpha) / (1 + min), the projection of the
    long vector on the short one in units of the short one; ``literal_312``
    uses the OCR text 1 + max cos(alpha) instead.
    """
    big, small = max(dt, da), min(dt, da)
    top = 1.0 + big * math.cos(alpha) if literal_312 else (1.0 + big) * math.cos(alpha)
    q = top / (1.0 + small)                                  # (3.12)
    n = math.floor(q)
    lam = q - n
    h = (1.0 + big) * math.sin(alpha)
    lam_len = lam * (1.0 + small) if corrected else lam
    beta = math.atan2(h, lam_len)                            # (3.13)
    delta = math.hypot(h, lam_len) - 1.0                     # (3.14)
    return Transformed(beta, min(small, delta), max(small, delta), n, lam, delta, small, h)  # (3.15)


def satisfies_35(tr: Transformed, slack=1e-12) -> bool:
    """(3.5): cos(beta) <= (1 + dmin)/(1 + dmax), i.e. the triangle A B C is not obtuse at B."""
    return math.cos(tr.beta) <= (1.0 + tr.dmin) / (1.0 + tr.dmax) + slack


@dataclass(frozen=True)
class ThesisLengths:
    y1: float
    y2: float
    y5: float
    y6: float
    e: float        # d + s_OG4, (3.43)
    zeta: float     # (3.44)
    area: float     # A* (3.47)
    lmax: float     # [l]_max (3.60)
    residual: float


def thesis_lengths(beta, dmin, dmax) -> ThesisLengths:
    """y1, y2 from (3.39)-(3.40), y5, y6 from (3.41)-(3.44), A (3.47), [l]_max (3.60).

    (3.40) and (3.42) are used multiplied by cos(beta), cos(zeta) so that the
    rectangular case beta = 90 deg is regular; the quadratic pairs are solved with
    fsolve from phi = beta/2 (zeta/2), i.e. a vertex on the bisector of the angle.
    """
    m1, big1 = 1.0 + dmin, 1.0 + dmax
    e1 = math.sqrt(m1**2 + big1**2 - 2 * m1 * big1 * math.cos(beta))          # (3.43)
    zeta = math.asin(min(1.0, big1 * math.sin(beta) / e1))                    # (3.44)
    cb, sb, cz, sz = math.cos(beta), math.sin(beta), math.cos(zeta), math.sin(zeta)

    def f12(y):
        y1, y2 = y
        return [4 * y1**2 - 4 * y2**2 - (big1**2 - m1**2),                      # (3.39)
                2 * big1 * y1 * cb + 2 * m1 * y2 * cb + 4 * sb * y1 * y2 - m1 * big1 * sb]  # (3.40)

    def f56(y):
        y5, y6 = y
        return [4 * y5**2 - 4 * y6**2 - (m1**2 - e1**2),                        # (3.41)
                2 * e1 * y6 * cz + 2 * m1 * y5 * cz + 4 * sz * y5 * y6 - m1 * e1 * sz]    # (3.42)

    t = math.tan(beta / 2)
    (y1, y2), info12, *_ = fsolve(f12, [0.5 * m1 * t, 0.5 * big1 * t], full_output=True, xtol=1e-13)
    t = math.tan(zeta / 2)
    (y5, y6), info56, *_ = fsolve(f56, [0.5 * e1 * t, 0.5 * m1 * t], full_output=True, xtol=1e-13)
    residual = float(max(np.max(np.abs(info12["fvec"])), np.max(np.abs(info56["fvec"]))))
    area = y1 * m1 + y2 * big1 + y5 * e1                                      # (3.47)
    lmax = 0.5 * math.sqrt(m1**2 + 4 * y1**2)                                 # (3.60)
    return ThesisLengths(y1, y2, y5, y6, e1, zeta, area, lmax, residual)


def thesis_l_s(eta_s, beta, dmin, dmax, y: ThesisLengths):
    """Piecewise l(eta_s) of (3.51)-(3.55) with the angles (3.48)-(3.50)."""
    m1, big1 = 1.0 + dmin, 1.0 + dmax
    phi1 = math.atan(2 * y.y1 / m1)                                           # (3.48)
    phi3 = math.atan(2 * y.y2 / big1)                                         # (3.49), y3 = y2
    phi4 = math.atan(2 * y.y5 / y.e)                                          # (3.50), y4 = y5
    phi6 = phi1
    e = np.mod(eta_s, np.pi)                                                  # (3.55)
    return np.select(
        [e <= phi1, e <= beta + phi3, e <= np.pi - phi6],
        [0.5 * m1 / np.cos(e),                                                # (3.51)
         0.5 * big1 / np.cos(e - beta),                                       # (3.52)
         0.5 * y.e / np.cos(e - beta - phi3 - phi4)],                         # (3.53)
        -0.5 * m1 / np.cos(e))                                                # (3.54)


def orientation_case(tr: Transformed, dt, da) -> str:
    if tr.small < tr.delta:
        return "3.56" if dt <= da else "3.57"
    return "3.58-t" if dt <= da else "3.58-alpha"


def thesis_l(eta, alpha, dt, da, printed_orientation: bool):
    """l(eta) from the corrected transform, the printed lengths and (3.56)-(3.58) (printed or corrected)."""
    tr = thesis_transform(alpha, dt, da, corrected=True)
    y = thesis_lengths(tr.beta, tr.dmin, tr.dmax)
    case = orientation_case(tr, dt, da)
    if printed_orientation:
        eta_s = {"3.56": eta, "3.57": eta - alpha, "3.58-t": eta - tr.beta, "3.58-alpha": eta - tr.beta}[case]
    else:  # eta_s measured counter-clockwise from s towards C
        eta_s = {"3.56": eta, "3.57": alpha - eta, "3.58-t": tr.beta - eta,
                 "3.58-alpha": eta - (alpha - tr.beta)}[case]
    return thesis_l_s(eta_s, tr.beta, tr.dmin, tr.dmax, y), case, tr


def relevant_lengths(lat: BumpLattice):
    """Lengths of the three Voronoi-relevant vectors u, v, u -/+ v from the reduced basis."""
    u, v = gauss_reduce(lat.a, lat.b)
    w = min(np.linalg.norm(u + v), np.linalg.norm(u - v))
    return float(np.linalg.norm(u)), float(np.linalg.norm(v)), float(w)


def _short_long_vectors(lat: BumpLattice, dt, da):
    return (lat.a, lat.b) if dt <= da else (lat.b, lat.a)


@FAST
@example(60.0, 0.2, 0.5)
@example(30.0, 0.2, 0.8)
@example(30.0, 0.8, 0.2)
@given(angles_deg, spacings, spacings)
def test_transform_step_corrected_vs_printed(alpha_deg, dt, da):
    """(3.13)/(3.14) corrected give the lattice vector b - n s; the printed ones are off by (1 + min)."""
    alpha = math.radians(alpha_deg)
    lat = lattice(dt, da, alpha_deg)
    s_vec, long_vec = _short_long_vectors(lat, dt, da)
    corr = thesis_transform(alpha, dt, da, corrected=True)
    printed = thesis_transform(alpha, dt, da, corrected=False)
    shifted = long_vec - corr.n * s_vec
    assert np.linalg.norm(shifted) == pytest.approx(1.0 + corr.delta, rel=1e-10)
    cos_beta = shifted @ s_vec / (np.linalg.norm(shifted) * np.linalg.norm(s_vec))
    assert math.cos(corr.beta) == pytest.approx(cos_beta, abs=1e-10)
    assert corr.beta <= math.pi / 2 + 1e-15
    # the printed discrepancy, exactly
    m1 = 1.0 + corr.small
    assert (1 + printed.delta) ** 2 - (1 + corr.delta) ** 2 == pytest.approx(corr.lam**2 * (1 - m1**2), abs=1e-12)
    if corr.lam > 1e-9:
        assert math.tan(printed.beta) == pytest.approx(m1 * math.tan(corr.beta), rel=1e-9)
    if corr.lam > 1e-3 and abs(corr.small) > 1e-3:
        assert abs(printed.delta - corr.delta) > 1e-9


def test_printed_transform_worked_example():
    """alpha = 60 deg, Delta_t = 0.2, Delta_alpha = 0.5: (3.12) gives n = 0, so the array needs no change,
    but the printed (3.13)/(3.14) still alter beta and delta (the area is unchanged)."""
    alpha, dt, da = math.radians(60.0), 0.2, 0.5
    lat = lattice(dt, da, 60.0)
    cell = lat.voronoi_cell()
    corr = thesis_transform(alpha, dt, da, corrected=True)
    printed = thesis_transform(alpha, dt, da, corrected=False)
    assert corr.n == 0 and corr.lam == pytest.approx(0.625)
    assert math.degrees(corr.beta) == pytest.approx(60.0) and corr.delta == pytest.approx(0.5)
    assert math.degrees(printed.beta) == pytest.approx(64.3066, abs=1e-4)
    assert printed.delta == pytest.approx(0.441570, abs=1e-6)
    yc = thesis_lengths(corr.beta, corr.dmin, corr.dmax)
    yp = thesis_lengths(printed.beta, printed.dmin, printed.dmax)
    assert yc.area == pytest.approx(cell.area, rel=1e-12) and yp.area == pytest.approx(cell.area, rel=1e-12)
    assert cell.area == pytest.approx(1.2 * 1.5 * math.sin(alpha))  # 1.558846
    assert yc.lmax == pytest.approx(cell.vertex_radius, rel=1e-12)
    assert cell.vertex_radius == pytest.approx(math.sqrt(0.63))     # 0.793725
    assert yp.lmax == pytest.approx(0.788239, abs=1e-6)              # printed: 0.7 % short


def test_literal_reading_of_312_fails_for_square_array():
    """Read literally, (3.12) 1 + max cos(alpha) gives lambda = 1/1.22 for the square array Delta = 0.22,
    and (3.13) then turns the square into beta = 56.1 deg (50.7 deg with the corrected (3.13));
    the bracketed reading [1 + max] cos(alpha) gives n = lambda = 0 and beta = 90 deg."""
    alpha = math.radians(90.0)
    literal = thesis_transform(alpha, 0.22, 0.22, corrected=True, literal_312=True)
    bracket = thesis_transform(alpha, 0.22, 0.22, corrected=True)
    assert literal.lam == pytest.approx(1 / 1.22)
    assert math.degrees(literal.beta) == pytest.approx(math.degrees(math.atan2(1.22, 1.0)), rel=1e-12)  # 50.66
    assert math.degrees(bracket.beta) == pytest.approx(90.0)
    y = thesis_transform(alpha, 0.22, 0.22, corrected=False, literal_312=True)
    assert math.degrees(y.beta) == pytest.approx(56.1, abs=0.1)
    # granmodel's square cell: side 1.22, vertices at 1.22/sqrt(2); the no-touch reach (3.60) is that radius
    lat = lattice(0.22, 0.22, 90.0)
    cell = lat.voronoi_cell()
    assert cell.area == pytest.approx(1.22**2, rel=1e-12)
    assert cell.vertex_radius == pytest.approx(1.22 / math.sqrt(2.0), rel=1e-12)
    assert reach(0.22, 0.22, 90.0) == pytest.approx(cell.vertex_radius, rel=1e-12)
    np.testing.assert_allclose(relevant_lengths(lat), [1.22, 1.22, 1.22 * math.sqrt(2.0)], rtol=1e-12)
    _assert_thesis_matches_voronoi(bracket, lat)  # the bracketed reading gives granmodel's cell
    # the literal reading keeps the row spacing (same area) but describes another lattice: its Voronoi
    # vectors are not the square's and its [l]_max falls 7 % short of granmodel's reach
    ylit = thesis_lengths(literal.beta, literal.dmin, literal.dmax)
    assert ylit.area == pytest.approx(cell.area, rel=1e-9)
    assert ylit.lmax < 0.95 * cell.vertex_radius
    assert abs(ylit.e - relevant_lengths(lat)[2]) > 0.4


def _assert_thesis_matches_voronoi(tr: Transformed, lat: BumpLattice):
    cell = lat.voronoi_cell()
    y = thesis_lengths(tr.beta, tr.dmin, tr.dmax)
    assert y.residual < 1e-10
    assert min(y.y1, y.y2, y.y5, y.y6) > -1e-12
    assert y.y6 == pytest.approx(y.y1, abs=1e-9)  # (3.48) phi1 = phi6
    assert y.area == pytest.approx(cell.area, rel=1e-9)
    assert y.lmax == pytest.approx(cell.vertex_radius, rel=1e-9)
    # all six vertices lie on the circumcircle of A, B, C: [l]_max = |B| |C| |E| / (2 A)
    assert y.lmax == pytest.approx((1 + tr.dmin) * (1 + tr.dmax) * y.e / (2 * y.area), rel=1e-9)
    # B, C and E = C - B are the Voronoi-relevant vectors
    thesis_set = sorted([1.0 + tr.dmin, 1.0 + tr.dmax, y.e])
    np.testing.assert_allclose(thesis_set, sorted(relevant_lengths(lat)), rtol=1e-9)
    return y


@FAST
@example(90.0, 0.22, 0.22)  # (3.6), rectangular
@example(75.0, 0.3, 0.1)  # (3.6)
@example(60.0, 0.2, 0.5)  # (3.8)
@example(50.0, 0.0, 0.0)  # (3.9)
@example(2.0, -0.9, 1.0)  # (3.9), 19 rows shifted
@given(angles_deg, spacings, spacings)
def test_corrected_thesis_geometry_matches_voronoi(alpha_deg, dt, da):
    alpha = math.radians(alpha_deg)
    tr = thesis_transform(alpha, dt, da, corrected=True)
    if alpha_deg >= 45.0:
        assert satisfies_35(tr)  # the single step always suffices for alpha >= 45 deg
    assume(satisfies_35(tr))
    lat = lattice(dt, da, alpha_deg)
    y = _assert_thesis_matches_voronoi(tr, lat)
    # delta_min, delta_max against the reduced (shortest) basis: (3.6)-(3.9)
    u_len, v_len, _ = relevant_lengths(lat)
    m1, big1, cb = 1.0 + tr.dmin, 1.0 + tr.dmax, math.cos(tr.beta)
    if cb <= m1 / (2 * big1):              # (3.6): B and C are the nearest neighbours
        expected = (m1, big1)
    elif cb <= big1 / (2 * m1):            # (3.8): B and E
        expected = (m1, y.e)
    else:                                  # (3.9): E nearer than B
        expected = (y.e, m1)
    np.testing.assert_allclose([u_len, v_len], expected, rtol=1e-9)


def iterated_transform(alpha, dt, da, max_steps=60) -> Transformed:
    """Repeat the corrected step on (beta, delta_min, delta_max) until (3.5) holds (Lagrange-Gauss)."""
    tr = thesis_transform(alpha, dt, da, corrected=True)
    for _ in range(max_steps):
        if satisfies_35(tr):
            return tr
        tr = thesis_transform(tr.beta, tr.dmin, tr.dmax, corrected=True)
    raise AssertionError("transform did not terminate")


@FAST
@example(10.0, 0.0, 0.5)  # one extra step
@example(2.0, -0.5, -0.2)  # three extra steps
@given(angles_deg, spacings, spacings)
def test_iterated_corrected_transform_matches_voronoi(alpha_deg, dt, da):
    tr = iterated_transform(math.radians(alpha_deg), dt, da)
    _assert_thesis_matches_voronoi(tr, lattice(dt, da, alpha_deg))


def test_single_step_transform_fails_for_skew_array():
    """alpha = 10 deg, Delta_t = 0, Delta_alpha = 0.5 (admissible: no touch for sigma = d).

    min = 0, so printed and corrected (3.13)/(3.14) coincide; the single step gives
    B at 0.544 d and C = the t row at d, beta = 28.6 deg, which violates (3.5):
    the printed hexagon uses the non-relevant C, y2 < 0 and A, [l]_max are wrong.
    """
    alpha, dt, da = math.radians(10.0), 0.0, 0.5
    lat = lattice(dt, da, 10.0)
    cell = lat.voronoi_cell()
    assert no_touch(lat, 1.0)
    for corrected in (True, False):
        tr = thesis_transform(alpha, dt, da, corrected=corrected)
        assert tr.n == 1 and tr.dmax == 0.0
        assert tr.dmin == pytest.approx(-0.456330, abs=1e-6)
        assert math.degrees(tr.beta) == pytest.approx(28.6267, abs=1e-4)
        assert not satisfies_35(tr)  # cos beta = 0.878 > 0.544
        y = thesis_lengths(tr.beta, tr.dmin, tr.dmax)
        assert y.residual < 1e-12 and y.y2 < 0
        assert y.area == pytest.approx(0.022576, abs=1e-6)
        assert cell.area == pytest.approx(1.5 * math.sin(alpha)) and cell.area == pytest.approx(0.260472, abs=1e-6)
        assert y.lmax == pytest.approx(0.609563, abs=1e-6)
        assert cell.vertex_radius == pytest.approx(0.318761, abs=1e-6)
    # the true shortest basis has lengths 0.5229 d and 0.5437 d (C = d is not a neighbour)
    assert relevant_lengths(lat)[:2] == pytest.approx((0.522934, 0.543670), abs=1e-6)
    tr = iterated_transform(alpha, dt, da)
    assert thesis_lengths(tr.beta, tr.dmin, tr.dmax).area == pytest.approx(cell.area, rel=1e-10)


@FAST
@example(60.0, 0.2, 0.5)
@example(30.0, 0.8, 0.2)
@given(angles_deg, spacings, spacings)
def test_printed_geometry_is_that_of_a_different_lattice(alpha_deg, dt, da):
    """With the printed (3.13)/(3.14) the lengths describe the lattice spanned by s = (1 + min) e_s and
    (lambda, h) instead of (lambda (1 + min), h): same area, different cell."""
    alpha = math.radians(alpha_deg)
    printed = thesis_transform(alpha, dt, da, corrected=False)
    assume(satisfies_35(printed))
    y = thesis_lengths(printed.beta, printed.dmin, printed.dmax)
    assert y.residual < 1e-10
    true_lat = lattice(dt, da, alpha_deg)
    wrong_lat = BumpLattice(np.array([1.0 + printed.small, 0.0]), np.array([printed.lam, printed.h]))
    assert y.area == pytest.approx(true_lat.voronoi_cell().area, rel=1e-9)  # area is right
    assert y.lmax == pytest.approx(wrong_lat.voronoi_cell().vertex_radius, rel=1e-9)
    sorted_printed = sorted([1.0 + printed.dmin, 1.0 + printed.dmax, y.e])
    np.testing.assert_allclose(sorted_printed, sorted(relevant_lengths(wrong_lat)), rtol=1e-9)


def test_printed_no_touch_limit_worked_example():
    """Largest admissible Delta_alpha at alpha = 60 deg, Delta_t = 0.2, sigma = d (Fig 3.10 setting)."""
    from scipy.optimize import brentq

    alpha, dt, lm = math.radians(60.0), 0.2, no_touch_radius(1.0)

    def voronoi(da):
        return lattice(dt, da, 60.0).voronoi_cell().vertex_radius - lm

    def thesis(da, corrected):
        tr = thesis_transform(alpha, dt, da, corrected=corrected)
        return thesis_lengths(tr.beta, tr.dmin, tr.dmax).lmax - lm

    true_limit = brentq(voronoi, 0.3, 0.9, xtol=1e-12)
    corr_limit = brentq(thesis, 0.3, 0.9, args=(True,), xtol=1e-12)
    printed_limit = brentq(thesis, 0.3, 0.9, args=(False,), xtol=1e-12)
    assert corr_limit == pytest.approx(true_limit, abs=1e-9)
    assert true_limit == pytest.approx(0.68167, abs=1e-5)
    assert printed_limit == pytest.approx(0.71248, abs=1e-5)  # admits arrays whose particles touch the base


@FAST
@example(60.0, 0.2, 0.5, 0.1)  # (3.56)
@example(60.0, 0.5, 0.2, 0.1)  # (3.57)
@example(30.0, 0.2, 0.8, 0.1)  # (3.58), s from t
@example(30.0, 0.8, 0.2, 0.1)  # (3.58), s from alpha
@example(90.0, 0.22, 0.22, 0.0)
@given(angles_deg, spacings, spacings, st.floats(0.0, 2 * math.pi))
def test_thesis_l_eta_and_orientation(alpha_deg, dt, da, eta0):
    """(3.51)-(3.55) with the corrected transform match the Voronoi l(eta) once eta_s is measured
    towards C; the printed (3.57)/(3.58) give the cell reflected (or rotated)."""
    alpha = math.radians(alpha_deg)
    assume(satisfies_35(thesis_transform(alpha, dt, da, corrected=True)))
    cell = lattice(dt, da, alpha_deg).voronoi_cell()
    eta = eta0 + np.linspace(0.0, 2 * np.pi, 37)
    ok, case, tr = thesis_l(eta, alpha, dt, da, printed_orientation=False)
    np.testing.assert_allclose(ok, cell.distance_to_boundary(eta), rtol=1e-9)
    printed, _, _ = thesis_l(eta, alpha, dt, da, printed_orientation=True)
    image = {"3.56": eta, "3.57": 2 * alpha - eta, "3.58-t": 2 * tr.beta - eta,
             "3.58-alpha": eta + alpha - 2 * tr.beta}[case]
    np.testing.assert_allclose(printed, cell.distance_to_boundary(image), rtol=1e-9)


@pytest.mark.parametrize("dt, da, case, eta_deg, printed_l, true_l", [
    (0.5, 0.2, "3.57", 0.0, 0.70, 0.75),
    (0.2, 0.8, "3.58-t", 150.0, 0.616987, 0.643865),   # alpha = 30 deg below
    (0.8, 0.2, "3.58-alpha", 60.0, 0.489531, 0.643865),
])
def test_printed_orientation_worked_examples(dt, da, case, eta_deg, printed_l, true_l):
    alpha_deg = 60.0 if case == "3.57" else 30.0
    alpha = math.radians(alpha_deg)
    eta = np.array([math.radians(eta_deg)])
    printed, got_case, _ = thesis_l(eta, alpha, dt, da, printed_orientation=True)
    corrected, _, _ = thesis_l(eta, alpha, dt, da, printed_orientation=False)
    voronoi = lattice(dt, da, alpha_deg).voronoi_cell().distance_to_boundary(eta)
    assert got_case == case
    assert printed[0] == pytest.approx(printed_l, abs=1e-6)
    assert voronoi[0] == pytest.approx(true_l, abs=1e-6)
    assert corrected[0] == pytest.approx(voronoi[0], rel=1e-12)


def test_printed_orientation_describes_reflected_array():
    """With the printed (3.57) the cell is the true one reflected in the s axis (the b row at alpha):
    the tangential part of I_ijn is reflected too, e.g. I_t tau n = -0.0130 becomes -0.0195."""
    alpha = math.radians(60.0)
    lat = lattice(0.5, 0.2, 60.0)
    c, s = math.cos(2 * alpha), math.sin(2 * alpha)
    reflect = np.array([[c, s], [s, -c]])  # reflection in the line at angle alpha
    mirrored = BumpLattice(reflect @ lat.a, reflect @ lat.b)
    eta = np.linspace(0, 2 * np.pi, 25)
    printed, case, _ = thesis_l(eta, alpha, 0.5, 0.2, printed_orientation=True)
    assert case == "3.57"
    np.testing.assert_allclose(printed, mirrored.voronoi_cell().distance_to_boundary(eta), rtol=1e-9)
    m_true = lattice_rule(lat, 1.0).moment(3)[:2, :2, 2]
    m_printed = lattice_rule(mirrored, 1.0).moment(3)[:2, :2, 2]
    np.testing.assert_allclose(m_printed, reflect @ m_true @ reflect.T, atol=1e-12)
    assert m_true[0, 1] == pytest.approx(-0.0129904, abs=1e-7)
    assert m_printed[0, 1] == pytest.approx(-0.0194856, abs=1e-7)


def test_reach_of_an_all_but_merged_array_is_its_ridge_limit():
    """A cell factor 1 + Δ below THIN_CELL (the Voronoi construction has no vertices there; found by the
    invalid-input property test at Δ_α = −1 + 4.5e-14, Δ_t = 79, α = 31.8°): the ridge's reach, continuous
    with the array's as the factor goes to zero."""
    from granmodel.boundaries.builtin import reach

    ridge = reach(79.240998, -1.0, 31.818052)
    assert reach(79.240998, -0.9999999999999551, 31.818052) == ridge
    assert abs(reach(79.240998, -1.0 + 1e-6, 31.818052) - ridge) < 1e-3 * ridge
    assert abs(reach(0.3, -1.0 + 1e-7, 60.0) - reach(0.3, -1.0, 60.0)) < 1e-6
