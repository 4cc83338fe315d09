"""Issue 12: physical units in and out, results as labelled data, grid sweeps, one JSON shape, the schema,
CLI feedback options."""
from __future__ import annotations

import copy
import glob
import json
import math
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pytest
import xarray as xr
import yaml
from pydantic import ValidationError

from granmodel import Problem, Solution, grid_sweep, registry, solve, sweep
from granmodel.cli import main
from granmodel.io import FORMAT
from granmodel.parameters.problem import load_mapping
from granmodel.parameters.schema import input_fields, problem_json_schema
from granmodel.studies.sweep import GridResult, SweepResult
from granmodel.units import Scales, UnitsUnavailable, parse_scale, si_unit
from tests.conftest import FIG51

ROOT = Path(__file__).resolve().parents[1]
CONVEYOR = ROOT / "examples" / "conveyor_harmonic.toml"


@pytest.fixture(scope="module")
def conveyor():
    return solve(Problem.from_file(CONVEYOR))


# --- units ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("scale, powers, unit", [
    ("σ", (1, 0, 0), "m"), ("(σg)^½", (Fraction(1, 2), Fraction(1, 2), 0), "m/s"), ("σg", (1, 1, 0), "m²/s²"),
    ("ρ_p σ", (1, 0, 1), "kg/m²"), ("ρ_p σ (σg)^½", (Fraction(3, 2), Fraction(1, 2), 1), "kg/m/s"),
    ("ρ_p σ g", (1, 1, 1), "Pa"), ("ρ_p (σg)^{3/2}", (Fraction(3, 2), Fraction(3, 2), 1), "W/m²"),
    ("(σg)/σ", (0, 1, 0), "m/s²"), ("(σg)^½/σ", (Fraction(-1, 2), Fraction(1, 2), 0), "1/s"), ("1", (0, 0, 0), ""),
])
def test_scale_strings_parse_to_exponents_and_si_units(scale, powers, unit):
    got = parse_scale(scale)
    assert (got["σ"], got["g"], got["ρ_p"]) == tuple(Fraction(p) for p in powers)
    assert si_unit(scale) == unit


@pytest.mark.parametrize("bad", ["σ^", "(σg", "σ kg", "σ ) g", "^2"])
def test_unreadable_scales_are_errors_that_quote_the_scale(bad):
    with pytest.raises(ValueError, match="scale"):
        parse_scale(bad)


def test_every_declared_output_of_every_registered_model_has_a_readable_scale():
    for name in registry.models:
        model = registry.models[name]
        for out in tuple(model.summary_outputs) + tuple(model.profile_outputs):
            parse_scale(out.scale)  # raises on an unreadable scale
            assert out.long_name, (name, out.name)


def test_scales_agree_with_a_hand_conversion():
    sc = Scales(0.002, 9.81, 2500.0)
    v = math.sqrt(0.002 * 9.81)
    assert sc.to_si(0.596, "(σg)^½").to("m/s").magnitude == pytest.approx(0.596 * v, rel=1e-14)
    assert sc.to_si(3.0, "ρ_p σ (σg)^½").to("kg/(m*s)").magnitude == pytest.approx(3.0 * 2500 * 0.002 * v, rel=1e-14)
    assert sc.to_si(2.0, "ρ_p σ g").to("Pa").magnitude == pytest.approx(2.0 * 2500 * 0.002 * 9.81, rel=1e-14)
    assert sc.to_si(5.0, "σg").to("m**2/s**2").magnitude == pytest.approx(5.0 * 0.002 * 9.81, rel=1e-14)
    with pytest.raises(UnitsUnavailable, match="density"):
        Scales(0.002, 9.81).to_si(1.0, "ρ_p σ")


def test_solve_reports_the_conveyor_in_si_and_agrees_with_a_hand_conversion(tmp_path, capsys):
    assert main(["solve", str(CONVEYOR), "--json", str(tmp_path / "c.json")]) == 0
    text = capsys.readouterr().out
    data = json.loads((tmp_path / "c.json").read_text())
    u, flow, m_t = data["summary"]["u_t"], data["summary"]["mass_flow_t"], 5.0
    sigma, g, rho = 0.002, 9.81, 2500.0
    u_si = u * math.sqrt(sigma * g)
    flow_si = flow * rho * sigma * math.sqrt(sigma * g)
    assert flow == pytest.approx(m_t * u, rel=1e-12)  # ∫ν u dz with uniform u (Chapter 5)
    assert 0.08 < u_si < 0.09  # the hand conversion: ≈ 0.083 m/s
    assert data["summary_si"]["u_t"] == {"value": pytest.approx(u_si, rel=1e-12), "unit": "m/s"}
    assert data["summary_si"]["mass_flow_t"] == {"value": pytest.approx(flow_si, rel=1e-12), "unit": "kg/m/s"}
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("u_t "))
    assert f"{u_si:.6g} m/s" in line
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("mass_flow_t "))
    assert f"{flow_si:.6g} kg/m/s" in line


def test_a_dimensionless_problem_says_so_and_refuses_si(capsys):
    assert main(["solve", str(ROOT / "examples" / "fig5_1.yaml")]) == 0
    assert "dimensionless: lengths σ" in capsys.readouterr().out
    sol = solve(Problem.model_validate(FIG51))
    assert sol.summary_si() == {}
    with pytest.raises(UnitsUnavailable, match="particles.diameter_m"):
        sol.quantity("u_t")


# --- dimensional inputs ---------------------------------------------------------------------------
def _conveyor_config() -> dict:
    return load_mapping(CONVEYOR)


def test_quantity_strings_equal_si_numbers():
    cfg = _conveyor_config()
    text = Problem.model_validate(cfg)
    cfg["particles"].update(diameter_m=0.002, density_kg_m3=2500.0)
    cfg["vibration"].update(frequency_hz=40.0, amplitude_n_m=0.0005, amplitude_t_m=0.0008)
    numbers = Problem.model_validate(cfg)
    assert text == numbers
    cfg["particles"]["density_kg_m3"] = "2.5 g/cm^3"
    cfg["vibration"]["frequency_hz"] = "2400 rpm"  # revolutions per minute: 40 Hz
    assert Problem.model_validate(cfg).beta() == pytest.approx(numbers.beta(), rel=1e-12)


@pytest.mark.parametrize("section, key, value, message", [
    ("particles", "diameter_m", "2 kg", "expects a length"),
    ("particles", "diameter_m", "0.002", "expects a length"),  # a number in a string is not a length
    ("vibration", "frequency_hz", "40 m", "expects a frequency"),
    ("vibration", "amplitude_n_m", "half a mm", "cannot read"),
    # strings on which pint's parser raises tokenize.TokenError, AssertionError, ZeroDivisionError (a fuzzed
    # config found the first: it escaped as a TokenError instead of a validation error naming the field)
    ("vibration", "amplitude_n_m", "(2 mm", "cannot read"),
    ("vibration", "amplitude_n_m", "\rR5x$!P", "cannot read"),
    ("particles", "diameter_m", "k/0", "cannot read"),
    ("bed", "mass_holdup", "3 m", "a hold-up is m_t"),
    ("bed", "mass_holdup", "5", "not a"),
    ("bed", "gravity_m_s2", "9.81 m/s", "expects a acceleration"),
])
def test_wrong_dimensions_name_the_field_and_what_it_expects(section, key, value, message):
    cfg = _conveyor_config()
    cfg[section][key] = value
    with pytest.raises(ValidationError) as err:
        Problem.model_validate(cfg)
    text = str(err.value)
    assert key in text and message in text


def test_hold_up_as_layers_and_as_mass_per_area():
    cfg = _conveyor_config()
    cfg["bed"]["mass_holdup"] = "6 layers"
    assert Problem.model_validate(cfg).bed.mass_holdup == pytest.approx(6 * math.pi / 6, rel=1e-15)
    cfg["bed"]["mass_holdup"] = "25 kg/m^2"
    assert Problem.model_validate(cfg).bed.mass_holdup == pytest.approx(25 / (2500 * 0.002), rel=1e-14)
    cfg["particles"]["density_kg_m3"] = None
    with pytest.raises(ValidationError, match="particles.density_kg_m3"):
        Problem.model_validate(cfg)


def test_gravity_lives_on_the_bed_and_the_old_place_is_a_clear_error():
    cfg = _conveyor_config()
    base = Problem.model_validate(cfg)
    cfg["bed"]["gravity_m_s2"] = 2 * 9.81
    np.testing.assert_allclose(Problem.model_validate(cfg).beta(), base.beta() / 2, rtol=1e-14)
    cfg = _conveyor_config()
    cfg["vibration"]["gravity_m_s2"] = 9.81
    with pytest.raises(ValidationError, match="moved to bed.gravity_m_s2"):
        Problem.model_validate(cfg)


# --- results as data ------------------------------------------------------------------------------
def test_solution_round_trips_through_json_netcdf_and_csv(conveyor, tmp_path):
    conveyor.to_json(tmp_path / "s.json")
    loaded = Solution.from_json(tmp_path / "s.json")
    assert loaded.summary == conveyor.summary and loaded.problem == conveyor.problem
    assert loaded.status == conveyor.status and loaded.to_dict()["flags"] == conveyor.to_dict()["flags"]
    for key, value in conveyor.profiles.items():
        np.testing.assert_array_equal(loaded.profiles[key], value)
    with pytest.raises(ValueError, match="no field to evaluate"):
        loaded.evaluate("nu", 1.0)

    conveyor.to_netcdf(tmp_path / "s.nc")
    back = Solution.from_netcdf(tmp_path / "s.nc")
    assert back.summary == conveyor.summary and back.problem == conveyor.problem
    xr.testing.assert_identical(xr.open_dataset(tmp_path / "s.nc", engine="scipy").load(), conveyor.to_xarray())

    conveyor.to_csv(tmp_path / "s.csv")
    frame = pd.read_csv(tmp_path / "s.csv", comment="#", index_col=0)
    pd.testing.assert_frame_equal(frame, conveyor.to_dataframe(), check_exact=True)


def test_to_xarray_labels_every_variable_and_converts_to_si(conveyor):
    ds = conveyor.to_xarray()
    assert ds["z"].attrs["units"] == "σ" and ds["u_t"].attrs["long_name"] == "mean velocity along t"
    for name in ds.variables:
        assert {"long_name", "units", "scale", "symbol"} <= set(ds[name].attrs), name
    si = conveyor.to_xarray("si")
    v = math.sqrt(0.002 * 9.81)
    assert si["z"].attrs["units"] == "m"
    np.testing.assert_allclose(si["z"].values, ds["z"].values * 0.002, rtol=1e-15)
    np.testing.assert_allclose(si["T"].values, ds["T"].values * 0.002 * 9.81, rtol=1e-15)
    assert float(si["summary_u_t"]) == pytest.approx(conveyor.summary["u_t"] * v, rel=1e-14)
    assert si["summary_u_t"].attrs["units"] == "m/s" and si["nu"].attrs["units"] == "1"
    assert json.loads(ds.attrs["problem"]) == conveyor.problem.model_dump(mode="json", by_alias=True)


@pytest.fixture(scope="module")
def theta_sweep():
    return sweep(Problem.model_validate(FIG51), "vibration.theta_deg", [0.0, 45.0, 90.0], progress=False)


def test_sweep_json_records_everything_and_reruns_to_the_same_table(theta_sweep, tmp_path):
    theta_sweep.to_json(tmp_path / "w.json")
    data = json.loads((tmp_path / "w.json").read_text())
    assert data["format"] == FORMAT and data["kind"] == "sweep" and data["granmodel_version"]
    assert data["problem"] == theta_sweep.problem.model_dump(mode="json", by_alias=True)
    assert all(type(c) is bool for c in data["table"]["converged"])  # booleans stay booleans
    for point, sol in zip(data["points"], theta_sweep.solutions):
        assert point["summary"]["T_sqrt_base"] == sol.summary["T_sqrt_base"]
        assert point["flags"] == list(sol.flags) + [n for n in sol.limit_notes if n not in sol.flags]
        assert point["solver"]["iterations"] == sol.solver.iterations
    loaded = SweepResult.from_json(tmp_path / "w.json")
    pd.testing.assert_frame_equal(loaded.to_dataframe(), theta_sweep.to_dataframe(), check_exact=True)
    again = loaded.rerun().to_dataframe()
    numeric = [c for c in again.columns if again[c].dtype.kind == "f"]
    np.testing.assert_allclose(again[numeric].to_numpy(), theta_sweep.to_dataframe()[numeric].to_numpy(),
                               rtol=1e-9, atol=1e-12)


def test_sweep_dataframe_and_xarray_round_trip_through_csv_and_netcdf(theta_sweep, tmp_path):
    frame = theta_sweep.to_dataframe()
    assert frame.index.name == "vibration.theta_deg" and frame["converged"].dtype == bool
    theta_sweep.to_csv(tmp_path / "w.csv")
    back = pd.read_csv(tmp_path / "w.csv", comment="#", index_col=0, keep_default_na=False,
                       na_values={c: ["", "NaN"] for c in frame.columns if c not in ("status", "flags")})
    pd.testing.assert_frame_equal(back, frame, check_exact=True)
    ds = theta_sweep.to_xarray()
    assert ds["beta"].attrs["units"] == "σ" and ds["beta"].attrs["symbol"] == r"$\beta$"
    ds.to_netcdf(tmp_path / "w.nc", engine="scipy")
    xr.testing.assert_identical(xr.open_dataset(tmp_path / "w.nc", engine="scipy").load(), ds)


def test_sweep_in_si_converts_each_point_with_its_own_scales():
    cfg = copy.deepcopy(FIG51)
    cfg["particles"]["diameter_m"] = 0.001
    result = sweep(Problem.model_validate(cfg), "particles.diameter_m", [0.001, 0.004], progress=False)
    si = result.to_dataframe("si")
    dimensionless = result.to_dataframe()
    np.testing.assert_allclose(si["beta"].to_numpy(), dimensionless["beta"].to_numpy() * [0.001, 0.004], rtol=1e-14)
    assert si.attrs["units"]["beta"] == "m" and si.attrs["units"]["nu_base"] == "1"


def test_grid_sweep_matches_independent_solves_and_round_trips(tmp_path):
    base = Problem.model_validate(FIG51)
    axes = {"vibration.theta_deg": [0.0, 60.0], "vibration.energy": [2.0, 3.0, 4.0]}
    grid = grid_sweep(base, axes, progress=False)
    assert grid.shape == (2, 3) and grid.complete and not grid.failures
    beta = grid.array("beta")
    for i, theta in enumerate(axes["vibration.theta_deg"]):
        for j, energy in enumerate(axes["vibration.energy"]):
            alone = solve(base.replace("vibration.theta_deg", theta).replace("vibration.energy", energy))
            assert beta[i, j] == pytest.approx(alone.summary["beta"], rel=1e-8)
    ds = grid.to_xarray()
    assert ds["beta"].dims == ("vibration.theta_deg", "vibration.energy")
    assert float(ds["beta"].sel({"vibration.theta_deg": 60.0, "vibration.energy": 3.0})) == beta[1, 1]
    grid.to_json(tmp_path / "g.json")
    loaded = GridResult.from_json(tmp_path / "g.json")
    np.testing.assert_array_equal(loaded.array("beta"), beta)
    assert loaded.problem == base and loaded.statuses == grid.statuses


def test_grid_sweep_validates_every_point_first():
    with pytest.raises(Exception, match="vibration.energy"):
        grid_sweep(Problem.model_validate(FIG51), {"vibration.theta_deg": [0.0], "vibration.energy": [1.0, -1.0]},
                   progress=False)


def test_cli_grid_sweep_prints_every_point_and_writes_json(tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(FIG51))
    out = tmp_path / "g.json"
    code = main(["sweep", str(cfg), "--field", "vibration.theta_deg", "--values", "0,90",
                 "--field", "vibration.energy", "--values", "2,4", "--json", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert text.count("converged") == 4
    data = json.loads(out.read_text())
    assert data["kind"] == "grid" and len(data["points"]) == 4 and data["complete"] is True
    assert main(["rerun", str(out), "--quiet"]) == 0
    assert "largest relative change" in capsys.readouterr().out


def test_every_command_writes_the_one_json_shape(tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(FIG51))
    runs = {"solution": ["solve", str(cfg)], "sweep": ["sweep", str(cfg), "--field", "vibration.theta_deg",
                                                      "--values", "0,10", "--quiet"],
            "relaxation": ["relax", "--restitution", "0.8"], "shear": ["shear", "--restitution", "0.8", "--nu", "0.2"],
            "validation": ["validate", "--boundaries", "flat", "--examples", "2", "--quiet"]}
    for kind, argv in runs.items():
        out = tmp_path / f"{kind}.json"
        assert main(argv + ["--json", str(out)]) == 0, kind
        data = json.loads(out.read_text())
        assert (data["format"], data["kind"]) == (FORMAT, kind)
        assert data["granmodel_version"]


# --- schema ---------------------------------------------------------------------------------------
def _examples() -> list:
    return sorted(glob.glob(str(ROOT / "examples" / "*.yaml")) + glob.glob(str(ROOT / "examples" / "*.toml"))
                  + glob.glob(str(ROOT / "granmodel" / "data" / "*.yaml")))


@pytest.mark.parametrize("path", _examples(), ids=lambda p: Path(p).name)
def test_schema_validates_every_shipped_example(path):
    schema = problem_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    errors = list(jsonschema.Draft202012Validator(schema).iter_errors(load_mapping(path)))
    assert not errors, [f"{list(e.path)}: {e.message}" for e in errors]


def test_schema_rejects_what_the_models_reject():
    schema = problem_json_schema()
    validator = jsonschema.Draft202012Validator(schema)
    bad = copy.deepcopy(FIG51)
    bad["closure"] = "isotropik"
    assert list(validator.iter_errors(bad))
    bad = copy.deepcopy(FIG51)
    bad["vibration"] = {"kind": "harmonic", "energy": 4}
    assert list(validator.iter_errors(bad))


def test_every_schema_field_has_a_description_and_vibration_kinds_are_discriminated():
    schema = problem_json_schema()
    missing = [path for path, description in input_fields(schema) if not description]
    assert not missing
    assert len(input_fields(schema)) > 40
    assert set(schema["properties"]["vibration"]["discriminator"]["mapping"]) == {"statistical", "harmonic", "tensor"}
    assert schema["properties"]["boundary"]["discriminator"]["propertyName"] == "kind"


# --- feedback -------------------------------------------------------------------------------------
def test_version_on_the_top_level_and_on_every_command(capsys):
    from granmodel import __version__

    for argv in (["--version"], ["solve", "--version"], ["sweep", "--version"], ["figures", "--version"],
                 ["dem", "--version"]):
        assert main(argv) == 0
        assert capsys.readouterr().out.strip() == f"granmodel {__version__}"


def test_verbose_and_quiet_set_the_log_level(tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(FIG51))
    assert main(["solve", str(cfg)]) == 0
    assert "solving" in capsys.readouterr().err  # INFO by default
    assert main(["solve", str(cfg), "--quiet"]) == 0
    assert "solving" not in capsys.readouterr().err
    assert main(["solve", str(cfg), "-v"]) == 0
    assert "INFO granmodel" in capsys.readouterr().err


def test_unknown_figure_is_an_input_error(tmp_path, capsys):
    assert main(["figures", "--only", "7.1", "--out", str(tmp_path)]) == 1
    assert "7.1" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_quantities_table_lists_inputs_and_outputs(capsys):
    assert main(["quantities"]) == 0
    text = capsys.readouterr().out
    for needle in ("particles.diameter_m", "bed.mass_holdup", "mass_flow_t", "kg/m/s", "(σg)^½"):
        assert needle in text


def test_importing_granmodel_does_not_touch_the_matplotlib_backend():
    code = ("import matplotlib; before = matplotlib.get_backend(); import granmodel, granmodel.cli, "
            "granmodel.solution; assert matplotlib.get_backend() == before, matplotlib.get_backend()")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_a_missing_optional_part_and_a_failed_run_are_not_internal_errors():
    from granmodel.cli import EXIT_FLAGGED, EXIT_INPUT, _classify
    from granmodel.dem.engine import LammpsUnavailableError
    from granmodel.errors import GranmodelError

    code, message, hint = _classify(LammpsUnavailableError('LAMMPS is not installed: pip install "granmodel[dem]"'))
    assert code == EXIT_INPUT and "pip install" in message and "internal" not in message and "extra" in hint
    code, message, _ = _classify(GranmodelError("the MPI run on 2 ranks failed (mpiexec exit code 1)"))
    assert code == EXIT_FLAGGED and "internal" not in message


def test_importing_and_solving_with_plain_numbers_leaves_pint_unimported():
    """pint (and the dask it imports) is ~0.5 s of a process's start: loaded only where a quantity string,
    a Quantity or an SI result needs it."""
    script = ("import sys; from granmodel import Problem, solve; "
              "p = Problem.model_validate({'closure': 'isotropic', 'particles': {'restitution': 0.9}, "
              "'bed': {'mass_holdup': 5}, 'boundary': {'kind': 'square', 'spacing_t': 0.22, 'size_ratio': 1, "
              "'restitution': 0.9}, 'vibration': {'energy': 4, 'theta_deg': 54.74}}); "
              "s = solve(p); assert s.converged; print('pint' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"
