"""Labelled regression cases: every model, boundary kind and vibration kind (issue 17, item 1b).

Each case is a config dict built from the shipped examples.  ``python -m tests.pins.make_pins``
re-solves them and rewrites ``pins.json``; the test ``tests/test_pins.py`` compares a fresh solve
with the stored numbers at 1e-8 (relative, with an absolute floor on quantities that vanish), so
that any change to a number the project produces is a visible decision (a diff of pins.json).
"""
from __future__ import annotations

import copy
from pathlib import Path

from granmodel.parameters.problem import Problem, load_mapping

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

RTOL = 1e-8


def _example(name: str) -> dict:
    return load_mapping(EXAMPLES / name)


def _with(base: dict, **changes) -> dict:
    """Copy of ``base`` with dotted-path changes ('vibration__theta_deg' -> vibration.theta_deg)."""
    out = copy.deepcopy(base)
    for key, value in changes.items():
        node = out
        parts = key.split("__")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def cases() -> dict[str, dict]:
    fig51 = _example("fig5_1.yaml")
    driven = _example("fig6_driven.yaml")
    skew = {"kind": "skew", "spacing_t": 0.3, "spacing_alpha": -0.5, "angle_deg": 60, "size_ratio": 1.2,
            "restitution": 0.85}
    return {
        # Chapter 5, isotropic: Fig 5.1/5.2 (square array, statistical vibration)
        "iso_fig5_1_theta90": _with(fig51, vibration__theta_deg=90),
        "iso_fig5_1_theta54.74": _with(fig51, vibration__theta_deg=54.74),
        "iso_fig5_1_theta35.26": _with(fig51, vibration__theta_deg=35.26),
        "iso_fig5_1_theta0": _with(fig51, vibration__theta_deg=0),
        # flat wall (Figs 5.3/5.4), normal vibration
        "iso_flat_E25": _with(fig51, boundary={"kind": "flat", "restitution": 0.9}, vibration__energy=25),
        # general skew array, oblique vibration with a t–τ phase (conveying)
        "iso_skew_oblique": _with(fig51, boundary=skew, vibration__theta_deg=60, vibration__phi_deg=30,
                                  vibration__phase_nt_deg=20, vibration__phase_ntau_deg=70),
        # harmonic (dimensional) vibration on a skew array
        "iso_harmonic_conveyor": _example("conveyor_harmonic.toml"),
        # Chapters 4/6, anisotropic: the driven case of Figs 6.36/6.37
        "aniso_fig6_driven": driven,
        "aniso_theta0": _with(driven, vibration__theta_deg=0, vibration__phase_nt_deg=90),
        "aniso_skew_oblique": _with(driven, boundary=skew, vibration__theta_deg=60, vibration__phi_deg=30,
                                    vibration__phase_nt_deg=20, vibration__phase_ntau_deg=70),
        "aniso_harmonic_conveyor": _with(_example("conveyor_harmonic.toml"), closure="anisotropic"),
        "aniso_inclined_5deg": _with(driven, bed__inclination_deg=5.0),
        # dense-limit closure (α = β = 1)
        "dense_fig6_driven": _with(driven, closure="dense"),
        # the third vibration kind: a given β tensor (t, τ, n), oblique and with a t–n correlation
        "iso_tensor_beta": _with(fig51, vibration={"beta": [[1.2, 0.1, 0.6], [0.1, 0.4, 0.0], [0.6, 0.0, 2.0]]}),
        "aniso_tensor_beta": _with(driven, vibration={"beta": [[1.2, 0.1, 0.6], [0.1, 0.4, 0.0], [0.6, 0.0, 2.0]]}),
        # plugins shipped in plugins/ (installed by the test command): a model, a closure, a boundary
        "sheared_inclined_5deg": _with(driven, model="sheared_isotropic", closure="isotropic",
                                       bed__inclination_deg=5.0),
        "iso_carnahan_starling": _with(fig51, closure="isotropic_cs", vibration__theta_deg=54.74),
        "iso_random_array": _with(fig51, boundary={"kind": "random_array", "mean_spacing": 0.3, "size_ratio": 1.0,
                                                   "restitution": 0.9}, vibration__theta_deg=54.74),
    }


def problem(name: str) -> Problem:
    return Problem.model_validate(cases()[name])
