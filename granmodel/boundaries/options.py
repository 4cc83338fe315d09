"""The wall-rate options of a boundary (``boundary.rates``, ``wall_motion``, ``phase_points``, ``amplitude``)
as the models need them: part of the build structure (a different CasADi expression), extra parameter
blocks (the harmonic orbit) and the :class:`~granmodel.boundaries.exact.WallSpec` of a build.

The thesis's rates (the default) add nothing: no structure entry, no parameter, ``wall=None`` in the rate
contract, so default builds are exactly those without this module.  See docs/walls.md.
"""
from __future__ import annotations

import numpy as np

from granmodel.boundaries.exact import WallSpec, harmonic_orbit, orbit_rank
from granmodel.errors import InputError, ModelMismatchError


def wall_structure(problem) -> tuple:
    """Build-structure entries of the wall option: () for the thesis's rates."""
    b = problem.boundary
    rates = getattr(b, "rates", "thesis")
    if rates == "thesis":
        return ()
    motion = getattr(b, "wall_motion", "gaussian")
    out = (("wall_rates", rates), ("wall_motion", motion))
    if motion == "harmonic":
        out += (("phase_points", int(b.phase_points)), ("orbit_rank", min(orbit_rank(problem.beta()), 2)))
        if getattr(b, "amplitude", "none") != "none":  # absent at 'none': default builds are unchanged
            out += (("amplitude", b.amplitude),)
    return out


def check_wall_option(problem) -> None:
    """ModelMismatchError if a harmonic wall is asked for a β that no single-frequency orbit has (rank 3);
    InputError naming boundary.amplitude if the finite-amplitude correction is asked without a harmonic
    vibration (a Problem validates this; this catches a problem assembled without validation)."""
    structure = dict(wall_structure(problem))
    if structure.get("wall_motion") == "harmonic":
        try:
            harmonic_orbit(problem.beta())
        except ValueError as exc:
            raise ModelMismatchError(f"boundary.wall_motion 'harmonic': {exc}") from None
    if structure.get("amplitude", "none") != "none":
        vib = problem.vibration
        if getattr(vib, "kind", None) != "harmonic" or (vib.multiplier_t, vib.multiplier_tau) != (1, 1):
            raise InputError(f"boundary.amplitude '{structure['amplitude']}' needs a single-frequency harmonic "
                             f"vibration (frequency_hz, amplitudes; multipliers 1), got a "
                             f"{getattr(vib, 'kind', type(vib).__name__)} vibration (docs/walls.md §3)")


def displaced_orbit(problem) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, c, d) of a single-frequency harmonic vibration in the units of σ and (σg)^½: the floor velocity
    W(φ) = a cos φ + b sin φ and displacement X(φ) = c cos φ + d sin φ (X' = W/ω), from (4.51):
    W_i = A_i ω sin(φ + ξ_i), X_i = −A_i cos(φ + ξ_i), i = (t, τ, n), A_i/σ and ω (σ/g)^½.
    ½(a aᵀ + b bᵀ) is the β of (4.52); unlike :func:`harmonic_orbit` this keeps the orbit's sense."""
    vib, sigma, g = problem.vibration, problem.particles.diameter_m, problem.bed.gravity_m_s2
    omega = 2.0 * np.pi * vib.frequency_hz * np.sqrt(sigma / g)
    amp = np.array([vib.amplitude_t_m, vib.amplitude_tau_m, vib.amplitude_n_m]) / sigma
    xi = np.radians([vib.phase_t_deg, vib.phase_tau_deg, vib.phase_n_deg])
    return amp * omega * np.sin(xi), amp * omega * np.cos(xi), -amp * np.cos(xi), amp * np.sin(xi)


def wall_option_parameters(structure: dict) -> list:
    """Parameter blocks of the option: the orbit (a, b) (6) for a harmonic wall, with the finite amplitude also
    the displacement (c, d) (6) and the floor gradients (κ, λ) (2); else none."""
    if structure.get("wall_motion") != "harmonic":
        return []
    extra = [("displacement", 6), ("floor_gradients", 2)] if structure.get("amplitude", "none") != "none" else []
    return [("orbit", 6)] + extra


def wall_option_values(setup, structure: dict) -> dict:
    """Values of :func:`wall_option_parameters` for a problem (the orbit from its β; with the finite amplitude
    the vibration's own orbit and displacement, and the boundary's gradients)."""
    if structure.get("wall_motion") != "harmonic":
        return {}
    if structure.get("amplitude", "none") != "none":
        a, b, c, d = displaced_orbit(setup.problem)
        bp = setup.problem.boundary
        return {"orbit": np.concatenate([a, b]), "displacement": np.concatenate([c, d]),
                "floor_gradients": np.array([bp.density_gradient, bp.temperature_gradient], float)}
    a, b = harmonic_orbit(setup.beta)
    return {"orbit": np.concatenate([a, b])}


def wall_spec(structure: dict, P: dict) -> WallSpec | None:
    """The WallSpec of a build (symbolic orbit from the unpacked parameters ``P``), None for the thesis."""
    if structure.get("wall_rates", "thesis") == "thesis":
        return None
    if structure["wall_motion"] == "gaussian":
        return WallSpec("gaussian")
    orbit = P["orbit"]
    if structure.get("amplitude", "none") != "none":
        X, grads = P["displacement"], P["floor_gradients"]
        return WallSpec("harmonic", (orbit[0:3], orbit[3:6]), structure["phase_points"], structure["orbit_rank"],
                        displacement=(X[0:3], X[3:6]), gradients=(grads[0], grads[1]))
    return WallSpec("harmonic", (orbit[0:3], orbit[3:6]), structure["phase_points"], structure["orbit_rank"])


def harmonic_equivalent(problem, frequency: float, diameter_m: float = 1.0e-3):
    """``problem`` with its statistical vibration replaced by the harmonic floor that ``granmodel dem`` drives for
    it at ``frequency`` = ω/2π in (g/σ)^½ (docs/dem.md): A_i = (2β_ii)^½/ω σ, ξ_n = 0, ξ_t = −ξ_nt, ξ_τ = −ξ_nτ,
    so β (4.52) is unchanged and the orbit's sense is the DEM's.  A problem without particles.diameter_m gets
    ``diameter_m`` (the dimensionless problem does not depend on it)."""
    vib = problem.vibration
    if vib.kind != "statistical":
        raise InputError(f"harmonic_equivalent needs a statistical vibration, got {vib.kind}")
    if problem.particles.diameter_m is None:
        problem = problem.replace("particles.diameter_m", diameter_m)
    sigma, g = problem.particles.diameter_m, problem.bed.gravity_m_s2
    beta = problem.beta()
    omega = 2.0 * np.pi * frequency  # in (g/σ)^½
    amp = np.sqrt(2.0 * np.clip(np.diag(beta), 0.0, None)) / omega * sigma
    harmonic = {"kind": "harmonic", "frequency_hz": frequency * np.sqrt(g / sigma),
                "amplitude_t_m": float(amp[0]), "amplitude_tau_m": float(amp[1]), "amplitude_n_m": float(amp[2]),
                "phase_n_deg": 0.0, "phase_t_deg": -float(vib.phase_nt_deg), "phase_tau_deg": -float(vib.phase_ntau_deg)}
    return problem.replace("vibration", harmonic)
