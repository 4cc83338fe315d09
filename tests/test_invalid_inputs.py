"""Invalid inputs: every one is refused with a typed error (pydantic ValidationError naming the field, or
granmodel's InputError naming the file / option), quickly, and no Problem is ever built from it.

(a) one regression test per defect found by the systematic trial of the issue "Nothing lost, nothing
    nonsensical" (item 1);
(b) Hypothesis-generated invalid configs: valid configs mutated (non-finite numbers, booleans and strings
    for numbers, wrong types, out-of-range values, unknown keys, huge spacings, missing fields, duplicate
    keys), given as a dict, as a YAML/JSON file and through ``Problem.replace``.  Budget: the fast default
    profile, or ``HYPOTHESIS_PROFILE=deep`` (10^4 mutated configs, plus the file and option fuzz).
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import re
import signal
import threading
import time
from contextlib import contextmanager
from datetime import timedelta

import annotated_types as at
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from granmodel import registry
from granmodel.cli import _number_option, _parse_values, _values_option, main
from granmodel.errors import InputError
from granmodel.geometry.lattice import BumpLattice, gauss_reduce
from granmodel.parameters.problem import Problem, load_mapping
from granmodel.parameters.types import valid_keys
from granmodel.parameters.vibration import HarmonicVibration, StatisticalVibration, TensorVibration, _vibration_kind
from tests.conftest import FIG51, budget

REFUSED = (ValidationError, InputError)
TIME_LIMIT_S = 10.0  # hard limit per validation (a hang fails the test instead of stalling the run)


def fuzz_budget() -> int:
    """Mutated configs per run: 10^4 under the deep profile, else a few times the unit budget."""
    return 10_000 if settings.get_current_profile_name() == "deep" else max(60, 4 * budget("unit"))


def fuzz_settings(n: int | None = None) -> settings:
    return settings(max_examples=n or fuzz_budget(), deadline=timedelta(seconds=5),
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


class Hung(Exception):
    pass


@contextmanager
def time_limit(seconds: float = TIME_LIMIT_S):
    """Raise :class:`Hung` if the block runs longer than ``seconds`` (SIGALRM; main thread only)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def fire(signum, frame):
        raise Hung(f"input validation ran longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def cfg(**sections) -> dict:
    """FIG51 with sections updated key by key (``bed={"mass_holdup": 3}``)."""
    out = copy.deepcopy(FIG51)
    for name, values in sections.items():
        old = out.get(name)
        out[name] = {**(old if isinstance(old, dict) else {}), **values} if isinstance(values, dict) else values
    return out


def refused(data) -> ValidationError | InputError:
    with time_limit(), pytest.raises(REFUSED) as err:
        Problem.model_validate(data)
    return err.value


# ================================================================================================
# (a) regression tests, one per defect
# ================================================================================================
@pytest.mark.parametrize("value", [True, False])
def test_boolean_mass_holdup_is_refused_not_solved_as_one(value, tmp_path):
    err = refused(cfg(bed={"mass_holdup": value}))
    assert "bed.mass_holdup" in str(err) and "boolean" in str(err)
    path = tmp_path / "p.yaml"  # the trial's case: `mass_holdup: true` in a YAML file
    path.write_text(yaml.safe_dump(FIG51).replace("mass_holdup: 5", "mass_holdup: true"))
    with pytest.raises(ValidationError, match="boolean"):
        Problem.from_file(path)


@pytest.mark.parametrize("field,value", [("particles.restitution", True), ("boundary.restitution", True),
                                         ("boundary.size_ratio", True), ("solver.mesh_intervals", True),
                                         ("vibration.energy", False), ("bed.mass_holdup", "5"),
                                         ("solver.error_estimate", 1), ("solver.error_estimate", "yes"),
                                         ("solver.quadrature.n_edge", True), ("closure.packing_limit", True)])
def test_no_booleans_or_strings_as_numbers(field, value):
    p = Problem.model_validate(FIG51)
    with pytest.raises(ValidationError, match=field.split(".")[-1]):
        p.replace(field, value)


def test_duplicate_yaml_key_is_an_error_naming_key_file_and_line(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("closure: isotropic\nparticles: {restitution: 0.9}\nbed:\n  mass_holdup: 5\n  mass_holdup: 50\n"
                    "boundary: {kind: flat, restitution: 0.9}\nvibration: {energy: 4, theta_deg: 0}\n")
    with pytest.raises(InputError, match=r"dup\.yaml, line 5, column 3: duplicate key 'mass_holdup' "
                                         r"\(first at line 4\)"):
        Problem.from_file(path)
    path.write_text(yaml.safe_dump(FIG51) + "bed: {mass_holdup: 50}\n")  # a whole section twice
    with pytest.raises(InputError, match="duplicate key 'bed'"):
        load_mapping(path)


def test_duplicate_json_key_is_an_error_naming_key_and_file(tmp_path):
    path = tmp_path / "dup.json"
    path.write_text(json.dumps(FIG51).replace('"bed": {', '"bed": {"mass_holdup": 50, ', 1))
    with pytest.raises(InputError, match=r"dup\.json, line 1, column \d+: duplicate key 'mass_holdup'"):
        Problem.from_file(path)


def test_duplicate_toml_key_is_an_input_error(tmp_path):
    path = tmp_path / "dup.toml"
    path.write_text('closure = "isotropic"\n[bed]\nmass_holdup = 5\nmass_holdup = 6\n')
    with pytest.raises(InputError, match=r"dup\.toml: malformed TOML: .*line 4"):
        load_mapping(path)


def test_huge_phase_is_reduced_exactly(tmp_path):
    """1e20° is 280° (math.fmod is exact); the old route through a rounded quotient gave 0°."""
    assert math.fmod(1e20, 360.0) == 280.0
    p = Problem.model_validate(cfg(vibration={"phase_nt_deg": 1e20}))
    assert p.vibration.phase_nt_deg == 280.0
    ref = Problem.model_validate(cfg(vibration={"phase_nt_deg": 280.0}))
    np.testing.assert_array_equal(p.beta(), ref.beta())
    assert p.beta()[0, 2] != 0.0  # cos 280° ≠ 0: the t–n correlation is not lost
    path = tmp_path / "p.yaml"  # YAML 1.2 exponent notation is read as a number
    path.write_text(yaml.safe_dump(FIG51).replace("phase_nt_deg: 90", "phase_nt_deg: 1e20"))
    assert Problem.from_file(path).vibration.phase_nt_deg == 280.0
    h = HarmonicVibration(frequency_hz=40, amplitude_n_m=1e-3, phase_t_deg=-1e300)
    assert h.phase_t_deg == math.fmod(-1e300, 360.0)
    assert StatisticalVibration(energy=1, theta_deg=0, phase_ntau_deg=-30.0).phase_ntau_deg == -30.0  # kept


@pytest.mark.parametrize("section,field,value", [("vibration", "theta_deg", 200.0), ("bed", "mass_holdup", -1.0),
                                                 ("particles", "restitution", 2.0), ("boundary", "spacing_t", 5.0),
                                                 ("solver", "mesh_intervals", 1), ("closure", "packing_limit", 7.0)])
def test_assignment_on_a_problem_is_refused(section, field, value):
    p = Problem.model_validate(FIG51)
    before = p.model_dump()
    with pytest.raises(ValidationError, match="immutable|frozen"):
        setattr(getattr(p, section), field, value)
    with pytest.raises(ValidationError, match="immutable|frozen"):
        setattr(p, section, None)
    assert p.model_dump() == before
    with pytest.raises(ValidationError, match="immutable|frozen"):
        p.solver.quadrature.n_edge = 10_000
    with pytest.raises(ValidationError):  # the documented way to change a value validates it
        p.replace(f"{section}.{field}", value)


def test_model_copy_with_update_is_validated():
    p = Problem.model_validate(FIG51)
    with pytest.raises(ValidationError, match="theta_deg"):
        p.model_copy(update={"vibration": {"energy": 4, "theta_deg": 200}})
    with pytest.raises(ValidationError, match="mass_holdup"):
        p.bed.model_copy(update={"mass_holdup": float("nan")})
    assert p.model_copy(update={"bed": {"mass_holdup": 7}}).bed.mass_holdup == 7


@pytest.mark.parametrize("spacing", [float("inf"), 1e154, 1e200, 1.7e308, 101.0])
def test_huge_or_infinite_spacing_is_refused_quickly(spacing):
    for boundary in ({"spacing_t": spacing, "spacing_alpha": spacing},
                     {"kind": "skew", "spacing_t": spacing, "spacing_alpha": 0.2, "angle_deg": 60},
                     {"kind": "skew", "spacing_t": 0.2, "spacing_alpha": spacing, "angle_deg": 60}):
        start = time.perf_counter()
        err = refused(cfg(boundary=boundary))
        assert time.perf_counter() - start < 2.0
        assert "spacing" in str(err) and ("finite" in str(err) or "less than or equal to 100" in str(err))


def test_infinite_spacing_in_a_yaml_file(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(FIG51).replace("spacing_t: 0.22", "spacing_t: .inf"))
    with time_limit(), pytest.raises(ValidationError, match="finite"):
        Problem.from_file(path)


@pytest.mark.parametrize("a,b,match", [((np.inf, 0.0), (0.0, 1.0), "finite"), ((np.nan, 0.0), (0.0, 1.0), "finite"),
                                       ((1e155, 0.0), (0.0, 1.0), "length"), ((1e-200, 0.0), (0.0, 1.0), "length"),
                                       ((1.0, 0.0), (3.0, 0.0), "collinear")])
def test_lattice_reduction_terminates_with_a_clear_error(a, b, match):
    with time_limit(5.0), pytest.raises(InputError, match=match):
        gauss_reduce(np.array(a), np.array(b))


def test_lattice_reduction_still_reduces():
    u, v = gauss_reduce(np.array([1.22, 0.0]), np.array([1e6 * 1.22, 1.22]))
    assert np.allclose(sorted([np.linalg.norm(u), np.linalg.norm(v)]), [1.22, 1.22])
    with pytest.raises(InputError, match="degenerate lattice: cell area"):
        BumpLattice(np.array([1.0, 0.0]), np.array([2.0, 1e-14])).voronoi_cell()


def test_nearly_merged_bumps_name_the_cell_area_and_the_remedy():
    err = refused(cfg(boundary={"kind": "skew", "spacing_t": -1 + 1e-14, "spacing_alpha": 0.1, "angle_deg": 60}))
    assert "cell of area" in str(err) and "spacing -1 exactly" in str(err)


def test_square_spacing_and_spacing_t_together_are_refused():
    refused(cfg(boundary={"spacing": 0.1}))  # one of the two would silently win


@pytest.mark.parametrize("suffix,text,match", [
    (".yaml", "closure: isotropic\nbed: {mass_holdup: 5\nparticles: [\n", r"line 3, column \d+: malformed YAML"),
    (".yaml", "bed:\n\tmass_holdup: 5\n", r"line 2, column 1: malformed YAML"),
    (".yaml", "- 1\n- 2\n", "a config is a mapping"),
    (".yaml", "", "an empty document"),
    (".yaml", "bed: !!python/object:os.system {}\n", "malformed YAML"),
    (".json", '{"bed": {"mass_holdup": 5,,}}', r"line 1, column 27: malformed JSON"),
    (".json", '{"bed": \n [1, 2', r"line 2, column \d+: malformed JSON"),
    (".json", "[1, 2]", "a config is a mapping"),
    (".toml", "[bed\nmass_holdup = 5\n", "malformed TOML.*line 1"),
    (".ini", "[bed]\n", "unknown config format '.ini'"),
])
def test_malformed_config_is_an_input_error_naming_file_line_and_column(tmp_path, suffix, text, match):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        Problem.from_file(path)
    assert str(path) in str(err.value)


def test_non_utf8_and_oversized_configs_are_input_errors(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_bytes(b"bed: {mass_holdup: \xff}\n")
    with pytest.raises(InputError, match="not UTF-8"):
        load_mapping(path)
    path.write_text("a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{k}: &{k} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n" for p, k in zip("abcdef", "bcdefg")))
    with time_limit(), pytest.raises(InputError, match="more than"):  # an alias bomb is not walked
        load_mapping(path)


def test_unknown_keys_suggest_the_nearest_valid_key():
    cases = [(cfg(bed={"mass_holdp": 5}), "bed.mass_holdp", "mass_holdup"),
             (cfg(boundary={"spacing_tt": 0.1}), "boundary.spacing_tt", "spacing_t"),
             (cfg(vibration={"theta": 5}), "theta", "theta_deg"),
             (cfg(solver={"quadrature": {"n_edg": 4}}), "solver.quadrature.n_edg", "n_edge"),
             (cfg(closure={"name": "isotropic", "packing_limt": 0.6}), "closure.packing_limt", "packing_limit"),
             ({**FIG51, "solvr": {}}, "solvr", "solver")]
    for data, where, hint in cases:
        err = refused(data)
        assert where in str(err) and f"did you mean '{hint}'?" in str(err), str(err)
    with pytest.raises(InputError, match="did you mean 'vibration.theta_deg'"):
        Problem.model_validate(FIG51).replace("vibration.theta", 1.0)
    with pytest.raises(KeyError):  # UnknownFieldError is also a KeyError, as before
        Problem.model_validate(FIG51).replace("vibration.theta", 1.0)


def test_geometry_errors_name_the_admissible_bound():
    err = refused(cfg(boundary={"spacing_t": 0.5, "spacing_alpha": 0.5}))
    assert "no-touch" in str(err) and "largest admissible spacing is 0.2247" in str(err)
    err = refused(cfg(boundary={"size_ratio": 1000.0}))
    assert "size_ratio" in str(err) and "less than or equal to 100" in str(err)


def test_vibration_of_non_finite_energy_is_refused():
    err = refused({**FIG51, "particles": {"restitution": 0.9, "diameter_m": 1e-12},
                   "vibration": {"frequency_hz": 1e6, "amplitude_n_m": 1.0}})
    assert "tr(β)/3" in str(err) and "at most 1e+06" in str(err)
    refused({**FIG51, "vibration": {"beta": [[1e7, 0, 0], [0, 1e7, 0], [0, 0, 1e7]]}})
    refused({**FIG51, "vibration": {"beta": [[1, 0, 0], [0, 1, 0], [0, 0, float("nan")]]}})
    refused({**FIG51, "vibration": {"beta": [[0.0] * 3] * 10**6}})  # the shape is checked first
    refused({**FIG51, "vibration": {"kind": ["statistical"], "energy": 4, "theta_deg": 0}})
    refused(cfg(boundary={"kind": ["square"]}))


def _run_cli(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    return code, out.err


@pytest.mark.parametrize("argv,option,expect", [
    (["shear", "--restitution", "0.8", "--nu", "-0.1"], "--nu", "0 < x < 0.65"),
    (["shear", "--restitution", "0.8", "--nu", "0.65"], "--nu", "0 < x < 0.65"),
    (["shear", "--restitution", "0.8", "--nu", "0.1,nan"], "--nu", "finite"),
    (["shear", "--restitution", "1.0"], "--restitution", "0 <= x < 1"),
    (["relax", "--restitution", "0.8", "--s-end", "-1"], "--s-end", "0 < x <= 10000"),
    (["relax", "--restitution", "0.8", "--s-end", "inf"], "--s-end", "finite"),
    (["relax", "--restitution", "true"], "--restitution", "takes a number"),
    (["relax", "--restitution", "0.8", "--kappa0", "1,1,1"], "--kappa0", "six comma-separated numbers"),
    (["sweep", "x.yaml", "--field", "bed.mass_holdup", "--values", "0:90"], "--values", "start:stop:count"),
    (["sweep", "x.yaml", "--field", "bed.mass_holdup", "--values", "0:90:0"], "--values", "count must lie in"),
    (["sweep", "x.yaml", "--field", "bed.mass_holdup", "--values", "1,,2"], "--values", "comma-separated"),
    (["validate", "--examples", "0"], "--examples", "1 <= x <= 1000000"),
    (["validate", "--examples", "2.5"], "--examples", "whole number"),
])
def test_cli_options_are_refused_naming_the_option_and_syntax(argv, option, expect, capsys):
    code, err = _run_cli(argv, capsys)
    assert code == 1
    assert f"argument {option}:" in err and expect in err, err


# ================================================================================================
# (b) Hypothesis: mutated valid configs are all refused
# ================================================================================================
def _bases() -> list[dict]:
    out = [copy.deepcopy(FIG51),
           cfg(closure={"name": "isotropic", "radial_distribution": "lun_savage", "packing_limit": 0.65},
               particles={"restitution": 0.8, "diameter_m": 0.002, "density_kg_m3": 2500.0},
               bed={"mass_holdup": 3.0, "inclination_deg": 0.0},
               boundary={"kind": "skew", "spacing_t": 0.1, "spacing_alpha": 0.2, "angle_deg": 60.0,
                         "size_ratio": 1.0, "restitution": 0.9},
               vibration={"kind": "statistical", "energy": 2.0, "theta_deg": 30.0, "phi_deg": 10.0,
                          "phase_nt_deg": 0.0, "phase_ntau_deg": 45.0},
               solver={"mesh_intervals": 16, "degree": 4, "mesh_grading": 2.0, "tolerance": 1e-9,
                       "max_iterations": 50, "error_estimate": False, "target_error": 1e-5,
                       "max_mesh_intervals": 64, "truncation_depth": 20.0, "max_truncation_depth": 40.0,
                       "quadrature": {"n_edge": 6, "n_xi": 5, "n_psi": 16}}),
           {"closure": "isotropic", "particles": {"restitution": 0.9, "diameter_m": 0.002},
            "bed": {"mass_holdup": 5, "gravity_m_s2": 9.81},
            "boundary": {"kind": "skew", "angle_deg": 60, "spacing_alpha": 0.2, "spacing_t": 0.2, "size_ratio": 1,
                         "restitution": 0.9},
            "vibration": {"frequency_hz": 40, "amplitude_n_m": 0.0005, "amplitude_t_m": 0.0008, "amplitude_tau_m": 0.0,
                          "multiplier_t": 1, "multiplier_tau": 2, "phase_n_deg": 0, "phase_t_deg": 0,
                          "phase_tau_deg": 10}},
           {"model": "isotropic", "closure": "isotropic", "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 2},
            "boundary": {"kind": "flat", "restitution": 0.95},
            "vibration": {"kind": "tensor", "beta": [[2.0, 0.0, 0.5], [0.0, 1.0, 0.0], [0.5, 0.0, 3.0]]}},
           cfg(boundary={"kind": "skew", "spacing_t": 0.1, "spacing_alpha": -1.0, "angle_deg": 60.0,
                         "size_ratio": 1.2, "restitution": 0.9})]
    if "random_array" in registry.boundaries:
        out.append({**copy.deepcopy(FIG51), "boundary": {"kind": "random_array", "mean_spacing": 0.2, "size_ratio": 1.0,
                                                         "restitution": 0.9}})
    return out


BASES = _bases()
VIBRATIONS = {"statistical": StatisticalVibration, "harmonic": HarmonicVibration, "tensor": TensorVibration}


def test_the_fuzz_bases_are_valid():
    for base in BASES:
        Problem.model_validate(base)


def _model_of(data: dict, path: tuple):
    """The input model class whose field ``path[-1]`` is at ``path`` in the config ``data``."""
    from granmodel.boundaries.base import QuadratureOptions
    from granmodel.closures.base import ClosureSpec
    from granmodel.parameters.particles import Bed, Particles
    from granmodel.parameters.problem import SolverOptions

    section = path[0]
    if len(path) == 1:
        return Problem
    if section == "solver":
        return QuadratureOptions if path[1] == "quadrature" and len(path) == 3 else SolverOptions
    if section == "vibration":
        return VIBRATIONS[_vibration_kind(data["vibration"])]
    if section == "boundary":
        return registry.boundaries[data["boundary"]["kind"]].Parameters
    return {"particles": Particles, "bed": Bed, "closure": ClosureSpec}[section]


def _field(data: dict, path: tuple):
    model = _model_of(data, path)
    for name, field in model.model_fields.items():
        if (field.alias or name) == path[-1]:
            return field
    raise KeyError(path)


def _bounds(field) -> list:
    """(kind, bound) for each numeric constraint of ``field`` (also inside an Optional)."""
    metadata = list(field.metadata)
    for arg in getattr(field.annotation, "__args__", ()):
        metadata += list(getattr(arg, "__metadata__", ()))
    out = []
    for m in metadata:
        for attr in ("ge", "gt", "le", "lt"):
            if isinstance(m, getattr(at, attr.capitalize())):
                out.append((attr, getattr(m, attr)))
    return out


def _leaves(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, prefix + (key,))
    elif isinstance(node, list) and prefix[-1] != "beta":
        for i, value in enumerate(node):
            yield from _leaves(value, prefix + (i,))
    else:
        yield prefix, node


def _numeric(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _set(data: dict, path: tuple, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _outside(kind: str, bound, is_int: bool, draw):
    """A value just or far beyond ``bound``."""
    below = kind in ("ge", "gt")
    if is_int:
        step = draw(st.one_of(st.just(1), st.integers(1, 10**6)))
        return int(bound) - step if below else int(bound) + step
    exact = kind in ("gt", "lt")  # the bound itself is outside an open interval
    far = draw(st.floats(1e-9, 1e300))
    choices = [math.nextafter(bound, -math.inf if below else math.inf), bound - far if below else bound + far]
    if exact:
        choices.append(float(bound))
    value = draw(st.sampled_from(choices))
    assume(math.isfinite(value) and (value < bound if below else value > bound) or (exact and value == bound))
    return value


NON_FINITE = st.sampled_from([float("nan"), float("inf"), float("-inf"), -float("nan"), np.float64("inf"),
                              np.float32("nan")])
NOT_A_NUMBER = st.one_of(st.booleans(), st.text(max_size=8), st.sampled_from(["5", "1e3", "0.5", "", "nan", "inf"]),
                         st.lists(st.floats(allow_nan=False), max_size=3), st.dictionaries(st.text(max_size=3),
                                                                                       st.integers(), max_size=2),
                         st.just(None), st.binary(max_size=4), st.just(complex(1, 0)), st.just(np.bool_(True)))
KEY_CHARS = st.characters(min_codepoint=32, max_codepoint=126)


@st.composite
def unknown_key(draw, valid: list):
    near = [k[:i] + k[i + 1:] for k in valid for i in range(len(k))] + [k + "s" for k in valid] + \
           [k.replace("_", "") for k in valid] + [k.upper() for k in valid] + ["spacing", "beta_matrix", "Kind"]
    key = draw(st.one_of(st.sampled_from(near), st.text(KEY_CHARS, min_size=1, max_size=12), st.integers(-5, 5)))
    assume(key not in valid and key != "")
    return key


@st.composite
def invalid_configs(draw):
    """(mutation kind, config dict, (dotted path, value) for Problem.replace or None, the valid base)."""
    base = draw(st.sampled_from(BASES))
    data = copy.deepcopy(base)
    leaves = [(p, v) for p, v in _leaves(data)]
    numeric = [(p, v) for p, v in leaves if _numeric(v)]
    kind = draw(st.sampled_from(["non_finite", "not_a_number", "out_of_range", "unknown_key", "huge_spacing",
                                 "missing", "bad_section", "bad_beta", "bad_kind", "bad_bool", "fraction_for_int"]))
    if kind == "non_finite":
        path, _ = draw(st.sampled_from(numeric))
        value = draw(NON_FINITE)
    elif kind == "not_a_number":
        path, _ = draw(st.sampled_from(numeric))
        value = draw(NOT_A_NUMBER)
        field = _field(data, path)
        if value is None:  # None is valid for an optional field (default None)
            assume(field.is_required() or field.default is not None)
    elif kind == "out_of_range":
        candidates = [(p, v) for p, v in numeric if len(p) >= 2 and _bounds(_field(data, p))]
        path, v = draw(st.sampled_from(candidates))
        bound_kind, bound = draw(st.sampled_from(_bounds(_field(data, path))))
        value = _outside(bound_kind, bound, isinstance(v, int) and _field(data, path).annotation is int, draw)
    elif kind == "unknown_key":
        sections = [()] + [(s,) for s in ("particles", "bed", "boundary", "vibration") if isinstance(data.get(s), dict)]
        if isinstance(data.get("solver"), dict):
            sections.append(("solver",))
            if isinstance(data["solver"].get("quadrature"), dict):
                sections.append(("solver", "quadrature"))
        if isinstance(data.get("closure"), dict):
            sections.append(("closure",))
        where = draw(st.sampled_from(sections))
        model = Problem if not where else _model_of(data, where + ("x",))
        key = draw(unknown_key(valid_keys(model)))
        node = data
        for k in where:
            node = node[k]
        node[key] = draw(st.one_of(st.floats(0.1, 1.0), st.text(max_size=3), st.just({})))
        return kind, data, (".".join(where + (str(key),)), 1.0) if isinstance(key, str) else None, base
    elif kind == "huge_spacing":
        fields = [p for p, _ in numeric if p[0] == "boundary" and "spacing" in str(p[-1])]
        assume(fields)
        path = draw(st.sampled_from(fields))
        value = draw(st.one_of(st.floats(101.0, 1.7e308), st.sampled_from([1e154, 1e155, math.inf, 1e308])))
    elif kind == "missing":
        required = [p for p, _ in leaves if len(p) == 2 and not isinstance(p[-1], int)
                    and p[0] in ("particles", "bed", "boundary", "vibration") and p[-1] != "kind"
                    and _field(data, p).is_required()]
        path = draw(st.sampled_from(required + [("particles",), ("bed",), ("boundary",), ("vibration",)]))
        node = data
        for k in path[:-1]:
            node = node[k]
        del node[path[-1]]
        return kind, data, None, base
    elif kind == "bad_section":
        path = (draw(st.sampled_from(["particles", "bed", "boundary", "vibration", "solver", "closure", "model"])),)
        value = draw(st.one_of(st.integers(), st.floats(), st.lists(st.integers(), max_size=2), st.booleans(),
                               st.just(None), st.text(max_size=5)))
        if path[0] == "model":
            assume(value is not None and not (isinstance(value, str) and value in registry.models))
        if path[0] == "closure" and isinstance(value, str):
            assume(value not in registry.closures)
    elif kind == "bad_beta":
        tensor = {"kind": "tensor", "beta": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}
        bad = draw(st.sampled_from(["asym", "neg", "huge", "shape", "nonfinite", "str"]))
        b = tensor["beta"]
        if bad == "asym":
            b[0][1] = draw(st.floats(0.01, 1.0))
        elif bad == "neg":
            b[2][2] = -draw(st.floats(1e-6, 10.0))
        elif bad == "huge":
            b[0][0] = b[1][1] = b[2][2] = draw(st.floats(1.0001e6, 1e300))
        elif bad == "shape":
            tensor["beta"] = draw(st.sampled_from([[[1.0, 0.0], [0.0, 1.0]], [1.0, 2.0, 3.0], [[1.0] * 3] * 4, [], 3.0]))
        elif bad == "nonfinite":
            b[draw(st.integers(0, 2))][draw(st.integers(0, 2))] = draw(NON_FINITE)
        else:
            b[1][1] = draw(st.sampled_from(["1", True, None, [1.0]]))
        data["vibration"] = tensor
        return kind, data, ("vibration", tensor), base
    elif kind == "bad_kind":
        path = (draw(st.sampled_from(["boundary", "vibration"])), "kind")
        value = draw(st.one_of(st.text(max_size=8), st.integers(), st.just(None), st.lists(st.text(max_size=2))))
        assume(not (isinstance(value, str) and value in list(registry.boundaries) + list(VIBRATIONS)))
    elif kind == "bad_bool":
        data.setdefault("solver", {})
        if not isinstance(data["solver"], dict):
            data["solver"] = {}
        path = ("solver", "error_estimate")
        value = draw(st.sampled_from([1, 0, "true", "yes", None, 1.0, "false", [True]]))
    else:  # fraction_for_int
        ints = [p for p, v in numeric if isinstance(v, int) and _field(data, p).annotation is int]
        ints += [("solver", "mesh_intervals"), ("solver", "degree")]
        path = draw(st.sampled_from(ints))
        data.setdefault("solver", {})
        value = draw(st.floats(0.01, 1000.0).filter(lambda x: not x.is_integer()))
    if len(path) > 1 and path[0] == "solver" and not isinstance(data.get("solver"), dict):
        data["solver"] = {}
    _set(data, path, value)
    dotted = ".".join(str(k) for k in path)
    return kind, data, (dotted, value) if all(isinstance(k, str) for k in path) else None, base


class _Dumper(yaml.SafeDumper):
    """Quotes strings that granmodel's YAML 1.2 reading would take for numbers (the string "1e3" stays one)."""


_EXPONENT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")
_Dumper.add_representer(str, lambda dumper, text: dumper.represent_scalar(
    "tag:yaml.org,2002:str", text, style='"' if _EXPONENT.match(text) else None))


def _dump(data: dict, fmt: str, tmp_path) -> object:
    path = tmp_path / f"fuzz.{fmt}"
    if fmt == "yaml":
        path.write_text(yaml.dump(data, Dumper=_Dumper))
    else:
        path.write_text(json.dumps(data, default=repr))
    return path


def _solve_cli(data: dict, fmt: str, tmp_path) -> None:
    """``granmodel solve`` of an invalid config: exit 1, one message and no traceback, no output file."""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    try:
        path = _dump(data, fmt, tmp_path)
    except (yaml.YAMLError, TypeError, ValueError):
        return
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(["solve", str(path), "--json", str(tmp_path / "out.json")])
    assert code == 1 and "Traceback" not in err.getvalue() and err.getvalue().startswith("error: "), err.getvalue()
    assert not (tmp_path / "out.json").exists()


@fuzz_settings()
@given(case=invalid_configs(), route=st.sampled_from(["dict", "dict", "file", "replace", "cli"]),
       fmt=st.sampled_from(["yaml", "json"]))
def test_mutated_configs_are_refused(case, route, fmt, tmp_path_factory):
    kind, data, replace, base = case
    event(f"mutation: {kind}")
    event(f"route: {route if route != 'replace' or replace is not None else 'dict'}")
    built = None
    with time_limit():
        if route == "cli":
            _solve_cli(data, fmt, tmp_path_factory.mktemp("cli"))
            return
        try:
            if route == "replace" and replace is not None:
                built = Problem.model_validate(base).replace(*replace)
            elif route == "file":
                try:
                    path = _dump(data, fmt, tmp_path_factory.mktemp("fuzz"))
                except (yaml.YAMLError, TypeError, ValueError):
                    built = Problem.model_validate(data)  # not serialisable: validate the dict itself
                else:
                    built = Problem.from_file(path)
            else:
                built = Problem.model_validate(data)
        except REFUSED:
            return
    pytest.fail(f"accepted an invalid input ({kind}, via {route}): {data!r} -> {built!r}")


# ------------------------------------------------------------------------------------------------
# corrupted files: any outcome but a typed error or a valid Problem is a failure
# ------------------------------------------------------------------------------------------------
def _toml(data: dict) -> str:
    lines = [f"{k} = {json.dumps(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, values in data.items():
        if isinstance(values, dict):
            lines.append(f"[{section}]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in values.items() if not isinstance(v, dict)]
    return "\n".join(lines) + "\n"


@st.composite
def corrupted_files(draw):
    base = draw(st.sampled_from(BASES))
    fmt = draw(st.sampled_from(["yaml", "json", "toml"]))
    if fmt == "yaml":
        text = yaml.safe_dump(base, default_flow_style=draw(st.booleans()))
    elif fmt == "json":
        text = json.dumps(base, indent=draw(st.sampled_from([None, 1])))
    else:
        text = _toml({k: v for k, v in base.items() if not (isinstance(v, dict) and any(
            isinstance(x, (dict, list)) for x in v.values()))})
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["delete", "insert", "duplicate_line", "truncate", "swap"]))
        i = draw(st.integers(0, max(0, len(text) - 1)))
        if op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 8)):]
        elif op == "insert":
            text = text[:i] + draw(st.text(st.sampled_from(list(":{}[],\"'#&*!-\n\t .eE0123456789abc")), min_size=1,
                                           max_size=6)) + text[i:]
        elif op == "duplicate_line":
            lines = text.split("\n")
            j = draw(st.integers(0, len(lines) - 1))
            lines.insert(j, lines[j])
            text = "\n".join(lines)
        elif op == "truncate":
            text = text[:i]
        else:
            j = draw(st.integers(0, max(0, len(text) - 1)))
            chars = list(text)
            if chars:
                chars[i], chars[j] = chars[j], chars[i]
            text = "".join(chars)
    return fmt, text


@fuzz_settings(max(30, fuzz_budget() // 10))
@given(case=corrupted_files())
def test_corrupted_config_files_give_a_typed_error_or_a_valid_problem(case, tmp_path_factory):
    fmt, text = case
    path = tmp_path_factory.mktemp("corrupt") / f"c.{fmt}"
    path.write_text(text)
    with time_limit():
        try:
            problem = Problem.from_file(path)
        except REFUSED:
            return
    assert isinstance(problem, Problem)  # an edit that left a valid config (e.g. a changed digit)


@fuzz_settings(max(30, fuzz_budget() // 10))
@given(base=st.sampled_from(BASES), fmt=st.sampled_from(["yaml", "json"]), data=st.data())
def test_a_repeated_key_is_always_refused(base, fmt, data, tmp_path_factory):
    """Any key written twice in one mapping, in any section, is an InputError naming it."""
    sections = [s for s, v in base.items() if isinstance(v, dict)]
    section = data.draw(st.sampled_from(sections))
    key = data.draw(st.sampled_from(list(base[section])))
    value = data.draw(st.one_of(st.just(base[section][key]), st.floats(0.1, 1.0)))
    path = tmp_path_factory.mktemp("dup") / f"d.{fmt}"
    if fmt == "yaml":
        text = yaml.safe_dump(base, default_flow_style=False)
        head = f"{section}:\n"
        text = text.replace(head, head + f"  {key}: {json.dumps(value)}\n", 1)
    else:
        text = json.dumps(base).replace(f'"{section}": {{', f'"{section}": {{"{key}": {json.dumps(value)}, ', 1)
    path.write_text(text)
    with time_limit(), pytest.raises(InputError, match=f"duplicate key '{key}'"):
        Problem.from_file(path)


# ------------------------------------------------------------------------------------------------
# CLI option parsers: a parsed option is finite and in range, or the error names the option
# ------------------------------------------------------------------------------------------------
OPTION_TEXT = st.one_of(st.text(st.sampled_from(list("0123456789.,:-+eEinfa x")), max_size=14),
                        st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=4).map(
                            lambda xs: ",".join(repr(x) for x in xs)),
                        st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.integers(-3, 20)).map(
                            lambda t: f"{t[0]}:{t[1]}:{t[2]}"))


@fuzz_settings(max(30, fuzz_budget() // 10))
@given(OPTION_TEXT)
def test_option_parsers_give_finite_in_range_values_or_name_the_option(text):
    nu = _values_option("--nu", 0.0, 0.65, lo_open=True, hi_open=True, what="solid fractions")
    s_end = _number_option("--s-end", 0.0, 1e4, lo_open=True)
    for check in (lambda t: _parse_values(t, "--values"), nu, s_end):
        try:
            out = check(text)
        except argparse.ArgumentTypeError as exc:
            assert str(exc)
            continue
        values = _parse_values(out, "--nu") if isinstance(out, str) else out if isinstance(out, list) else [out]
        assert values and all(math.isfinite(v) for v in values)
        if check is nu:
            assert all(0.0 < v < 0.65 for v in values)
        if check is s_end:
            assert 0.0 < values[0] <= 1e4
