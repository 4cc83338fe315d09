"""granmodel.testing on every built-in, on deliberately broken plugins, and on the example plugins."""
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from granmodel import registry
from granmodel.boundaries.builtin import SkewArray, SkewParameters, SquareArray, in_plane_mirror, in_plane_rotation
from granmodel.closures.anisotropic import AnisotropicKhat
from granmodel.geometry.quadrature import CollisionRule
from granmodel.parameters.problem import Problem
from granmodel.simulation import solve
from granmodel.testing import check_boundary, check_closure
from granmodel.testing.strategies import ARRAY_FAMILIES, BOUNDARY_RANGES, array_families, invalid_model_data
from tests.conftest import FIG51, budget, unit_settings

BUILTIN_CLOSURES = ["isotropic", "anisotropic", "dense"]
BUILTIN_BOUNDARIES = ["flat", "square", "skew"]


@pytest.mark.parametrize("name", ["isotropic", "anisotropic", pytest.param("dense", marks=pytest.mark.xfail(
    strict=False, reason="finding (DENSE_FINDING below, tested strictly there): the dense-limit closure's solved "
    "beds do not converge for some ordinary draws (e.g. square Δ ≈ 0, r ≈ 1, e = .85, e_w = .75, E = 8, θ ≈ 0, "
    "any m_t; and m_t <= 1 beds), while the anisotropic closure solves them.  Not strict: whether the check "
    "draws such a bed depends on the modules loaded before it (Hypothesis 6.131+ mixes numeric constants "
    "harvested from the loaded local modules into its draws, so the same seed draws other beds after, e.g., "
    "an isotropic model import)"))])
def test_builtin_closures_pass(name):
    report = check_closure(name, examples=budget("unit"), solve_examples=budget("solved" if name == "isotropic" else "cold"))
    assert report.passed, str(report)


# a bed check_closure("dense") draws and fails on (seed 0, in a fresh process): square array Δ_t ≈ 0
DENSE_FINDING = {
    "particles": {"restitution": 0.7732823371451384},
    "boundary": {"kind": "square", "restitution": 0.6459910308750066, "size_ratio": 0.6600473245874199,
                 "spacing_t": 8.437590315208219e-288},
    "vibration": {"energy": 16.0, "theta_deg": 10.786799686806095, "phi_deg": 1.1754943508222875e-38,
                  "phase_nt_deg": 129.75147670225903},
    "bed": {"mass_holdup": 9.129271685881756, "gravity_m_s2": 936.7156467124764},
    "solver": {"error_estimate": False},
}


def test_the_anisotropic_closure_solves_the_dense_findings_bed():
    assert solve(Problem.model_validate({**DENSE_FINDING, "closure": {"name": "anisotropic"}})).converged


@pytest.mark.xfail(strict=True, reason="finding: the dense-limit closure does not converge on DENSE_FINDING's bed "
                   "(direct solve: line search without descent; m_t continuation cannot start at m_t = 1)")
def test_the_dense_closure_solves_the_dense_findings_bed():
    assert solve(Problem.model_validate({**DENSE_FINDING, "closure": {"name": "dense"}})).converged


@pytest.mark.parametrize("name", BUILTIN_BOUNDARIES)
def test_builtin_boundaries_pass(name):
    report = check_boundary(name, examples=budget("unit"), solve_examples=budget("solved"))
    assert report.passed, str(report)


class AsymmetricPressure(AnisotropicKhat):
    """Broken on purpose: adds an antisymmetric part proportional to K̂_12 to P."""

    def pressure_tensor(self, nu, T, Khat, D, e, free=None):
        P = super().pressure_tensor(nu, T, Khat, D, e, free)
        return P + Khat[0, 1] * np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


class TiltedSquare(SquareArray):
    """Broken on purpose: its bumps are turned by 10° but it still declares the square's mirrors."""

    def collision_rule(self, quadrature):
        rule = super().collision_rule(quadrature)
        return CollisionRule(rule.directions @ in_plane_rotation(10.0).T, rule.weights)


def test_broken_closure_is_caught_with_a_counterexample():
    report = check_closure(AsymmetricPressure, examples=30)
    assert not report.passed
    failed = {r.name: r for r in report.failures()}
    sym = failed["tensor symmetries (P, Γ symmetric; Q_ijk = Q_ikj)"]
    assert "shrunk counterexample" in sym.detail and "P_ij = P_ji" in sym.detail


def test_broken_boundary_is_caught_with_a_counterexample():
    report = check_boundary(TiltedSquare, examples=20)
    failed = {r.name: r for r in report.failures()}
    assert list(failed) == ["declared array symmetries map M, F, D"]
    assert "shrunk counterexample" in failed["declared array symmetries map M, F, D"].detail
    assert any(r.status == "skipped" for r in report.results)  # unregistered: no solved-problem checks


class MisplacedRhombicMirrors(SkewArray):
    """Broken on purpose: declares the mirrors of a rhombic array along its sides, not its diagonals."""

    def symmetries(self):
        p = self.params
        out = super().symmetries()
        if p.spacing_t == p.spacing_alpha and 0.0 < p.angle_deg < 90.0:
            out = [in_plane_rotation(180.0), in_plane_mirror(p.angle_deg), in_plane_mirror(p.angle_deg + 90.0)]
        return out


class RectangularDiagonal(SkewArray):
    """Broken on purpose: declares the square's diagonal mirror for every rectangular array."""

    def symmetries(self):
        extra = [in_plane_mirror(45.0)] if self.params.angle_deg == 90.0 else []
        return super().symmetries() + extra


@pytest.mark.parametrize("cls", [MisplacedRhombicMirrors, RectangularDiagonal])
def test_wrong_mirrors_of_one_array_family_are_caught(cls):
    """Every family (rectangular, rhombic, ridges, general skew) is drawn in every example, so a wrong
    mirror of one family is found even with the fast budget."""
    report = check_boundary(cls, examples=4)
    failed = {r.name for r in report.failures()}
    assert failed == {"declared array symmetries map M, F, D (every array family)"}, str(report)


FAMILIES = array_families(SkewArray)


@unit_settings()
@given(st.tuples(*FAMILIES.values()))
def test_skew_strategy_covers_every_array_family(drawn):
    assert set(FAMILIES) == set(ARRAY_FAMILIES)
    p = dict(zip(FAMILIES, drawn))
    assert p["rectangular"].angle_deg == 90.0 and p["rectangular"].spacing_t != p["rectangular"].spacing_alpha
    assert p["rhombic"].spacing_t == p["rhombic"].spacing_alpha and p["rhombic"].angle_deg != 90.0
    assert p["ridges_t"].spacing_t == -1.0 and p["ridges_alpha"].spacing_alpha == -1.0
    assert p["ridges_limit"].angle_deg == 0.0
    assert len(SkewArray(p["skew"]).symmetries()) == 1  # the half turn only
    for name in ("rectangular", "rhombic", "ridges_t", "ridges_alpha", "ridges_limit"):
        assert len(SkewArray(p[name]).symmetries()) == 3, name  # the half turn and two mirrors


def test_skipped_properties_are_not_a_pass(capsys):
    """An unregistered closure cannot be solved by name: its solved-problem properties are skipped, which
    shows in the report and does not count as passed (nor does an empty report)."""

    class Unregistered(AnisotropicKhat):
        pass

    report = check_closure(Unregistered, examples=5)
    assert not report.failures() and report.skipped()
    assert not report.passed and report.verdict == "INCOMPLETE"
    assert "INCOMPLETE (1 skipped, not passed)" in str(report) and "[skipped]" in str(report)
    d = report.to_dict()
    assert d["passed"] is False and d["verdict"] == "INCOMPLETE" and d["skipped"] == ["solved problems"]
    from granmodel.testing import Report

    assert not Report("nothing", "closure").passed


@unit_settings()
@given(invalid_model_data(SkewParameters, BOUNDARY_RANGES))  # the wall options at their defaults, as the checks draw them
def test_invalid_boundary_inputs_are_rejected(data):
    with pytest.raises(ValidationError):
        SkewParameters.model_validate(data)


def test_example_plugins_are_registered_and_usable_by_name():
    """Installed from plugins/ (README test command): they register through entry points only."""
    assert "isotropic_cs" in registry.closures and "carnahan_starling" in registry.radial_distributions
    assert "random_array" in registry.boundaries
    cfg = dict(FIG51, closure="isotropic_cs",
               boundary={"kind": "random_array", "mean_spacing": 0.5, "size_ratio": 1.0, "restitution": 0.9})
    sol = solve(Problem.model_validate(cfg))
    assert sol.converged and sol.summary["T_sqrt_base"] > 0
    cfg["closure"] = {"name": "isotropic", "radial_distribution": "carnahan_starling"}
    assert solve(Problem.model_validate(cfg)).converged
