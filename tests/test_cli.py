"""Command line: solve writes the documented JSON, list/schema work, bad input exits non-zero."""
import json

import yaml

from granmodel.cli import main
from tests.conftest import FIG51


def test_solve_writes_json_and_plot(tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(FIG51))
    out, png = tmp_path / "o.json", tmp_path / "o.png"
    assert main(["solve", str(cfg), "--json", str(out), "--plot", str(png)]) == 0
    data = json.loads(out.read_text())
    assert data["summary"]["converged"] is True
    assert set(data["solver"]) >= {"converged", "iterations", "residual", "mesh_points", "wall_time_s"}
    assert png.stat().st_size > 10_000
    assert "T_sqrt_base" in capsys.readouterr().out


def test_solve_prints_the_anisotropic_summary(tmp_path, capsys):
    cfg = tmp_path / "a.yaml"
    cfg.write_text(yaml.safe_dump({**FIG51, "closure": "anisotropic",
                                   "vibration": {**FIG51["vibration"], "phase_nt_deg": 0.0}}))
    assert main(["solve", str(cfg), "--json", str(tmp_path / "a.json")]) == 0
    text = capsys.readouterr().out
    for key in ("T_n_base", "T_tau_base", "u_t_top", "mass_flow_t"):
        assert key in text
    assert json.loads((tmp_path / "a.json").read_text())["summary"]["mass_flow_t"] > 0.0


def test_list_shows_builtin_plugins(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for name in ("isotropic", "flat", "square", "skew", "lun_savage"):
        assert name in text


def test_schema_lists_every_boundary_kind(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    kinds = {d["properties"]["kind"]["const"] for name, d in schema["$defs"].items() if name.endswith("Parameters")}
    assert kinds >= {"flat", "square", "skew"}  # plus any installed plugin kinds


def test_invalid_config_exits_with_message(tmp_path, capsys):
    bad = json.loads(json.dumps(FIG51))
    bad["boundary"]["spacing_t"] = bad["boundary"]["spacing_alpha"] = 0.4
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(bad))
    assert main(["solve", str(cfg)]) == 1
    assert "no-touch" in capsys.readouterr().err


def test_sweep_prints_table_and_writes_json(tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(FIG51))
    out = tmp_path / "s.json"
    assert main(["sweep", str(cfg), "--field", "vibration.theta_deg", "--values", "0:90:4", "--quiet",
                 "--json", str(out)]) == 0
    table = json.loads(out.read_text())["table"]
    assert len(table["T_sqrt_base"]) == 4 and table["T_sqrt_base"][0] > table["T_sqrt_base"][-1]


def test_relax_and_shear_commands(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["relax", "--restitution", "0.8", "--json", str(out), "--plot", str(tmp_path / "r.png")]) == 0
    data = json.loads(out.read_text())
    assert data["tau"][0] == 1.0 and data["tau"][-1] < 1.0
    assert main(["shear", "--restitution", "0.8", "--nu", "0.1,0.3", "--json", str(tmp_path / "s.json")]) == 0
    rows = json.loads((tmp_path / "s.json").read_text())["points"]
    assert rows[1]["R"] > rows[0]["R"] and all(r["converged"] for r in rows)
    assert main(["relax", "--restitution", "0.8", "--kappa0", "1,1,2,0,0,0"]) == 1  # trace ≠ 3
    assert "tr/3 = 1" in capsys.readouterr().err


def test_figures_command_writes_selected_figures(tmp_path):
    assert main(["figures", "--out", str(tmp_path), "--only", "2.1,2.9", "--quiet"]) == 0
    assert (tmp_path / "fig2_1.png").exists() and (tmp_path / "fig2_9.json").exists()
    assert not (tmp_path / "fig5_8.png").exists()
