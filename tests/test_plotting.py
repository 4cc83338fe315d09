"""Plots: every axis the CLI or ``figures`` draws is labelled (symbol, and a unit in brackets where the
quantity has one), SI labels for a problem with a particle size, Figs 6.1/6.3 as probability densities,
sweeps with gaps and panels, grid maps, titles stating the case, and a library that leaves the user's
matplotlib backend alone.

Figures are caught as they are written (``granmodel.plotting.save`` → ``atomic_savefig``), so the
checks see exactly what the commands write."""
import logging
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import granmodel.plotting as plotting
from granmodel import registry
from granmodel.cli import main
from granmodel.errors import InputError
from granmodel.figures import check_only, figure_list, figure_numbers, make_figures
from granmodel.models.base import Output
from granmodel.parameters.problem import Problem
from granmodel.plotting import (
    FIELD_LABELS,
    case_title,
    field_label,
    moves,
    plot_grid,
    plot_solution,
    plot_sweep_result,
)
from granmodel.simulation import solve
from granmodel.studies.sweep import sweep
from granmodel.units import DEGREE, VELOCITY, axis_label, parse_scale
from tests.conftest import FIG51

ROOT = Path(__file__).resolve().parents[1]
E_EW = "particles.restitution,boundary.restitution"
CONVEYOR = ROOT / "examples" / "conveyor_harmonic.toml"
DRIVEN = {**FIG51, "vibration": {**FIG51["vibration"], "phase_nt_deg": 0.0}}  # the floor conveys along t

# Pure numbers drawn by the Chapter 2 and 6.1/6.3 figures (defined ratios, no scale to state).
DIMENSIONLESS_FIGURE_LABELS = {
    r"$R = \sigma u'/T^{1/2}$", r"$P_{11}/P_{22}$", r"$P_{33}/P_{22}$",
    r"$C_n/T^{1/2}$", r"$C_t/T^{1/2}$", r"$T^{1/2}P(C_n)$", r"$T^{1/2}P(C_t)$",
}


def _dimensionless(scale: str) -> bool:
    return scale.strip() != DEGREE and not any(parse_scale(scale).values())


def _unitless_labels() -> set:
    """Labels allowed without '[unit]': declared dimensionless outputs, dimensionless input fields."""
    labels = set(DIMENSIONLESS_FIGURE_LABELS)
    for name in registry.models:
        model = registry.models[name]
        for out in tuple(model.summary_outputs) + tuple(model.profile_outputs):
            if _dimensionless(out.scale):
                labels.add(axis_label(out))
    labels |= {field_label(p) for p, (_, unit) in FIELD_LABELS.items() if not unit}
    labels.add(field_label(E_EW))
    return labels


UNITLESS = _unitless_labels()
UNIT = re.compile(r"\[[^\]]+\]\s*$")


def _label_ok(label: str) -> bool:
    """A unit in brackets at the end, or every comma-separated symbol a known pure number."""
    return bool(UNIT.search(label)) or all(part.strip() in UNITLESS for part in label.split(", "))


def _holds_data(ax) -> bool:
    lines = [ln for ln in ax.lines if np.size(ln.get_xdata()) and np.any(np.isfinite(np.asarray(ln.get_ydata(), float)))]
    return bool(lines or ax.collections)


def _shared_label(ax, which: str) -> str:
    """The axis label of ``ax`` or of an axes sharing that axis (shared y panels label the first)."""
    group = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
    for other in [ax] + list(group.get_siblings(ax)):
        label = other.get_xlabel() if which == "x" else other.get_ylabel()
        if label.strip():
            return label
    return ""


def label_problems(fig) -> list:
    """Every axis holding data without a label, or with a label that names no unit."""
    problems = []
    for k, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        if hasattr(ax, "_colorbar"):
            labels = [("colour bar", ax.get_ylabel() or ax.get_xlabel())]
        elif _holds_data(ax):
            labels = [("x", _shared_label(ax, "x")), ("y", ax.get_ylabel() or _shared_label(ax, "y"))]
        else:
            continue
        for which, label in labels:
            if not label.strip():
                problems.append(f"axes {k}: no {which} label")
            elif not _label_ok(label):
                problems.append(f"axes {k}: {which} label {label!r} states no unit and is not a known pure number")
    if not (fig._suptitle and fig._suptitle.get_text().strip()):
        problems.append("no title")
    return problems


class Caught:
    """Figures written through granmodel.plotting.save, by file name."""

    def __init__(self, monkeypatch):
        self.figures = {}
        real = plotting.atomic_savefig

        def record(fig, path, **kwargs):
            self.figures[Path(path).name] = fig
            return real(fig, path, **kwargs)

        monkeypatch.setattr(plotting, "atomic_savefig", record)


@pytest.fixture
def caught(monkeypatch):
    return Caught(monkeypatch)


@pytest.fixture
def config(tmp_path):
    cfg = tmp_path / "fig51.yaml"
    cfg.write_text(yaml.safe_dump(FIG51))
    return cfg


# --- the library leaves matplotlib's state alone -------------------------------------------------------
def test_importing_and_plotting_keep_the_users_backend_and_never_load_pyplot(tmp_path):
    code = ("import sys, matplotlib\n"
            "import granmodel.plotting, granmodel.figures\n"
            "from granmodel.models.base import Output\n"
            "fig = granmodel.plotting.plot_curves([0, 1], [{'y': [1, 2], 'output': Output('nu', 'ν', '1', r'$\\nu$'),"
            " 'label': 'x'}], 'vibration.energy', sys.argv[1])\n"
            "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules, type(fig).__name__)\n")
    env = {**os.environ, "MPLBACKEND": "svg"}
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path / "f.png")], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["svg", "False", "Figure"]
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- what the CLI writes -------------------------------------------------------------------------------
def test_every_plot_of_solve_sweep_grid_and_demo_is_labelled_with_units(tmp_path, config, caught):
    assert main(["solve", str(config), "--plot", str(tmp_path / "solve.png")]) == 0
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    assert main(["sweep", str(config), "--field", E_EW, "--values", "0.9,1.0", "--quiet",
                 "--plot", str(tmp_path / "sweep.png")]) == 2
    assert main(["sweep", str(config), "--field", "vibration.theta_deg", "--values", "0,45", "--field",
                 "vibration.energy", "--values", "3,4", "--quiet", "--plot", str(tmp_path / "grid.png")]) == 0
    assert set(caught.figures) == {"solve.png", "demo.png", "sweep.png", "grid.png"}
    for name, fig in caught.figures.items():
        assert label_problems(fig) == [], name
    sweep_fig = caught.figures["sweep.png"]
    assert sweep_fig.axes[0].get_xlabel() == "$e$ = $e_w$"
    assert [ax.get_ylabel() for ax in sweep_fig.axes[:3]] == [
        r"$T^{1/2}(0)$ [$(\sigma g)^{1/2}$]", r"$\nu(0)$", r"$\beta$ [$\sigma$]"]
    grid_fig = caught.figures["grid.png"]
    assert grid_fig.axes[0].get_xlabel() == "$E$" and grid_fig.axes[0].get_ylabel() == r"$\theta$ [°]"


def test_relax_and_shear_plots_are_labelled(tmp_path, caught):
    assert main(["relax", "--restitution", "0.8", "--plot", str(tmp_path / "relax.png")]) == 0
    assert main(["shear", "--restitution", "0.8", "--nu", "0.1,0.3", "--plot", str(tmp_path / "shear.png")]) == 0
    assert set(caught.figures) == {"relax.png", "shear.png"}
    for name, fig in caught.figures.items():
        assert label_problems(fig) == [], name


# --- what `figures` writes -----------------------------------------------------------------------------
FAST_FIGURES = ["2.1", "2.5", "2.9", "2.10", "5.1", "5.8", "6.1", "6.5", "6.37"]  # one of each kind, ~25 s


@pytest.fixture(scope="module")
def fast_figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    with pytest.MonkeyPatch.context() as mp:
        got = Caught(mp)
        assert make_figures(out, only=FAST_FIGURES, progress=False) == []
    return got.figures


def test_figures_of_every_kind_have_labelled_axes_and_the_case_in_the_title(fast_figures):
    assert set(fast_figures) == {"fig2_1.png", "fig2_5.png", "fig2_9.png", "fig2_10.png", "fig5_1_5_2.png",
                                 "fig5_8.png", "fig6_1_6_3.png", "fig6_5_6_6_6_7_6_8.png", "fig6_37.png"}
    for name, fig in fast_figures.items():
        assert label_problems(fig) == [], name
    profile = fast_figures["fig6_5_6_6_6_7_6_8.png"]
    assert [ax.get_xlabel() for ax in profile.axes] == [
        r"$T^{1/2}$ [$(\sigma g)^{1/2}$]", r"$\nu$", r"$T_n^{1/2}$ [$(\sigma g)^{1/2}$]",
        r"$T_t^{1/2}$ [$(\sigma g)^{1/2}$]", r"$T_\tau^{1/2}$ [$(\sigma g)^{1/2}$]"]
    assert profile.axes[0].get_ylabel() == r"$z$ [$\sigma$]"
    title = profile._suptitle.get_text()
    assert "anisotropic model" in title and r"$\theta$ varied" in title and "$m_t$ = 5" in title
    motion = fast_figures["fig6_37.png"]  # velocities left, the mass flow on a twin axis
    assert [ax.get_ylabel() for ax in motion.axes] == [
        r"$u_t(0)$, $u_{t,top}$ [$(\sigma g)^{1/2}$]", r"$\int\nu u_t\,dz$ [$\rho_p \sigma (\sigma g)^{1/2}$]"]
    assert "$E$ = 4" in motion._suptitle.get_text() and r"$\xi_{nt}$ = 0°" in motion._suptitle.get_text()


def test_figures_6_1_and_6_3_are_densities_in_the_plotted_variable_with_a_legend(fast_figures):
    fig = fast_figures["fig6_1_6_3.png"]
    axes = [ax for ax in fig.axes if ax.lines]
    assert [ax.get_xlabel() for ax in axes] == [r"$C_n/T^{1/2}$", r"$C_t/T^{1/2}$"]
    for ax in axes:
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["theory (2.88)–(2.90)", "Gaussian"]
        assert [ln.get_linestyle() for ln in ax.lines] == ["-", "--"]
        for line in ax.lines:
            area = np.trapezoid(line.get_ydata(), line.get_xdata())
            assert abs(area - 1.0) < 1e-3, (ax.get_xlabel(), line.get_label(), area)
    normal = axes[0].lines[0].get_ydata()
    assert np.max(np.abs(normal - axes[0].lines[1].get_ydata())) > 0.01  # θ = 0: far from Gaussian (Fig 6.1)
    assert "$E$ = 4" in fig._suptitle.get_text() and r"$\theta$ = 0°" in fig._suptitle.get_text()


def test_figures_log_which_figure_what_it_wrote_and_how_long(tmp_path, caplog):
    with caplog.at_level(logging.INFO, logger="granmodel.figures"):
        make_figures(tmp_path, only=["2.1"], progress=False)
    messages = [r.getMessage() for r in caplog.records if r.name.startswith("granmodel.figures")]
    assert len(messages) == 1
    assert re.fullmatch(r"Fig 2\.1: wrote .*fig2_1\.png, .*fig2_1\.json \(\d+\.\d s\)", messages[0]), messages


def test_figure_list_names_every_figure_and_unknown_numbers_stay_errors():
    listed = figure_list()
    assert [n for n, _ in listed] == figure_numbers()
    assert all(title.strip() for _, title in listed)
    assert dict(listed)["6.38"].startswith("θ of the largest mass flow")
    with pytest.raises(InputError, match="unknown figure number"):
        check_only(["7.1"])


@pytest.mark.slow
def test_every_figure_is_labelled(tmp_path, caught):
    """All of `granmodel figures` (a few minutes): every axis of every figure labelled, with units."""
    make_figures(tmp_path, progress=False)
    written = {p.name for p in tmp_path.glob("*.png")}
    assert set(caught.figures) == written and len(written) > 60
    problems = {name: label_problems(fig) for name, fig in caught.figures.items()}
    assert {k: v for k, v in problems.items() if v} == {}


# --- plot_solution, units and titles ------------------------------------------------------------------
def test_a_problem_with_a_particle_size_is_plotted_in_si_and_the_velocity_panel_appears():
    sol = solve(Problem.from_file(CONVEYOR))
    assert sol.converged and moves(sol)
    fig = plot_solution(sol)
    assert label_problems(fig) == []
    assert [ax.get_xlabel() for ax in fig.axes] == [r"$T^{1/2}$ [m/s]", r"$\nu$", r"$u_t$, $u_\tau$ [m/s]"]
    assert fig.axes[0].get_ylabel() == "$z$ [m]"
    sigma, g = sol.problem.particles.diameter_m, sol.problem.bed.gravity_m_s2
    u_line = fig.axes[2].lines[0]
    assert u_line.get_xdata()[0] == pytest.approx(sol.summary["u_t"] * math.sqrt(sigma * g), rel=1e-9)
    assert np.max(u_line.get_ydata()) <= 1.5 * sol.summary["beta"] * sigma * (1 + 1e-9)  # z in m, up to 1.5 β
    title = fig._suptitle.get_text()
    assert "harmonic, $f$ = 40 Hz" in title and "$A_{n}$ = 0.5 mm" in title and "$A_{t}$ = 0.8 mm" in title
    assert r"$\sigma$ = 2 mm" in title and "skew array" in title and r"$\Delta_t$ = 0.2" in title
    plain = plot_solution(sol, si=False)
    assert [ax.get_xlabel() for ax in plain.axes][0] == r"$T^{1/2}$ [$(\sigma g)^{1/2}$]"
    assert plain.axes[0].get_ylabel() == r"$z$ [$\sigma$]"


def test_si_is_refused_without_a_particle_size():
    from granmodel.units import UnitsUnavailable

    sol = solve(Problem.model_validate(FIG51))
    with pytest.raises(UnitsUnavailable, match="diameter"):
        plot_solution(sol, si=True)
    assert plot_solution(sol).axes[0].get_ylabel() == r"$z$ [$\sigma$]"  # si=None: dimensionless


def test_velocity_panel_only_when_the_bed_moves_and_component_temperatures_for_anisotropic_beds():
    still = solve(Problem.model_validate(FIG51))  # ξ_nt = 90°: no slip (round-off only)
    assert not moves(still) and abs(still.summary["slip"]) < 1e-12
    assert len(plot_solution(still).axes) == 2
    aniso = solve(Problem.model_validate({**DRIVEN, "closure": "anisotropic"}))
    assert moves(aniso)
    fig = plot_solution(aniso)
    assert label_problems(fig) == []
    assert fig.axes[3].get_xlabel() == r"$T_n^{1/2}$, $T_t^{1/2}$, $T_\tau^{1/2}$, $T^{1/2}$ [$(\sigma g)^{1/2}$]"
    assert [ln.get_label() for ln in fig.axes[3].lines] == [r"$T_n^{1/2}$", r"$T_t^{1/2}$", r"$T_\tau^{1/2}$",
                                                            r"$T^{1/2}$"]
    assert np.sqrt(aniso.profiles["T_n"][0]) == pytest.approx(fig.axes[3].lines[0].get_xdata()[0])


def test_case_title_states_the_statistical_vibration_and_what_varies():
    problem = Problem.model_validate(FIG51)
    title = case_title(problem)
    for part in ("isotropic model, isotropic closure", "$e$ = 0.9", "$e_w$ = 0.9", "$m_t$ = 5", "square array",
                 r"$\Delta$ = 0.22", "$E$ = 4", r"$\theta$ = 54.74°", r"$\phi$ = 0°", r"$\xi_{nt}$ = 90°",
                 r"$\xi_{n\tau}$ = 90°"):
        assert part in title, part
    other = problem.replace("vibration.energy", 9.0)
    both = case_title([problem, other], vary=["vibration.theta_deg"])
    assert "$E$ varied" in both and r"$\theta$ varied" in both and "$E$ = 4" not in both
    assert "flat floor" in case_title(problem.replace("boundary", {"kind": "flat", "restitution": 0.8}))


# --- sweeps and grids ---------------------------------------------------------------------------------
def test_sweep_plot_has_a_panel_per_quantity_gaps_at_failed_points_and_twin_axes():
    result = sweep(Problem.model_validate(FIG51), E_EW, [0.9, 1.0], progress=False)
    assert [s.converged for s in result.solutions] == [True, False]
    fig = plot_sweep_result(result)
    assert label_problems(fig) == []
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 3  # T^½(0), ν(0), β: the bed does not move
    for ax in visible:
        y = ax.lines[0].get_ydata()
        assert np.isfinite(y[0]) and np.isnan(y[1])
    assert "1 of 2 points failed" in fig._suptitle.get_text()
    driven = sweep(Problem.model_validate(DRIVEN), "vibration.theta_deg", [30.0, 60.0], progress=False)
    fig = plot_sweep_result(driven)
    assert len([ax for ax in fig.axes if ax.get_visible()]) == 5  # + floor velocities, mass flows
    twin = plot_sweep_result(driven, keys=[("u_t", "mass_flow_t")])
    assert label_problems(twin) == []
    assert [ax.get_ylabel() for ax in twin.axes] == [r"$u_t(0)$ [$(\sigma g)^{1/2}$]",
                                                    r"$\int\nu u_t\,dz$ [$\rho_p \sigma (\sigma g)^{1/2}$]"]
    assert twin.axes[0].get_xlabel() == r"$\theta$ [°]"
    with pytest.raises(KeyError, match="no summary key never"):
        plot_sweep_result(driven, keys=["never"])


def test_sweep_plot_in_si_for_a_dimensional_problem():
    result = sweep(Problem.from_file(CONVEYOR), "vibration.frequency_hz", [40.0, 45.0], progress=False)
    fig = plot_sweep_result(result, keys=["u_t", "mass_flow_t", "beta"])
    assert [ax.get_ylabel() for ax in fig.axes] == [r"$u_t(0)$ [m/s]", r"$\int\nu u_t\,dz$ [kg/m/s]",
                                                    r"$\beta$ [m]"]
    assert fig.axes[0].get_xlabel() == "$f$ [Hz]"
    speed = result.solutions[0].quantity("u_t").to("m/s").magnitude
    assert fig.axes[0].lines[0].get_ydata()[0] == pytest.approx(speed, rel=1e-12)


class StandInGrid:
    """The interface plot_grid reads (as granmodel.studies.sweep's grid result offers it)."""

    def __init__(self, problem):
        self.paths = ["vibration.theta_deg", "vibration.energy"]
        self.axes = {"vibration.theta_deg": np.array([0.0, 30.0, 60.0]), "vibration.energy": np.array([2.0, 4.0])}
        self.problem = problem

    def array(self, key):
        values = np.arange(6.0).reshape(3, 2) + 1.0
        values[1, 1] = np.nan
        return values

    def output(self, key):
        return Output("T_sqrt_base", "square root of the granular temperature at the floor", VELOCITY,
                      r"$T^{1/2}(0)$")


def test_grid_map_labels_rows_columns_and_colour_bar_and_leaves_failed_points_blank():
    fig = plot_grid(StandInGrid(Problem.model_validate(FIG51)), "T_sqrt_base")
    assert label_problems(fig) == []
    ax, bar = fig.axes
    assert ax.get_xlabel() == "$E$" and ax.get_ylabel() == r"$\theta$ [°]"
    assert bar.get_ylabel() == r"$T^{1/2}(0)$ [$(\sigma g)^{1/2}$]"
    mesh = ax.collections[0].get_array()
    assert mesh.shape == (3, 2) and bool(mesh.mask[1, 1]) and int(mesh.mask.sum()) == 1
    assert "1 failed point" in fig._suptitle.get_text() and r"$\theta$ varied" in fig._suptitle.get_text()
    sized = Problem.model_validate({**FIG51, "particles": {**FIG51["particles"], "diameter_m": 0.002}})
    fig = plot_grid(StandInGrid(sized), "T_sqrt_base")
    assert fig.axes[1].get_ylabel() == r"$T^{1/2}(0)$ [m/s]"
    assert float(fig.axes[0].collections[0].get_array().max()) == pytest.approx(6.0 * math.sqrt(0.002 * 9.81))


def test_written_plots_are_complete_pngs(tmp_path):
    """A path writes the figure (atomically) and the Figure is returned for notebooks."""
    sol = solve(Problem.model_validate(FIG51))
    fig = sol.plot(tmp_path / "p.png")
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.axes
