"""Figures of granmodel results: a solution's profiles, sweeps, grid maps, and the thesis figures' parts.

Every axis is labelled 'symbol [unit]' from the declared outputs (:class:`~granmodel.models.base.Output`,
through :func:`granmodel.units.axis_label`): in SI units when the problem gives a particle size (and,
for masses, flows and pressures, a density), else in the dimensionless scales (lengths σ, velocities
(σg)^½, temperatures σg).  Titles state the case (:func:`case_title`).

Library code never touches pyplot's global state nor the matplotlib backend: every function builds a
:class:`matplotlib.figure.Figure` and returns it (Jupyter displays it; ``fig.savefig`` writes it), and
writes it atomically to ``path`` when one is given.

* :func:`plot_solution` (``Solution.plot()``): T^½(z), ν(z), the velocities when the bed moves,
  T_n, T_t, T_τ for anisotropic solutions;
* :func:`plot_profiles`, :func:`plot_profile_panels`: several solutions side by side (Figs 5.1, 6.5, …);
* :func:`plot_sweep_result`: one panel per quantity of a sweep, against the swept field;
* :func:`plot_grid`: a map of one summary quantity over a two-field grid sweep;
* :func:`plot_sweep`, :func:`plot_curves`: curves against any x (the relax/shear commands, figures).
"""
from __future__ import annotations

import math
import sys

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from granmodel import registry
from granmodel.io import atomic_savefig
from granmodel.models.base import Output
from granmodel.models.outputs import MASS_FRACTION_HEIGHT
from granmodel.units import DEGREE, SIGMA, UnitsUnavailable, axis_label

__all__ = ["FIELD_LABELS", "MOTION_FACTOR", "case_title", "field_label", "moves", "plot_curves", "plot_grid",
           "plot_profile_panels", "plot_profiles", "plot_solution", "plot_sweep", "plot_sweep_result", "save",
           "summary_output"]

#: A bed "moves" when a floor or top velocity, or a mass flow per unit hold-up, exceeds
#: MOTION_FACTOR × 1e-8 × T^½(0): a symmetric drive leaves velocities of round-off size (~1e-15).
MOTION_FACTOR = 10.0

#: Axis labels of the input fields most often swept: dotted path → (mathtext symbol, unit or "").
FIELD_LABELS = {
    "vibration.energy": ("$E$", ""),
    "vibration.theta_deg": (r"$\theta$", "°"),
    "vibration.phi_deg": (r"$\phi$", "°"),
    "vibration.phase_nt_deg": (r"$\xi_{nt}$", "°"),
    "vibration.phase_ntau_deg": (r"$\xi_{n\tau}$", "°"),
    "vibration.frequency_hz": ("$f$", "Hz"),
    "vibration.amplitude_n_m": ("$A_n$", "m"),
    "vibration.amplitude_t_m": ("$A_t$", "m"),
    "vibration.amplitude_tau_m": (r"$A_\tau$", "m"),
    "vibration.phase_n_deg": (r"$\xi_n$", "°"),
    "vibration.phase_t_deg": (r"$\xi_t$", "°"),
    "vibration.phase_tau_deg": (r"$\xi_\tau$", "°"),
    "vibration.multiplier_t": ("$d_1$", ""),
    "vibration.multiplier_tau": ("$d_2$", ""),
    "bed.mass_holdup": ("$m_t$", r"$\sigma$"),
    "bed.inclination_deg": (r"$\Phi$", "°"),
    "bed.gravity_m_s2": ("$g$", "m/s²"),
    "particles.restitution": ("$e$", ""),
    "particles.diameter_m": (r"$\sigma$", "m"),
    "particles.density_kg_m3": (r"$\rho_p$", "kg/m³"),
    "boundary.restitution": ("$e_w$", ""),
    "boundary.spacing_t": (r"$\Delta_t$", ""),
    "boundary.spacing_alpha": (r"$\Delta_\alpha$", ""),
    "boundary.angle_deg": (r"$\alpha$", "°"),
    "boundary.size_ratio": ("$r$", ""),
    "boundary.mean_spacing": (r"$\Delta$", ""),
    "closure.packing_limit": (r"$\nu_m$", ""),
}

#: Input fields that set the dimensional scales: a sweep over one has a scale per point.
SCALE_FIELDS = ("particles.diameter_m", "particles.density_kg_m3", "bed.gravity_m_s2")


# --- writing ----------------------------------------------------------------------------------------
def save(fig, path, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` atomically (an existing file is replaced only by a complete one;
    :class:`~granmodel.errors.OutputError` if it cannot be written).  A figure made with pyplot by
    the caller is closed afterwards, also when the write fails; granmodel's own figures are plain
    :class:`~matplotlib.figure.Figure` objects that pyplot never holds."""
    try:
        atomic_savefig(fig, path, dpi=dpi)
    finally:
        pyplot = sys.modules.get("matplotlib.pyplot")  # never imported here: only if the caller did
        if pyplot is not None:
            pyplot.close(fig)


def _finish(fig, path):
    if path:
        save(fig, path)
    return fig


def _figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), layout="constrained")


# --- labels and titles ------------------------------------------------------------------------------
def field_label(path: str) -> str:
    """Axis label of the input field ``path`` ('vibration.theta_deg' → 'θ [°]' in mathtext); tied
    paths ('particles.restitution,boundary.restitution') → '$e$ = $e_w$'; the path itself if unknown."""
    parts = [p.strip() for p in str(path).split(",")]
    if not all(p in FIELD_LABELS for p in parts):
        return str(path)
    units = {FIELD_LABELS[p][1] for p in parts}
    if len(units) != 1:
        return str(path)
    symbol = " = ".join(FIELD_LABELS[p][0] for p in parts)
    unit = units.pop()
    return f"{symbol} [{unit}]" if unit else symbol


def _g(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else str(value)


def _model_name(problem) -> str:
    if problem.model:
        return problem.model
    try:
        return registry.closures[problem.closure.name].default_model
    except Exception:  # noqa: BLE001 - a closure without a default model: name the closure only
        return "?"


def _title_parts(problem) -> list:
    """[(group, paths, symbol, text)] of the case: model and closure, material, boundary, vibration."""
    parts = [("model", ("model", "closure.name"), "model", f"{_model_name(problem)} model, "
              f"{problem.closure.name} closure")]
    parts.append(("bed", ("particles.restitution",), "$e$", f"$e$ = {_g(problem.particles.restitution)}"))
    parts.append(("bed", ("boundary.restitution",), "$e_w$", f"$e_w$ = {_g(problem.boundary.restitution)}"))
    parts.append(("bed", ("bed.mass_holdup",), "$m_t$", f"$m_t$ = {problem.bed.mass_holdup:.4g}"))
    if problem.bed.inclination_deg:
        parts.append(("bed", ("bed.inclination_deg",), r"$\Phi$", rf"$\Phi$ = {_g(problem.bed.inclination_deg)}°"))
    if problem.particles.diameter_m is not None:
        parts.append(("bed", ("particles.diameter_m",), r"$\sigma$",
                      rf"$\sigma$ = {problem.particles.diameter_m * 1e3:.4g} mm"))
    parts += _boundary_parts(problem.boundary)
    parts += _vibration_parts(problem.vibration)
    return parts


def _boundary_parts(b) -> list:
    kind = b.kind
    if kind == "flat":
        return [("boundary", ("boundary.kind",), "floor", "flat floor")]
    if kind == "square":
        return [("boundary", ("boundary.kind",), "floor", "square array"),
                ("boundary", ("boundary.spacing_t",), r"$\Delta$", rf"$\Delta$ = {_g(b.spacing_t)}"),
                ("boundary", ("boundary.size_ratio",), "$r$", f"$r$ = {_g(b.size_ratio)}")]
    if kind == "skew":
        return [("boundary", ("boundary.kind",), "floor", "skew array"),
                ("boundary", ("boundary.angle_deg",), r"$\alpha$", rf"$\alpha$ = {_g(b.angle_deg)}°"),
                ("boundary", ("boundary.spacing_t",), r"$\Delta_t$", rf"$\Delta_t$ = {_g(b.spacing_t)}"),
                ("boundary", ("boundary.spacing_alpha",), r"$\Delta_\alpha$",
                 rf"$\Delta_\alpha$ = {_g(b.spacing_alpha)}"),
                ("boundary", ("boundary.size_ratio",), "$r$", f"$r$ = {_g(b.size_ratio)}")]
    parts = [("boundary", ("boundary.kind",), "floor", f"{kind} floor")]
    for name, value in b.model_dump().items():
        if name in ("kind", "restitution", "quadrature") or isinstance(value, (dict, list, bool)) or value is None:
            continue
        symbol, unit = FIELD_LABELS.get(f"boundary.{name}", (name, ""))
        unit = "°" if unit == "°" else ""
        parts.append(("boundary", (f"boundary.{name}",), symbol, f"{symbol} = {_g(value)}{unit}"))
    return parts


def _vibration_parts(v) -> list:
    kind = getattr(v, "kind", "")
    if kind == "statistical":
        return [("vibration", (f"vibration.{name}",), symbol, f"{symbol} = {_g(getattr(v, name))}{unit}")
                for name, symbol, unit in (("energy", "$E$", ""), ("theta_deg", r"$\theta$", "°"),
                                           ("phi_deg", r"$\phi$", "°"), ("phase_nt_deg", r"$\xi_{nt}$", "°"),
                                           ("phase_ntau_deg", r"$\xi_{n\tau}$", "°"))]
    if kind == "harmonic":
        parts = [("vibration", ("vibration.frequency_hz",), "$f$", f"harmonic, $f$ = {_g(v.frequency_hz)} Hz")]
        for axis, sub, mult in (("n", "n", None), ("t", "t", "multiplier_t"), ("tau", r"\tau", "multiplier_tau")):
            amplitude = getattr(v, f"amplitude_{axis}_m")
            if not amplitude:
                continue
            text = f"$A_{{{sub}}}$ = {amplitude * 1e3:.4g} mm, $\\xi_{{{sub}}}$ = {_g(getattr(v, f'phase_{axis}_deg'))}°"
            if mult and getattr(v, mult) != 1:
                text += f" at {getattr(v, mult)}$f$"
            parts.append(("vibration", (f"vibration.amplitude_{axis}_m", f"vibration.phase_{axis}_deg"),
                          f"$A_{{{sub}}}$", text))
        return parts
    if kind == "tensor":
        beta = np.asarray(v.beta_matrix, float)
        if np.allclose(beta, np.diag(np.diag(beta))):
            text = r"$\beta$ = diag(" + ", ".join(f"{x:.3g}" for x in np.diag(beta)) + ")"
        else:
            text = r"$\beta$ = [" + "; ".join(" ".join(f"{x:.3g}" for x in row) for row in beta) + "]"
        return [("vibration", ("vibration.beta",), r"$\beta$", text)]
    return [("vibration", ("vibration",), "vibration", f"{kind or type(v).__name__} vibration")]


def case_title(problem, vary=()) -> str:
    """The case's parameters in two lines (mathtext): model and closure, e, e_w, m_t; the boundary
    (kind and spacings) and the vibration (E, θ, φ, phases; or a harmonic frequency and amplitudes).

    ``problem``: a Problem, or several (the parts in which they differ are shown as 'varied');
    ``vary``: dotted paths shown as 'varied' (e.g. the swept field)."""
    problems = list(problem) if isinstance(problem, (list, tuple)) else [problem]
    varied = {p.strip() for path in vary for p in str(path).split(",")}
    all_parts = [_title_parts(p) for p in problems]
    first = all_parts[0]
    texts = [{paths: text for _, paths, _, text in parts} for parts in all_parts]
    groups: dict = {}
    for group, paths, symbol, text in first:
        differs = any(t.get(paths) != text for t in texts[1:]) or bool(varied & set(paths))
        groups.setdefault(group, []).append(f"{symbol} varied" if differs else text)
    line1 = "; ".join(", ".join(groups.pop(g)) for g in ("model", "bed") if g in groups)
    line2 = "; ".join(", ".join(items) for items in groups.values())
    return f"{line1}\n{line2}" if line2 else line1


# --- units ------------------------------------------------------------------------------------------
def _use_si(si, scales, scale: str) -> bool:
    """Whether an axis of ``scale`` is drawn in SI: ``si`` True/False, or None: when the scales allow."""
    if si is False:
        return False
    if scales is None:
        if si:
            raise UnitsUnavailable("axes in SI units need the particle size: set particles.diameter_m")
        return False
    if scales.available(scale):
        return True
    if si:
        raise UnitsUnavailable(f"an axis in {scale} needs the material density for SI units: set "
                               "particles.density_kg_m3")
    return False


def _convert(values, out: Output, scales, use_si: bool) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if not use_si or out.scale.strip() in ("", "1", DEGREE):
        return values
    return np.asarray(scales.to_si(values, out.scale).magnitude, dtype=float)


def _unit_part(out: Output, use_si: bool) -> str:
    """' [unit]' of ``out``'s axis label ('' when dimensionless)."""
    return axis_label(out, use_si)[len(out.symbol or out.name):]


def _joint_label(outputs, use_si: bool) -> str:
    """'sym1, sym2 [unit]' for outputs sharing one scale."""
    symbols = []
    for out in outputs:
        if (out.symbol or out.name) not in symbols:
            symbols.append(out.symbol or out.name)
    return ", ".join(symbols) + _unit_part(outputs[0], use_si)


def _root(out: Output) -> Output:
    """The square root of a temperature-like output (T_n → T_n^½ in (σg)^½)."""
    symbol = out.symbol or out.name
    if symbol.startswith("$") and symbol.endswith("$"):
        symbol = "$" + symbol[1:-1] + "^{1/2}$"
    else:
        symbol += "^1/2"
    scale = out.scale.strip()
    scale = "1" if scale in ("", "1") else f"({scale})^½"
    return Output(f"{out.name}_sqrt", f"square root of the {out.long_name}", scale, symbol)


def _profile_output(sol, key: str) -> Output:
    """The declared profile output ``key`` (profile declarations first: 'u_t' is also a summary key)."""
    for out in tuple(sol.profile_outputs) + tuple(sol.summary_outputs):
        if out.name == key:
            return out
    return Output(key, key, "1", key)


def summary_output(solutions, key: str, problem=None) -> Output:
    """The declared summary Output of ``key`` (from the first solution declaring it, else the problem's
    registered model), or an undeclared dimensionless stand-in named ``key``."""
    for sol in solutions:
        for out in sol.summary_outputs:
            if out.name == key:
                return out
    if problem is not None:
        try:
            for out in registry.models[_model_name(problem)].summary_outputs:
                if out.name == key:
                    return out
        except Exception:  # noqa: BLE001 - an unregistered model: the key, undeclared
            pass
    return Output(key, key, "1", key)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def moves(sol) -> bool:
    """Whether the bed of ``sol`` moves: |slip|, a floor or top velocity, or a mass flow divided by
    m_t above :data:`MOTION_FACTOR` × 1e-8 × T^½(0) (decided from the summary)."""
    s = sol.summary
    w0 = s.get("T_sqrt_base")
    if not _finite(w0):
        return False
    floor = MOTION_FACTOR * 1e-8 * abs(w0)
    m_t = float(sol.problem.bed.mass_holdup)
    speeds = [abs(s[k]) for k in ("slip", "u_t", "u_tau", "u_t_base", "u_tau_base", "u_t_top", "u_tau_top")
              if _finite(s.get(k))]
    speeds += [abs(s[k]) / m_t for k in ("mass_flow_t", "mass_flow_tau") if _finite(s.get(k))]
    return any(v > floor for v in speeds)


# --- profiles ---------------------------------------------------------------------------------------
def _require_profiles(sol):
    prof = sol.profiles
    if not prof or "z" not in prof or len(np.asarray(prof["z"])) == 0:
        raise ValueError(f"a {sol.status} solution ({sol.summary.get('state', sol.status)}) has no profiles to plot")
    return prof


def _profile_values(sol, key: str, si):
    """(values, Output, use_si) of profile ``key`` ('T_n' etc. given as 'T_n^½': square roots)."""
    root = key.endswith("^½")
    name = key[:-2] if root else key
    out = _profile_output(sol, name)
    values = np.asarray(sol.profiles[name], dtype=float)
    if root:
        out, values = _root(out), np.sqrt(values)
    use = _use_si(si, sol.scales, out.scale)
    return _convert(values, out, sol.scales, use), out, use


def _z(sol, si):
    out = next((o for o in sol.profile_outputs if o.name == "z"), Output("z", "height above the floor", SIGMA, "$z$"))
    use = _use_si(si, sol.scales, out.scale)
    z = _convert(sol.profiles["z"], out, sol.scales, use)
    beta = sol.summary.get("beta")
    beta = float(_convert([beta], out, sol.scales, use)[0]) if _finite(beta) else math.nan
    return z, beta, axis_label(out, use)


def _z_max(zs_betas) -> float:
    tops = [z[-1] for z, _ in zs_betas]
    betas = [b for _, b in zs_betas if math.isfinite(b)]
    return min(max(tops), 1.5 * max(betas)) if betas else max(tops)


def _draw_profiles(ax, entries, z_max, dots: bool):
    """entries: (z, beta, values, label, style, color); dots at β.  Returns the lines drawn."""
    lines = []
    for z, beta, values, label, style, color in entries:
        keep = z <= z_max * (1 + 1e-12)
        line, = ax.plot(values[keep], z[keep], style, color=color, label=label)
        lines.append(line)
        if dots and math.isfinite(beta) and z[0] <= beta <= z[-1]:
            ax.plot([np.interp(beta, z, values)], [beta], "o", ms=4, color=line.get_color())
    ax.set_ylim(0, z_max)
    ax.grid(alpha=0.3)
    return lines


DOTS = f"dots: β, {int(100 * MASS_FRACTION_HEIGHT)} % of the mass below"


def plot_solution(sol, path=None, si: bool | None = None, title: str | None = None) -> Figure:
    """The profiles of one solution against z: T^½ and ν (dots at β); u_t, u_τ when the bed moves
    (:func:`moves`); T_n^½, T_t^½, T_τ^½ for anisotropic solutions.  Axes in SI units when the problem
    gives a particle size (``si=None``), or as ``si`` says; the case in the title (``title`` replaces
    it).  Written to ``path`` atomically when given; the :class:`~matplotlib.figure.Figure` is returned."""
    prof = _require_profiles(sol)
    z, beta, zlabel = _z(sol, si)
    panels = [(("T_sqrt", "-", None, True),), (("nu", "-", None, True),)]
    if moves(sol) and {"u_t", "u_tau"} <= set(prof):
        panels.append((("u_t", "-", "C0", False), ("u_tau", "--", "C1", False)))
    if {"T_n", "T_t", "T_tau"} <= set(prof):
        panels.append((("T_n^½", "-", "C2", False), ("T_t^½", "-", "C3", False), ("T_tau^½", "-", "C4", False),
                       ("T_sqrt", ":", "k", False)))
    fig = _figure(3.2 * len(panels) + 0.4, 4.6)
    axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
    z_max = _z_max([(z, beta)])
    for ax, panel in zip(axes, panels):
        outs, use = [], None
        for key, style, color, dots in panel:
            values, out, use = _profile_values(sol, key, si)
            outs.append(out)
            _draw_profiles(ax, [(z, beta, values, out.symbol or out.name, style, color)], z_max, dots)
        ax.set_xlabel(_joint_label(outs, use))
        if len(panel) > 1:
            ax.legend(fontsize=7)
    axes[0].set_ylabel(zlabel)
    head = title if title is not None else case_title(sol.problem)
    status = "" if sol.status == "converged" else f"[{sol.status}] "
    fig.suptitle(f"{status}{head}\n{DOTS}", fontsize=8)
    return _finish(fig, path)


def plot_profiles(solutions, labels, path=None, title: str = "", si: bool | None = False) -> Figure:
    """T^½(z) and ν(z) of several solutions side by side, dots at β, below which 99 % of m_t lies
    (Fig 5.1); u_t (solid) and u_τ (dashed) in a third panel when a bed moves.  Dimensionless axes
    unless ``si`` (True, or None: SI when every problem gives a particle size).  ``title``: the
    figure's own (the case is added below it); empty: the case only."""
    solutions = list(solutions)
    for sol in solutions:
        _require_profiles(sol)
    if si is None:
        si = None if all(s.scales is not None for s in solutions) else False
    zs = [_z(s, si) for s in solutions]
    z_max = _z_max([(z, b) for z, b, _ in zs])
    keys = [[("T_sqrt", "-")], [("nu", "-")]]
    if any(moves(s) and {"u_t", "u_tau"} <= set(s.profiles) for s in solutions):
        keys.append([("u_t", "-"), ("u_tau", "--")])
    fig = _figure(3.6 * len(keys) + 0.6, 4.6)
    axes = fig.subplots(1, len(keys), sharey=True, squeeze=False)[0]
    for ax, panel in zip(axes, keys):
        outs, use = [], None
        for key, style in panel:
            entries = []
            for i, (sol, label, (z, beta, _)) in enumerate(zip(solutions, labels, zs)):
                values, out, use = _profile_values(sol, key, si)
                outs.append(out)
                tag = label if len(panel) == 1 else f"{label} {out.symbol or out.name}".strip()
                entries.append((z, beta, values, tag, style, f"C{i}"))
            _draw_profiles(ax, entries, z_max, dots=len(panel) == 1)
        ax.set_xlabel(_joint_label(outs, use))
    axes[0].set_ylabel(zs[0][2])
    axes[0].legend(fontsize=7)
    lines = ([title] if title else []) + [case_title([s.problem for s in solutions]), DOTS]
    fig.suptitle("\n".join(lines), fontsize=8)
    return _finish(fig, path)


def plot_profile_panels(solutions, labels, keys, path=None, title: str = "", si: bool | None = False) -> Figure:
    """One panel per profile key against z; temperatures T_n, T_t, T_τ (keys 'T_…' other than T_sqrt)
    are drawn as square roots and labelled so (Figs 6.5–6.8).  Dimensionless unless ``si``."""
    solutions = list(solutions)
    for sol in solutions:
        _require_profiles(sol)
    zs = [_z(s, si) for s in solutions]
    z_max = _z_max([(z, b) for z, b, _ in zs])
    fig = _figure(3.0 * len(keys) + 0.6, 3.9)
    axes = fig.subplots(1, len(keys), sharey=True, squeeze=False)[0]
    for ax, key in zip(axes, keys):
        name = f"{key}^½" if key.startswith("T_") and key != "T_sqrt" else key
        outs, use, entries = [], None, []
        for i, (sol, label, (z, beta, _)) in enumerate(zip(solutions, labels, zs)):
            values, out, use = _profile_values(sol, name, si)
            outs.append(out)
            entries.append((z, beta, values, label, "-", f"C{i}"))
        _draw_profiles(ax, entries, z_max, dots=False)
        ax.set_xlabel(_joint_label(outs, use))
    axes[0].set_ylabel(zs[0][2])
    axes[0].legend(fontsize=7)
    case = case_title([s.problem for s in solutions])
    fig.suptitle(f"{title}\n{case}" if title else case, fontsize=8)
    return _finish(fig, path)


# --- curves against x -------------------------------------------------------------------------------
def _draw_curves(ax, x, curves, use_si: bool = False, marker: str = "") -> list:
    """Curves (dicts: y, output, label, style, color) on ``ax``; outputs of a second scale on a twin
    y axis (at most two scales).  Each y axis is labelled with its outputs' symbols and unit."""
    groups: dict = {}
    for c in curves:
        groups.setdefault(_unit_part(c["output"], use_si), []).append(c)
    if len(groups) > 2:
        raise ValueError(f"one panel holds quantities of at most two scales, got {', '.join(groups)}")
    handles, axes = [], [ax]
    for k, members in enumerate(groups.values()):
        target = ax if k == 0 else ax.twinx()
        if k:
            axes.append(target)
        for c in members:
            line, = target.plot(x, c["y"], c.get("style") or "-", color=c.get("color"), label=c["label"],
                                marker=c.get("marker", marker), ms=3)
            handles.append(line)
        target.set_ylabel(_joint_label([c["output"] for c in members], use_si))
    ax.grid(alpha=0.3)
    if len(handles) > 1 or len(groups) > 1:
        ax.legend(handles=handles, labels=[h.get_label() for h in handles], fontsize=7)
    return axes


def plot_curves(x, curves, xlabel: str, path=None, title: str = "", size=(6.4, 4.6)) -> Figure:
    """Curves of declared quantities against ``x``: ``curves`` is a list of dicts with ``y``, ``output``
    (an :class:`~granmodel.models.base.Output`, dimensionless values), ``label`` and optional ``style``,
    ``color``.  Quantities of a second scale (e.g. a mass flow beside velocities) go on a twin y axis."""
    fig = _figure(*size)
    ax = fig.subplots()
    _draw_curves(ax, np.asarray(x, float), curves)
    ax.set_xlabel(field_label(xlabel) if xlabel in FIELD_LABELS else xlabel)
    if title:
        fig.suptitle(title, fontsize=8)
    return _finish(fig, path)


def plot_sweep(x, curves: dict, xlabel: str, ylabel: str, path=None, title: str = "", styles: dict | None = None,
               colors: dict | None = None) -> Figure:
    """Curves y(x); ``curves`` maps label → y array (NaN where a point failed).  ``xlabel`` may be
    an input field's dotted path (labelled as :func:`field_label` does)."""
    fig = _figure(6.0, 4.4)
    ax = fig.subplots()
    for label, y in curves.items():
        ax.plot(x, y, (styles or {}).get(label, "-"), color=(colors or {}).get(label), label=label)
    ax.set_xlabel(field_label(xlabel) if xlabel in FIELD_LABELS or "," in xlabel else xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=8)
    return _finish(fig, path)


def _sweep_problem(result):
    if getattr(result, "problem", None) is not None:
        return result.problem
    return result.solutions[0].problem if result.solutions else None


def _default_sweep_keys(result, table) -> list:
    panels = [("T_sqrt_base",), ("nu_base",), ("beta",)]
    if any(s.converged and moves(s) for s in result.solutions):
        panels += [("u_t", "u_tau"), ("mass_flow_t", "mass_flow_tau")]
    if {"T_n_base", "T_t_base", "T_tau_base"} <= set(table):
        panels.append(("T_n_base", "T_t_base", "T_tau_base", "T_base"))
    kept = [tuple(k for k in panel if k in table) for panel in panels]
    return [panel for panel in kept if panel]


def _sweep_use_si(si, point_scales, scale: str) -> bool:
    """SI for a sweep's axis of ``scale`` only if every point's problem has the scales it needs."""
    if si is False or scale.strip() in ("", "1", DEGREE):
        return False
    for scales in point_scales:
        if not _use_si(si, scales, scale):
            return False
    return True


def plot_sweep_result(result, keys=None, path=None, si: bool | None = None, title: str | None = None) -> Figure:
    """One panel per quantity of a sweep (:class:`~granmodel.studies.sweep.SweepResult`) against the
    swept field; failed points are gaps.  ``keys``: summary keys, each a panel, or tuples of keys
    sharing a panel (a second scale on a twin y axis); default T^½(0), ν(0), β, and the floor
    velocities and mass flows when a bed moves, the base temperatures of anisotropic sweeps.
    ``si``: as in :func:`plot_solution` (SI when every point's problem gives a particle size)."""
    if not result.solutions:
        raise ValueError(f"the sweep of {result.path} has no solved point to plot")
    table = result.table()
    panels = _default_sweep_keys(result, table) if keys is None else [
        (k,) if isinstance(k, str) else tuple(k) for k in keys]
    missing = [k for panel in panels for k in panel if k not in table]
    if missing:
        numeric = [k for k in table if k not in (result.path, "converged", "status")]
        raise KeyError(f"no summary key {', '.join(missing)} in the sweep; keys: {', '.join(numeric)}")
    problem = _sweep_problem(result)
    solutions = result.solutions
    x = np.asarray(result.done, dtype=float)
    ok = np.asarray(table["converged"], dtype=bool)
    point_scales = [s.problem.scales() if s.problem is not None else None for s in solutions]
    ncols = min(len(panels), 3)
    nrows = math.ceil(len(panels) / ncols)
    fig = _figure(4.0 * ncols + 0.4, 3.1 * nrows + 0.8)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, squeeze=False)).ravel()
    for ax, panel in zip(axes, panels):
        curves, use_any = [], False
        for j, key in enumerate(panel):
            out = summary_output(solutions, key, problem)
            use = _sweep_use_si(si, point_scales, out.scale)
            y = np.where(ok, np.asarray(table[key], float), np.nan)
            if use:
                y = np.array([float(sc.to_si(v, out.scale).magnitude) for v, sc in zip(y, point_scales)])
            use_any = use_any or use
            curves.append({"y": y, "output": out, "label": out.symbol or out.name, "style": "-",
                           "color": f"C{j}", "marker": "o"})
        _draw_curves(ax, x, curves, use_si=use_any)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    xlabel = field_label(result.path)
    for ax in axes[:len(panels)]:
        ax.set_xlabel(xlabel)
        ax.xaxis.set_tick_params(labelbottom=True)
    failed = int((~ok).sum())
    note = f"\n{failed} of {len(ok)} points failed (gaps)" if failed else ""
    head = title if title is not None else (f"sweep of {xlabel}\n" + (case_title(problem, vary=[result.path])
                                                                     if problem is not None else ""))
    fig.suptitle(head.rstrip() + note, fontsize=8)
    return _finish(fig, path)


def plot_grid(grid, key: str, path=None, si: bool | None = None, title: str | None = None) -> Figure:
    """A map (pcolormesh and colour bar) of summary ``key`` over a two-field grid sweep: ``grid.paths``
    (two dotted fields: rows, columns), ``grid.axes`` (path → values), ``grid.array(key)`` (rows ×
    columns, NaN where a point failed: drawn grey; so are points whose ``grid.status_array()``, when
    the grid has one, says not_converged or not_run), ``grid.output(key)`` (the declared Output or None)
    and ``grid.problem`` (the base Problem).  SI units as in :func:`plot_solution`, unless a swept
    field sets the scales (then dimensionless, or :class:`~granmodel.units.UnitsUnavailable` if
    ``si``)."""
    paths = list(grid.paths)
    if len(paths) != 2:
        raise ValueError(f"a map needs a grid of two fields; this grid has {len(paths)}: {', '.join(paths)}")
    p0, p1 = paths
    rows, cols = np.asarray(grid.axes[p0], float), np.asarray(grid.axes[p1], float)
    values = np.asarray(grid.array(key), float)
    if values.shape != (len(rows), len(cols)):
        raise ValueError(f"grid.array('{key}') has shape {values.shape}, expected {(len(rows), len(cols))}")
    status = getattr(grid, "status_array", None)
    if callable(status):  # an unconverged point keeps its last iterate's summary: not drawn either
        values = np.where(np.isin(np.asarray(status(), dtype=object).astype(str), ["not_converged", "not_run"]),
                          np.nan, values)
    out = grid.output(key) or Output(key, key, "1", key)
    problem = grid.problem
    scales = problem.scales() if problem is not None else None
    swept_scale = any(p.strip() in SCALE_FIELDS for path_ in (p0, p1) for p in path_.split(","))
    if swept_scale:
        if si:
            raise UnitsUnavailable(f"a grid over {p0} × {p1} has a scale per point: plot it dimensionless")
        use = False
    else:
        use = _use_si(si, scales, out.scale)
    values = _convert(values, out, scales, use)
    fig = _figure(6.2, 4.9)
    ax = fig.subplots()
    cmap = colormaps["viridis"].with_extremes(bad="0.8")
    mesh = ax.pcolormesh(cols, rows, np.ma.masked_invalid(values), shading="nearest", cmap=cmap)
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label(axis_label(out, use))
    ax.set_xlabel(field_label(p1))
    ax.set_ylabel(field_label(p0))
    failed = int(np.isnan(values).sum())
    note = f"\ngrey: {failed} failed point{'s' if failed != 1 else ''}" if failed else ""
    head = title if title is not None else (f"{out.long_name}\n" + (case_title(problem, vary=[p0, p1])
                                                                    if problem is not None else ""))
    fig.suptitle(head.rstrip() + note, fontsize=8)
    return _finish(fig, path)
