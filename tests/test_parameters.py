"""Input models: validation errors name the field, the condition and the bound; config formats."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from granmodel.parameters.problem import Problem
from granmodel.parameters.vibration import HarmonicVibration, StatisticalVibration
from granmodel.simulation import solve

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
from tests.conftest import FIG51


def with_boundary(**kw):
    cfg = json.loads(json.dumps(FIG51))
    cfg["boundary"].update(kw)
    return cfg


def test_no_touch_violation_names_field_condition_and_bound():
    cfg = with_boundary(kind="skew", spacing_t=0.6, spacing_alpha=0.22, angle_deg=90)
    with pytest.raises(ValidationError) as err:
        Problem.model_validate(cfg)
    text = str(err.value)
    assert "spacing_t" in text and "no-touch" in text and "(3.59)" in text
    bound = float(text.split("largest admissible spacing_t is ")[1].split()[0])
    ok = with_boundary(kind="skew", spacing_t=bound - 1e-4, spacing_alpha=0.22, angle_deg=90)
    Problem.model_validate(ok)  # just inside the bound is admissible


def test_square_bound_matches_circumradius_condition():
    """Square array, r = 1: half-diagonal (1+Δ)/√2 < √3/2 ⇒ Δ < √(3/2) − 1."""
    limit = np.sqrt(1.5) - 1.0
    Problem.model_validate(with_boundary(spacing_t=limit - 1e-6, spacing_alpha=limit - 1e-6))
    with pytest.raises(ValidationError, match="largest admissible spacing is 0.2247"):
        Problem.model_validate(with_boundary(spacing_t=limit + 1e-6, spacing_alpha=limit + 1e-6))


@pytest.mark.parametrize("field,value,match", [
    ("particles", {"restitution": 1.2}, "less than or equal to 1"),
    ("particles", {"restitution": 0.0}, "greater than 0"),
    ("vibration", {"beta": [[1, 0, 2], [0, 1, 0], [2, 0, 1]]}, "positive semi-definite"),
    ("vibration", {"beta": [[1, 0, 0.1], [0, 1, 0], [0, 0, 1]]}, "symmetric"),
    ("closure", "garzo", "registered: anisotropic, dense, isotropic"),  # (+ plugins, sorted after)
    ("bed", {"mass_holdup": -1}, "greater than 0"),
])
def test_invalid_inputs_are_rejected_with_a_clear_message(field, value, match):
    cfg = json.loads(json.dumps(FIG51))
    cfg[field] = value
    with pytest.raises((ValidationError, KeyError), match=match):
        Problem.model_validate(cfg)


def test_unknown_boundary_kind_lists_registered_kinds():
    # the registry's UnknownPluginError is an InputError (a ValueError): pydantic reports it under 'boundary'
    with pytest.raises(ValidationError, match="registered: flat, .*skew, square"):
        Problem.model_validate(with_boundary(kind="random"))


def test_spacing_below_minus_one_is_rejected():
    with pytest.raises(ValidationError, match="spacing_alpha"):
        Problem.model_validate(with_boundary(kind="skew", spacing_alpha=-1.5, angle_deg=60))


def test_square_requires_square_geometry():
    with pytest.raises(ValidationError, match="use kind 'skew'"):
        Problem.model_validate(with_boundary(spacing_alpha=0.1))


def test_statistical_vibration_energy_split():
    b = StatisticalVibration(energy=4, theta_deg=35.26438968, phi_deg=0).beta()
    assert np.trace(b) / 3 == pytest.approx(4)
    assert b[2, 2] == pytest.approx(2 / 3 * 12, rel=1e-9)  # θ = 35.26°: 2/3 of the energy normal
    assert b[0, 2] == 0.0  # ξ_nt = 90° exactly decouples t and n


def test_harmonic_vibration_maps_by_4_52():
    h = HarmonicVibration(frequency_hz=50, amplitude_n_m=1e-3, amplitude_t_m=2e-3, multiplier_t=1,
                          multiplier_tau=2, amplitude_tau_m=1e-3, phase_t_deg=30)
    B = h.dimensional_B()
    omega = 2 * np.pi * 50
    assert B[2, 2] == pytest.approx(0.5 * (1e-3 * omega) ** 2)
    assert B[0, 2] == pytest.approx(0.5 * 1e-3 * 2e-3 * omega**2 * np.cos(np.radians(30)))
    assert B[1, 2] == 0.0 and B[0, 1] == 0.0  # unequal frequency multipliers do not correlate
    assert np.linalg.eigvalsh(B).min() >= -1e-15


def test_harmonic_input_needs_particle_diameter():
    cfg = json.loads(json.dumps(FIG51))
    cfg["vibration"] = {"frequency_hz": 30, "amplitude_n_m": 1e-3}
    with pytest.raises(ValidationError, match="diameter_m"):
        Problem.model_validate(cfg)


def test_harmonic_and_statistical_inputs_give_the_same_solution():
    d, g = 2e-3, 9.81
    omega = 2 * np.pi * 40.0
    amp = np.sqrt(2 * 12.0 * d * g) / omega  # V_n² = 3E = 12 (θ = 0, E = 4)
    cfg = json.loads(json.dumps(FIG51))
    cfg["particles"]["diameter_m"] = d
    cfg["vibration"] = {"frequency_hz": 40.0, "amplitude_n_m": amp}
    cfg["bed"] = {**cfg["bed"], "gravity_m_s2": g}
    harmonic = Problem.model_validate(cfg)
    cfg["vibration"] = {"energy": 4, "theta_deg": 0}
    statistical = Problem.model_validate(cfg)
    np.testing.assert_allclose(harmonic.beta(), statistical.beta(), atol=1e-12)
    assert solve(harmonic).summary["T_sqrt_base"] == pytest.approx(solve(statistical).summary["T_sqrt_base"],
                                                                    rel=1e-9)


@pytest.mark.parametrize("suffix", [".yaml", ".json", ".toml"])
def test_config_formats_round_trip(tmp_path, suffix):
    path = tmp_path / f"p{suffix}"
    if suffix == ".yaml":
        path.write_text(yaml.safe_dump(FIG51))
    elif suffix == ".json":
        path.write_text(json.dumps(FIG51))
    else:
        lines = ['closure = "isotropic"']
        for section in ("particles", "bed", "boundary", "vibration"):
            lines.append(f"[{section}]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in FIG51[section].items()]
        path.write_text("\n".join(lines))
    assert Problem.from_file(path) == Problem.model_validate(FIG51)


def test_replace_validates_the_new_value():
    p = Problem.model_validate(FIG51)
    assert p.replace("vibration.theta_deg", 10.0).vibration.theta_deg == 10.0
    with pytest.raises(ValidationError):
        p.replace("vibration.theta_deg", 120.0)
    with pytest.raises(KeyError, match="no field"):
        p.replace("vibration.nonsense", 1.0)


def test_replace_ties_comma_separated_paths():
    p = Problem.model_validate(FIG51).replace("particles.restitution,boundary.restitution", 0.7)
    assert p.particles.restitution == p.boundary.restitution == 0.7
    with pytest.raises(KeyError, match="boundary.nonsense"):
        p.replace("particles.restitution,boundary.nonsense", 0.7)


def _replaced_by_full_validation(problem: Problem, path: str, value) -> Problem:
    """Problem.replace as it was written first: the whole problem dumped, changed and validated again."""
    data = problem.model_dump(by_alias=True)
    for one in path.split(","):
        node, keys = data, one.split(".")
        for key in keys[:-1]:
            node = node[key]
        if keys[-1] not in node:
            raise KeyError(one)
        node[keys[-1]] = value
    return Problem.model_validate(data)


REPLACEMENTS = [
    ("vibration.theta_deg", 12.0), ("vibration.energy", 2), ("bed.mass_holdup", 3), ("bed.mass_holdup", -1.0),
    ("particles.restitution", 0.8), ("particles.restitution,boundary.restitution", 0.85),
    ("boundary.spacing_t", 0.2), ("boundary.spacing_t", 0.3), ("boundary.size_ratio", 0.5),
    ("solver.mesh_intervals", 64), ("solver.mesh_intervals", 2), ("vibration.theta_deg", float("nan")),
    ("vibration.frequency_hz", 60.0), ("particles.diameter_m", 0.003), ("bed.gravity_m_s2", 9.0),
]


@pytest.mark.parametrize("example", ["fig5_1.yaml", "fig6_driven.yaml", "conveyor_harmonic.toml"])
@pytest.mark.parametrize("path, value", REPLACEMENTS)
def test_replace_validates_like_a_full_validation(example, path, value):
    """replace validates only the sections it changes; the result (or the error) is that of validating
    the whole changed problem."""
    problem = Problem.from_file(EXAMPLES / example)
    outcomes = []
    for how in (problem.replace, lambda p, v: _replaced_by_full_validation(problem, p, v)):
        try:
            outcomes.append(how(path, value).model_dump())
        except (ValidationError, KeyError) as exc:
            outcomes.append(("invalid", [e["loc"] for e in exc.errors()]) if isinstance(exc, ValidationError)
                            else ("unknown field",))
    assert outcomes[0] == outcomes[1]


def test_closed_limits_of_a_field_by_path():
    """ge/le of the field at a dotted path (through the vibration's kind); open limits and none are None."""
    problem = Problem.model_validate(FIG51)
    assert problem.closed_limits("vibration.phi_deg") == (0.0, 90.0)
    assert problem.closed_limits("particles.restitution") == (None, 1.0)  # 0 < e <= 1: the lower limit is open
    with pytest.raises(KeyError, match="phi_deg"):
        problem.closed_limits("vibration.phi_dg")
