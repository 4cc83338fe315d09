"""Mutation benchmark: does the fast test suite notice wrong physics?  (Not run in CI.)

Each mutation replaces one exact snippet of the committed source by a wrong one (a sign, a
factor, an index, a swapped phase, a dropped term).  For every mutation a scratch copy of the
committed tree (``git archive <ref>``) is extracted to a temporary directory, the snippet is
replaced there, and the fast suite of the *copy* is run against the *copy's* granmodel
(``PYTHONPATH=<copy>``, working directory ``<copy>``), with ``-x`` so that a caught mutant
stops at its first failure.  The working tree is never touched.

Outcomes: ``caught`` (first failing test recorded), ``survived`` (the suite passed),
``not applicable`` (the snippet does not occur exactly once in the committed file, e.g. after
a refactor: update the table below), ``error`` (the copy could not be prepared).

Test files run in a fixed order (cheap unit tests first, the solved-bed tests after them and
the regression pins ``tests/test_pins.py`` LAST).  With ``-x``, a mutant whose first failure
lies in the pins passed every other test: it is "caught only by the pins", so one run gives
both rates; ``--exclude-pins`` runs without the pins outright.

Before the mutations the script checks that (1) the copy's ``granmodel`` is the one imported
(not the editable install of the working tree), (2) a sanity mutation that breaks the import
is caught and (3) the unmutated copy passes.

    python benchmarks/mutations.py                      # everything, one job (≈ 25 min)
    python benchmarks/mutations.py --only tensor-bulk-P --only iso-q0-10pc
    python benchmarks/mutations.py --exclude-pins --json out.json --jobs 2
    python benchmarks/mutations.py --list               # the table, without running anything
"""
from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# --- the mutation table ----------------------------------------------------------------------
# (id, file, exact original snippet, replacement, category, description).  A snippet must occur
# exactly once in the committed file; otherwise the mutation is reported "not applicable".
TENSOR = "granmodel/closures/tensor.py"
ISO = "granmodel/closures/isotropic.py"
ANISO = "granmodel/closures/anisotropic.py"
RADIAL = "granmodel/closures/radial.py"
TRANSFER = "granmodel/boundaries/transfer.py"
BUILTIN = "granmodel/boundaries/builtin.py"
BBASE = "granmodel/boundaries/base.py"
LATTICE = "granmodel/geometry/lattice.py"
QUAD = "granmodel/geometry/quadrature.py"
VIB = "granmodel/parameters/vibration.py"
ISO_MODEL = "granmodel/models/isotropic/model.py"
ANISO_MODEL = "granmodel/models/anisotropic/model.py"
COMPONENTS = "granmodel/models/anisotropic/components.py"
OUT = "granmodel/models/outputs.py"
ISO_OUT = "granmodel/models/isotropic/outputs.py"
ANISO_OUT = "granmodel/models/anisotropic/outputs.py"

MUTATIONS = [
    # --- tensor core (Chapter 2) ---
    ("tensor-F-factor", TENSOR,
     "return 1.0 + 1.0 / (2.0 * (1.0 + e) * G)", "return 1.0 + 1.0 / (4.0 * (1.0 + e) * G)",
     "factor", "F (2.31): 2(1+e)G -> 4(1+e)G"),
    ("tensor-H-factor", TENSOR,
     "return 0.4 * (1.0 + 5.0 / (4.0 * (1.0 + e) * G))", "return 0.4 * (1.0 + 5.0 / (2.0 * (1.0 + e) * G))",
     "factor", "H (2.32): 5/(4(1+e)G) -> 5/(2(1+e)G)"),
    ("tensor-jr-sign", TENSOR,
     "(49.0 - 33.0 * e)", "(49.0 + 33.0 * e)",
     "sign", "common factor of (2.33)-(2.36): 49 - 33e -> 49 + 33e"),
    ("tensor-alpha-elastic", TENSOR,
     "return 1.0 + sqrt(pi) * _jr_factor(G, e) * (1.0 + 5.0 / (4.0 * (1.0 + e) * G))",
     "return 1.0 + sqrt(pi) * _jr_factor(G, 1.0) * (1.0 + 5.0 / (8.0 * G))",
     "dropped-term", "alpha (2.35) evaluated at e = 1 for every e"),
    ("tensor-beta-factor", TENSOR,
     "return 1.0 + 9.0 * sqrt(pi) / 4.0 * _jr_factor", "return 1.0 + 9.0 * sqrt(pi) / 2.0 * _jr_factor",
     "factor", "beta (2.36): 9/4 -> 9/2"),
    ("tensor-M-factor", TENSOR,
     "(1.0 + 5.0 / (6.0 * (1.0 + e) * G))", "(1.0 + 5.0 / (3.0 * (1.0 + e) * G))",
     "factor", "M (2.48): 5/(6(1+e)G) -> 5/(3(1+e)G)"),
    ("tensor-bulk-P", TENSOR,
     "(F_coefficient(G, e) - 2.0 / (3.0 * sqrt(pi) * sT) * np.trace(D)) * I3",
     "F_coefficient(G, e) * I3",
     "dropped-term", "bulk (tr D) term of P (2.30) dropped"),
    ("tensor-P-shear-factor", TENSOR,
     "- 4.0 / (5.0 * sqrt(pi) * sT) * _dev(D)\n        + H_coefficient",
     "- 8.0 / (5.0 * sqrt(pi) * sT) * _dev(D)\n        + H_coefficient",
     "factor", "shear-viscous term of P (2.30): 4/5 -> 8/5"),
    ("tensor-theta-khat-factor", TENSOR,
     "+ 2.0 / (5.0 * T) * Khat\n    )", "+ 4.0 / (5.0 * T) * Khat\n    )",
     "factor", "K-hat term of the collisional pressure (2.29): 2/5 -> 4/5"),
    ("tensor-K3-index", TENSOR,
     "out[i, j, k] = c * (gradT[i] * I3[j, k] + gradT[j] * I3[k, i] + gradT[k] * I3[i, j])",
     "out[i, j, k] = c * (gradT[i] * I3[j, k] + gradT[j] * I3[k, i] + gradT[k] * I3[i, k])",
     "index", "third moment (2.33): delta_ij -> delta_ik in the last term"),
    ("tensor-Q-r-sign", TENSOR,
     "r = (1.0 + 3.0 * e) / 7.0", "r = (1.0 - 3.0 * e) / 7.0",
     "sign", "flux (2.34): (1+3e)/7 -> (1-3e)/7"),
    ("tensor-Q-div-dropped", TENSOR,
     "\n                    + r * (div[i] * I3[j, k] + div[j] * I3[k, i] + div[k] * I3[i, j])", "",
     "dropped-term", "flux (2.34): divergence-of-K-hat terms dropped"),
    ("tensor-Q-alpha-beta-swap", TENSOR,
     "alpha * gradT[i] * I3[j, k] + beta * (gradT[j]", "beta * gradT[i] * I3[j, k] + alpha * (gradT[j]",
     "swap", "flux (2.34): alpha and beta swapped"),
    ("tensor-gamma-khat-sign", TENSOR,
     "2.0 * (3.0 - e) / (5.0 * T) * (-2.0", "2.0 * (3.0 + e) / (5.0 * T) * (-2.0",
     "sign", "source (2.38): (3 - e) -> (3 + e) in the K-hat relaxation"),
    ("tensor-gamma-diss-factor", TENSOR,
     "-4.0 + sqrt(pi) / sT * trD", "-2.0 + sqrt(pi) / sT * trD",
     "factor", "source (2.38): isotropic dissipation -4 -> -2"),
    ("tensor-spin-transpose", TENSOR,
     "spin = theta @ W.T", "spin = theta @ W",
     "index", "source (2.37): theta W^T -> theta W (spin sign)"),
    ("tensor-dissipation-factor", TENSOR,
     "return -24.0 * (1.0 + e) * nu * G * T**1.5 / sqrt(pi)", "return -12.0 * (1.0 + e) * nu * G * T**1.5 / sqrt(pi)",
     "factor", "isotropic dissipation (2.49): -24 -> -12"),
    ("tensor-conductivity-swap", TENSOR,
     "(3.0 * a + 2.0 * b)", "(2.0 * a + 3.0 * b)",
     "swap", "conductivity (2.47): 3 alpha + 2 beta -> 2 alpha + 3 beta"),
    ("tensor-khat-sign", TENSOR,
     "return -sqrt(pi) / (6.0 * (3.0 - e)) * (", "return -sqrt(pi) / (6.0 * (3.0 + e)) * (",
     "sign", "nearly elastic K-hat (2.43): (3 - e) -> (3 + e)"),
    # --- closures ---
    ("iso-pressure-e", ISO,
     "tensor.isotropic_pressure(nu, self.radial.G(nu, free), T, ELASTIC)",
     "tensor.isotropic_pressure(nu, self.radial.G(nu, free), T, e)",
     "dropped-term", "isotropic pressure at e instead of the nearly elastic e = 1"),
    ("iso-dissipation-e", ISO,
     "tensor.dissipation_per_inelasticity(nu, self.radial.G(nu, free), T, ELASTIC)",
     "tensor.dissipation_per_inelasticity(nu, self.radial.G(nu, free), T, e)",
     "factor", "isotropic dissipation (1+e) kept instead of 2"),
    ("aniso-alpha-beta-swap", ANISO,
     "return tensor.alpha_coefficient(G, e), tensor.beta_coefficient(G, e)",
     "return tensor.beta_coefficient(G, e), tensor.alpha_coefficient(G, e)",
     "swap", "anisotropic closure returns (beta, alpha)"),
    ("radial-exponent-4pc", RADIAL,
     "return free ** (-2.5 * self.packing_limit)", "return free ** (-2.6 * self.packing_limit)",
     "factor", "g0 exponent 5 nu_m/2 -> 5.2 nu_m/2 (4 % off)"),
    ("radial-G-nu-dropped", RADIAL,
     "return nu * self.g0(nu, free)", "return self.g0(nu, free)",
     "dropped-term", "G = nu g0 -> g0"),
    # --- walls: transfer rates (Section 3.2) ---
    ("transfer-beta-offdiag", TRANSFER,
     "b6 = ca.vertcat(*[beta[i, j] * (1.0 if i == j else 2.0) for i, j in PAIRS])\n"
     "    s = ca.sqrt(T + ca.mtimes(r.monomials, b6))\n    ws =",
     "b6 = ca.vertcat(*[beta[i, j] * (1.0 if i == j else 1.0) for i, j in PAIRS])\n"
     "    s = ca.sqrt(T + ca.mtimes(r.monomials, b6))\n    ws =",
     "factor", "s^2 = T + k.beta.k counts off-diagonal beta once"),
    ("transfer-S3-power", TRANSFER,
     "ca.mtimes(r.monomials.T, ws * s**2)", "ca.mtimes(r.monomials.T, ws * s)",
     "factor", "S3 = sum W s^3 k k -> sum W s^2 k k"),
    ("transfer-slip-sign", TRANSFER,
     "geometric_drive(rule, T, beta) + sqrt(2.0) * ca.mtimes(S, v))",
     "geometric_drive(rule, T, beta) - sqrt(2.0) * ca.mtimes(S, v))",
     "sign", "M (3.29): sign of the slip term"),
    ("transfer-F-factor", TRANSFER,
     "F = (1 + e_w) / sqrt(2 * pi) * nu_chi * (bS + bS.T)", "F = (1 + e_w) / sqrt(pi) * nu_chi * (bS + bS.T)",
     "factor", "F (3.33): 1/sqrt(2 pi) -> 1/sqrt(pi)"),
    ("transfer-D-factor", TRANSFER,
     "-(1 + e_w) * S3 + 2 * T * S", "-(1 + e_w) * S3 + T * S",
     "factor", "D (3.34): 2 T S -> T S"),
    ("transfer-gradient-sign", TRANSFER,
     "- sqrt(2.0) * contact_distance * gradient)", "+ sqrt(2.0) * contact_distance * gradient)",
     "sign", "M (3.29)/(3.32): printed + sign of the velocity-gradient term"),
    ("transfer-khat-dropped", TRANSFER,
     "drive = geometric_drive(rule, T, beta) + ca.mtimes(_arrays(rule).I3, ca.vec(Khat))",
     "drive = geometric_drive(rule, T, beta)",
     "dropped-term", "M (3.29): K-hat drive term dropped"),
    ("transfer-k3-power", TRANSFER,
     "r.weights * s * ca.sqrt(r.monomials[:, 2])", "r.weights * s * r.monomials[:, 2]",
     "factor", "(3.32): k_3 -> k_3^2 in the gradient moment"),
    ("transfer-drive-beta-factor", TRANSFER,
     "return T * r.mu + ca.mtimes(r.I3, ca.vec(beta))", "return T * r.mu + 2.0 * ca.mtimes(r.I3, ca.vec(beta))",
     "factor", "geometric drive (3.29): beta_lm I_ilm doubled"),
    # --- walls: geometry ---
    ("lattice-no-touch", LATTICE,
     "0.5 * np.sqrt((1.0 + size_ratio) ** 2 - size_ratio**2)", "0.5 * np.sqrt((1.0 + size_ratio) ** 2 - 1.0)",
     "index", "no-touch radius (3.59): sigma^2 -> d^2 (right only at r = 1)"),
    ("lattice-b-cos-sin", LATTICE,
     "np.array([np.cos(angle_rad), np.sin(angle_rad)])\n        return cls(a, b)",
     "np.array([np.sin(angle_rad), np.cos(angle_rad)])\n        return cls(a, b)",
     "swap", "lattice vector b: cos and sin of alpha swapped"),
    ("lattice-ridge-spacing", LATTICE,
     "spacing_alpha)) * np.sin(angle_rad)", "spacing_alpha)) * np.cos(angle_rad)",
     "swap", "ridge spacing (1+Delta) sin(alpha) -> cos(alpha)"),
    ("quad-lattice-weight", QUAD,
     "scale = radius**2 / cell.area", "scale = radius / cell.area",
     "factor", "lattice rule weight R^2/A* -> R/A*"),
    ("quad-ridge-perp", QUAD,
     "perp = np.array([-direction[1], direction[0]])", "perp = np.array([direction[0], direction[1]])",
     "index", "ridge rule: k tilts along the ridge instead of across it"),
    ("builtin-contact-distance", BBASE,
     "return 1.0 if r is None else (1.0 + r) / (2.0 * r)", "return 1.0 if r is None else (1.0 + r) / 2.0",
     "factor", "lever arm (d+sigma)/2 in sigma: (1+r)/(2r) -> (1+r)/2"),
    ("builtin-mirror-rotation", BUILTIN,
     "return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, 1.0]])",
     "return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])",
     "index", "in-plane mirror replaced by a rotation (symmetry claims)"),
    # --- vibrations (4.51)-(4.55), (5.8) ---
    ("vib-ttau-phase-sign", VIB,
     "cosd(xnta - xnt)", "cosd(xnta + xnt)",
     "sign", "t-tau phase (5.8): cos(xi_ntau - xi_nt) -> cos(xi_ntau + xi_nt)"),
    ("vib-phases-swapped", VIB,
     "cos[N, T] = cos[T, N] = cosd(xnt)\n        cos[N, TAU] = cos[TAU, N] = cosd(xnta)",
     "cos[N, T] = cos[T, N] = cosd(xnta)\n        cos[N, TAU] = cos[TAU, N] = cosd(xnt)",
     "swap", "xi_nt and xi_ntau swapped"),
    ("vib-phi-swapped", VIB,
     "sind(th) * cosd(ph), sind(th) * sind(ph), cosd(th)", "sind(th) * sind(ph), sind(th) * cosd(ph), cosd(th)",
     "swap", "(4.54): phi measured from tau instead of t"),
    ("vib-energy-factor", VIB,
     "np.sqrt(3.0 * self.energy)", "np.sqrt(self.energy)",
     "factor", "(4.55): V^2 = 3E -> E"),
    ("vib-harmonic-half", VIB,
     "0.5 * np.outer(vel, vel)", "np.outer(vel, vel)",
     "factor", "(4.52): B = 1/2 A A omega^2 -> A A omega^2"),
    ("vib-harmonic-multiplier", VIB,
     "vel = amp * mult * omega", "vel = amp * omega",
     "dropped-term", "(4.52): frequency multiplier d_i dropped from the velocity amplitude"),
    # --- boundary conditions and outputs (models) ---
    ("iso-q0-10pc", ISO_MODEL,
     '"q0": 2.0 * energy', '"q0": 1.8 * energy',
     "factor", "isotropic floor energy flux q(0) 10 % too small"),
    ("iso-q0-factor2", ISO_MODEL,
     '"q0": 2.0 * energy', '"q0": energy',
     "factor", "isotropic floor energy condition: q instead of 1/2 q (printed (5.14))"),
    ("iso-slip-work-dropped", ISO_MODEL,
     "energy = ca.dot(M, -u) + ca.trace(F) - ca.trace(D)", "energy = ca.trace(F) - ca.trace(D)",
     "dropped-term", "isotropic floor energy: slip work M.v dropped"),
    ("iso-slip-rhs-factor", ISO_MODEL,
     "rhs = sqrt(pi) / (2.0 * sqrt(2.0)) * transfer", "rhs = sqrt(pi) / 2.0 * transfer",
     "factor", "shear-free slip (5.11)-(5.12): sqrt(pi)/(2 sqrt 2) -> sqrt(pi)/2"),
    ("iso-conduction-factor", ISO_MODEL,
     "dL = -m_t * Q / (2.0 * w * nu", "dL = -m_t * Q / (w * nu",
     "factor", "(5.6): dw/dx loses the 1/2 of dT = 2w dw"),
    ("iso-dissipation-w", ISO_MODEL,
     "dq_over_w = m_t * self.closure.dissipation(nu, T, e, free) / (nu * w)",
     "dq_over_w = m_t * self.closure.dissipation(nu, T, e, free) / nu",
     "dropped-term", "(5.4): dq/dx divided by w missing in the Q = q/w equation"),
    ("aniso-slip-work-dropped", ANISO_MODEL,
     "half_q = 0.5 * (ca.mtimes(M, v.T) + ca.mtimes(v, M.T)) + nu_chi * (unit.F - unit.D)",
     "half_q = nu_chi * (unit.F - unit.D)",
     "dropped-term", "anisotropic wall balance (3.2): slip work 1/2(Mv + vM) dropped"),
    ("aniso-q-factor2", ANISO_MODEL,
     "trace_and_deviator(2.0 * half_q)", "trace_and_deviator(half_q)",
     "factor", "anisotropic wall balance: q instead of 1/2 q (printed (4.35)-(4.40))"),
    ("aniso-slip-sign", ANISO_MODEL,
     'v = -ca.vertcat(Y["u"], 0.0)', 'v = ca.vertcat(Y["u"], 0.0)',
     "sign", "anisotropic wall slip v = U - u -> u - U"),
    ("aniso-nuchi-cosphi", ANISO_MODEL,
     'nu_chi = P["m_t"] * P["cos_phi"] / unit.M[2]', 'nu_chi = P["m_t"] / unit.M[2]',
     "dropped-term", "(4.30): M_n = m_t instead of m_t cos(Phi) on an inclined bed"),
    ("aniso-shear-sign", ANISO_MODEL,
     "target = ca.vertcat(-sin_phi * m_t * eps, 0.0)", "target = ca.vertcat(sin_phi * m_t * eps, 0.0)",
     "sign", "(4.1): sign of the gravity shear stress S_nt in the bulk"),
    ("aniso-flux-scaling", ANISO_MODEL,
     "- f * dlnw + 2.0 * f", "- f * dlnw + f",
     "factor", "scaled flux ODE: d(1-x)^-2/dzeta = 2 f -> f"),
    ("components-production-index", COMPONENTS,
     '"production": -(P @ L.T) - (L @ P.T) + Gamma', '"production": -(P @ L) - (L.T @ P.T) + Gamma',
     "index", "balance (2.18): P L^T + L P^T -> P L + L^T P^T"),
    ("out-beta-99pc", OUT,
     "MASS_FRACTION_HEIGHT = 0.99", "MASS_FRACTION_HEIGHT = 0.95",
     "factor", "beta: height of 99 % of the mass -> 95 %"),
    ("out-iso-height-G", ISO_OUT,
     "w**2 * (1.0 + 4.0 * self.model.closure.radial.G(nu, free))",
     "w**2 * (1.0 + 2.0 * self.model.closure.radial.G(nu, free))",
     "factor", "isotropic height dz/dx: T(1 + 4G) -> T(1 + 2G)"),
    ("out-aniso-Tt-Ttau-swap", ANISO_OUT,
     'out["T_t"], out["T_tau"], out["T_n"] = T + out["khat11"], T + k["khat22"], T + k["khat33"]',
     'out["T_t"], out["T_tau"], out["T_n"] = T + k["khat22"], T + out["khat11"], T + k["khat33"]',
     "swap", "anisotropic outputs: T_t and T_tau swapped"),
    ("out-aniso-qtt", ANISO_OUT,
     "(tr - q22 - q33, q22, q33,", "(tr - q22, q22, q33,",
     "dropped-term", "anisotropic profiles: q_tt = tr q - q_tautau - q_nn loses q_nn"),
]

# Breaks the import of the copy's granmodel: must be caught, or the copy is not what is tested.
SANITY = ("sanity-import", "granmodel/__init__.py",
          "from granmodel.parameters.problem import Problem",
          "raise ImportError('mutation benchmark sanity check')\nfrom granmodel.parameters.problem import Problem",
          "sanity", "granmodel fails to import (the copy must be the package under test)")

# Cheap unit tests first, solved beds after, the regression pins last (see the module docstring).
ORDER = [
    "test_tensor_core.py", "test_closure.py", "test_velocity_distribution.py", "test_relaxation.py",
    "test_anisotropic_components.py", "test_transfer.py", "test_transfer_anisotropic.py", "test_parameters.py",
    "test_shear.py", "test_geometry.py", "test_plugin_validation.py", "test_physics_anchors.py",
    "test_transfer_montecarlo.py", "test_isotropic_bvp.py", "test_independent_shooting.py", "test_properties.py",
    "test_anisotropic_bvp.py", "test_independent_bvp_anisotropic.py", "test_properties_anisotropic.py",
    "test_sweep.py", "test_cli.py", "test_figures_chapter6.py",
]
PINS = "test_pins.py"


@dataclass
class Mutation:
    id: str
    file: str
    original: str
    replacement: str
    category: str
    description: str


@dataclass
class Result:
    id: str
    category: str
    description: str
    status: str  # caught | survived | not applicable | error | baseline-pass | baseline-fail
    first_failure: str = ""
    pins_only: bool = False
    seconds: float = 0.0
    detail: str = ""


def _archive(ref: str) -> bytes:
    return subprocess.run(["git", "archive", ref], cwd=REPO, check=True, capture_output=True).stdout


def _extract(archive: bytes, dest: Path) -> None:
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(dest, filter="data") if sys.version_info >= (3, 12) else tar.extractall(dest)


def _test_files(copy: Path, exclude_pins: bool, ignore=()) -> list[str]:
    present = sorted(p.name for p in (copy / "tests").glob("test_*.py") if f"tests/{p.name}" not in ignore)
    known = [f for f in ORDER if f in present]
    rest = [f for f in present if f not in ORDER and f != PINS]
    files = known + rest + ([PINS] if PINS in present and not exclude_pins else [])
    return [f"tests/{f}" for f in files]


def _env(copy: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.pop("HYPOTHESIS_PROFILE", None)
    return env


def _first_failure(output: str) -> str:
    for line in output.splitlines():
        m = re.match(r"^(FAILED|ERROR) (\S+)", line)
        if m:
            return m.group(2)
    m = re.search(r"^E\s+(.*)$", output, re.M)
    return f"(no test id) {m.group(1)[:120]}" if m else "(no test id)"


def _run_suite(copy: Path, exclude_pins: bool, timeout: float, ignore=()) -> tuple[int | None, str]:
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not slow",
           "--hypothesis-seed=0", *_test_files(copy, exclude_pins, ignore)]
    proc = subprocess.Popen(cmd, cwd=copy, env=_env(copy), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
        return proc.returncode, out
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the process group of the pytest this function started
        out, _ = proc.communicate()
        return None, out


def _apply(copy: Path, m: Mutation) -> str | None:
    """Apply the mutation in the copy; an error message when the snippet is not found exactly once."""
    path = copy / m.file
    if not path.is_file():
        return f"{m.file} does not exist in the committed tree"
    text = path.read_text()
    n = text.count(m.original)
    if n != 1:
        return f"snippet found {n} times in {m.file} (must be exactly once)"
    path.write_text(text.replace(m.original, m.replacement))
    return None


def run_one(m: Mutation | None, archive: bytes, args) -> Result:
    t0 = time.perf_counter()
    mid = m.id if m else "baseline"
    res = Result(mid, m.category if m else "-", m.description if m else "no mutation", "error")
    tmp = Path(tempfile.mkdtemp(prefix="granmodel-mutant-"))
    try:
        copy = tmp / "tree"
        copy.mkdir()
        _extract(archive, copy)
        for overlay in args.overlay:
            shutil.copy2(REPO / overlay, copy / overlay)
        if m is not None:
            err = _apply(copy, m)
            if err:
                res.status, res.detail = "not applicable", err
                return res
        rc, out = _run_suite(copy, args.exclude_pins, args.timeout, args.ignore)
        if m is None:
            res.status = "baseline-pass" if rc == 0 else "baseline-fail"
            res.first_failure = "" if rc == 0 else _first_failure(out)
            res.detail = out.strip().splitlines()[-1] if out.strip() else ""
        elif rc == 0:
            res.status = "survived"
        elif rc is None:
            res.status, res.first_failure = "caught", "(timeout)"
        elif rc in (1, 2, 3):  # tests failed / interrupted (collection error) / internal error
            res.status, res.first_failure = "caught", _first_failure(out)
            res.pins_only = res.first_failure.startswith(f"tests/{PINS}")
        elif rc == 4 and "while loading conftest" in out:  # granmodel breaks on import in tests/conftest.py
            res.status, res.first_failure = "caught", "tests/conftest.py (import error)"
        else:
            res.status, res.detail = "error", f"pytest exit code {rc}: " + out.strip()[-300:]
    except Exception as exc:  # noqa: BLE001 - report, never count as caught
        res.status, res.detail = "error", repr(exc)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        res.seconds = time.perf_counter() - t0
    return res


def check_import_source(archive: bytes) -> str:
    """The copy's granmodel must shadow the editable install: returns the imported file."""
    tmp = Path(tempfile.mkdtemp(prefix="granmodel-mutant-"))
    try:
        copy = tmp / "tree"
        copy.mkdir()
        _extract(archive, copy)
        out = subprocess.run([sys.executable, "-c", "import granmodel; print(granmodel.__file__)"], cwd=copy,
                             env=_env(copy), capture_output=True, text=True, check=True).stdout.strip()
        if not Path(out).resolve().is_relative_to(copy.resolve()):
            raise SystemExit(f"the copy's granmodel is shadowed: imported {out}")
        return "ok (the copy's granmodel/__init__.py is imported)"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _table(results: list[Result]) -> str:
    w = max(len(r.id) for r in results)
    lines = [f"{'id':<{w}}  {'category':<12}  {'status':<15}  {'s':>5}  first failing test / detail"]
    for r in results:
        status = r.status + (" (pins)" if r.pins_only else "")
        lines.append(f"{r.id:<{w}}  {r.category:<12}  {status:<15}  {r.seconds:5.0f}  {r.first_failure or r.detail}")
    return "\n".join(lines)


def _rates(results: list[Result]) -> dict:
    mut = [r for r in results if r.category not in ("-", "sanity")]
    applicable = [r for r in mut if r.status in ("caught", "survived")]
    caught = [r for r in applicable if r.status == "caught"]
    physics = [r for r in caught if not r.pins_only]
    n = len(applicable) or 1
    return {"mutations": len(mut), "applicable": len(applicable), "caught": len(caught),
            "survived": len(applicable) - len(caught),
            "not_applicable": sum(r.status == "not applicable" for r in mut),
            "errors": sum(r.status == "error" for r in mut),
            "caught_only_by_pins": len(caught) - len(physics),
            "caught_pct": 100.0 * len(caught) / n, "caught_without_pins_pct": 100.0 * len(physics) / n}


def markdown(data: dict, notes: dict | None = None) -> str:
    """The results of a ``--json`` file as the markdown table of docs/testing.md."""
    notes = notes or {}
    rows = ["| id | category | description | result |", "|---|---|---|---|"]
    for r in data["results"]:
        if r["status"] == "caught":
            where = r["first_failure"].replace("tests/", "", 1)
            result = f"caught by `{where}`" + (" (**pins only**)" if r["pins_only"] else "")
        elif r["status"] == "survived":
            result = "**survived**" + (f": {notes[r['id']]}" if r["id"] in notes else "")
        else:
            result = f"**{r['status']}**: {r['detail']}"
        rows.append(f"| `{r['id']}` | {r['category']} | {r['description']} | {result} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", default=[], help="run only this mutation id (repeatable)")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run in parallel (default 1)")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--exclude-pins", action="store_true", help="deselect tests/test_pins.py")
    ap.add_argument("--ref", default="HEAD", help="committed tree to mutate (default HEAD)")
    ap.add_argument("--overlay", action="append", default=[],
                    help="copy this repository file from the working tree over the copy (for new tests "
                         "not committed yet; never a source file under test)")
    ap.add_argument("--ignore", action="append", default=[],
                    help="leave this test file out (e.g. one that does not import in the committed tree); "
                         "reported in the output")
    ap.add_argument("--no-checks", action="store_true", help="skip the import, sanity and baseline checks")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per suite run (timeout = caught)")
    ap.add_argument("--list", action="store_true", help="print the table and exit")
    ap.add_argument("--markdown", type=Path, help="print the results of this --json file as markdown and exit")
    args = ap.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text())))
        return 0

    table = [Mutation(*row) for row in MUTATIONS]
    ids = [m.id for m in table]
    if len(set(ids)) != len(ids):
        raise SystemExit("duplicate mutation ids")
    if args.list:
        for m in table:
            print(f"{m.id:<28} {m.category:<12} {m.file:<45} {m.description}")
        return 0
    unknown = set(args.only) - set(ids)
    if unknown:
        raise SystemExit(f"unknown mutation ids: {sorted(unknown)}")
    chosen = [m for m in table if not args.only or m.id in args.only]
    for overlay in args.overlay:
        if overlay.startswith("granmodel/"):
            raise SystemExit("--overlay is for test files; the sources under test come from the committed tree")

    commit = subprocess.run(["git", "rev-parse", args.ref], cwd=REPO, check=True, capture_output=True,
                            text=True).stdout.strip()
    archive = _archive(commit)
    print(f"mutating the committed tree {args.ref} = {commit}", flush=True)
    t0 = time.perf_counter()
    for ignored in args.ignore:
        print(f"!!! test file left out: {ignored}", flush=True)
    checks = []
    if not args.no_checks:
        print("import check:", check_import_source(archive), flush=True)
        sanity = run_one(Mutation(*SANITY), archive, args)
        print(f"sanity mutation: {sanity.status} by {sanity.first_failure}", flush=True)
        if sanity.status != "caught":
            raise SystemExit("the import-breaking sanity mutation was not caught: the copy is not under test")
        base = run_one(None, archive, args)
        print(f"baseline: {base.status} in {base.seconds:.0f} s ({base.detail})", flush=True)
        if base.status != "baseline-pass":
            raise SystemExit(f"the unmutated tree fails: {base.first_failure}")
        checks = [sanity, base]

    results = []

    def job(m):
        r = run_one(m, archive, args)
        print(f"  {r.id}: {r.status}{' (pins only)' if r.pins_only else ''} {r.first_failure or r.detail}"
              f" [{r.seconds:.0f} s]", flush=True)
        return r

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(job, chosen))
    total = time.perf_counter() - t0

    print()
    print(_table(checks + results))
    na = [r for r in results if r.status in ("not applicable", "error")]
    if na:
        print("\n!!! NOT APPLICABLE / ERROR (update the snippets in MUTATIONS):")
        for r in na:
            print(f"!!!   {r.id}: {r.status}: {r.detail}")
    rates = _rates(results)
    print(f"\n{rates['caught']}/{rates['applicable']} applicable mutations caught ({rates['caught_pct']:.1f} %), "
          f"{rates['survived']} survived, {rates['not_applicable']} not applicable, {rates['errors']} errors; "
          + ("pins excluded" if args.exclude_pins else
             f"without the pins: {rates['applicable'] - rates['survived'] - rates['caught_only_by_pins']}"
             f"/{rates['applicable']} ({rates['caught_without_pins_pct']:.1f} %)")
          + f"; wall time {total:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({"ref": args.ref, "commit": commit, "exclude_pins": args.exclude_pins, "ignored": args.ignore,
                                         "seconds": total,
                                         "rates": rates, "checks": [asdict(r) for r in checks],
                                         "results": [asdict(r) for r in results]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
