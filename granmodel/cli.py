"""Command line: granmodel demo | solve | sweep | relax | shear | figures | validate | list | schema | dem | compare."""
from __future__ import annotations

import argparse
import json
import logging
import sys
import traceback
from importlib.resources import files
from pathlib import Path

import numpy as np

EXIT_OK, EXIT_INPUT, EXIT_FLAGGED, EXIT_IO, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_CODES = f"""exit codes:
  {EXIT_OK}    ok: every result converged (or is an exact compact bed)
  {EXIT_INPUT}    input error: a bad config, field, value or option (the message names it), no steady state
  {EXIT_FLAGGED}    a result did not converge, or converged with a model limit exceeded (status "flagged"),
       or a sweep point failed; the results are still printed and written
  {EXIT_IO}    I/O error: an output could not be written (an existing file there is unchanged)
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C); a sweep prints and writes the points finished so far
Errors are one line plus a hint; --debug shows the traceback."""

SUMMARY_KEYS = ["T_sqrt_base", "T_sqrt_top", "nu_base", "nu_max", "beta_d", "beta", "u_t", "u_tau", "converged"]
ANISOTROPIC_KEYS = ["T_n_base", "T_t_base", "T_tau_base", "u_t_top", "u_tau_top", "mass_flow_t", "mass_flow_tau"]
log = logging.getLogger("granmodel.cli")


def _keys(summary) -> list:
    """The printed summary keys (the anisotropic ones too when the model has them)."""
    extra = [k for k in ANISOTROPIC_KEYS if k in summary]
    return SUMMARY_KEYS[:-1] + extra + SUMMARY_KEYS[-1:]


def _si_text(si_summary: dict, key) -> str:
    """'= 0.0835 m/s' for a summary key the problem can make dimensional (in ``si_summary``,
    :meth:`Solution.summary_si`), else ''."""
    si = si_summary.get(key)
    if si is None or not np.isfinite(si.magnitude) or f"{si.units:~P}" in ("", "°"):
        return ""
    return f"   = {si.magnitude:.6g} {si.units:~P}"


def _print_summary(sol) -> None:
    scales = sol.scales
    if scales is not None:
        rho = f", ρ_p = {scales.density_kg_m3:g} kg/m³" if scales.density_kg_m3 else " (no density: no SI masses/flows)"
        print(f"  dimensionless (σ, (σg)^½, σg) and SI (σ = {scales.diameter_m:g} m, g = {scales.gravity_m_s2:g} m/s²"
              f"{rho}):")
    else:
        print("  dimensionless: lengths σ, velocities (σg)^½, temperatures σg (set particles.diameter_m for SI)")
    si_summary = sol.summary_si()
    for key in _keys(sol.summary):
        value = sol.summary[key]
        text = f"{value:.6g}" if isinstance(value, float) else str(value)
        print(f"  {key:13s} {text:>12s}{_si_text(si_summary, key) if key != 'converged' else ''}")
    rep = sol.solver
    print(f"  solver: {rep.method}, {rep.iterations} iterations, residual {rep.residual:.2e}, "
          f"{rep.mesh_intervals}x{rep.degree} mesh, error estimate {rep.error_estimate}, {rep.wall_time_s:.3f} s")
    for flag in sol.reported_flags:
        print(f"  flag: {flag}")
    print(f"  status: {sol.status}")


def _load(config):
    from pydantic import ValidationError

    from granmodel.errors import GranmodelError, InputError
    from granmodel.parameters.problem import Problem

    try:
        return Problem.from_file(config)
    except (GranmodelError, ValidationError):
        raise
    except OSError as exc:
        raise InputError(f"cannot read config {config}: {exc.strerror or exc}") from exc
    except Exception as exc:  # a malformed YAML / JSON / TOML file
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:  # YAML: the problem and where
            first = f"{getattr(exc, 'problem', None) or 'syntax error'} at line {mark.line + 1}, column {mark.column + 1}"
        else:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"cannot parse config {config}: {first}") from exc


def _exit_for(statuses) -> int:
    """0 if every status is converged/compact, else 2 (not converged or flagged)."""
    return EXIT_OK if all(s in ("converged", "compact") for s in statuses) else EXIT_FLAGGED


def _solve_and_write(problem, json_out, plot_out, label, args=None) -> int:
    from granmodel.simulation import solve

    log.info("solving (%s closure, %s boundary, %s vibration)", problem.closure.name, problem.boundary.kind,
             problem.vibration.kind)
    sol = solve(problem)
    _print_summary(sol)
    if json_out:
        sol.to_json(json_out)
        print(f"  wrote {json_out}")
    for option, writer in (("netcdf", sol.to_netcdf), ("csv", sol.to_csv)):
        target = getattr(args, option, None) if args is not None else None
        if target:
            writer(target)
            print(f"  wrote {target}")
    if plot_out:
        sol.plot(plot_out)
        print(f"  wrote {plot_out}")
    return _exit_for([sol.status])


def cmd_demo(args) -> int:
    from granmodel.parameters.problem import Problem, load_mapping

    path = files("granmodel") / "data" / "default.yaml"
    problem = Problem.model_validate(load_mapping(Path(str(path))))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("granmodel demo: isotropic bed (Chapter 5) on a square array, θ = 54.74°, E = 4, m_t = 5")
    return _solve_and_write(problem, out / "demo.json", out / "demo.png", "θ = 54.74°")


def cmd_solve(args) -> int:
    return _solve_and_write(_load(args.config), args.json, args.plot, Path(args.config).stem, args)


MAX_VALUES = 10_000  # values of one --values / --nu option
VALUES_SYNTAX = "start:stop:count (count a whole number >= 1) or a comma-separated list of numbers"


def _finite(text: str, option: str, what: str = "a number") -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{option} takes {what}, got '{text}'") from None
    if not np.isfinite(x):
        raise argparse.ArgumentTypeError(f"{option} takes finite numbers, got '{text}'")
    return x


def _parse_values(text: str, option: str = "--values") -> list:
    """``start:stop:count`` or a comma-separated list of finite numbers; a malformed value raises
    ``argparse.ArgumentTypeError`` naming ``option`` and the expected syntax."""
    text = text.strip()
    if not text:
        raise argparse.ArgumentTypeError(f"{option} is empty; expected {VALUES_SYNTAX}")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f"{option} '{text}' has {len(parts)} parts; expected {VALUES_SYNTAX}, "
                                             "e.g. 0:90:19")
        start, stop = (_finite(v, option, f"{VALUES_SYNTAX}; start and stop are numbers") for v in parts[:2])
        try:
            num = int(parts[2])
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} '{text}': count '{parts[2]}' is not a whole number; "
                                             f"expected {VALUES_SYNTAX}") from None
        if not 1 <= num <= MAX_VALUES:
            raise argparse.ArgumentTypeError(f"{option} '{text}': count must lie in 1..{MAX_VALUES}, got {num}")
        return list(np.linspace(start, stop, num))
    items = text.split(",")
    if len(items) > MAX_VALUES:
        raise argparse.ArgumentTypeError(f"{option} has {len(items)} values; at most {MAX_VALUES}")
    return [_finite(v, option, f"{VALUES_SYNTAX}") for v in items]


def _values_option(option: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                   hi_open: bool = False, what: str = "values"):
    """argparse ``type=`` for a list option: checks the syntax and every value's range, returns the text
    (the command parses it again with :func:`_parse_values`)."""
    def check(text: str) -> str:
        with _named_by_argparse(option):
            for x in _parse_values(text, option):
                _check_range(x, option, lo, hi, lo_open, hi_open, what)
        return text

    check.__name__ = option
    return check


class _named_by_argparse:
    """Drop the leading option name from an ArgumentTypeError raised inside (argparse prefixes
    "argument --option:" itself)."""

    def __init__(self, option: str):
        self.option = option

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if isinstance(exc, argparse.ArgumentTypeError):
            text = str(exc)
            for prefix in (self.option + ": ", self.option + " "):
                if text.startswith(prefix):
                    raise argparse.ArgumentTypeError(text[len(prefix):]) from None
        return False


def _check_range(x, option, lo, hi, lo_open, hi_open, what) -> None:
    low_bad = lo is not None and (x <= lo if lo_open else x < lo)
    high_bad = hi is not None and (x >= hi if hi_open else x > hi)
    if low_bad or high_bad:
        show = (lambda v: f"{v}") if isinstance(x, int) else (lambda v: f"{v:g}")
        left = "" if lo is None else f"{show(lo)} {'<' if lo_open else '<='} "
        right = "" if hi is None else f" {'<' if hi_open else '<='} {show(hi)}"
        raise argparse.ArgumentTypeError(f"{option}: {what} must satisfy {left}x{right}, got {x:g}")


def _number_option(option: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                   hi_open: bool = False, integer: bool = False, what: str = "the value"):
    """argparse ``type=`` for one finite number (or whole number) within a range, naming ``option``."""
    def parse(text: str):
        with _named_by_argparse(option):
            if integer:
                try:
                    x = int(text)
                except ValueError:
                    raise argparse.ArgumentTypeError(f"{option} takes a whole number, got '{text}'") from None
            else:
                x = _finite(text, option)
            _check_range(x, option, lo, hi, lo_open, hi_open, what)
        return x

    parse.__name__ = option
    return parse


def _kappa0_option(text: str) -> str:
    """--kappa0: six comma-separated finite numbers (symmetry, trace and definiteness are checked by relax)."""
    items = text.split(",")
    with _named_by_argparse("--kappa0"):
        if len(items) != 6:
            raise argparse.ArgumentTypeError(f"--kappa0 takes six comma-separated numbers k11,k22,k33,k12,k13,k23, "
                                             f"got {len(items)}: '{text}'")
        for v in items:
            _finite(v, "--kappa0", "six comma-separated numbers k11,k22,k33,k12,k13,k23")
    return text


_kappa0_option.__name__ = "--kappa0"


def _packing_limit() -> float:
    from granmodel.closures.radial import LunSavage

    return float(LunSavage().packing_limit)


def _write_study(result, args) -> None:
    """--json / --csv / --netcdf / --plot of a sweep or grid."""
    for option, writer in (("json", result.to_json), ("csv", getattr(result, "to_csv", None)),
                           ("netcdf", lambda path: _write_netcdf(result, path))):
        target = getattr(args, option, None)
        if target and writer is not None:
            writer(target)
            total = len(result.values) if hasattr(result, "values") else len(result.points)
            print(f"wrote {target} ({len(result.solutions)} of {total} points)")
    if args.plot and result.solutions:
        if hasattr(result, "array"):
            if len(result.paths) != 2:
                raise ValueError(f"--plot of a grid draws a map of two fields; this grid has {len(result.paths)}")
            result.plot(args.plot_key, path=args.plot)
        else:
            result.plot(path=args.plot)
        print(f"wrote {args.plot}")


def _write_netcdf(result, path) -> None:
    from granmodel.io import atomic_write_netcdf

    atomic_write_netcdf(path, result.to_xarray())


def cmd_sweep(args) -> int:
    from granmodel.studies.sweep import grid_sweep, sweep

    fields, values = args.field, args.values
    if len(fields) != len(values):
        raise ValueError(f"sweep: {len(fields)} --field and {len(values)} --values; give one --values per --field")
    problem = _load(args.config)
    if len(fields) == 1 and (args.workers or args.scheduler):
        raise ValueError("--workers/--scheduler run a grid's rows in parallel; a one-field sweep is one "
                         "warm-started chain (give a second --field/--values for a map)")
    if len(fields) == 1:
        return _sweep_one(problem, fields[0], _parse_values(values[0]), args, sweep)
    axes = {f: _parse_values(v) for f, v in zip(fields, values)}
    if len(set(axes)) != len(axes):
        raise ValueError(f"sweep: a field is given twice: {fields}")
    executor = None
    if args.scheduler:
        from granmodel.errors import InputError

        try:
            from dask.distributed import Client
        except ImportError:
            raise InputError('--scheduler needs Dask: pip install "granmodel[scale]"') from None
        executor = Client(args.scheduler)
    try:
        result = grid_sweep(problem, axes, progress=not args.quiet, workers=args.workers, executor=executor)
    finally:
        if executor is not None:
            executor.close()
    table = result.to_dataframe()
    keys = [k for k in _keys(table) if k in table and k != "converged"]
    print(table[keys + ["status"]].to_string(float_format=lambda x: f"{x:.6g}"))
    _write_study(result, args)
    return _study_exit(result, " × ".join(fields))


def _study_exit(result, what) -> int:
    if result.interrupted:
        print(f"interrupted: {result.stopped}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.failures:
        print(f"failed points of {what}: {result.failures}", file=sys.stderr)
    if result.flagged:
        print(f"flagged points of {what} (a model limit exceeded): {result.flagged}", file=sys.stderr)
    return _exit_for(result.statuses)


def _sweep_one(problem, field, values, args, sweep) -> int:
    result = sweep(problem, field, values, progress=not args.quiet)
    table = result.table()
    keys = [k for k in _keys(table) if k in table and k != "converged"]
    print(" ".join(f"{k:>12s}" for k in [field] + keys + ["status"]))
    for i, v in enumerate(result.done):
        row = [v] + [table[k][i] for k in keys]
        print(" ".join(f"{x:12.6g}" for x in row), table["status"][i])
    for v, s in zip(result.done, result.solutions):
        if s.status in ("not_converged", "flagged"):
            why = s.solver.message if s.summary.get("state") == "failed" else "; ".join(
                (s.limit_notes or [f for f in s.flags if f.startswith("not converged")]) or [s.solver.message])
            print(f"  {field} = {v:g}: {s.status}: {why}", file=sys.stderr)
    _write_study(result, args)
    return _study_exit(result, field)


def cmd_rerun(args) -> int:
    """Re-run a sweep or grid from its JSON and report the largest change of any summary value."""
    from granmodel.io import read_result
    from granmodel.studies.sweep import GridResult, SweepResult

    data = read_result(args.result)
    kinds = {"sweep": SweepResult, "grid": GridResult}
    if data["kind"] not in kinds:
        raise ValueError(f"{args.result}: a '{data['kind']}' result; rerun takes a sweep or grid JSON")
    before = kinds[data["kind"]].from_dict(data)
    after = before.rerun(progress=not args.quiet)
    a, b = before.to_dataframe(), after.to_dataframe()
    numeric = [c for c in a.columns if c in b.columns and a[c].dtype.kind == "f"]
    scale = np.maximum(np.abs(a[numeric].to_numpy()), 1e-12)
    change = np.abs(a[numeric].to_numpy() - b[numeric].to_numpy()) / scale
    worst = float(np.nanmax(change)) if change.size else 0.0
    same_status = list(a["status"]) == list(b["status"])
    print(f"re-ran {len(after.solutions)} points of {args.result}: largest relative change {worst:.3g} "
          f"(summary values above 1e-12), statuses {'unchanged' if same_status else 'CHANGED'}")
    if args.json:
        after.to_json(args.json)
        print(f"wrote {args.json}")
    return EXIT_OK if same_status and worst <= args.tolerance else EXIT_FLAGGED


def cmd_quantities(args) -> int:
    """The table of every input field and every output of the registered models, with scales and SI units."""
    from granmodel import registry
    from granmodel.parameters.schema import input_fields
    from granmodel.units import si_unit

    if args.inputs or not args.model:
        print("inputs (config path, description):")
        for path, description in input_fields():
            print(f"  {path:34s} {description}")
    names = [args.model] if args.model else list(registry.models)
    for name in names:
        model = registry.models[name]
        for title, outputs in (("summary", model.summary_outputs), ("profiles", model.profile_outputs)):
            print(f"{name} {title} (key, scale, SI unit, long name):")
            for o in outputs:
                print(f"  {o.name:20s} {o.scale:16s} {si_unit(o.scale) or '-':10s} {o.long_name}")
    return EXIT_OK


def cmd_figures(args) -> int:
    from granmodel.figures import make_figures

    if args.list:
        from granmodel.figures import figure_list

        for number, title in figure_list():
            print(f"  {number:6s} {title}")
        return EXIT_OK
    only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only is not None else None
    failures = make_figures(Path(args.out), only=only, progress=not args.quiet, workers=args.workers)
    return EXIT_FLAGGED if failures else EXIT_OK


def cmd_relax(args) -> int:
    from granmodel.homogeneous.relaxation import relax

    k = [float(v) for v in args.kappa0.split(",")]
    if len(k) != 6:
        raise ValueError("--kappa0 takes six numbers: k11,k22,k33,k12,k13,k23")
    kappa0 = np.array([[k[0], k[3], k[4]], [k[3], k[1], k[5]], [k[4], k[5], k[2]]])
    r = relax(args.restitution, kappa0, args.s_end)
    print(f"e = {r.e:g}: τ(s_end) = {r.tau[-1]:.6g} (closed form {r.tau_closed[-1]:.6g}); "
          f"κ(s_end) diagonal {np.round(np.diag(r.kappa[-1]), 6).tolist()}")
    if args.json:
        from granmodel.io import atomic_write_json, envelope

        atomic_write_json(args.json, envelope("relaxation", r.to_dict()))
    if args.plot:
        from granmodel.plotting import plot_sweep

        curves = {"τ": r.tau, "κ11": r.kappa[:, 0, 0], "κ22": r.kappa[:, 1, 1], "κ33": r.kappa[:, 2, 2],
                  "κ12": r.kappa[:, 0, 1], "τ (2.57)": r.tau_closed}
        from granmodel.figures.chapter2 import NOTATION, SECOND_MOMENT_LABEL, TIME_LABEL

        plot_sweep(r.s, curves, TIME_LABEL, SECOND_MOMENT_LABEL, args.plot, f"relaxation, e = {r.e:g}; {NOTATION}",
                   {"τ (2.57)": "--"})
    return 0


def cmd_shear(args) -> int:
    from granmodel.closures.radial import LunSavage
    from granmodel.homogeneous.shear import shear_curve

    nus = _parse_values(args.nu)
    radial = LunSavage()
    states = shear_curve(args.restitution, nus, radial)
    rows = []
    print(f"{'nu':>8s} {'R':>10s} {'k12':>10s} {'xi':>10s} {'eta':>10s} {'p11/p22':>10s} {'p33/p22':>10s} converged")
    for s in states:
        p = s.pressures(float(radial.G(s.nu)))
        rows.append({"nu": s.nu, "R": s.R, "k12": s.k12, "xi": s.xi, "eta": s.eta, **p, "converged": s.converged,
                     "residual": s.residual})
        print(f"{s.nu:8.4f} {s.R:10.6f} {s.k12:10.6f} {s.xi:10.6f} {s.eta:10.6f} "
              f"{p['p11'] / p['p22']:10.6f} {p['p33'] / p['p22']:10.6f} {s.converged}")
    if args.json:
        from granmodel.io import atomic_write_json, envelope

        atomic_write_json(args.json, envelope("shear", {"restitution": args.restitution, "points": rows}))
    if args.plot:
        from granmodel.figures.chapter2 import NU_LABEL, R_LABEL
        from granmodel.plotting import plot_sweep

        plot_sweep(np.array(nus), {"R": np.array([r["R"] for r in rows])}, NU_LABEL, R_LABEL, args.plot,
                   f"homogeneous shear, e = {args.restitution:g}")
    return 0 if all(s.converged for s in states) else 2


def cmd_validate(args) -> int:
    from tqdm import tqdm

    from granmodel import registry
    from granmodel.testing import check_boundary, check_closure, check_model

    chosen = args.models or args.closures or args.boundaries
    models = args.models.split(",") if args.models else ([] if chosen else list(registry.models))
    closures = args.closures.split(",") if args.closures else ([] if chosen else list(registry.closures))
    boundaries = args.boundaries.split(",") if args.boundaries else ([] if chosen else list(registry.boundaries))
    jobs = [(check_model, n, max(1, args.examples // 5)) for n in models if n]
    jobs += [(check_closure, n, args.examples) for n in closures if n]
    jobs += [(check_boundary, n, args.examples) for n in boundaries if n]
    reports = []
    for check, name, examples in tqdm(jobs, desc="validate", disable=args.quiet):
        reports.append(check(name, examples=examples, random_seed=args.seed))
    for rep in reports:
        print(rep)
    failed = [r for r in reports if not r.passed]
    print(f"{len(reports) - len(failed)} passed, {len(failed)} failed")
    if args.json:
        from granmodel.io import atomic_write_json, envelope

        atomic_write_json(args.json, envelope("validation", {"seed": args.seed, "examples": args.examples,
                                                             "reports": [r.to_dict() for r in reports]}))
    return 1 if failed else 0


def cmd_list(args) -> int:
    from granmodel import registry

    for title, reg in (("models", registry.models), ("closures", registry.closures), ("boundaries", registry.boundaries),
                       ("radial distributions", registry.radial_distributions)):
        print(f"{title} ({reg.group}):")
        for name, doc in reg.describe().items():
            print(f"  {name:18s} {doc}")
    return 0


def cmd_schema(args) -> int:
    from granmodel.parameters.schema import problem_json_schema

    print(json.dumps(problem_json_schema(), indent=1))
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as input errors: one line, a hint, exit 1 (not argparse's 2,
    which here means "not converged / flagged")."""

    def error(self, message):
        self.print_usage(sys.stderr)
        print(f"error: {message}\nhint: {self.prog} --help", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


HINTS = {  # exception class name -> hint
    "ValidationError": "check the config against 'granmodel schema'",
    "InputError": "fix the named field or option ('granmodel <command> --help', 'granmodel schema')",
    "UnknownPluginError": "'granmodel list' shows the installed models, closures and boundaries",
    "ModelMismatchError": "choose a closure / model pair that fits ('granmodel list')",
    "NoSteadyStateError": "the inputs admit no steady state: e.g. make a restitution coefficient < 1",
    "NotConvergedError": "try a warm start, a finer mesh (solver.mesh_intervals) or more iterations",
    "OutputError": "check that the output folder exists and is writable and that the disk has space",
}


def _validation_message(exc) -> str:
    errors = exc.errors()
    parts = [f"{'.'.join(str(x) for x in e['loc']) or '(top)'}: {e['msg']}" for e in errors[:3]]
    more = f" (+{len(errors) - 3} more)" if len(errors) > 3 else ""
    return "invalid problem: " + "; ".join(parts) + more


def _classify(exc: BaseException) -> tuple:
    """(exit code, message, hint) of an exception that ended a command."""
    from pydantic import ValidationError

    from granmodel.errors import GranmodelError, InputError, NoSteadyStateError, NotConvergedError, OutputError

    name = type(exc).__name__
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED, "interrupted", "existing output files are unchanged"
    if isinstance(exc, ValidationError):
        return EXIT_INPUT, _validation_message(exc), HINTS["ValidationError"]
    if isinstance(exc, OutputError):
        return EXIT_IO, str(exc), HINTS["OutputError"]
    if isinstance(exc, NotConvergedError):
        return EXIT_FLAGGED, str(exc), HINTS["NotConvergedError"]
    if isinstance(exc, (InputError, NoSteadyStateError)):
        if str(exc).startswith(("cannot read config", "cannot parse config")):
            return EXIT_INPUT, str(exc), "check the path and the YAML / JSON / TOML syntax of the config"
        return EXIT_INPUT, str(exc), HINTS.get(name, HINTS["InputError"])
    if isinstance(exc, GranmodelError) and isinstance(exc, ImportError):  # an optional part not installed
        return EXIT_INPUT, str(exc), "install the optional extra the message names (README, 'Set-up')"
    if isinstance(exc, GranmodelError) and not isinstance(exc, (ValueError, KeyError, OSError)):
        return EXIT_FLAGGED, str(exc), "the run failed: see the message (and the messages printed above it)"
    if isinstance(exc, OSError):
        where = f": {exc.filename}" if exc.filename else ""
        return EXIT_IO, f"{exc.strerror or exc}{where}", HINTS["OutputError"]
    if isinstance(exc, KeyError):
        return EXIT_INPUT, str(exc.args[0]) if exc.args else name, HINTS["InputError"]
    if isinstance(exc, (ValueError, TypeError, NotImplementedError)):
        return EXIT_INPUT, str(exc) or name, HINTS["InputError"]
    if isinstance(exc, (RuntimeError, ArithmeticError)):
        return EXIT_FLAGGED, f"the solve failed: {exc}", HINTS["NotConvergedError"]
    return EXIT_INPUT, f"internal error: {name}: {exc}", "rerun with --debug and report the traceback"


def _configure_logging(args) -> None:
    """granmodel's log on stderr: INFO (progress, what was written) by default, warnings only with
    --quiet, DEBUG with --verbose (-vv: also the libraries below)."""
    verbose, quiet = getattr(args, "verbose", 0) or 0, getattr(args, "quiet", False)
    level = logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO
    logger = logging.getLogger("granmodel")
    for handler in list(logger.handlers):
        if getattr(handler, "granmodel_cli", False):
            logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s" if verbose else "%(message)s"))
    handler.granmodel_cli = True
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = verbose >= 2


def _common_options(parser, top: bool = False) -> None:
    """--debug, --verbose, --quiet, --version: on the top level and on every command."""
    from granmodel.version import __version__

    default = False if top else argparse.SUPPRESS
    parser.add_argument("--debug", action="store_true", default=default, help="show the traceback of an error")
    parser.add_argument("-v", "--verbose", action="count", default=0 if top else argparse.SUPPRESS,
                        help="more log output (-v: each solve and point; -vv: libraries too)")
    parser.add_argument("-q", "--quiet", action="store_true", default=default,
                        help="warnings and errors only, no progress bars")
    parser.add_argument("--version", action="version", version=f"granmodel {__version__}")


def cmd_optimise(args) -> int:
    """One NLP over the --vary inputs and the collocation unknowns (granmodel.studies.design.optimise)."""
    from granmodel.errors import InputError
    from granmodel.io import atomic_write_json
    from granmodel.studies.design import optimise

    def ranges(items, what):
        out = {}
        for item in items or []:
            name, sep, span = item.partition("=")
            lo, colon, hi = span.partition(":")
            if not sep or not colon or not name.strip():
                raise InputError(f"--{what} {item!r}: expected NAME=LO:HI (either side may be empty for no bound)")
            try:
                out[name.strip()] = (float(lo) if lo.strip() else None, float(hi) if hi.strip() else None)
            except ValueError:
                raise InputError(f"--{what} {item!r}: LO and HI must be numbers") from None
        return out

    if (args.maximise is None) == (args.minimise is None):
        raise InputError("optimise: give exactly one of --maximise KEY or --minimise KEY")
    vary = ranges(args.vary, "vary")
    if not vary:
        raise InputError("optimise: give at least one --vary PATH=LO:HI")
    missing = [k for k, (lo, hi) in vary.items() if lo is None or hi is None]
    if missing:
        raise InputError(f"--vary {missing}: a design input needs both bounds")
    result = optimise(_load(args.config), args.maximise or args.minimise, vary, ranges(args.constrain, "constrain"),
                      maximise=args.maximise is not None, max_iterations=args.max_iterations,
                      progress=bool(getattr(args, "verbose", False)))
    word = "maximum" if result.maximise else "minimum"
    print(f"  IPOPT ({'reduced space' if result.method == 'reduced' else 'one NLP'}): {result.status} "
          f"({result.iterations} iterations, {result.evaluations['nlp_rounds']} round(s), "
          f"{result.evaluations['plain_solves']} plain solves, {result.wall_time_s:.2f} s)")
    if result.success:
        for path, value in result.values.items():
            bound = result.active["bounds"][path]
            print(f"  {path:28s} {value:14.8g}" + (f"   ({bound} bound binds)" if bound else ""))
        print(f"  {word} of {result.objective}: {result.objective_value:.10g}  (plain solve: "
              f"{result.verified_objective:.10g}, error estimate {result.solution.solver.error_estimate})")
        for key, side in result.active["constraints"].items():
            print(f"  constraint {key} = {result.outputs[key]:.8g}" + (f" ({side} bound binds)" if side else ""))
        for key, side in result.active.get("geometry", {}).items():  # the reduced method's no-touch condition
            print(f"  geometry {key} = {result.outputs[key]:.3g}" + (" (binds: the no-touch limit)" if side else ""))
    else:
        print(f"  no optimum: {result.message or result.status}", file=sys.stderr)
    for note in result.notes:
        print(f"  note: {note}")
    if args.json:
        atomic_write_json(args.json, result.to_dict())
    return EXIT_OK if result.success else EXIT_FLAGGED


def main(argv=None) -> int:
    common = argparse.ArgumentParser(add_help=False)
    _common_options(common)
    parser = _Parser(prog="granmodel", description=__doc__, epilog=EXIT_CODES,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    _common_options(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_parser = sub.add_parser

    def add_parser(name, **kwargs):  # every command: the shared options, the exit codes in its help
        return _add_parser(name, parents=[common], epilog=EXIT_CODES,
                           formatter_class=argparse.RawDescriptionHelpFormatter, **kwargs)

    sub.add_parser = add_parser
    p = sub.add_parser("demo", help="solve the built-in default example")
    p.add_argument("--out", default="granmodel-demo", help="output folder for demo.json and demo.png")
    p.set_defaults(func=cmd_demo)
    p = sub.add_parser("solve", help="solve a YAML/JSON/TOML problem")
    p.add_argument("config")
    p.add_argument("--json", help="the solution as JSON (granmodel's result format; Solution.from_json reads it)")
    p.add_argument("--netcdf", help="the profiles and summary as NetCDF (Solution.from_netcdf reads it)")
    p.add_argument("--csv", help="the profiles as CSV (units in the header line)")
    p.add_argument("--plot", help="PNG of the profiles (velocity and component temperatures where present)")
    p.set_defaults(func=cmd_solve)
    p = sub.add_parser("sweep", help="sweep one field, or a grid of several: --field vibration.theta_deg "
                       "--values 0:90:19 [--field vibration.phase_nt_deg --values 0:180:7]")
    p.add_argument("config")
    p.add_argument("--field", required=True, action="append", help="dotted field path; repeat for a grid")
    p.add_argument("--values", required=True, action="append", type=_values_option("--values"),
                   help="start:stop:count (count >= 1) or comma-separated list of finite numbers; one per --field")
    p.add_argument("--json", help="the sweep as JSON (every point's summary, flags and solver report; "
                   "'granmodel rerun' repeats it)")
    p.add_argument("--csv", help="the table as CSV")
    p.add_argument("--netcdf", help="the table as NetCDF (xarray)")
    p.add_argument("--plot", help="PNG: one panel per quantity (a map for a two-field grid)")
    p.add_argument("--plot-key", default="T_sqrt_base", help="summary key of a grid map (default T_sqrt_base)")
    p.add_argument("--workers", type=_number_option("--workers", 1, 1024, integer=True, what="a number of processes"),
                   help="a grid's rows on this many local processes (results identical to serial)")
    p.add_argument("--scheduler", help="a grid's rows on a Dask cluster: the scheduler's address (tcp://host:8786)")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("rerun", help="re-run a sweep or grid from its JSON and compare")
    p.add_argument("result", help="JSON written by 'granmodel sweep --json'")
    p.add_argument("--json", help="write the re-run as JSON")
    p.add_argument("--tolerance", type=_number_option("--tolerance", 0.0, 1.0, what="a relative tolerance"),
                   default=1e-6, help="largest relative change accepted (default 1e-6; exit 2 above it)")
    p.set_defaults(func=cmd_rerun)
    p = sub.add_parser("figures", help="reproduce the thesis figures of Chapters 2, 5 and 6")
    p.add_argument("--out", default="figures")
    p.add_argument("--only", help="comma-separated figure numbers, e.g. 2.9,5.1,5.8")
    p.add_argument("--list", action="store_true", help="list the figure numbers and titles and exit")
    p.add_argument("--workers", type=_number_option("--workers", 1, 1024, integer=True, what="a number of processes"),
                   help="draw the figures on a pool of this many processes (default: one, in this process)")
    p.set_defaults(func=cmd_figures)
    p = sub.add_parser("relax", help="relaxation of a homogeneous anisotropic state (Section 2.4)")
    p.add_argument("--restitution", required=True, help="e, 0 <= e <= 1",
                   type=_number_option("--restitution", 0.0, 1.0, what="the restitution e"))
    p.add_argument("--kappa0", default="3,0,0,0,0,0", type=_kappa0_option, help="k11,k22,k33,k12,k13,k23 with trace 3")
    p.add_argument("--s-end", default=0.3, help="end of the scaled time s, 0 < s_end <= 10000",
                   type=_number_option("--s-end", 0.0, 1e4, lo_open=True, what="the end time s_end"))
    p.add_argument("--json")
    p.add_argument("--plot")
    p.set_defaults(func=cmd_relax)
    p = sub.add_parser("shear", help="steady homogeneous shear (Section 2.5)")
    p.add_argument("--restitution", required=True, help="e, 0 <= e < 1 (no steady shear for e = 1)",
                   type=_number_option("--restitution", 0.0, 1.0, hi_open=True, what="the restitution e"))
    p.add_argument("--nu", default="0.05:0.6:12", type=_values_option(
        "--nu", 0.0, _packing_limit(), lo_open=True, hi_open=True, what="solid fractions ν (below the packing limit)"),
        help="solid fraction(s) 0 < ν < 0.65: value, list or start:stop:count")
    p.add_argument("--json")
    p.add_argument("--plot")
    p.set_defaults(func=cmd_shear)
    p = sub.add_parser("validate", help="run the plugin invariants (granmodel.testing) on registered plugins")
    p.add_argument("--models", help="comma-separated model names (default: all registered, with closures and "
                   "boundaries, unless one of --models/--closures/--boundaries is given)")
    p.add_argument("--closures", help="comma-separated closure names (default: all registered)")
    p.add_argument("--boundaries", help="comma-separated boundary kinds (default: all registered)")
    p.add_argument("--examples", type=_number_option("--examples", 1, 1_000_000, integer=True,
                                                     what="the number of examples"), default=20, help=(
        "Hypothesis examples per property, 1..1000000 (a fifth of it, at least 1, for the solved-problem checks "
        "of models)"))
    p.add_argument("--seed", type=_number_option("--seed", 0, 2**32 - 1, integer=True, what="the seed"), default=0,
                   help="random seed of the checks, 0..2**32-1")
    p.add_argument("--json")
    p.set_defaults(func=cmd_validate)
    sub.add_parser("list", help="registered models, closures, boundaries, radial distributions").set_defaults(
        func=cmd_list)
    sub.add_parser("schema", help="JSON schema of a problem config").set_defaults(func=cmd_schema)
    p = sub.add_parser("quantities", help="every input field and every output (symbol, scale, SI unit) of the models")
    p.add_argument("--model", help="one registered model (default: all)")
    p.add_argument("--inputs", action="store_true", help="also the inputs when --model is given")
    p.set_defaults(func=cmd_quantities)
    p = sub.add_parser("optimise", help="optimal design: one NLP (IPOPT) over --vary inputs with the BVP as constraints "
                       "(floor geometry: the BVP solved per design point, IPOPT on the reduced problem)")
    p.add_argument("config")
    p.add_argument("--maximise", metavar="KEY", help="summary output to maximise (e.g. mass_flow_t)")
    p.add_argument("--minimise", metavar="KEY", help="summary output to minimise")
    p.add_argument("--vary", action="append", metavar="PATH=LO:HI", help="design input and its bounds; repeatable")
    p.add_argument("--constrain", action="append", metavar="KEY=LO:HI", help="output bounds (a side may be empty)")
    p.add_argument("--max-iterations", type=int, default=200, help="IPOPT iterations at most per round")
    p.add_argument("--json", help="the result as JSON (kind 'optimum')")
    p.set_defaults(func=cmd_optimise)
    from granmodel.dem.cli import add_commands as add_dem_commands  # dem, compare (LAMMPS only when run)

    add_dem_commands(sub)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (1, printed by _Parser.error)
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    _configure_logging(args)
    interrupts = _Interrupts()
    try:
        with interrupts:
            code = args.func(args)
        if interrupts.count:  # a KeyboardInterrupt swallowed on its way up (e.g. inside a compiled call)
            raise KeyboardInterrupt
        return code
    except (Exception, KeyboardInterrupt) as exc:  # the one error path: a line and a hint, no traceback
        if getattr(args, "debug", False):
            traceback.print_exc()
        code, message, hint = _classify(KeyboardInterrupt() if interrupts.count else exc)
        print(f"error: {message}\nhint: {hint}", file=sys.stderr)
        return code


class _Interrupts:
    """SIGINT raises KeyboardInterrupt as usual, and is counted, so that an interrupt swallowed by
    library code on its way up still ends the command with exit 130 (main thread only)."""

    def __init__(self):
        self.count, self.previous = 0, None

    def _handler(self, signum, frame):
        self.count += 1
        raise KeyboardInterrupt

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread() \
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self.previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc_info):
        if self.previous is not None:
            import signal

            signal.signal(signal.SIGINT, self.previous)
        return False


if __name__ == "__main__":
    sys.exit(main())
