"""Hypothesis strategies for granmodel inputs, generated from the Pydantic models' constraints.

``model_strategy(Model)`` draws every field within its declared bounds (ge/gt/le/lt,
Literal, nested models) and keeps only draws the model accepts — so the no-touch
condition (3.59)–(3.61) and any plugin validator are respected automatically.
``invalid_model_data(Model)`` draws dictionaries with exactly one field out of bounds.
"""
from __future__ import annotations

import typing

import annotated_types as at
import numpy as np
from hypothesis import assume
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

from granmodel import registry
from granmodel.closures import tensor
from granmodel.parameters.particles import Bed, Particles
from granmodel.parameters.problem import Problem, SolverOptions
from granmodel.parameters.vibration import StatisticalVibration

DEFAULT_SPAN = 2.0  # width of the drawn range for a float bounded on one side only


def _bounds(field):
    lo = hi = None
    lo_open = hi_open = False
    for m in field.metadata:
        if isinstance(m, at.Ge):
            lo = m.ge
        elif isinstance(m, at.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, at.Le):
            hi = m.le
        elif isinstance(m, at.Lt):
            hi, hi_open = m.lt, True
    return lo, lo_open, hi, hi_open


def field_strategy(field, ranges: dict | None = None, name: str = ""):
    """Strategy for one Pydantic field (floats, ints, bools, Literals, nested models)."""
    if ranges and name in ranges:
        return ranges[name]
    ann = field.annotation
    origin = typing.get_origin(ann)
    if origin is typing.Literal:
        return st.sampled_from(typing.get_args(ann))
    if type(None) in typing.get_args(ann):
        return st.just(field.default)  # optional inputs keep their default
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return model_strategy(ann, ranges)
    if ann is bool:
        return st.booleans()
    lo, lo_open, hi, hi_open = _bounds(field)
    if lo is None and hi is None and field.default is not None:
        return st.just(field.default)  # unconstrained settings keep their default unless ranged
    if ann is int:
        lo = 0 if lo is None else int(lo) + (1 if lo_open else 0)
        hi = lo + 10 if hi is None else int(hi) - (1 if hi_open else 0)
        return st.integers(lo, hi)
    if ann is float:
        if lo is None and hi is None:
            lo, hi = -DEFAULT_SPAN / 2, DEFAULT_SPAN / 2
        elif hi is None:
            hi = lo + DEFAULT_SPAN
        elif lo is None:
            lo = hi - DEFAULT_SPAN
        return st.floats(lo, hi, exclude_min=lo_open, exclude_max=hi_open, allow_nan=False)
    if field.default is not None:
        return st.just(field.default)
    raise TypeError(f"no strategy for field {name!r} of type {ann!r}")


def _try(model, data):
    try:
        return model.model_validate(data)
    except ValidationError:
        return None


def model_strategy(model: type[BaseModel], ranges: dict | None = None):
    """Valid instances of ``model``: each field within its bounds, then filtered by the validators."""
    fields = {}
    for name, field in model.model_fields.items():
        key = field.alias or name
        fields[key] = field_strategy(field, ranges, name)
    return st.fixed_dictionaries(fields).map(lambda d: _try(model, d)).filter(lambda m: m is not None)


def invalid_model_data(model: type[BaseModel], ranges: dict | None = None):
    """Dictionaries valid except for one numeric field pushed beyond its bound (rejected by the model);
    ``ranges``: strategies of some fields for the valid draw (as :func:`model_strategy`)."""
    numeric = [(n, f) for n, f in model.model_fields.items()
               if f.annotation in (float, int) and (_bounds(f)[0] is not None or _bounds(f)[2] is not None)]

    @st.composite
    def build(draw):
        valid = draw(model_strategy(model, ranges)).model_dump(by_alias=True)
        name, field = draw(st.sampled_from(numeric))
        lo, _, hi, _ = _bounds(field)
        choices = ([lo - draw(st.floats(1e-6, 10.0))] if lo is not None else []) + \
                  ([hi + draw(st.floats(1e-6, 10.0))] if hi is not None else [])
        valid[field.alias or name] = draw(st.sampled_from(choices))
        return valid

    return build()


# --- the built-in inputs ---------------------------------------------------------------------
SENSIBLE = {
    "energy": st.floats(0.25, 16.0),
    "mass_holdup": st.floats(0.5, 12.0),
    "restitution": st.floats(0.6, 0.98),
    "size_ratio": st.floats(0.5, 2.0),
    "phase_nt_deg": st.floats(0.0, 360.0),
    "phase_ntau_deg": st.floats(0.0, 360.0),
}


def particles():
    """Particles from the field constraints, restitution in the sensible range (``SENSIBLE``)."""
    return model_strategy(Particles, {"restitution": SENSIBLE["restitution"]})


def beds(inclined: bool = False, mass_holdup=None):
    """Beds; horizontal unless ``inclined`` (the isotropic model has no shear stress)."""
    ranges = {"mass_holdup": SENSIBLE["mass_holdup"] if mass_holdup is None else mass_holdup}
    if not inclined:
        ranges["inclination_deg"] = st.just(0.0)
    return model_strategy(Bed, ranges)


def vibrations():
    """Statistical vibrations from the field constraints; energy and phases in the sensible ranges."""
    return model_strategy(StatisticalVibration, {k: SENSIBLE[k] for k in ("energy", "phase_nt_deg", "phase_ntau_deg")})


ARRAY_FIELDS = ("angle_deg", "spacing_t", "spacing_alpha")
ARRAY_FAMILIES = ("rectangular", "rhombic", "ridges_t", "ridges_alpha", "ridges_limit", "skew")


def _array_family(model: type[BaseModel], family: str):
    """Parameters of one family of bump arrays α, Δ_t, Δ_α (Fig 3.3), each with its own symmetries:

    * rectangular: α = 90°, Δ_t ≠ Δ_α (mirrors along t and τ);
    * rhombic: Δ_t = Δ_α, α ≠ 90° (mirrors along the bisectors of the array directions);
    * ridges_t / ridges_alpha: Δ_t = −1 or Δ_α = −1, bumps merged into ridges (mirrors along and across them);
    * ridges_limit: α = 0 with Δ_t = Δ_α, the α → 0 limit (ridges along τ);
    * skew: a general array (centrosymmetric only).
    The other fields are drawn as by :func:`model_strategy`; the no-touch condition filters the draws.
    """
    others = {(f.alias or n): field_strategy(f, BOUNDARY_RANGES, n)
              for n, f in model.model_fields.items() if n not in ARRAY_FIELDS}
    gap = st.floats(-0.95, 0.3)  # wider gaps mostly violate the no-touch condition (3.59)–(3.61)
    angle = st.floats(5.0, 85.0)

    @st.composite
    def build(draw):
        data = draw(st.fixed_dictionaries(others))
        if family == "rectangular":
            a, dt, da = 90.0, draw(gap), draw(gap)
            assume(dt != da)
        elif family == "rhombic":
            a, dt = draw(angle), draw(gap)
            da = dt
        elif family == "ridges_t":
            a, dt, da = draw(st.one_of(angle, st.just(90.0))), -1.0, draw(gap)
        elif family == "ridges_alpha":
            a, dt, da = draw(st.one_of(angle, st.just(90.0))), draw(gap), -1.0
        elif family == "ridges_limit":
            a, dt = 0.0, draw(gap)
            da = dt
        else:
            a, dt, da = draw(angle), draw(gap), draw(gap)
            assume(dt != da)
        data.update(angle_deg=a, spacing_t=dt, spacing_alpha=da)
        return data

    return build().map(lambda d: _try(model, d)).filter(lambda m: m is not None)


def array_families(boundary_cls) -> dict | None:
    """{family: strategy} for a boundary whose parameters are a general array (angle_deg, spacing_t,
    spacing_alpha all free, as the built-in 'skew'); None for any other boundary."""
    fields = boundary_cls.Parameters.model_fields
    if not all(n in fields for n in ARRAY_FIELDS) or any(fields[n].annotation is not float for n in ARRAY_FIELDS):
        return None
    return {family: _array_family(boundary_cls.Parameters, family) for family in ARRAY_FAMILIES}


#: Drawn boundaries keep the thesis's wall rates: the plugin checks are about a boundary's geometry and the
#: framework's invariants, and an exact or phase-resolved wall (docs/walls.md, tests/test_walls.py) is a
#: far larger build (a harmonic wall with up to 256 phases exhausted 24 GB in the model checks).
WALL_DEFAULTS = {"rates": st.just("thesis"), "wall_motion": st.just("gaussian"), "phase_points": st.just(16),
                 "amplitude": st.just("none"), "density_gradient": st.none(), "temperature_gradient": st.none()}
BOUNDARY_RANGES = {"restitution": SENSIBLE["restitution"], "size_ratio": SENSIBLE["size_ratio"], **WALL_DEFAULTS}


def boundaries_of(boundary_cls):
    """Valid parameters of one boundary class (registered or not); for general arrays every family of
    :func:`array_families` is drawn (uniform draws of α, Δ_t, Δ_α would almost never give α = 90°, Δ_t = Δ_α
    or Δ = −1, whose extra symmetries would then go unchecked)."""
    families = array_families(boundary_cls)
    if families:
        return st.one_of(*families.values())
    return model_strategy(boundary_cls.Parameters, BOUNDARY_RANGES)


def boundaries(kind: str | None = None):
    """Valid parameters of a registered boundary kind (all kinds if None)."""
    kinds = [kind] if kind else list(registry.boundaries)
    return st.one_of(*[boundaries_of(registry.boundaries[k]) for k in kinds])


def problems(closure: str = "isotropic", boundary_kind: str | None = None, mass_holdup=None):
    """Valid, solvable Problems (the named closure, moderate energy and depth, error estimate off);
    ``mass_holdup`` (a strategy) overrides the drawn depths."""
    return st.builds(
        lambda p, b, v, d: Problem(closure=closure, particles=p, boundary=b, vibration=v, bed=d,
                                   solver=SolverOptions(error_estimate=False)),
        particles(), boundaries(boundary_kind), vibrations(), beds(mass_holdup=mass_holdup))


# --- local states for constitutive checks -----------------------------------------------------
_unit = st.floats(-1.0, 1.0)


@st.composite
def psd_matrices(draw, scale: float = 4.0):
    """Symmetric positive semi-definite 3×3 matrices (second moments β)."""
    a = np.array(draw(st.lists(_unit, min_size=9, max_size=9))).reshape(3, 3)
    return scale * a @ a.T


@st.composite
def local_states(draw):
    """(ν, T, K̂, L, ∇T, ∇K̂, e): a local state for the tensor relations (conventions of closures.tensor)."""
    nu = draw(st.floats(0.01, 0.6))
    T = draw(st.floats(0.1, 5.0))
    e = draw(st.floats(0.3, 1.0))
    m = np.array(draw(st.lists(_unit, min_size=9, max_size=9))).reshape(3, 3)
    Khat = 0.2 * T * tensor.deviatoric_part(tensor.symmetric_part(m))
    L = np.array(draw(st.lists(_unit, min_size=9, max_size=9))).reshape(3, 3)
    gradT = np.array(draw(st.lists(_unit, min_size=3, max_size=3)))
    g = np.array(draw(st.lists(_unit, min_size=27, max_size=27))).reshape(3, 3, 3)
    gradKhat = 0.5 * (g + g.transpose(0, 2, 1))
    gradKhat -= np.einsum("imm->i", gradKhat)[:, None, None] * np.eye(3) / 3.0
    return nu, T, Khat, L, gradT, gradKhat, e


@st.composite
def rotations(draw):
    """Proper rotations of 3-space (from random unit quaternions)."""
    q = np.array(draw(st.lists(_unit, min_size=4, max_size=4)))
    q = q / np.linalg.norm(q) if np.linalg.norm(q) > 1e-3 else np.array([1.0, 0, 0, 0])
    a, b, c, d = q
    return np.array([[a*a+b*b-c*c-d*d, 2*(b*c-a*d), 2*(b*d+a*c)],
                     [2*(b*c+a*d), a*a-b*b+c*c-d*d, 2*(c*d-a*b)],
                     [2*(b*d-a*c), 2*(c*d+a*b), a*a-b*b-c*c+d*d]])
