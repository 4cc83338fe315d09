"""Every model reports, never raises, on a valid problem it cannot solve (issue 11, item 5)."""
import json
import math

import pytest

from granmodel import Problem, solve


@pytest.fixture
def starved():
    """The driven anisotropic case with a Newton budget too small for any cold solve: the isotropic
    initial guess fails, so does the m_t continuation."""
    return Problem.from_file("examples/fig6_driven.yaml").replace("solver.max_iterations", 2)


def test_failed_isotropic_guess_is_reported_not_raised(starved):
    sol = solve(starved)
    assert not sol.converged
    assert "isotropic initial guess (m_t = 5) did not converge" in sol.solver.message
    assert any(f.startswith("not converged:") for f in sol.flags)
    assert sol.summary["converged"] is False
    for o in sol.summary_outputs:  # every declared output is present (a number or NaN, never missing)
        assert o.name in sol.summary


def test_deep_dissipative_anisotropic_bed_reports_where_it_stopped():
    """m_t = 200, e = .5: the isotropic guess fails at m_t = 200 (it stops at ≈ 141); the anisotropic m_t
    continuation then stops at ≈ 29 — reported, not raised (it used to end in RuntimeError)."""
    p = Problem.from_file("examples/fig6_driven.yaml").replace("bed.mass_holdup", 200).replace(
        "particles.restitution", 0.5)
    sol = solve(p)
    assert not sol.converged and "m_t continuation stopped at m_t =" in sol.solver.message
    assert math.isfinite(sol.summary["T_sqrt_base"])
    json.dumps(sol.summary)  # the summary is plain data
