"""A solved problem, the same for every model: summary, profiles, evaluation at any height, report, flags.

``Solution`` is public and model-independent.  What a model computes lies behind its declared
outputs (``solution.summary_outputs``, ``solution.profile_outputs``: key, long name, scale) and
the evaluation methods; nothing here, and nothing a user calls, reaches into a model's internals.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from granmodel.io import (
    NON_FINITE_NOTE,
    atomic_write_json,
    atomic_write_netcdf,
    atomic_write_text,
    collapse,
    envelope,
    read_result,
    strict,
)
from granmodel.version import __version__

#: Statuses of a :class:`Solution` (``solution.status``), the same strings in JSON and sweep tables.
STATUSES = ("converged", "flagged", "not_converged", "compact")

#: Model flags that mean a converged result lies outside the model's limits (status "flagged").  Not
#: limits: 'inclined_truncated_top' (the documented domain of every inclined bed, docs/reconstructions.md)
#: and 'slip_partly_indeterminate' (a property of the wall: no tangential momentum along a direction).
LIMIT_FLAGS = ("non_realisable_second_moment", "truncated top is denser")


@dataclass
class SolverReport:
    converged: bool
    iterations: int
    residual: float
    mesh_points: int
    mesh_intervals: int
    degree: int
    method: str
    wall_time_s: float
    message: str = ""
    error_estimate: float | None = None
    boundary_residuals: dict = field(default_factory=dict)


@dataclass(frozen=True)
class HalfMesh:
    """The error estimate's half-mesh solve of a solution: its mesh and the offset of its unknowns from this
    solution packed onto that mesh (``Outputs.pack_onto``).  The next point of a sweep starts its own
    half-mesh Newton from its packed solution plus this offset, or plus one extrapolated from the sweep's last
    points (docs/solver.md)."""

    mesh: np.ndarray
    offset: np.ndarray


@dataclass(frozen=True)
class Discrete:
    """The discrete solution behind a :class:`Solution`: model, mesh of its coordinate, the collocation
    unknowns and the build structure (e.g. a truncation depth) — what a warm start needs; ``half``: its
    error estimate's half-mesh solve (:class:`HalfMesh`), if one was made."""

    model: str
    mesh: np.ndarray
    unknowns: np.ndarray
    structure: dict
    half: HalfMesh | None = None


class Solution:
    """A solved problem.  ``converged`` is False unless Newton met the tolerance.

    * ``summary``: scalar results (declared in ``summary_outputs``), ``profiles``: fields on a dense
      grid of heights z (declared in ``profile_outputs``), both dimensionless (lengths σ, velocities
      (σg)^½, temperatures σg);
    * ``evaluate(name, z)``: any profile field at heights z; ``interpolant(name)`` the same as a callable;
      ``local_state(z)``: ν, G, T, K̂, ∇T at height z (the input of the velocity distributions);
    * ``solver``: the :class:`SolverReport`; ``flags``: warnings and degenerate states; ``identities``:
      relative residuals of the conservation identities; ``discrete``: the unknowns, for warm starts.

    ``profiles`` and ``identities`` are evaluated on first access, so sweeps that only read
    ``summary`` stay cheap.
    """

    def __init__(self, problem, model: str, summary: dict, solver: SolverReport, flags: list, outputs=None,
                 discrete: Discrete | None = None, profiles: dict | None = None, identities: dict | None = None,
                 outputs_declared: tuple = ((), ())):
        self.problem, self.model, self.summary, self.solver, self.flags = problem, model, summary, solver, flags
        self.discrete = discrete
        self.summary_outputs, self.profile_outputs = outputs_declared
        self.__outputs = outputs  # the model's evaluator; reached only through the methods below
        if profiles is not None:
            self.__dict__["profiles"] = profiles
        if identities is not None:
            self.__dict__["identities"] = identities

    def __repr__(self) -> str:
        state = "converged" if self.converged else "NOT converged"
        main = ", ".join(f"{k}={self.summary[k]:.6g}" for k in ("T_sqrt_base", "nu_base", "beta", "u_t")
                         if isinstance(self.summary.get(k), float))
        return f"<Solution {self.model}: {state}; {main}>"

    @property
    def converged(self) -> bool:
        return self.solver.converged

    @property
    def status(self) -> str:
        """"converged", "flagged" (converged, but a model limit is exceeded: see :attr:`limit_notes`),
        "not_converged" (including a point of a sweep whose solve raised) or "compact" (a compact,
        unthermalised bed: exact, no solve)."""
        if not self.converged:
            return "not_converged"
        if self.summary.get("state") == "compact":
            return "compact"
        return "flagged" if self.limit_notes else "converged"

    @property
    def limit_notes(self) -> list:
        """Why a converged result is flagged: the model's limit flags (:data:`LIMIT_FLAGS`) and a
        discretisation error estimate above the target (refinement stopped at solver.max_mesh_intervals)
        or unavailable (the half-mesh solve of the estimate did not converge)."""
        if not self.converged or self.summary.get("state") == "compact":
            return []
        notes = [f for f in self.flags if f.startswith(LIMIT_FLAGS)]
        est, opts = self.solver.error_estimate, getattr(self.problem, "solver", None)
        if est is not None and opts is not None and getattr(opts, "error_estimate", False):
            if not math.isfinite(est):
                notes.append("error_estimate_unavailable: the half-mesh solve of the error estimate did not "
                             f"converge (reported as null) at {self.solver.mesh_intervals} intervals")
            elif est > opts.target_error:
                notes.append(f"error_estimate_above_target: {est:.3g} > solver.target_error = {opts.target_error:g} "
                             f"at {self.solver.mesh_intervals} intervals (solver.max_mesh_intervals = "
                             f"{opts.max_mesh_intervals})")
        return notes

    @property
    def reported_flags(self) -> list:
        """The flags as every output reports them: the model's own, then the :attr:`limit_notes` not
        among them."""
        return list(self.flags) + [n for n in self.limit_notes if n not in self.flags]

    @classmethod
    def failed(cls, problem, model: str, exc: BaseException, wall_time_s: float = 0.0) -> "Solution":
        """The record of a solve that raised ``exc`` (a failed sweep point): not converged, no fields,
        the reason in ``solver.message`` and ``flags``."""
        reason = f"{type(exc).__name__}: {exc}"
        report = SolverReport(False, 0, float("nan"), 0, 0, 0, "failed", wall_time_s, message=reason)
        return cls(problem, model, {"converged": False, "state": "failed"}, report, [f"failed: {reason}"],
                   profiles={}, identities={})

    def detached(self) -> "Solution":
        """This solution without the model's evaluator (summary, flags, solver report, problem and the
        discrete unknowns, so it still warm-starts a solve on the same mesh; no profiles): small and
        picklable, to travel between processes (:func:`granmodel.studies.sweep.grid_sweep` workers)."""
        return Solution(self.problem, self.model, dict(self.summary), self.solver, list(self.flags), outputs=None,
                        discrete=self.discrete, profiles={}, identities={},
                        outputs_declared=(self.summary_outputs, self.profile_outputs))

    @property
    def has_evaluator(self) -> bool:
        """Whether the model's evaluator is attached (False for a :meth:`detached` solution)."""
        return self.__outputs is not None

    def with_evaluator(self, outputs) -> "Solution":
        """This solution with the model's evaluator ``outputs`` attached again (a detached solution that came
        from another process, its evaluator rebuilt from its problem and unknowns: ``Simulation.attached``)."""
        return Solution(self.problem, self.model, dict(self.summary), self.solver, list(self.flags), outputs=outputs,
                        discrete=self.discrete, outputs_declared=(self.summary_outputs, self.profile_outputs))

    @property
    def state(self):
        """The collocation unknowns (None for a compact bed)."""
        return None if self.discrete is None else self.discrete.unknowns

    @cached_property
    def profiles(self) -> dict:
        """Profile fields on a dense grid of heights z (see ``profile_outputs``)."""
        return self.__outputs.profiles()

    @cached_property
    def identities(self) -> dict:
        """Relative residuals: P_nn(0) = m_t, ∫ν dz = m, q(0) = ∫(−Γ_ii) dz (and the model's own)."""
        return self.__outputs.identities(self.profiles)

    def _evaluator(self):
        if self.__outputs is None:
            raise ValueError(f"a {self.summary.get('state', 'degenerate')} bed has no field to evaluate: "
                             f"flags {self.flags}")
        return self.__outputs

    def evaluate(self, name: str, z) -> np.ndarray:
        """Profile field ``name`` (a key of ``profiles``) at heights ``z`` (σ; 0 <= z < top)."""
        return self._evaluator().evaluate(name, np.atleast_1d(np.asarray(z, float)))

    def interpolant(self, name: str):
        """z ↦ field ``name`` at heights z."""
        return lambda z: self.evaluate(name, z)

    def local_state(self, z: float) -> dict:
        """ν, G, T, K̂ (3×3), ∇T and e at height z: the inputs of the velocity distributions (2.88)–(2.90)."""
        return self._evaluator().local_state(float(z))

    def evaluate_mass(self, names, mass_fraction) -> dict:
        """Fields ``names`` (T_sqrt, T, q, nu, free = 1 − ν/ν_m, u_t, u_tau, …) at mass fractions m/m_t < 1."""
        return self._evaluator().fields_at_mass(np.asarray(mass_fraction, float), tuple(names))

    def warm_start_fields(self, coordinate):
        """The model's fields at its own coordinate values (used by models to warm-start from this)."""
        return self._evaluator().warm_start_fields(np.asarray(coordinate, float))

    # --- declared outputs and physical units -------------------------------------------------------
    def output(self, key: str, where: str = "auto"):
        """The declared :class:`~granmodel.models.base.Output` (long name, scale, symbol) of a summary
        (``where="summary"``) or profile (``where="profile"``) key; "auto" looks in the summary first
        (u_t, u_tau are both: the floor value and the profile).  KeyError naming the declared keys otherwise."""
        if where not in ("auto", "summary", "profile"):
            raise ValueError(f"where must be 'auto', 'summary' or 'profile', got {where!r}")
        places = {"auto": tuple(self.summary_outputs) + tuple(self.profile_outputs),
                  "summary": tuple(self.summary_outputs), "profile": tuple(self.profile_outputs)}[where]
        for out in places:
            if out.name == key:
                return out
        declared = [o.name for o in tuple(self.summary_outputs) + tuple(self.profile_outputs)]
        raise KeyError(f"'{key}' is not a declared output of the {self.model} model; declared: {', '.join(declared)}")

    @property
    def scales(self):
        """The problem's dimensional scales (:class:`granmodel.units.Scales`), None without a particle size."""
        return self.problem.scales()

    def quantity(self, key: str, where: str = "auto"):
        """A summary value or profile (``where`` = "summary" / "profile"; "auto": the summary first) as a
        pint Quantity in SI units (heights m, velocities m/s, temperatures m²/s², mass flows kg/(m·s), …).
        :class:`~granmodel.units.UnitsUnavailable` (an InputError) when the problem lacks the particle
        diameter, or the density for a ρ_p scale."""
        from granmodel.units import UnitsUnavailable

        scales = self.scales
        if scales is None:
            raise UnitsUnavailable(f"'{key}' in SI units needs the particle size: set particles.diameter_m "
                                   "(and particles.density_kg_m3 for masses, flows and pressures)")
        in_summary = key in self.summary and where in ("auto", "summary")
        value = self.summary[key] if in_summary else np.asarray(self.profiles[key])
        declared = {o.name: o for o in (self.summary_outputs if in_summary else self.profile_outputs)}
        if key not in declared:
            raise KeyError(f"'{key}' has no declared scale in the {self.model} model")
        return scales.to_si(value, declared[key].scale)

    def summary_si(self) -> dict:
        """Every summary key that can be made dimensional, as a pint Quantity (an empty dict without a
        particle size; ρ_p scales only with a density)."""
        scales = self.scales
        if scales is None:
            return {}
        return {o.name: scales.to_si(self.summary[o.name], o.scale) for o in self.summary_outputs
                if o.name in self.summary and isinstance(self.summary[o.name], (int, float))
                and not isinstance(self.summary[o.name], bool) and scales.available(o.scale)}

    def plot(self, path=None, si: bool | None = None, **kwargs):
        """A figure of the profiles (:func:`granmodel.plotting.plot_solution`); written to ``path`` if given."""
        from granmodel.plotting import plot_solution

        return plot_solution(self, path=path, si=si, **kwargs)

    def to_dict(self) -> dict:
        """What :meth:`to_json` writes (granmodel's one JSON shape, :func:`granmodel.io.envelope`, kind
        "solution"): model, status, summary, profiles, the problem, the solver report with identities,
        flags, the declared scale of every key and, with a particle size, the summary in SI units.
        Strict JSON values: non-finite numbers (an unconverged state, an unavailable error estimate)
        become None, and a 'non_finite' flag says where and why.  ``status`` and the flags explaining
        it (:attr:`limit_notes`, beyond the model's own) are included."""
        solver = asdict(self.solver)
        solver["identities"] = {k: float(v) for k, v in self.identities.items()}
        data = envelope("solution", {
            "model": self.model,
            "status": self.status,
            "summary": self.summary,
            "profiles": {k: np.asarray(v).tolist() for k, v in self.profiles.items()},
            "problem": self.problem.model_dump(mode="json", by_alias=True),
            "solver": solver,
        })
        data, paths = strict(data)
        flags = self.reported_flags
        if paths:
            why = ("the solve did not converge" if not self.converged else
                   "the half-mesh solve of the error estimate did not converge" if paths == ["solver.error_estimate"]
                   else "values without a finite limit")
            flags.append(f"{NON_FINITE_FLAG} {', '.join(collapse(paths))} written as null ({why})")
        data["flags"] = flags
        if paths:
            data["non_finite"] = {"note": NON_FINITE_NOTE, "where": collapse(paths)}
        data["scales"] = {"summary": {o.name: o.scale for o in self.summary_outputs},
                          "profiles": {o.name: o.scale for o in self.profile_outputs}}
        si = {}
        for key, q in self.summary_si().items():
            if np.isfinite(q.magnitude):
                si[key] = {"value": float(q.magnitude), "unit": f"{q.units:~P}"}
        data["summary_si"] = si
        return data

    def to_json(self, path) -> None:
        """Write :meth:`to_dict` as strict JSON, atomically (an existing file is replaced only by a
        complete one; :class:`~granmodel.errors.OutputError` if it cannot be written).
        :meth:`from_json` reads it back."""
        atomic_write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict) -> "Solution":
        """A :class:`Solution` from :meth:`to_dict`'s data: summary, profiles, problem (re-validated),
        solver report, flags and the declared outputs of its model (when that model is installed).
        It holds no discrete state: :meth:`evaluate` and :meth:`local_state` need a re-solve
        (``granmodel.solve(loaded.problem)``) and say so."""
        from granmodel.parameters.problem import Problem

        problem = Problem.model_validate(data["problem"])
        non_finite = set((data.get("non_finite") or {}).get("where", []))
        summary = {k: (float("nan") if v is None else v) for k, v in data["summary"].items()}
        profiles = {k: np.asarray(v, dtype=float) for k, v in data.get("profiles", {}).items()}
        solver = dict(data["solver"])
        identities = {k: (float("nan") if v is None else float(v)) for k, v in solver.pop("identities", {}).items()}
        for key in ("residual", "error_estimate"):
            if solver.get(key) is None and f"solver.{key}" in non_finite:
                solver[key] = float("nan")
        report = SolverReport(**solver)
        flags = [f for f in data.get("flags", []) if not f.startswith(NON_FINITE_FLAG)]
        return cls(problem, data["model"], summary, report, flags, outputs=None, discrete=None, profiles=profiles,
                   identities=identities, outputs_declared=declared_outputs(data["model"]))

    @classmethod
    def from_json(cls, path) -> "Solution":
        """Read a solution written by :meth:`to_json` (or ``granmodel solve --json``)."""
        return cls.from_dict(read_result(path, "solution"))

    # --- labelled data ------------------------------------------------------------------------------
    def to_xarray(self, units: str = "dimensionless"):
        """The profiles as an :class:`xarray.Dataset` on the height coordinate ``z`` and the summary as
        scalar variables named ``summary_<key>``; each variable's attrs hold ``long_name``, ``units``,
        ``symbol`` and the dimensionless ``scale``; the Dataset's attrs the model, status, problem
        (JSON), flags (JSON), solver report (JSON) and granmodel version.

        ``units="si"`` converts every variable whose scale the problem can make dimensional (a
        particle size; ρ_p scales need the density) to SI units (heights m, velocities m/s,
        temperatures m²/s², …); the others keep their dimensionless values and say so in ``units``.
        """
        import json

        import xarray as xr

        if units not in ("dimensionless", "si"):
            raise ValueError(f"units must be 'dimensionless' or 'si', got {units!r}")
        scales = self.scales if units == "si" else None
        if units == "si" and scales is None:
            from granmodel.units import UnitsUnavailable

            raise UnitsUnavailable("to_xarray(units='si') needs the particle size: set particles.diameter_m")
        declared = {"profiles": {o.name: o for o in self.profile_outputs},
                    "summary": {o.name: o for o in self.summary_outputs}}

        def variable(value, key, where, dims):
            out = declared[where].get(key)
            attrs = {"long_name": out.long_name if out else key, "symbol": out.symbol if out else "",
                     "scale": out.scale if out else "1"}
            value = np.asarray(value, dtype=float)
            if out is not None and scales is not None and scales.available(out.scale) and out.scale != "1":
                q = scales.to_si(value, out.scale)
                value, attrs["units"] = np.asarray(q.magnitude, float), f"{q.units:~P}"
            else:
                attrs["units"] = "1" if (out is None or out.scale == "1") else out.scale
            return xr.Variable(dims, value, attrs)

        profiles = self.profiles
        coords = {}
        if "z" in profiles:
            coords["z"] = variable(profiles["z"], "z", "profiles", ("z",))
        data_vars = {k: variable(v, k, "profiles", ("z",)) for k, v in profiles.items() if k != "z"}
        for key, value in self.summary.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                data_vars[f"summary_{key}"] = variable(value, key, "summary", ())
        strict_problem = self.problem.model_dump(mode="json", by_alias=True)
        solver, _ = strict(asdict(self.solver))
        attrs = {"granmodel_kind": "solution", "model": self.model, "status": self.status,
                 "converged": int(self.converged), "units_system": units,
                 "problem": json.dumps(strict_problem), "solver": json.dumps(solver),
                 "flags": json.dumps(self.reported_flags),
                 "summary_text": json.dumps({k: v for k, v in self.summary.items() if isinstance(v, str)}),
                 "granmodel_version": __version__}
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def to_netcdf(self, path) -> None:
        """Write :meth:`to_xarray` (dimensionless) as NetCDF 3 (through scipy), atomically;
        :meth:`from_netcdf` reads it back."""
        atomic_write_netcdf(path, self.to_xarray())

    @classmethod
    def from_netcdf(cls, path) -> "Solution":
        """A :class:`Solution` from a file of :meth:`to_netcdf` (summary, profiles, problem, report, flags)."""
        import json

        import xarray as xr

        from granmodel.errors import InputError

        with xr.open_dataset(path, engine="scipy") as ds:
            ds.load()
            attrs = dict(ds.attrs)
            if attrs.get("granmodel_kind") != "solution" or attrs.get("units_system") != "dimensionless":
                raise InputError(f"{path}: not a dimensionless granmodel solution written by Solution.to_netcdf")
            profiles = {"z": np.asarray(ds["z"].values, float)} if "z" in ds.coords else {}
            profiles.update({k: np.asarray(ds[k].values, float) for k in ds.data_vars if not k.startswith("summary_")})
            summary = {k[len("summary_"):]: float(ds[k].values) for k in ds.data_vars if k.startswith("summary_")}
        summary.update(json.loads(attrs["summary_text"]))
        solver = json.loads(attrs["solver"])
        non_finite = {"where": [f"solver.{k}" for k in ("residual", "error_estimate") if solver.get(k) is None]}
        data = {"model": attrs["model"], "summary": {**summary, "converged": bool(attrs["converged"])},
                "profiles": profiles, "problem": json.loads(attrs["problem"]), "solver": solver,
                "flags": json.loads(attrs["flags"]), "non_finite": non_finite}
        return cls.from_dict(data)

    def to_dataframe(self, units: str = "dimensionless"):
        """The profiles as a :class:`pandas.DataFrame` indexed by ``z`` (units as in :meth:`to_xarray`;
        ``df.attrs['units']`` maps each column to its unit)."""
        ds = self.to_xarray(units)
        profile_vars = [k for k in ds.data_vars if not k.startswith("summary_")]
        frame = ds[profile_vars].to_dataframe()
        frame.attrs["units"] = {k: ds[k].attrs["units"] for k in ["z", *profile_vars] if k in ds.variables}
        return frame

    def to_csv(self, path, units: str = "dimensionless") -> None:
        """The profiles as CSV (a header line '# granmodel …' with the units of every column, then
        ``z`` and one column per profile key), atomically; ``pandas.read_csv(path, comment='#')`` reads it."""
        frame = self.to_dataframe(units)
        note = ", ".join(f"{k} [{u}]" for k, u in frame.attrs["units"].items())
        text = f"# granmodel {self.model} solution ({self.status}); units: {note}\n" + frame.to_csv()
        atomic_write_text(path, text)

    def sensitivity(self, outputs, inputs):
        """d(summary ``outputs``)/d(numeric ``inputs``) (a key/path or lists of them) of this converged
        solution, exact by the implicit-function theorem on its collocation system: a
        :class:`granmodel.sensitivity.Sensitivity` (``s["mass_flow_t", "vibration.theta_deg"]``; per unit of
        the input as given, e.g. per degree).  See docs/design.md."""
        from granmodel.sensitivity import sensitivity

        return sensitivity(self, outputs, inputs)


NON_FINITE_FLAG = "non_finite:"


def declared_outputs(model: str) -> tuple:
    """(summary outputs, profile outputs) declared by the registered model ``model``; empty for a model
    that is not installed (a loaded result still has its values, without long names or scales)."""
    from granmodel import registry

    if model not in registry.models:
        return (), ()
    model_class = registry.models[model]
    return model_class.summary_outputs, model_class.profile_outputs
