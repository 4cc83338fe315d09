"""Plugin validation in the spirit of scikit-learn's ``check_estimator``.

``check_closure`` and ``check_boundary`` run the invariants every model in granmodel
must respect against any closure or boundary (a registered name or a class) and return
a :class:`Report`: one line per property with the shrunk Hypothesis counterexample of
any failure.
"""
from __future__ import annotations

import json
import traceback
from dataclasses import asdict, dataclass, field

import numpy as np
from hypothesis import HealthCheck, Phase, Verbosity, given, seed, settings
from hypothesis import strategies as st

from granmodel import registry
from granmodel.boundaries.base import Boundary, QuadratureOptions
from granmodel.closures import tensor
from granmodel.closures.base import IsotropicClosure, SecondMomentClosure
from granmodel.closures.radial import LunSavage
from granmodel.testing import strategies as gst


@dataclass
class PropertyResult:
    """One checked property: its name, status (passed, failed or skipped) and detail (e.g. the counterexample)."""

    name: str
    status: str  # "passed" | "failed" | "skipped"
    detail: str = ""


@dataclass
class Report:
    """The results of checking one plugin (``plugin`` of ``kind`` model, closure or boundary), one per property."""

    plugin: str
    kind: str
    results: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """True only if every property ran and passed: a skipped property is not a pass."""
        return bool(self.results) and all(r.status == "passed" for r in self.results)

    def failures(self) -> list:
        """The results that failed."""
        return [r for r in self.results if r.status == "failed"]

    def skipped(self) -> list:
        """The results that were not run."""
        return [r for r in self.results if r.status == "skipped"]

    @property
    def verdict(self) -> str:
        """PASSED, FAILED (a property failed) or INCOMPLETE (none failed, but some were not run)."""
        if self.failures():
            return "FAILED"
        return "PASSED" if self.passed else "INCOMPLETE"

    def to_dict(self) -> dict:
        """The report as a JSON-ready dict: plugin, kind, passed, verdict, skipped names, results."""
        return {"plugin": self.plugin, "kind": self.kind, "passed": self.passed, "verdict": self.verdict,
                "skipped": [r.name for r in self.skipped()], "results": [asdict(r) for r in self.results]}

    def __str__(self) -> str:
        head = self.verdict + (f" ({len(self.skipped())} skipped, not passed)" if self.skipped() else "")
        lines = [f"{self.kind} '{self.plugin}': {head}"]
        for r in self.results:
            lines.append(f"  [{r.status:7s}] {r.name}")
            if r.status != "passed" and r.detail:
                lines += ["            " + line for line in r.detail.splitlines()]
        return "\n".join(lines)

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON."""
        return json.dumps(self.to_dict(), indent=1)


def run_property(name: str, strategy, check, examples: int, random_seed: int, shrink: bool = True) -> PropertyResult:
    """Run ``check`` on ``examples`` draws of ``strategy``.

    ``random_seed`` fixes Hypothesis's random stream, but not the draws alone: Hypothesis (6.131 on) mixes
    numeric constants harvested from the source of the local modules already imported into its draws, so the
    same seed can draw other inputs in a process that has imported other modules (measured: the third draw
    of ``strategies.problems("dense")`` changed after importing the isotropic model).  A counterexample is
    reported in full, so a failure is reproduced by solving it, not by the seed.

    A failure reports the counterexample: Hypothesis replays the shrunk (minimal)
    failing input last, so the last input that failed is the one shown.  ``shrink=False``
    reports the first failing input instead (for checks that solve problems, where
    shrinking could take minutes).
    """
    failing = []
    phases = [Phase.explicit, Phase.reuse, Phase.generate] + ([Phase.shrink] if shrink else [])

    @seed(random_seed)
    @settings(max_examples=examples, deadline=None, database=None, verbosity=Verbosity.quiet, phases=phases,
              suppress_health_check=list(HealthCheck), print_blob=False, report_multiple_bugs=False)
    @given(strategy)
    def prop(x):
        try:
            check(x)
        except Exception:
            failing.append(x)
            raise

    try:
        prop()
    except Exception as exc:  # noqa: BLE001 - any failure of a plugin is a finding
        shown = [f"{'shrunk ' if shrink else ''}counterexample: {_show(failing[-1])}"] if failing else []
        return PropertyResult(name, "failed", "\n".join(shown + _describe(exc)))
    return PropertyResult(name, "passed")


def _show(x) -> str:
    if isinstance(x, tuple):
        return "(" + ", ".join(_show(v) for v in x) + ")"
    if isinstance(x, np.ndarray):
        return np.array2string(x, precision=6, separator=", ").replace("\n", "")
    if hasattr(x, "model_dump_json"):
        return x.model_dump_json(exclude_defaults=True)
    return repr(x)


def _describe(exc) -> list:
    """Counterexample notes, message and location of a failure (each one of an exception group)."""
    if isinstance(getattr(exc, "exceptions", None), (list, tuple)):  # an exception group
        return [line for sub in exc.exceptions for line in _describe(sub)]
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    loc = [f"at {where.filename.split('/')[-1]}:{where.lineno}"] if where else []
    return [f"{type(exc).__name__}: {exc}".strip()] + loc


def _resolve(reg, cls_or_name):
    if isinstance(cls_or_name, str):
        return cls_or_name, reg[cls_or_name]
    names = [n for n in reg if reg[n] is cls_or_name]
    return (names[0] if names else None), cls_or_name


def _close(a, b, tol=1e-9, what=""):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(1.0, float(np.max(np.abs(b))) if b.size else 1.0)
    err = float(np.max(np.abs(a - b))) if a.size else 0.0
    assert err <= tol * scale, f"{what}: max deviation {err:.3e} (scale {scale:.3g})"


# --- closures --------------------------------------------------------------------------------
def _isotropic_properties(c: IsotropicClosure):
    states = st.tuples(st.floats(1e-3, 0.6 * c.packing_limit / 0.65), st.floats(1e-2, 10.0), st.floats(0.3, 0.999))

    def positivity(x):
        nu, T, e = x
        assert c.pressure(nu, T, e) > 0 and c.conductivity(nu, T, e) > 0, "p and κ must be positive"
        assert c.dissipation(nu, T, e) < 0, "inelastic collisions must dissipate (Γ_ii < 0)"
        assert c.dissipation(nu, T, 1.0) == 0.0, "elastic collisions must not dissipate"

    def monotone(x):
        nu, T, e = x
        assert c.pressure(nu * 1.01, T, e) > c.pressure(nu, T, e), "p must increase with ν (ν from P_nn)"

    def unbounded(x):
        _, T, e = x
        nu_m = c.packing_limit
        near = float(c.pressure(nu_m * (1.0 - 1e-9), T, e, 1e-9))
        assert near > 1e6 * float(c.pressure(0.5 * nu_m, T, e)), \
            f"p must diverge at the packing limit ν_m = {nu_m:g} (ν from any P_nn): p(ν_m(1 − 1e-9)) = {near:.3g}"

    def scaling(x):
        nu, T, e = x
        for fn, power in ((c.pressure, 1.0), (c.conductivity, 0.5), (c.dissipation, 1.5)):
            a, b = float(fn(nu, T, e)), float(fn(nu, 4.0 * T, e))
            assert abs(b - 4.0**power * a) <= 1e-9 * abs(b), f"{fn.__name__} must scale as T^{power}"

    def dilute(x):
        _, T, e = x
        assert abs(float(c.pressure(1e-9, T, e)) / (1e-9 * T) - 1.0) < 1e-6, "p → νT as ν → 0"
        assert np.isfinite(float(c.conductivity(1e-9, T, e))), "κ must stay finite as ν → 0"

    def symbolic(x):
        import casadi as ca

        nu, T, e = x
        s = ca.SX.sym("s", 2)
        f = ca.Function("f", [s], [ca.vertcat(c.pressure(s[0], s[1], e), c.conductivity(s[0], s[1], e),
                                             c.dissipation(s[0], s[1], e))])
        _close(np.asarray(f([nu, T])).ravel(),
               [c.pressure(nu, T, e), c.conductivity(nu, T, e), c.dissipation(nu, T, e)], 1e-12, "CasADi values")
        J = ca.Function("J", [s], [ca.jacobian(f(s), s)])
        assert np.all(np.isfinite(np.asarray(J([nu, T])))), "derivatives must exist"

    return [("p, κ > 0; Γ_ii < 0 for e < 1, = 0 for e = 1", states, positivity),
            ("p increasing in ν (unique ν from P_nn)", states, monotone),
            ("p → ∞ at the packing limit (a ν for every P_nn)", states, unbounded),
            ("hard-sphere scaling p ∝ T, κ ∝ T^1/2, Γ ∝ T^3/2", states, scaling),
            ("dilute limit p → νT, finite κ", states, dilute),
            ("CasADi symbols: same values, finite derivatives", states, symbolic)]


def _second_moment_properties(c: SecondMomentClosure):
    def parts(s):
        nu, T, Khat, L, gradT, gradKhat, e = s
        return {"P": c.pressure_tensor(nu, T, Khat, tensor.symmetric_part(L), e),
                "Gamma": c.source_of_second_moment(nu, T, Khat, L, e),
                "Q": c.flux_of_second_moment(nu, T, gradT, gradKhat, e)}

    def symmetry(s):
        out = parts(s)
        _close(out["P"], out["P"].T, 1e-12, "P_ij = P_ji")
        _close(out["Gamma"], out["Gamma"].T, 1e-12, "Γ_ij = Γ_ji")
        _close(out["Q"], out["Q"].transpose(0, 2, 1), 1e-12, "Q_ijk = Q_ikj")

    def frame(x):
        s, R = x
        nu, T, Khat, L, gradT, gradKhat, e = s
        rot = (nu, T, R @ Khat @ R.T, R @ L @ R.T, R @ gradT, np.einsum("ia,jb,kc,abc->ijk", R, R, R, gradKhat), e)
        a, b = parts(s), parts(rot)
        _close(b["P"], R @ a["P"] @ R.T, 1e-9, "P under rotation")
        _close(b["Gamma"], R @ a["Gamma"] @ R.T, 1e-9, "Γ under rotation")
        _close(b["Q"], np.einsum("ia,jb,kc,abc->ijk", R, R, R, a["Q"]), 1e-9, "Q under rotation")

    def isotropic_limit(s):
        nu, T, _, _, gradT, _, e = s
        Z, G = np.zeros((3, 3)), c.radial.G(nu)
        _close(c.pressure_tensor(nu, T, Z, Z, e), tensor.isotropic_pressure(nu, G, T, e) * np.eye(3), 1e-12,
               "K̂ = D = 0: P = p δ")
        a, b = c.alpha_beta(G, e)
        Q = c.flux_of_second_moment(nu, T, gradT, np.zeros((3, 3, 3)), e)
        _close(np.einsum("kii->k", Q), -tensor.isotropic_conductivity(nu, G, T, e, a, b) * gradT, 1e-10,
               "K̂ = 0: Q_kii = −κ ∂T/∂x_k")
        _close(np.trace(c.source_of_second_moment(nu, T, Z, Z, e)),
               (1 - e) * tensor.dissipation_per_inelasticity(nu, G, T, e), 1e-10, "K̂ = D = 0: Γ_ii")

    def elastic(s):
        nu, T = s[0], s[1]
        Z = np.zeros((3, 3))
        assert abs(np.trace(c.source_of_second_moment(nu, T, Z, Z, 1.0))) < 1e-12, "e = 1, K̂ = 0: no dissipation"

    return [("tensor symmetries (P, Γ symmetric; Q_ijk = Q_ikj)", gst.local_states(), symmetry),
            ("frame indifference", st.tuples(gst.local_states(), gst.rotations()), frame),
            ("isotropic limit (K̂ → 0, D → 0)", gst.local_states(), isotropic_limit),
            ("elastic isotropic state does not dissipate", gst.local_states(), elastic)]


def _solved_properties(closure: str, boundary_kind: str | None, second_moment: bool = False):
    """Properties every correct solved bed has, for the isotropic (Chapter 5) and the second-moment
    (Chapters 4/6) models alike: a converged solve, the integral identities, positive temperatures and
    densities, and the phase symmetries of the vibration."""
    from granmodel.simulation import solve  # the public granmodel.solve (not via the package: no cycle)

    cache = {}  # the properties draw the same problems (same seed): solve each once

    def solved(p):
        key = p.model_dump_json()
        if key not in cache:
            if len(cache) >= 64:
                cache.clear()
            cache[key] = solve(p)
        sol = cache[key]
        assert sol.converged, f"not converged: {sol.solver.message}"
        return sol

    def identities(p):
        sol = solved(p)
        ids = sol.identities
        # P_nn(0) = m_t holds to round-off in the isotropic model; the second-moment model imposes it
        # through the base flux conditions, i.e. to the Newton tolerance
        tol = 10.0 * p.solver.tolerance if second_moment else 1e-10
        assert ids["base_normal_stress"] < tol, f"P_nn(0) = m_t violated: {ids['base_normal_stress']:.2e}"
        assert ids["mass_integral"] < 1e-5, f"∫ν dz = m_t violated: {ids['mass_integral']:.2e}"
        assert ids["energy_balance"] < 1e-7, f"energy in at the base ≠ dissipation: {ids['energy_balance']:.2e}"
        if "shear_stress" in ids:
            assert ids["shear_stress"] < 1e-10, f"S_nt = S_nτ = 0 violated on a level bed: {ids['shear_stress']:.2e}"
        assert all(v < 1e-9 for v in sol.solver.boundary_residuals.values()), sol.solver.boundary_residuals

    def positivity(p):
        sol = solved(p)
        prof, s = sol.profiles, sol.summary
        T, nu = np.asarray(prof["T"], float), np.asarray(prof["nu"], float)
        assert np.all(np.isfinite(T)) and T.min() > 0.0, f"T must be positive: min T = {T.min():.3g}"
        spec = p.closure  # the closure's own ν_m (a plugin may fix its radial distribution, e.g. ν_m = 1)
        limit = registry.closures[spec.name](registry.radial_distributions[spec.radial_distribution](
            spec.packing_limit)).packing_limit
        assert nu.min() > 0.0 and nu.max() < limit, f"0 < ν < ν_m = {limit:g} violated: [{nu.min():.3g}, {nu.max():.3g}]"
        assert 0.0 < s["nu_base"] <= s["nu_max"] < limit, "summary ν out of (0, ν_m)"
        assert s["T_sqrt_top"] <= s["T_sqrt_base"], "the top of a bed heated from below is not hotter than its base"
        if second_moment and not any(f.startswith("non_realisable") for f in sol.flags):
            for key in ("T_n", "T_t", "T_tau"):
                assert np.asarray(prof[key]).min() > 0.0, f"{key} must be positive in a realisable state"

    def phases(p):
        base = solved(p)
        scale = max(1.0, base.summary["T_sqrt_base"])
        still = solve(p.replace("vibration.phase_nt_deg", 90.0).replace("vibration.phase_ntau_deg", 90.0),
                      warm_start=base)
        assert still.converged, f"ξ = 90° not converged: {still.solver.message}"
        floor = (1e-8 if second_moment else 1e-10) * scale  # a resting bed is at rest to the Newton tolerance
        assert still.summary["slip"] <= floor, \
            f"ξ_nt = ξ_nτ = 90° must give no mean motion (slip {still.summary['slip']:.3e})"
        shifted = p.replace("vibration.phase_nt_deg", p.vibration.phase_nt_deg + 180.0) \
                   .replace("vibration.phase_ntau_deg", p.vibration.phase_ntau_deg + 180.0)
        other = solve(shifted, warm_start=base)
        assert other.converged, f"ξ + 180° not converged: {other.solver.message}"
        a, b = base.summary, other.summary
        tol = 1e-7 * a["slip"] + floor
        assert abs(a["u_t"] + b["u_t"]) <= tol and abs(a["u_tau"] + b["u_tau"]) <= tol, \
            f"ξ → ξ + 180° must reverse the motion: {a['u_t'], a['u_tau']} vs {b['u_t'], b['u_tau']}"
        assert abs(a["T_sqrt_base"] - b["T_sqrt_base"]) <= 1e-7 * a["T_sqrt_base"], \
            "ξ → ξ + 180° must keep the temperature"

    # second-moment models: beds of m_t >= 2, where the dense bed the Chapter 4/6 closures describe exists
    # (the dense-limit closure has no converged solution for m_t ~ 0.5-1, whose bed is dilute throughout)
    strategy = gst.problems(closure, boundary_kind, mass_holdup=st.floats(2.0, 12.0) if second_moment else None)
    return [("solved problems: P_nn(0) = m_t, ∫ν dz = m_t, energy balance, boundary residuals", strategy, identities),
            ("solved problems: T > 0, 0 < ν < ν_m, top no hotter than base", strategy, positivity),
            ("solved problems: ξ = 90° no motion, ξ + 180° reverses it", strategy, phases)]


def check_closure(cls_or_name, examples: int = 20, random_seed: int = 0, solve_examples: int | None = None) -> Report:
    """Run the closure invariants and, for a registered closure (isotropic or second-moment), the
    solved-problem properties; an unregistered closure gets a 'skipped' result, which is not a pass."""
    name, cls = _resolve(registry.closures, cls_or_name)
    report = Report(name or cls.__name__, "closure")
    closure = cls(LunSavage(0.65))
    if isinstance(closure, IsotropicClosure):
        props = _isotropic_properties(closure)
    elif isinstance(closure, SecondMomentClosure):
        props = _second_moment_properties(closure)
    else:
        report.results.append(PropertyResult("interface", "failed",
                                             f"{cls!r} is neither an IsotropicClosure nor a SecondMomentClosure"))
        return report
    solved = _solved_properties(name, "square", isinstance(closure, SecondMomentClosure)) if name else []
    if not name:  # a Problem names its closure: an unregistered class cannot be solved
        report.results.append(PropertyResult("solved problems", "skipped", "closure is not registered by name"))
    n_solve = max(2, examples // 5) if solve_examples is None else solve_examples
    for prop_name, strategy, check in props:
        report.results.append(run_property(prop_name, strategy, check, examples, random_seed))
    for prop_name, strategy, check in solved:
        report.results.append(run_property(prop_name, strategy, check, n_solve, random_seed, shrink=False))
    return report


# --- boundaries --------------------------------------------------------------------------------
def _rates(boundary_cls, rule, T, beta, v, e_w):
    r = boundary_cls.transfer_rates(rule, 1.0, T, beta, v, e_w)
    return np.asarray(r.M, float).ravel(), np.asarray(r.F, float), np.asarray(r.D, float)


def _boundary_properties(cls):
    quad = QuadratureOptions()
    params = gst.boundaries_of(cls)

    def well_formed(p):
        rule = cls(p).collision_rule(quad)
        K, W = rule.directions, rule.weights
        _close(np.linalg.norm(K, axis=1), np.ones(len(W)), 1e-12, "|k| = 1")
        assert np.all(K[:, 2] > 0), "collision directions point into the flow (k_n > 0)"
        assert np.all(W > 0) and np.all(np.isfinite(W)), "weights positive and finite"
        assert abs(W @ K[:, 2] - 1.0) < 1e-8, f"normal particle flux Σ W k_n = {W @ K[:, 2]:.10f} ≠ 1"

    def energy(x):
        p, T = x
        b = cls(p)
        rule = b.collision_rule(quad)
        _, F, D = _rates(cls, rule, T, np.zeros((3, 3)), np.zeros(3), b.restitution)
        assert abs(np.trace(F)) < 1e-12, "a still wall supplies no energy"
        if b.restitution < 1.0:
            assert np.trace(D) > 0, "a still inelastic wall removes energy"
        _, _, D1 = _rates(cls, rule, T, np.zeros((3, 3)), np.zeros(3), 1.0)
        assert abs(np.trace(D1)) < 1e-10 * max(1.0, abs(np.trace(D))), "a still elastic wall conserves energy"

    def symmetric_rates(x):
        p, beta, T = x
        b = cls(p)
        _, F, D = _rates(cls, b.collision_rule(quad), T, beta, np.zeros(3), b.restitution)
        _close(F, F.T, 1e-12, "F_ij = F_ji")
        _close(D, D.T, 1e-12, "D_ij = D_ji")

    def symmetries(x):
        ps, beta, T, v = x
        for p in ps:  # one parameter set per array family (or the single one of another boundary)
            b = cls(p)
            rule = b.collision_rule(quad)
            M, F, D = _rates(cls, rule, T, beta, v, b.restitution)
            for S in b.symmetries():
                _close(S @ S.T, np.eye(3), 1e-12, "a declared symmetry must be orthogonal")
                assert abs(S[2, 2] - 1.0) < 1e-12 and np.allclose(S[2, :2], 0.0) and np.allclose(S[:2, 2], 0.0), \
                    "a declared symmetry must keep the normal n"
                M2, F2, D2 = _rates(cls, rule, T, S @ beta @ S.T, S @ v, b.restitution)
                _close(M2, S @ M, 1e-8, f"M under declared symmetry {np.round(S, 3).tolist()}")
                _close(F2, S @ F @ S.T, 1e-8, "F under declared symmetry")
                _close(D2, S @ D @ S.T, 1e-8, "D under declared symmetry")

    def flat(x):
        p, beta, T, v = x
        b = cls(p)
        rule = b.collision_rule(quad)
        if np.allclose(rule.directions[:, :2], 0.0):
            M, _, _ = _rates(cls, rule, T, beta, v, b.restitution)
            assert M[0] == 0.0 and M[1] == 0.0, "a flat wall transmits no tangential momentum"

    temps = st.floats(0.05, 10.0)
    slips = st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2).map(lambda u: np.array([u[0], u[1], 0.0]))
    families = gst.array_families(cls)
    # every family of a general array in every example, so each family's extra mirrors are checked
    param_sets = st.tuples(*families.values()) if families else st.tuples(params)
    return [("collision rule: unit k, k_n > 0, W > 0, Σ W k_n = 1", params, well_formed),
            ("still wall (B = 0): only removes energy; elastic: conserves it", st.tuples(params, temps), energy),
            ("F, D symmetric", st.tuples(params, gst.psd_matrices(), temps), symmetric_rates),
            ("declared array symmetries map M, F, D" + (" (every array family)" if families else ""),
             st.tuples(param_sets, gst.psd_matrices(), temps, slips), symmetries),
            ("flat wall: no tangential momentum", st.tuples(params, gst.psd_matrices(), temps, slips), flat)]


def check_boundary(cls_or_name, examples: int = 20, random_seed: int = 0, solve_examples: int | None = None) -> Report:
    """Run the boundary invariants (and, for registered kinds, solved-problem identities)."""
    name, cls = _resolve(registry.boundaries, cls_or_name)
    report = Report(name or cls.__name__, "boundary")
    if not (isinstance(cls, type) and issubclass(cls, Boundary)):
        report.results.append(PropertyResult("interface", "failed", f"{cls!r} is not a Boundary subclass"))
        return report
    for prop_name, strategy, check in _boundary_properties(cls):
        report.results.append(run_property(prop_name, strategy, check, examples, random_seed))
    if name:
        n_solve = max(2, examples // 5) if solve_examples is None else solve_examples
        for prop_name, strategy, check in _solved_properties("isotropic", name):
            report.results.append(run_property(prop_name, strategy, check, n_solve, random_seed, shrink=False))
    else:
        report.results.append(PropertyResult("solved problems", "skipped", "boundary is not registered by name"))
    return report

