"""The Chapter 6 figure specifications: complete, and every swept field and output exists."""
from granmodel import registry
from granmodel.cli import main
from granmodel.figures import chapter6

SPECIAL = {"6.1", "6.3", "6.38"}  # velocity distributions; the optimum-θ maximisation
EXPERIMENTS = {"6.2", "6.4"}  # Blair & Kudrolli's measurements, not theory


def test_every_theory_figure_of_chapter_6_is_specified_once():
    numbers = [f.number for f in chapter6.SWEEPS] + [n for spec in chapter6.PROFILES for n in spec[0]]
    assert len(numbers) == len(set(numbers))
    wanted = {"6.1", "6.3"} | {f"6.{k}" for k in range(5, 55)}
    assert set(numbers) | SPECIAL == wanted and not set(numbers) & EXPERIMENTS


def test_every_sweep_field_and_output_exists():
    keys = {o.name for o in registry.models["anisotropic"].summary_outputs}
    for fig in chapter6.SWEEPS:
        problem = chapter6._config(fig.common)
        assert problem.closure.name == "anisotropic"
        problem.replace(fig.path, fig.values[-1])  # a valid field, a valid value
        assert set(fig.outputs) <= keys, fig.number


def test_figure_6_1_command(tmp_path):
    assert main(["figures", "--out", str(tmp_path), "--only", "6.1", "--quiet"]) == 0
    assert (tmp_path / "fig6_1_6_3.png").exists() and (tmp_path / "fig6_1_6_3.json").exists()
