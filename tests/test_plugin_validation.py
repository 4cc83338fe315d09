"""granmodel.testing on every built-in, on deliberately broken plugins, and on the example plugins."""
import numpy as np
import pytest
from hypothesis import given, settings
from pydantic import ValidationError

from granmodel import registry
from granmodel.boundaries.builtin import SkewParameters, SquareArray, in_plane_rotation
from granmodel.closures.anisotropic import AnisotropicKhat
from granmodel.geometry.quadrature import CollisionRule
from granmodel.parameters.problem import Problem
from granmodel.simulation import solve
from granmodel.testing import check_boundary, check_closure
from granmodel.testing.strategies import invalid_model_data
from tests.conftest import FIG51

BUILTIN_CLOSURES = ["isotropic", "anisotropic", "dense"]
BUILTIN_BOUNDARIES = ["flat", "square", "skew"]


@pytest.mark.parametrize("name", BUILTIN_CLOSURES)
def test_builtin_closures_pass(name):
    report = check_closure(name, examples=8, solve_examples=2)
    assert report.passed, str(report)


@pytest.mark.parametrize("name", BUILTIN_BOUNDARIES)
def test_builtin_boundaries_pass(name):
    report = check_boundary(name, examples=8, solve_examples=2)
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


@settings(max_examples=25, deadline=None)
@given(invalid_model_data(SkewParameters))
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
