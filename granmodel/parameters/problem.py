"""The composed problem: closure + particles + boundary + vibration + bed + solver options."""
from __future__ import annotations

import difflib
import json
import math
from functools import cached_property
from pathlib import Path
from typing import Any

import annotated_types as at
import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializeAsAny,
    ValidationError,
    field_validator,
    model_validator,
)

from granmodel import registry
from granmodel.boundaries.base import BoundaryParameters, QuadratureOptions
from granmodel.closures.base import ClosureSpec
from granmodel.errors import InputError
from granmodel.parameters.particles import Bed, Particles
from granmodel.parameters.types import InputModel, Integer, Real, StrictBool, hint_unknown_keys, screen_numbers
from granmodel.parameters.vibration import MAX_ENERGY, Vibration


class FrozenQuadratureOptions(QuadratureOptions):
    """The quadrature options of a Problem: immutable, like every other input of a Problem."""

    model_config = ConfigDict(frozen=True)


class FrozenClosureSpec(ClosureSpec):
    """The closure of a Problem: immutable, like every other input of a Problem."""

    model_config = ConfigDict(frozen=True)


def _validate_foreign(model: type, value: Any, frozen: type | None = None):
    """``value`` validated as ``model`` (a model declared outside granmodel.parameters: a closure spec,
    quadrature options, a plugin's boundary parameters) with the strict numbers of
    :mod:`granmodel.parameters.types` and the nearest valid key for an unknown one; as ``frozen`` (an
    immutable subclass of ``model``) when given."""
    if isinstance(value, model) and (frozen is None or isinstance(value, frozen)):
        return value
    if isinstance(value, model):
        value = value.model_dump(by_alias=True)
    target = frozen or model
    try:
        return target.model_validate(screen_numbers(model, value))
    except ValidationError as exc:
        hinted = hint_unknown_keys(exc, model)
        if hinted is exc:
            raise
        raise hinted from None


def areal_mass(text: str):
    """The pint Quantity of a hold-up string that is a mass per floor area (kg/m², g/cm², …), else None."""
    from granmodel.units import Quantity, ureg

    try:
        q = Quantity(text)
    except Exception:  # noqa: BLE001 - not a quantity: Bed's own check explains it
        return None
    return q if q.dimensionality == ureg.Unit("kg/m**2").dimensionality else None


def holdup_from_areal_mass(areal, particles) -> float:
    """m_t = M/(ρ_p σ) (units from ``particles``, a raw mapping or Particles); ValueError naming what is missing."""
    from granmodel.units import dimensional, mass_holdup_from_areal_mass

    get = (particles.get if isinstance(particles, dict) else lambda k: getattr(particles, k, None))
    diameter, density = (get("diameter_m") if particles is not None else None,
                         get("density_kg_m3") if particles is not None else None)
    missing = [name for name, v in (("particles.diameter_m", diameter), ("particles.density_kg_m3", density))
               if v is None]
    if missing:
        raise ValueError(f"bed.mass_holdup = '{areal:~P}' is a mass per floor area: m_t = M/(ρ_p σ) needs "
                         f"{' and '.join(missing)}")
    sigma = dimensional(diameter, "m", "particles.diameter_m")
    rho = dimensional(density, "kg/m**3", "particles.density_kg_m3")
    if not (isinstance(sigma, (int, float)) and isinstance(rho, (int, float)) and sigma > 0 and rho > 0):
        raise ValueError("bed.mass_holdup in kg/m² needs positive numbers particles.diameter_m and "
                         "particles.density_kg_m3")
    return mass_holdup_from_areal_mass(float(areal.to("kg/m**2").magnitude), float(sigma), float(rho))


class UnknownFieldError(InputError, KeyError):
    """A dotted path that names no field of a Problem."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SolverOptions(InputModel):
    """Collocation mesh in the mass coordinate and Newton settings."""

    mesh_intervals: Integer = Field(32, ge=4, le=2000, description="collocation intervals on m ∈ [0, m_t]")
    degree: Integer = Field(5, ge=2, le=9, description="Gauss–Legendre collocation points per interval")
    mesh_grading: Real = Field(2.0, ge=1.0, le=8.0, description="nodes x = 1 − (1 − s)^g refine toward the top")
    tolerance: Real = Field(1e-10, gt=0.0, lt=1e-3, description="max-norm of the scaled residual")
    max_iterations: Integer = Field(80, ge=1, le=1000, description="Newton iterations at most, per mesh")
    error_estimate: StrictBool = Field(True, description="also solve on a mesh of half the intervals and compare")
    target_error: Real = Field(1e-6, gt=0.0, lt=1.0, description=(
        "refine (double the intervals) while the estimate exceeds"))
    max_mesh_intervals: Integer = Field(256, ge=4, le=4000, description="refinement stops at this many intervals")
    truncation_depth: Real = Field(25.0, ge=8.0, le=80.0, description=(
        "anisotropic model: the domain ends at ζ = −ln(1 − m/m_t) = this value (mass fraction e^−ζ above)"))
    max_truncation_depth: Real = Field(55.0, ge=8.0, le=80.0, description=(
        "anisotropic model: the truncation deepens by 10 while the top (ν = 1e-6) lies above it, up to this"))
    quadrature: QuadratureOptions = FrozenQuadratureOptions()

    @field_validator("quadrature", mode="before")
    @classmethod
    def _quadrature(cls, value):
        return _validate_foreign(QuadratureOptions, value, FrozenQuadratureOptions)


class Problem(InputModel):
    """A vibrated bed, declaratively.  ``Problem.from_file`` reads YAML, JSON or TOML.

    A Problem and its parts are immutable; :meth:`replace` returns a validated copy with a field changed.
    """

    model: str | None = Field(None, description=(
        "registered model (granmodel list); default: the closure's model (isotropic -> 'isotropic', "
        "second-moment closures -> 'anisotropic')"))
    closure: ClosureSpec = FrozenClosureSpec()
    particles: Particles
    boundary: SerializeAsAny[BoundaryParameters]
    vibration: Vibration
    bed: Bed
    solver: SolverOptions = SolverOptions()

    @field_validator("closure", mode="before")
    @classmethod
    def _closure_name(cls, value):
        if isinstance(value, str):
            value = {"name": value}
        spec = _validate_foreign(ClosureSpec, value, FrozenClosureSpec)
        registry.closures[spec.name]  # raises with the registered names
        registry.radial_distributions[spec.radial_distribution]
        return spec

    @field_validator("model")
    @classmethod
    def _model_name(cls, value):
        if value is not None and value not in registry.models:
            raise ValueError(f"unknown model '{value}'; registered: {', '.join(registry.models)}")
        return value

    @field_validator("boundary", mode="before")
    @classmethod
    def _boundary_kind(cls, value):
        if isinstance(value, BoundaryParameters):  # its own class (registered or not); re-validated if mutable
            if type(value).model_config.get("frozen"):
                return value
            return _validate_foreign(type(value), value.model_dump(by_alias=True))
        if not isinstance(value, dict) or "kind" not in value:
            raise ValueError(f"boundary needs a 'kind' (registered: {', '.join(registry.boundaries)})")
        kind = value["kind"]
        if not isinstance(kind, str):
            raise ValueError(f"boundary kind must be a name (registered: {', '.join(registry.boundaries)}), "
                             f"got {kind!r}")
        return _validate_foreign(registry.boundaries[kind].Parameters, value)

    @model_validator(mode="before")
    @classmethod
    def _dimensional_inputs(cls, data):
        """A hold-up given as a mass per floor area becomes m_t = M/(ρ_p σ); g moved to the bed."""
        if not isinstance(data, dict):
            return data
        vibration = data.get("vibration")
        if isinstance(vibration, dict) and "gravity_m_s2" in vibration:
            raise ValueError("vibration.gravity_m_s2 has moved to bed.gravity_m_s2 (one g for the vibration "
                             "and for results in SI units)")
        bed, particles = data.get("bed"), data.get("particles")
        if isinstance(bed, dict) and isinstance(bed.get("mass_holdup"), str):
            areal = areal_mass(bed["mass_holdup"])
            if areal is not None:
                data = dict(data)
                data["bed"] = {**bed, "mass_holdup": holdup_from_areal_mass(areal, particles)}
        return data

    @model_validator(mode="after")
    def _vibration_is_dimensionable(self):
        rows = self._beta_rows  # harmonic input needs the particle diameter
        energy = (rows[0] + rows[4] + rows[8]) / 3.0  # tr(β)/3, in floats: this runs for every validated problem
        if not all(math.isfinite(b) for b in rows) or energy > MAX_ENERGY:
            raise ValueError(f"the vibration gives β = B/(σg) with energy tr(β)/3 = {energy:g}; "
                             f"admissible: finite and at most {MAX_ENERGY:g} (check the amplitudes, frequency, "
                             "gravity and particles.diameter_m)")
        return self

    @model_validator(mode="after")
    def _amplitude_needs_harmonic_vibration(self):
        """boundary.amplitude 'leading' needs the floor's displacement, which only a harmonic vibration defines."""
        if getattr(self.boundary, "amplitude", "none") == "none":
            return self
        if self.vibration.kind != "harmonic":
            raise ValueError(f"boundary.amplitude '{self.boundary.amplitude}' needs the floor's displacement in σ, "
                             f"which only a harmonic vibration (frequency_hz, amplitudes) defines; a "
                             f"{self.vibration.kind} vibration gives β only (use amplitude 'none', docs/walls.md §3)")
        if (self.vibration.multiplier_t, self.vibration.multiplier_tau) != (1, 1):
            raise ValueError("boundary.amplitude 'leading' needs one frequency (vibration.multiplier_t = "
                             "multiplier_tau = 1): the harmonic wall is a single-frequency orbit")
        return self

    def beta(self) -> np.ndarray:
        """β = B/(σg), 3×3 in (t, τ, n) (computed once per problem, when it is validated; a new array each call)."""
        return np.array(self._beta_rows).reshape(3, 3)

    @cached_property
    def _beta_rows(self) -> tuple:
        """β row by row as floats, kept: the problem is immutable and a solve asks for β several times (pydantic
        leaves a cached property out of comparisons and dumps)."""
        return tuple(self.vibration.beta(self.particles, self.bed.gravity_m_s2).ravel().tolist())

    def scales(self):
        """The dimensional scales (σ, g, ρ_p) of this problem, a :class:`granmodel.units.Scales`; None
        without ``particles.diameter_m`` (results are then dimensionless only)."""
        from granmodel.units import Scales

        return Scales.of(self)

    def replace(self, path: str, value: Any) -> "Problem":
        """A validated copy with the dotted field ``path`` (e.g. 'vibration.theta_deg') set.

        Comma-separated paths are tied: 'particles.restitution,boundary.restitution' sets
        e = e_w together (the e = e_w sweeps of Chapters 5 and 6).  An unknown path raises
        :class:`UnknownFieldError` (an InputError and a KeyError) naming the nearest valid path.
        """
        sections = {one.strip().split(".")[0] for one in path.split(",")}
        if not isinstance(value, str) and sections <= set(type(self).model_fields):
            # only the sections named by the path are dumped and validated again; the others are this
            # problem's own (immutable, validated) parts, which pydantic keeps as they are; every
            # problem-level check runs as in a full validation
            data = {name: getattr(self, name) for name in type(self).model_fields}
            data.update({name: getattr(self, name).model_dump(by_alias=True) for name in sections
                         if isinstance(getattr(self, name), BaseModel)})
        else:  # a quantity string may need other sections (a hold-up in kg/m² needs the particles)
            data = self.model_dump(by_alias=True)
        for one in path.split(","):
            node = data
            keys = one.strip().split(".")
            for depth, key in enumerate(keys):
                if not isinstance(node, dict) or key not in node:
                    raise UnknownFieldError(self._unknown_path(one.strip(), data))
                if depth < len(keys) - 1:
                    node = node[key]
            node[keys[-1]] = value
        return Problem.model_validate(data)

    def closed_limits(self, path: str) -> tuple:
        """(lower, upper): the closed limits (``ge``, ``le``) of the numeric field at dotted ``path``, None
        where the field has none (an open limit, ``gt``/``lt``, is not a value the field may take, so it is
        None here too).  An unknown path raises :class:`UnknownFieldError`."""
        node, keys = self, path.strip().split(".")
        for key in keys[:-1]:
            node = getattr(node, key, None)
        fields = type(node).model_fields if isinstance(node, BaseModel) else {}
        if keys[-1] not in fields:
            raise UnknownFieldError(self._unknown_path(path.strip(), self.model_dump(by_alias=True)))
        metadata = fields[keys[-1]].metadata
        lower = next((m.ge for m in metadata if isinstance(m, at.Ge)), None)
        upper = next((m.le for m in metadata if isinstance(m, at.Le)), None)
        return lower, upper

    @staticmethod
    def _unknown_path(path: str, data: dict) -> str:
        def paths(node, prefix=""):
            for key, val in node.items():
                yield prefix + str(key)
                if isinstance(val, dict):
                    yield from paths(val, prefix + str(key) + ".")

        valid = list(paths(data))
        close = difflib.get_close_matches(path, valid, n=1, cutoff=0.6)
        return f"no field '{path}' in Problem" + (f"; did you mean '{close[0]}'?" if close else "")

    @classmethod
    def from_file(cls, path: str | Path) -> "Problem":
        return cls.model_validate(load_mapping(path))


MAX_CONFIG_BYTES = 1_000_000
MAX_CONFIG_ITEMS = 100_000  # values in a config, counted with every alias expanded


def _yaml_loader():
    """A safe YAML loader that rejects duplicate keys and reads 1e-6 (YAML 1.2) as a number."""
    import re

    import yaml

    class StrictLoader(yaml.SafeLoader):
        def construct_mapping(self, node, deep=False):
            if isinstance(node, yaml.MappingNode):
                seen = {}
                for key_node, _ in node.value:
                    if key_node.tag == "tag:yaml.org,2002:merge":
                        continue
                    key = self.construct_object(key_node, deep=True)
                    try:
                        hash(key)
                    except TypeError:
                        raise yaml.constructor.ConstructorError(
                            "while constructing a mapping", node.start_mark, "found an unhashable key",
                            key_node.start_mark) from None
                    if key in seen:
                        raise yaml.constructor.ConstructorError(
                            None, None, f"duplicate key '{key}' (first at line {seen[key].line + 1})",
                            key_node.start_mark)
                    seen[key] = key_node.start_mark
            return super().construct_mapping(node, deep)

    StrictLoader.add_implicit_resolver(  # 1e-6, 2E3: floats in YAML 1.2 (YAML 1.1 reads them as strings)
        "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
        list("-+0123456789"))
    return StrictLoader


def _where(path: Path, line: int | None, column: int | None) -> str:
    return f"{path}" + (f", line {line}" if line else "") + (f", column {column}" if column else "")


def _load_yaml(text: str, path: Path):
    import yaml

    try:
        return yaml.load(text, Loader=_yaml_loader())  # noqa: S506 (a SafeLoader subclass)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        what = "; ".join(str(x) for x in (exc.problem, exc.context) if x)
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        kind = "" if str(exc.problem).startswith("duplicate key") else "malformed YAML: "
        raise InputError(f"{_where(path, line, col)}: {kind}{what}") from None
    except yaml.YAMLError as exc:
        raise InputError(f"{path}: malformed YAML: {exc}") from None


def _load_json(text: str, path: Path):
    def pairs(items):
        out = {}
        for key, value in items:
            if key in out:
                raise InputError(f"{_json_duplicate_where(text, key, path)}: duplicate key '{key}' in a JSON object")
            out[key] = value
        return out

    try:
        return json.loads(text, object_pairs_hook=pairs)
    except json.JSONDecodeError as exc:
        raise InputError(f"{_where(path, exc.lineno, exc.colno)}: malformed JSON: {exc.msg}") from None
    except RecursionError:
        raise InputError(f"{path}: malformed JSON: nested too deeply") from None


def _json_duplicate_where(text: str, key: str, path: Path) -> str:
    """The line and column of the repeated key when the text names it exactly twice (else the file only:
    the same key may legitimately recur in other objects)."""
    import re

    found = [m.start() for m in re.finditer(re.escape(json.dumps(key)) + r"\s*:", text)]
    if len(found) != 2:
        return str(path)
    at = found[1]
    line = text.count("\n", 0, at) + 1
    return _where(path, line, at - (text.rfind("\n", 0, at) + 1) + 1)


def _load_toml(text: str, path: Path):
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # the message ends "(at line L, column C)"
        raise InputError(f"{path}: malformed TOML: {exc}") from None


def _count_items(data, limit: int) -> int:
    """Values in ``data`` with shared (aliased) parts counted at every use; stops past ``limit``."""
    count, stack = 0, [data]
    while stack:
        node = stack.pop()
        count += 1
        if count > limit:
            break
        if isinstance(node, dict):
            stack.extend(node.keys())
            stack.extend(node.values())
        elif isinstance(node, (list, tuple)):
            stack.extend(node)
    return count


def load_mapping(path: str | Path) -> dict:
    """Read a YAML, JSON or TOML file into a dict.

    Config-level faults are an :class:`~granmodel.errors.InputError` naming the file (and the line and
    column where the parser knows them): an unknown suffix, a malformed file, a duplicate key (YAML, JSON;
    TOML rejects duplicates itself), a document that is not a mapping, a file too large.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    loaders = {".yaml": _load_yaml, ".yml": _load_yaml, ".json": _load_json, ".toml": _load_toml}
    if suffix not in loaders:
        raise InputError(f"{path}: unknown config format '{suffix}' (use .yaml, .yml, .json or .toml)")
    raw = path.read_bytes()
    if len(raw) > MAX_CONFIG_BYTES:
        raise InputError(f"{path}: config file of {len(raw)} bytes; at most {MAX_CONFIG_BYTES} are read")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    data = loaders[suffix](text, path)
    if not isinstance(data, dict):
        raise InputError(f"{path}: a config is a mapping of sections (closure, particles, boundary, vibration, "
                         f"bed, solver), got {'an empty document' if data is None else 'a ' + type(data).__name__}")
    if _count_items(data, MAX_CONFIG_ITEMS) > MAX_CONFIG_ITEMS:
        raise InputError(f"{path}: config has more than {MAX_CONFIG_ITEMS} values (aliases expanded)")
    return data
