"""Physical units of granmodel's inputs and outputs (through pint).

The theory is dimensionless: lengths in particle diameters σ, velocities in (σg)^½, temperatures
(mean squared velocity fluctuations) in σg, densities in ρ_p, so that a mass per unit floor area is in
ρ_p σ, a mass flow per unit width in ρ_p σ (σg)^½, a pressure in ρ_p σ g and an energy flux in
ρ_p (σg)^{3/2} (thesis Sections 3.1, 4.1; docs/reconstructions.md).  Every reported quantity declares
its scale as such a string (:class:`granmodel.models.base.Output`), written with the symbols

    σ (particle diameter), g (gravity), ρ_p (material density of the particles)

combined by products (a space), quotients (``/``), parentheses and exponents (``^½``, ``^{3/2}``,
``^2``, ``^{-1}``).  :func:`parse_scale` reads such a string into exponents of σ, g and ρ_p, and
:class:`Scales` (the σ, g and ρ_p of a problem, from ``particles.diameter_m``,
``particles.density_kg_m3`` and ``bed.gravity_m_s2``) turns a dimensionless number into a pint
Quantity in SI units.  Scales that need ρ_p are unavailable (:class:`UnitsUnavailable`) when the
problem gives no density; every scale is unavailable without a diameter.

``ureg`` is pint's application registry, so Quantities from granmodel combine with a user's own.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

from granmodel.errors import InputError

if TYPE_CHECKING:
    import pint


def _ureg():
    """pint's application registry, imported on first use: pint (and what it imports) adds ~0.4 s to
    ``import granmodel``, which a solve given plain numbers never needs."""
    import pint

    return pint.get_application_registry()


def __getattr__(name: str):
    """``ureg`` (pint's application registry) and ``Quantity`` (its Quantity class), made on first use."""
    if name == "ureg":
        return _ureg()
    if name == "Quantity":
        return _ureg().Quantity
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

#: The symbols a scale string may use, with the SI unit each stands for.
BASE_SYMBOLS = {"σ": "m", "g": "m/s**2", "ρ_p": "kg/m**3"}

#: The SI unit granmodel reports for each dimensionality (the others: pint's base units).
PREFERRED_UNITS = ("m", "m/s", "m**2/s**2", "kg/m**2", "kg/(m*s)", "Pa", "W/m**2", "1/s", "s", "m/s**2",
                   "kg/m**3", "Pa*s", "1/m")

#: Named scales used by the built-in models (strings, exactly as declared in their outputs).
SIGMA, VELOCITY, TEMPERATURE = "σ", "(σg)^½", "σg"
MASS_PER_AREA, MASS_FLOW, PRESSURE, ENERGY_FLUX = "ρ_p σ", "ρ_p σ (σg)^½", "ρ_p σ g", "ρ_p (σg)^{3/2}"
DIMENSIONLESS, DEGREE = "1", "degree"

_TOKEN = re.compile(r"\s*(?:(?P<sym>ρ_p|σ|g)|(?P<num>\d+)|(?P<op>[()/*^])|(?P<exp>½|\{[-+]?\d+(?:/\d+)?\}|"
                    r"[-+]?\d+(?:/\d+)?))")


class UnitsUnavailable(InputError):
    """A dimensional value was asked for a problem that lacks the particle size (or density)."""


def _tokens(text: str):
    pos, out = 0, []
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise ValueError(f"scale '{text}': cannot read '{text[pos:]}' (symbols σ, g, ρ_p; '/', '^', '(', ')')")
        pos = m.end()
        kind = m.lastgroup
        out.append((kind, m.group(kind)))
    return out


def _exponent(tok: str) -> Fraction:
    tok = tok.strip("{}")
    return Fraction(1, 2) if tok == "½" else Fraction(tok)


def parse_scale(scale: str) -> dict:
    """Exponents of σ, g and ρ_p in ``scale`` (e.g. "ρ_p σ (σg)^½" → {σ: 3/2, g: 1/2, ρ_p: 1}).

    "1" and "" are dimensionless; "degree" is an angle (no exponents, reported in degrees).
    :class:`ValueError` names what cannot be read.
    """
    if scale.strip() in ("", DIMENSIONLESS, DEGREE):
        return {s: Fraction(0) for s in BASE_SYMBOLS}
    tokens = _tokens(scale)
    pos = 0

    def factor():
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError(f"scale '{scale}': ends early")
        kind, tok = tokens[pos]
        if kind == "sym":
            pos += 1
            powers = {s: Fraction(int(s == tok)) for s in BASE_SYMBOLS}
        elif kind == "num" and tok == "1":
            pos += 1
            powers = {s: Fraction(0) for s in BASE_SYMBOLS}
        elif (kind, tok) == ("op", "("):
            pos += 1
            powers = product()
            if pos >= len(tokens) or tokens[pos] != ("op", ")"):
                raise ValueError(f"scale '{scale}': unbalanced parenthesis")
            pos += 1
        else:
            raise ValueError(f"scale '{scale}': unexpected '{tok}'")
        if pos < len(tokens) and tokens[pos] == ("op", "^"):
            pos += 1
            if pos >= len(tokens) or tokens[pos][0] not in ("exp", "num"):
                raise ValueError(f"scale '{scale}': '^' needs an exponent")
            power = _exponent(tokens[pos][1])
            pos += 1
            powers = {s: p * power for s, p in powers.items()}
        elif pos < len(tokens) and tokens[pos][0] == "exp" and tokens[pos][1] == "½":
            pos += 1
            powers = {s: p / 2 for s, p in powers.items()}
        return powers

    def product():
        nonlocal pos
        powers = factor()
        while pos < len(tokens) and tokens[pos] != ("op", ")"):
            sign = 1
            if tokens[pos] == ("op", "/"):
                sign, pos = -1, pos + 1
            elif tokens[pos] == ("op", "*"):
                pos += 1
            nxt = factor()
            powers = {s: p + sign * nxt[s] for s, p in powers.items()}
        return powers

    powers = product()
    if pos != len(tokens):
        raise ValueError(f"scale '{scale}': unexpected '{tokens[pos][1]}'")
    return powers


def preferred_unit(dimensionality) -> str | None:
    """The unit of :data:`PREFERRED_UNITS` with this dimensionality (None: none listed)."""
    ureg = _ureg()
    for unit in PREFERRED_UNITS:
        if ureg.Unit(unit).dimensionality == dimensionality:
            return unit
    return None


def si_unit(scale: str) -> str:
    """The SI unit (pint's short pretty form, e.g. 'm/s', 'kg/m/s') of a quantity with ``scale``."""
    if scale.strip() == DEGREE:
        return "°"
    powers = parse_scale(scale)
    if not any(powers.values()):
        return ""
    ureg = _ureg()
    unit = ureg.Unit("dimensionless")
    for sym, p in powers.items():
        unit = unit * ureg.Unit(BASE_SYMBOLS[sym]) ** float(p)
    target = preferred_unit(unit.dimensionality)
    return f"{ureg.Unit(target) if target else unit:~P}"


@dataclass(frozen=True)
class Scales:
    """The dimensional scales of one problem: σ (m), g (m/s²) and, when known, ρ_p (kg/m³)."""

    diameter_m: float
    gravity_m_s2: float
    density_kg_m3: float | None = None

    @classmethod
    def of(cls, problem) -> "Scales | None":
        """The scales of ``problem`` (a Problem), or None when it gives no particle diameter."""
        particles = problem.particles
        if particles.diameter_m is None:
            return None
        return cls(float(particles.diameter_m), float(problem.bed.gravity_m_s2), particles.density_kg_m3)

    def unit_quantity(self, scale: str) -> pint.Quantity:
        """One unit of ``scale`` as a pint Quantity in the preferred SI unit (e.g. (σg)^½ = 0.14 m/s)."""
        Q = _ureg().Quantity
        if scale.strip() == DEGREE:
            return Q(1.0, "degree")
        powers = parse_scale(scale)
        if powers["ρ_p"] and self.density_kg_m3 is None:
            raise UnitsUnavailable(f"a quantity in {scale} needs the material density: set particles.density_kg_m3")
        values = {"σ": Q(self.diameter_m, "m"), "g": Q(self.gravity_m_s2, "m/s**2"),
                  "ρ_p": Q(self.density_kg_m3 or 1.0, "kg/m**3")}
        q = Q(1.0)
        for sym, p in powers.items():
            if p:
                q = q * values[sym] ** float(p)
        target = preferred_unit(q.dimensionality)
        return q.to(target) if target else q.to_base_units()

    def to_si(self, value, scale: str) -> pint.Quantity:
        """The dimensionless ``value`` (a number or an array) of a quantity with ``scale``, in SI."""
        return value * self.unit_quantity(scale)

    def available(self, scale: str) -> bool:
        """Whether ``scale`` can be made dimensional (ρ_p scales need the density)."""
        try:
            return not parse_scale(scale)["ρ_p"] or self.density_kg_m3 is not None
        except ValueError:
            return False


def dimensional(value, unit: str, field: str = "") -> float:
    """``value`` (a number, already in ``unit``, or a string with units such as '2 mm', or a pint
    Quantity) as a number in ``unit``; :class:`ValueError` naming ``field`` (when given) and the expected
    dimension.  Anything else is returned unchanged for the caller's own number checks."""
    if not isinstance(value, str) and "pint" not in sys.modules:
        return value  # not a Quantity (pint was never imported): the caller's number checks
    import pint

    ureg = _ureg()
    expected = ureg.Unit(unit)
    what = f"{field} " if field else ""
    example = {"m": "'2 mm'", "Hz": "'40 Hz'", "m/s**2": "'9.81 m/s^2'", "kg/m**3": "'2500 kg/m^3'"}.get(unit, "")
    if isinstance(value, str):
        try:
            value = ureg.Quantity(value)
        except Exception as exc:  # noqa: BLE001 - any unreadable string (pint's parser may also raise
            # tokenize.TokenError, AssertionError or ZeroDivisionError on garbage, e.g. '(2 mm' or 'k/0')
            raise ValueError(f"{what}expects a {_dimension_name(expected)}: a number in {expected:~P} or a "
                             f"quantity such as {example or unit}; cannot read '{value}' ({exc})") from None
    if isinstance(value, pint.Quantity):
        if unit == "Hz" and any(name in ANGLE_UNITS for name, _ in value.unit_items()):
            # pint counts an angle as dimensionless (1 rpm = 2π/60 s⁻¹): an angular rate (rpm, rad/s, cycle/s) is
            # read as cycles per time, so that '2400 rpm' and '251.33 rad/s' are the cyclic frequency 40 Hz
            return float(value.to("turn/s").magnitude)
        if value.dimensionality != expected.dimensionality:
            raise ValueError(f"{what}expects a {_dimension_name(expected)} (a number in {expected:~P} or a quantity "
                             f"such as {example or unit}), got '{value:~P}' (a {_dimension_name(value.units)})")
        return float(value.to(expected).magnitude)
    return value


#: pint's angle units (dimensionless in pint): in a frequency they mean an angular rate (see dimensional).
ANGLE_UNITS = frozenset({"radian", "degree", "turn", "revolutions_per_minute", "revolutions_per_second",
                         "arcminute", "arcsecond", "gradian", "milliradian", "microradian"})


def _dimension_name(unit) -> str:
    ureg = _ureg()
    dim = ureg.Unit(unit).dimensionality
    names = {ureg.Unit("m").dimensionality: "length", ureg.Unit("Hz").dimensionality: "frequency",
             ureg.Unit("m/s**2").dimensionality: "acceleration", ureg.Unit("kg/m**3").dimensionality: "density",
             ureg.Unit("kg/m**2").dimensionality: "mass per unit area", ureg.Unit("kg").dimensionality: "mass",
             ureg.Unit("s").dimensionality: "time", ureg.Unit("m/s").dimensionality: "velocity",
             ureg.Unit("m**2").dimensionality: "area"}
    return names.get(dim, str(dim) if dim else "dimensionless number")


def mass_holdup_from_areal_mass(kg_m2: float, diameter_m: float, density_kg_m3: float) -> float:
    """m_t (σ, (4.50)) of a hold-up given as mass per unit floor area: m_t = M/(ρ_p σ)."""
    return kg_m2 / (density_kg_m3 * diameter_m)


#: Solid volume per unit floor area of one "layer" (N σ²/A = 1 particle per σ² of floor), in σ.
LAYER_MASS_HOLDUP = math.pi / 6.0


def mass_holdup_from_layers(layers: float) -> float:
    """m_t (σ) of ``layers`` particle layers, F = N σ²/A (particles per σ² of floor): m_t = F π/6."""
    return layers * LAYER_MASS_HOLDUP


def _mathtext_scale(scale: str) -> str:
    """A scale string in mathtext: (σg)^½ → $(\\sigma g)^{1/2}$."""
    text = scale.replace("ρ_p", r"\rho_p ").replace("σ", r"\sigma ").replace("^½", "^{1/2}")
    text = re.sub(r"\s+", " ", text).replace(" )", ")").replace(" /", "/").replace(" ^", "^").strip()
    return f"${text}$"


def axis_label(output, si: bool = False) -> str:
    """'symbol [unit]' for a plot axis of ``output`` (an :class:`~granmodel.models.base.Output`): the SI
    unit if ``si``, else the dimensionless scale (e.g. '$u_t$ [$(\\sigma g)^{1/2}$]', '$u_t$ [m/s]')."""
    symbol = output.symbol or output.name
    if output.scale.strip() == DEGREE:
        return f"{symbol} [°]"
    if not any(parse_scale(output.scale).values()):
        return symbol
    return f"{symbol} [{si_unit(output.scale) if si else _mathtext_scale(output.scale)}]"
