"""A LAMMPS simulation of a granmodel :class:`~granmodel.Problem`, as input text (no LAMMPS needed).

Units and mapping (every number in the input is dimensionless): σ = ρ_p = g = 1, so lengths are in
particle diameters, times in (σ/g)^½, velocities in (σg)^½, temperatures in σg and masses in ρ_p σ³
(one flow particle has mass π/6).  Components are (x, y, z) = (t, τ, n) as in granmodel.

* **Flow particles**: frictionless inelastic spheres of diameter 1 (LAMMPS type 1) under gravity −z.
* **Bumps**: spheres of diameter d = 1/r (type 2) at the sites of the boundary's lattice
  ``granmodel.geometry.lattice.BumpLattice`` (a = (1+Δ_t) d t, b = (1+Δ_α) d (cos α t + sin α τ)),
  centres on the plane z = −d/2 of the flat surface, so that the bump **crowns lie at z = 0**: the
  height origin of the DEM, which is also the height reported in every profile (see
  ``docs/dem.md``).  The no-touch condition (3.59)–(3.61) that granmodel enforces means no flow
  particle reaches the lower halves, so full spheres act as the thesis' hemispheres.  Bumps are
  rigid: ``fix freeze`` (so the contact's effective mass is the flow particle's) plus ``fix move``
  (their prescribed motion).
* **Box**: periodic in x and y over n_t × n_α whole lattice cells (triclinic when the lattice is
  oblique), each side at least ``min_width``; open (shrink-wrapped) in z.
* **Particle number**: N = round(m_t A / (π/6)) with A the box's floor area (m_t is the mass per unit
  area in ρ_p σ, (4.50)); the hold-up actually simulated, N (π/6)/A, is reported.
* **Base motion** (4.51): ẋ_i = A_i d_i ω sin(d_i ω t + ξ_i), i.e. the displacement from the mean
  position is x_i = −A_i cos(d_i ω t + ξ_i); then B_ij = ½ ω² d_i d_j A_i A_j cos(ξ_i − ξ_j) for
  d_i = d_j (4.52).  A statistical or tensor vibration gives only β = B/(σg); with the frequency
  ``frequency`` (= ω/2π in (g/σ)^½) the amplitudes are A_i = √(2 β_ii)/ω and the phases are
  ξ_n = 0, ξ_t = −ξ_nt, ξ_τ = −ξ_nτ (ξ_nt = ξ_n − ξ_t, "the phase of n relative to t", and
  ξ_tτ = ξ_nτ − ξ_nt, as in ``StatisticalVibration``), which reproduces β exactly (5.8).
* **Contacts**: linear spring–dashpot (LAMMPS ``pair granular`` ``hooke`` with ``damping
  mass_velocity``): F_n = k_n δ − γ m_eff δ̇ on overlap δ, no tangential force.  For this model a
  head-on collision is a damped oscillator of angular frequency ω_0 = (k_n/m_eff)^½; it lasts
  t_c = π/(ω_0² − γ²/4)^½ and separates with e = exp(−γ t_c/2), so that

      γ = 2 ω_0 |ln e| / (π² + ln² e)^½,     t_c = (π² + ln² e)^½ / ω_0

  (the standard result, e.g. Schäfer, Dippel & Wolf, J. Phys. I France 6 (1996) 5; Silbert et al.,
  Phys. Rev. E 64 (2001) 051302).  m_eff = m/2 between flow particles (e) and m against a rigid bump
  (e_w).  The velocity-Verlet step of LAMMPS shifts the restitution of a contact resolved in n steps
  by O(1/n) (0.3 % at n = 70): :func:`calibrated_damping` removes that by solving for the γ whose
  *discrete* collision, stepped exactly as LAMMPS steps it, restitutes e.
* **Time step**: a whole number of steps per vibration period and at most t_c/``steps_per_contact``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from granmodel import Problem
from granmodel.errors import InputError
from granmodel.geometry.lattice import BumpLattice

PARTICLE_VOLUME = math.pi / 6.0  # σ = 1
PARTICLE_MASS = PARTICLE_VOLUME  # ρ_p = 1
FLOW, BUMP = 1, 2  # LAMMPS atom types


def _f(x) -> str:
    """A float as LAMMPS reads it back exactly (shortest round-trip repr)."""
    return repr(float(x))


class DEMOptions(BaseModel):
    """Settings of the particle simulation (the ``dem:`` section of a config file)."""

    model_config = ConfigDict(extra="forbid")

    frequency: float | None = Field(None, gt=0.0, description=(
        "ω/2π in (g/σ)^½; required for a statistical or tensor vibration (it fixes the amplitudes "
        "A_i = (2β_ii)^½/ω); a harmonic vibration brings its own"))
    stiffness: float | None = Field(None, gt=0.0, description=(
        "k_n in ρ_p σ² g (overlap ~ v (m/k_n)^½); default: default_stiffness(), from the floor's peak speed"))
    steps_per_contact: int = Field(50, ge=20, description="time step at most t_c / this")
    min_width: float = Field(10.0, gt=0.0, description="each periodic side at least this many σ")
    cells: tuple[int, int] | None = Field(None, description="lattice cells (n_t, n_α); default from min_width")
    equilibration_periods: int = Field(200, ge=0)
    averaging_periods: int = Field(400, ge=1)
    blocks: int = Field(5, ge=2, description="block averages for the error bars (averaging_periods splits evenly)")
    samples_per_period: int = Field(4, ge=1)
    bin_width: float = Field(0.25, gt=0.0, description="profile bin width in σ")
    seed: int = Field(20240613, ge=1)
    skin: float = Field(0.3, gt=0.0, description="neighbour-list skin in σ")
    start_gap: float = Field(0.1, ge=0.0, description="initial clearance of the lowest particles above the crowns")

    def check(self) -> None:
        if self.averaging_periods % self.blocks:
            raise InputError(f"dem.averaging_periods = {self.averaging_periods} must be a whole number of "
                             f"dem.blocks = {self.blocks}")


@dataclass(frozen=True)
class BaseMotion:
    """x_i(t) = −A_i cos(d_i ω t + ξ_i) about the mean position, i = (t, τ, n)."""

    omega: float
    amplitude: np.ndarray  # A_i
    phase: np.ndarray  # ξ_i in radians
    multiplier: np.ndarray  # d_i (integers; d_n = 1)

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    def B(self) -> np.ndarray:
        """B_ij = ½ ω² d_i d_j A_i A_j cos(ξ_i − ξ_j) where d_i = d_j, else 0 (4.52)."""
        vel = self.amplitude * self.multiplier * self.omega
        same = self.multiplier[:, None] == self.multiplier[None, :]
        return np.where(same, 0.5 * np.outer(vel, vel) * np.cos(self.phase[:, None] - self.phase[None, :]), 0.0)

    def displacement(self, t) -> np.ndarray:
        t = np.asarray(t, float)[..., None]
        return -self.amplitude * np.cos(self.multiplier * self.omega * t + self.phase)

    def velocity(self, t) -> np.ndarray:
        t = np.asarray(t, float)[..., None]
        w = self.multiplier * self.omega
        return self.amplitude * w * np.sin(w * t + self.phase)


def _phases_from_beta(beta: np.ndarray) -> np.ndarray:
    """ξ (t, τ, n) with ξ_n = 0 such that V_i V_j cos(ξ_i − ξ_j) = β_ij; InputError if none exists."""
    V = np.sqrt(np.clip(np.diag(beta), 0.0, None))
    T_, TAU, N = 0, 1, 2

    def angle(i, j):
        if V[i] == 0.0 or V[j] == 0.0:
            return None
        return math.acos(max(-1.0, min(1.0, beta[i, j] / (V[i] * V[j]))))

    a_nt, a_ntau = angle(N, T_), angle(N, TAU)
    scale = max(1.0, float(np.abs(beta).max()))
    candidates = []
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            xi_t = -s1 * a_nt if a_nt is not None else 0.0
            xi_tau = -s2 * a_ntau if a_ntau is not None else 0.0
            if a_nt is None and a_ntau is None and V[T_] > 0 and V[TAU] > 0:  # no normal motion
                xi_tau = -math.acos(max(-1.0, min(1.0, beta[T_, TAU] / (V[T_] * V[TAU]))))
            xi = np.array([xi_t, xi_tau, 0.0])
            err = np.abs(np.outer(V, V) * np.cos(xi[:, None] - xi[None, :]) - beta).max()
            candidates.append((err, tuple(xi)))
    err, xi = min(candidates)
    if err > 1e-9 * scale:
        raise InputError("this β cannot be produced by a floor vibrating at one frequency (it needs "
                         "β_ij = V_i V_j cos(ξ_i − ξ_j), rank ≤ 2); give a harmonic vibration instead")
    return np.array(xi)


def base_motion(problem: Problem, options: DEMOptions) -> BaseMotion:
    """The floor's harmonic motion in σ, (σ/g)^½ units, reproducing the problem's β (see module doc)."""
    vib = problem.vibration
    if vib.kind == "harmonic":
        sigma = problem.particles.diameter_m
        g = problem.bed.gravity_m_s2
        omega = 2.0 * math.pi * vib.frequency_hz * math.sqrt(sigma / g)
        if options.frequency is not None and abs(options.frequency - omega / (2 * math.pi)) > 1e-9 * omega:
            raise InputError(f"dem.frequency = {options.frequency:g} contradicts the harmonic vibration's "
                             f"frequency_hz (= {omega / (2 * math.pi):g} in (g/σ)^½); leave dem.frequency out")
        amp = np.array([vib.amplitude_t_m, vib.amplitude_tau_m, vib.amplitude_n_m]) / sigma
        phase = np.radians([vib.phase_t_deg, vib.phase_tau_deg, vib.phase_n_deg])
        mult = np.array([vib.multiplier_t, vib.multiplier_tau, 1])
        return BaseMotion(omega, amp, phase, mult)
    if options.frequency is None:
        raise InputError(f"a {vib.kind} vibration gives only β = B/(σg); the DEM needs a frequency: set "
                         "dem.frequency (ω/2π in units of (g/σ)^½), e.g. 'dem: {frequency: 5}'")
    omega = 2.0 * math.pi * options.frequency
    beta = problem.beta()
    amp = np.sqrt(2.0 * np.clip(np.diag(beta), 0.0, None)) / omega
    if vib.kind == "statistical":
        # the phases as given, signs included: β sees only cos ξ, but ξ_nt = +90° and −90° are floors
        # orbiting in opposite senses, which a DEM (unlike the theory) can tell apart
        phase = np.radians([-vib.phase_nt_deg, -vib.phase_ntau_deg, 0.0])
    else:  # a tensor: phases recovered from β, up to the sense of rotation (ξ_nt, ξ_nτ in [0°, 180°])
        phase = _phases_from_beta(beta)
    return BaseMotion(omega, amp, phase, np.array([1, 1, 1]))


# --- contacts --------------------------------------------------------------------------------------

#: default stiffness: a head-on collision with a bump at SPEED_FACTOR times the floor's peak speed
#: overlaps OVERLAP_TARGET σ (never softer than STIFFNESS_MIN).  Calibrated on the largest overlaps
#: measured in Fig 5.1 runs (docs/dem.md): those were 2.5-2.9 times the floor's peak speed times
#: (m/k_n)^½, so the default keeps the largest overlap near 0.7 % of σ.
SPEED_FACTOR = 3.0
OVERLAP_TARGET = 0.008
STIFFNESS_MIN = 2.0e5


def peak_floor_speed(motion: "BaseMotion") -> float:
    """(Σ_i (A_i d_i ω)²)^½ = (2 tr B)^½ for equal multipliers: the floor's speed bound (4.51)."""
    return float(np.sqrt(np.sum((motion.amplitude * motion.multiplier * motion.omega) ** 2)))


def default_stiffness(motion: "BaseMotion") -> float:
    """k_n with which an undamped head-on collision of a flow particle (mass m = π/6) with a rigid bump at
    speed v = SPEED_FACTOR × the floor's peak speed overlaps δ = v (m/k_n)^½ = OVERLAP_TARGET σ."""
    v = SPEED_FACTOR * peak_floor_speed(motion)
    return max(STIFFNESS_MIN, PARTICLE_MASS * (v / OVERLAP_TARGET) ** 2)


def damping_for_restitution(e: float, stiffness: float, m_eff: float) -> float:
    """γ (per unit m_eff) of the linear spring–dashpot giving restitution e: 2ω_0|ln e|/(π² + ln² e)^½."""
    if not 0.0 < e <= 1.0:
        raise InputError(f"restitution must lie in (0, 1], got {e}")
    L = -math.log(e)
    return 2.0 * math.sqrt(stiffness / m_eff) * L / math.sqrt(math.pi**2 + L**2)


def restitution_for_damping(gamma: float, stiffness: float, m_eff: float) -> float:
    """Inverse of :func:`damping_for_restitution`: e = exp(−γ t_c/2), t_c = π/(ω_0² − γ²/4)^½."""
    wd2 = stiffness / m_eff - 0.25 * gamma**2
    if wd2 <= 0:
        return 0.0
    return math.exp(-0.5 * gamma * math.pi / math.sqrt(wd2))


def contact_time(e: float, stiffness: float, m_eff: float) -> float:
    """t_c = (π² + ln² e)^½ / ω_0 of the linear spring–dashpot."""
    return math.sqrt(math.pi**2 + math.log(e) ** 2) / math.sqrt(stiffness / m_eff)


def discrete_restitution(gamma: float, stiffness: float, m_eff: float, dt: float, offsets: int = 8) -> float:
    """Restitution of a head-on collision stepped as LAMMPS's velocity Verlet steps it.

    The force is evaluated with the half-step velocity (``fix nve/sphere`` then ``pair granular``);
    the result is averaged over ``offsets`` positions of the first overlap within a step.
    """
    w2 = stiffness / m_eff
    out = []
    for j in range(offsets):
        v0 = -1.0
        s, v, a = -v0 * dt * (j + 0.5) / offsets, v0, 0.0  # gap s > 0 before contact
        for _ in range(100000):
            vh = v + 0.5 * dt * a
            s += dt * vh
            a = (-w2 * s - gamma * vh) if s < 0.0 else 0.0
            v = vh + 0.5 * dt * a
            if s > 0.0 and v > 0.0:
                break
        out.append(v / -v0)
    return float(np.mean(out))


def calibrated_damping(e: float, stiffness: float, m_eff: float, dt: float) -> float:
    """γ whose discrete (velocity-Verlet, step dt) head-on collision restitutes exactly e (bisection)."""
    g0 = damping_for_restitution(e, stiffness, m_eff)
    if e == 1.0:
        return 0.0
    lo, hi = 0.5 * g0, 1.5 * g0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if discrete_restitution(mid, stiffness, m_eff, dt) > e else (lo, mid)
    return 0.5 * (lo + hi)


# --- geometry -------------------------------------------------------------------------------------

def bump_lattice(problem: Problem) -> tuple[np.ndarray, np.ndarray, float]:
    """Lattice vectors a, b in σ and the bump diameter d = σ/r; InputError for boundaries without bumps."""
    bnd = problem.boundary
    kind = getattr(bnd, "kind", None)
    if kind not in ("square", "skew"):
        raise InputError(f"the DEM builds bump arrays (boundary kinds 'square', 'skew'); '{kind}' is not supported")
    st = bnd.spacing_t
    sa = bnd.spacing_t if kind == "square" else bnd.spacing_alpha
    angle = 90.0 if kind == "square" else bnd.angle_deg
    if st <= -1.0 or sa <= -1.0 or angle == 0.0:
        raise InputError("ridges (a spacing of -1 or angle_deg = 0) are continuous humps that spheres cannot "
                         "represent; the DEM supports bump arrays with spacings > -1 and angle_deg > 0")
    d = 1.0 / bnd.size_ratio
    lat = BumpLattice.from_spacings(st, sa, math.radians(angle))
    return lat.a * d, lat.b * d, d


def supercell(a: np.ndarray, b: np.ndarray, options: DEMOptions) -> tuple[int, int, float, float, float]:
    """(n_t, n_α, L_x, L_y, xy-tilt) of the periodic box: n_t a along x, n_α b (reduced) as the second side."""
    if options.cells is not None:
        n1, n2 = options.cells
        if n1 < 1 or n2 < 1:
            raise InputError(f"dem.cells must be positive, got {options.cells}")
    else:
        n1 = max(1, math.ceil(options.min_width / a[0] - 1e-9))
        n2 = max(1, math.ceil(options.min_width / b[1] - 1e-9))
    Lx, Ly = n1 * a[0], n2 * b[1]
    xy = n2 * b[0]
    xy -= Lx * round(xy / Lx)  # the same periodic lattice, tilt within ±L_x/2
    if abs(xy) < 1e-12:
        xy = 0.0
    for side, length in (("x (t)", Lx), ("y", Ly)):
        if length < 2.0 + 2 * options.skin:
            raise InputError(f"the periodic box is {length:.3g} σ along {side}, too small for one lattice cell "
                             "of contacts; raise dem.min_width or dem.cells")
    return n1, n2, Lx, Ly, xy


@dataclass
class DEMSetup:
    """Everything the run needs: numbers, positions and the LAMMPS commands."""

    problem: Problem
    options: DEMOptions
    motion: BaseMotion
    cells: tuple[int, int]
    box: tuple[float, float, float]  # L_x, L_y, xy tilt
    bump_diameter: float
    bump_positions: np.ndarray  # (n, 3) mean positions
    particle_positions: np.ndarray  # (N, 3) initial
    stiffness: float
    gamma_pp: float
    gamma_pw: float
    contact_time: float
    dt: float
    steps_per_period: int
    info: dict = field(default_factory=dict)

    @property
    def area(self) -> float:
        return self.box[0] * self.box[1]

    @property
    def n_particles(self) -> int:
        return len(self.particle_positions)

    @property
    def mass_holdup(self) -> float:
        """m_t actually simulated, N (π/6)/A."""
        return self.n_particles * PARTICLE_VOLUME / self.area

    # --- LAMMPS input ---------------------------------------------------------------------------
    def create_commands(self) -> str:
        """Box, atoms and initial velocities (a fresh start; a resumed run reads a restart instead)."""
        Lx, Ly, xy = self.box
        d = self.bump_diameter
        zlo = -d - 1.0
        zhi = max(float(self.particle_positions[:, 2].max()) + 2.0, 5.0)
        lines = ["# granmodel.dem: fresh start", "units lj", "atom_style sphere", "dimension 3",
                 "boundary p p m", "atom_modify map array", "comm_modify vel yes"]
        if xy == 0.0:
            lines.append(f"region box block 0 {_f(Lx)} 0 {_f(Ly)} {_f(zlo)} {_f(zhi)}")
        else:
            lines.append(f"region box prism 0 {_f(Lx)} 0 {_f(Ly)} {_f(zlo)} {_f(zhi)} {_f(xy)} 0 0")
        lines.append("create_box 2 box")
        for x, y, z in self.bump_positions:
            lines.append(f"create_atoms {BUMP} single {_f(x)} {_f(y)} {_f(z)} remap yes")
        for x, y, z in self.particle_positions:
            lines.append(f"create_atoms {FLOW} single {_f(x)} {_f(y)} {_f(z)} remap yes")
        lines += [f"set type {FLOW} diameter 1.0", f"set type {FLOW} density 1.0",
                  f"set type {BUMP} diameter {_f(d)}", f"set type {BUMP} density 1.0",
                  f"group flow type {FLOW}", f"group bumps type {BUMP}",
                  f"velocity flow create 1.0 {self.options.seed} loop geom dist gaussian", "reset_timestep 0"]
        return "\n".join(x for x in lines if x) + "\n"

    def model_commands(self) -> str:
        """Groups, contacts, gravity, integration and the base motion (after create or read_restart)."""
        m = self.motion
        w = m.multiplier * m.omega
        names = ("x", "y", "z")
        lines = ["# granmodel.dem: model", f"group flow type {FLOW}", f"group bumps type {BUMP}",
                 self.contact_commands(),
                 "fix integrate flow nve/sphere",
                 "fix gravity flow gravity 1.0 vector 0 0 -1",
                 "fix rigid_bumps bumps freeze"]
        for i, c in enumerate(names):
            lines.append(f"variable d{c} equal {_f(-m.amplitude[i])}*cos({_f(w[i])}*time+({_f(m.phase[i])}))")
            lines.append(f"variable v{c} equal {_f(m.amplitude[i] * w[i])}*sin({_f(w[i])}*time+({_f(m.phase[i])}))")
        lines.append("fix base bumps move variable v_dx v_dy v_dz v_vx v_vy v_vz")
        lines += ["compute pairdist all pair/local dist", "compute pairtype all property/local ptype1 ptype2",
                  "thermo_style custom step time atoms ke", "thermo 0"]
        return "\n".join(lines) + "\n"

    def contact_commands(self) -> str:
        """Pair style and coefficients (linear spring–dashpot, frictionless), neighbour lists, time step."""
        k = self.stiffness
        lines = ["pair_style granular",
                 f"pair_coeff {FLOW} {FLOW} hooke {_f(k)} {_f(self.gamma_pp)} tangential linear_nohistory 0.0 0.0 "
                 "damping mass_velocity",
                 f"pair_coeff {FLOW} {BUMP} hooke {_f(k)} {_f(self.gamma_pw)} tangential linear_nohistory 0.0 0.0 "
                 "damping mass_velocity",
                 f"pair_coeff {BUMP} {BUMP} hooke {_f(k)} 0.0 tangential linear_nohistory 0.0 0.0 "
                 "damping mass_velocity",
                 f"neighbor {_f(self.options.skin)} bin",
                 f"neigh_modify delay 0 every 1 check yes exclude type {BUMP} {BUMP}",
                 f"timestep {_f(self.dt)}"]
        return "\n".join(lines)

    def collision_input(self, kind: str, speed: float = 1.0, phase: float = 0.5) -> tuple[str, int]:
        """A head-on collision of a flow particle (moving down at ``speed``) with another flow particle
        (``kind`` 'pp', at rest, free) or with a rigid bump ('pw'); returns (input, steps to separation).

        The first overlap falls a fraction ``phase`` of a step into the step (the restitution of a
        discretely stepped contact depends on it by O(dt/t_c); averaged over phases it is e)."""
        if kind not in ("pp", "pw"):
            raise InputError(f"collision kind is 'pp' or 'pw', got {kind!r}")
        d = self.bump_diameter
        other = FLOW if kind == "pp" else BUMP
        reach = 0.5 + (0.5 if kind == "pp" else 0.5 * d)
        gap = speed * self.dt * (5.0 + phase)  # a few steps of approach
        z1 = reach + gap
        lines = ["units lj", "atom_style sphere", "dimension 3", "boundary f f f", "atom_modify map array",
                 "comm_modify vel yes", f"region box block -3 3 -3 3 {_f(-d - 1)} {_f(z1 + 2)}", "create_box 2 box",
                 f"create_atoms {other} single 0 0 0", f"create_atoms {FLOW} single 0 0 {_f(z1)}",
                 f"set type {FLOW} diameter 1.0", f"set type {FLOW} density 1.0",
                 f"set type {BUMP} diameter {_f(d)}", f"set type {BUMP} density 1.0",
                 f"group flow type {FLOW}", f"group bumps type {BUMP}", "velocity all set 0 0 0",
                 f"set atom 2 vz {_f(-speed)}", self.contact_commands(), "fix integrate flow nve/sphere"]
        if kind != "pp":
            lines.append("fix rigid_bumps bumps freeze")
        steps = int(math.ceil((2 * gap / speed + 2.0 * self.contact_time) / self.dt))
        return "\n".join(x for x in lines if x) + "\n", steps

    def input_text(self) -> str:
        """The complete input of a fresh run (for reading and for running under ``lmp -in``)."""
        return self.create_commands() + self.model_commands()


def _initial_positions(n: int, Lx: float, Ly: float, xy: float, z0: float, seed: int) -> np.ndarray:
    """n centres on a loose grid (spacing ≥ 1.1σ in every direction) in layers from z0 upward."""
    spacing = 1.1
    nx, ny = max(1, int(Lx // spacing)), max(1, int(Ly // spacing))
    per_layer = nx * ny
    layers = math.ceil(n / per_layer)
    pts = []
    for k in range(layers):
        for j in range(ny):
            for i in range(nx):
                u, v = (i + 0.5) / nx, (j + 0.5) / ny
                pts.append((u * Lx + v * xy, v * Ly, z0 + k * spacing))
    pts = np.array(pts[:n])
    rng = np.random.default_rng(seed)
    pts[:, 2] += rng.uniform(0.0, 0.02, size=n)  # break the grid's symmetry, never downward
    return pts


def build(problem: Problem, options: DEMOptions | dict | None = None) -> DEMSetup:
    """The DEM of ``problem``: geometry, particle number, base motion, contacts and time step."""
    options = DEMOptions.model_validate(options or {}) if not isinstance(options, DEMOptions) else options
    options.check()
    if problem.bed.inclination_deg != 0.0:
        raise InputError("the DEM builds horizontal floors only (bed.inclination_deg = 0)")
    motion = base_motion(problem, options)
    a, b, d = bump_lattice(problem)
    n1, n2, Lx, Ly, xy = supercell(a, b, options)
    sites = np.array([i * a + j * b for j in range(n2) for i in range(n1)])
    # wrap into the (possibly tilted) box: y in [0, Ly), then x in [y xy/Ly, y xy/Ly + Lx)
    y = sites[:, 1] - Ly * np.floor(sites[:, 1] / Ly + 1e-12)
    shift = y * xy / Ly
    x = sites[:, 0] - shift
    x = x - Lx * np.floor(x / Lx + 1e-12) + shift
    bumps = np.column_stack([x, y, np.full(len(sites), -0.5 * d)])

    area = Lx * Ly
    n = int(round(problem.bed.mass_holdup * area / PARTICLE_VOLUME))
    if n < 1:
        raise InputError("the box holds no particle at this mass_holdup; raise dem.min_width")
    z0 = float(np.abs(motion.amplitude[2])) + 0.5 + options.start_gap
    particles = _initial_positions(n, Lx, Ly, xy, z0, options.seed)

    e, e_w = problem.particles.restitution, problem.boundary.restitution
    k = options.stiffness if options.stiffness is not None else default_stiffness(motion)
    m_pp, m_pw = 0.5 * PARTICLE_MASS, PARTICLE_MASS
    tc = min(contact_time(e, k, m_pp), contact_time(e_w, k, m_pw))
    steps = math.ceil(motion.period / (tc / options.steps_per_contact))
    steps = options.samples_per_period * math.ceil(steps / options.samples_per_period)
    dt = motion.period / steps
    g_pp = calibrated_damping(e, k, m_pp, dt)
    g_pw = calibrated_damping(e_w, k, m_pw, dt)
    info = {"damping_continuous_pp": damping_for_restitution(e, k, m_pp),
            "damping_continuous_pw": damping_for_restitution(e_w, k, m_pw)}
    return DEMSetup(problem, options, motion, (n1, n2), (Lx, Ly, xy), d, bumps, particles, k, g_pp, g_pw, tc,
                    dt, steps, info)


def describe(setup: DEMSetup) -> dict:
    """The mapping's numbers (JSON-ready) for the result file and ``docs/dem.md``."""
    m = setup.motion
    return {"n_particles": setup.n_particles, "n_bumps": len(setup.bump_positions), "cells": list(setup.cells),
            "box": {"Lx": setup.box[0], "Ly": setup.box[1], "xy": setup.box[2]}, "area": setup.area,
            "mass_holdup_requested": setup.problem.bed.mass_holdup, "mass_holdup_simulated": setup.mass_holdup,
            "bump_diameter": setup.bump_diameter, "omega": m.omega, "period": m.period,
            "amplitude_t_tau_n": m.amplitude.tolist(), "phase_deg_t_tau_n": np.degrees(m.phase).tolist(),
            "multiplier_t_tau_n": m.multiplier.tolist(), "beta_target": setup.problem.beta().tolist(),
            "beta_motion": m.B().tolist(), "stiffness": setup.stiffness, "gamma_pp": setup.gamma_pp,
            "gamma_pw": setup.gamma_pw, "contact_time": setup.contact_time, "dt": setup.dt,
            "steps_per_period": setup.steps_per_period, **setup.info}
