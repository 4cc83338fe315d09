"""Regression pins of solved beds (issue 17, 1b): every model, boundary kind and vibration kind.

A fresh solve must reproduce the stored summaries and profiles (tests/pins/pins.json) to 1e-8
relative.  Quantities that vanish by symmetry (u_τ of a t-driven bed, …) are compared against a
floor: 1e-8 of the case's T^½(0) (velocities, heights are O(1) there) or of m_t T^½(0) (mass
flows).  Regenerate with ``python -m tests.pins.make_pins`` only when a change is intended.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from granmodel import solve
from tests.pins.cases import RTOL, cases, problem

PINS = json.loads((Path(__file__).parent / "pins" / "pins.json").read_text())
STRIDE = 7


def _floor(key: str, pinned: dict, m_t: float) -> float:
    scale = pinned["summary"]["T_sqrt_base"] or 1.0
    if key.startswith("mass_flow"):
        return RTOL * m_t * scale
    if key.startswith(("u_", "slip", "k1", "k2", "khat", "q", "dT")):
        return RTOL * scale
    return 0.0


def _close(name, key, got, want, floor):
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape, f"{name}:{key}: shape {got.shape} vs pinned {want.shape}"
    err = np.abs(got - want)
    bound = RTOL * np.abs(want) + floor + 1e-300
    worst = int(np.argmax(err / bound)) if err.size else 0
    assert np.all(err <= bound), (f"{name}:{key} moved: {got.ravel()[worst]!r} vs pinned {want.ravel()[worst]!r} "
                                  f"(rel {err.ravel()[worst] / max(abs(want.ravel()[worst]), 1e-300):.2e})")


def test_every_case_is_pinned():
    assert set(PINS) == set(cases())


@pytest.mark.parametrize("name", sorted(cases()))
def test_solved_bed_matches_pin(name):
    pinned = PINS[name]
    sol = solve(problem(name))
    assert sol.converged, sol.solver.message
    assert sol.solver.mesh_intervals == pinned["mesh_intervals"]
    m_t = problem(name).bed.mass_holdup
    for key, want in pinned["summary"].items():
        _close(name, key, sol.summary[key], want, _floor(key, pinned, m_t))
    for key, want in pinned["profiles"].items():
        got = np.asarray(sol.profiles[key], float)[::STRIDE]
        _close(name, key, got, want, _floor(key, pinned, m_t))
    assert [f.split(":")[0] for f in sol.flags] == pinned["flags"]
