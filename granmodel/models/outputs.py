"""What every model's evaluator offers the :class:`~granmodel.solution.Solution` (shared code).

A model's ``outputs(compiled, X, p, setup)`` returns an :class:`Outputs`: summary, profiles,
identities, any profile field at any height, the local state at a height, and the pieces the
pipeline needs (warm-start fields, re-packing onto another mesh for the error estimate).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from functools import cached_property, lru_cache

import numpy as np
from scipy.optimize import brentq

from granmodel.models.base import Output
from granmodel.units import DEGREE, ENERGY_FLUX, MASS_FLOW, MASS_PER_AREA, SIGMA, TEMPERATURE, VELOCITY

MASS_FRACTION_HEIGHT = 0.99  # β: height below which 99 % of m_t lies (Fig 5.1 dots)
TOP_VOLUME_FRACTION = 1e-6  # "top" values where the bed is a continuum no longer: ν = 1e-6 (Ch 5)

FLUX = ENERGY_FLUX
__all__ = ["COMMON_PROFILES", "COMMON_SUMMARY", "DEGREE", "FLUX", "MASS_FLOW", "MASS_PER_AREA", "SIGMA",
           "TEMPERATURE", "VELOCITY", "Outputs", "gauss_points", "slip_direction_deg", "summary_change"]
COMMON_SUMMARY = (
    Output("T_sqrt_base", "square root of the granular temperature at the floor", VELOCITY, r"$T^{1/2}(0)$"),
    Output("T_sqrt_top", "square root of the granular temperature at the top", VELOCITY, r"$T^{1/2}_{top}$"),
    Output("T_base", "granular temperature at the floor", TEMPERATURE, r"$T(0)$"),
    Output("T_top", "granular temperature at the top", TEMPERATURE, r"$T_{top}$"),
    Output("nu_base", "volume fraction at the floor", symbol=r"$\nu(0)$"),
    Output("nu_max", "largest volume fraction", symbol=r"$\nu_{max}$"),
    Output("beta_d", "height of the densest layer", SIGMA, r"$\beta_d$"),
    Output("beta", f"height below which {MASS_FRACTION_HEIGHT:.0%} of the mass lies", SIGMA, r"$\beta$"),
    Output("u_t", "mean velocity along t at the floor (the slip)", VELOCITY, r"$u_t(0)$"),
    Output("u_tau", "mean velocity along τ at the floor", VELOCITY, r"$u_\tau(0)$"),
    Output("slip", "magnitude of the slip", VELOCITY, r"$|u(0)|$"),
    Output("slip_direction_deg", "direction of the slip from t toward τ", DEGREE, r"$\arg u(0)$"),
    Output("q_base", "energy flux q = Q_3ii into the bed at the floor", FLUX, r"$q(0)$"),
)
COMMON_PROFILES = (
    Output("z", "height above the floor", SIGMA, r"$z$"),
    Output("m", "mass per unit area below z", MASS_PER_AREA, r"$m$"),
    Output("nu", "volume fraction", symbol=r"$\nu$"),
    Output("T", "granular temperature", TEMPERATURE, r"$T$"),
    Output("T_sqrt", "square root of the granular temperature", VELOCITY, r"$T^{1/2}$"),
    Output("q", "flux of tr K, q = Q_3ii", FLUX, r"$q$"),
    Output("u_t", "mean velocity along t", VELOCITY, r"$u_t$"),
    Output("u_tau", "mean velocity along τ", VELOCITY, r"$u_\tau$"),
)


@lru_cache(maxsize=None)
def _leggauss(order: int) -> tuple:
    nodes, weights = np.polynomial.legendre.leggauss(order)  # on [−1, 1]; an eigenproblem: once per order
    nodes.flags.writeable = weights.flags.writeable = False  # shared by every caller
    return nodes, weights


def gauss_points(mesh: np.ndarray, order: int):
    """Gauss–Legendre nodes and weights of ``order`` points on every mesh interval (ravelled)."""
    g, wgl = _leggauss(order)
    a, b = mesh[:-1], mesh[1:]
    nodes = (0.5 * (b - a)[:, None] * (g[None, :] + 1.0) + a[:, None]).ravel()
    weights = (0.5 * (b - a)[:, None] * wgl[None, :]).ravel()
    return nodes, weights


def slip_direction_deg(u_t: float, u_tau: float, w0: float) -> float:
    """Direction of the floor velocity from t toward τ (degrees); 0 when the slip is below round-off of a
    symmetric drive, 1e-12 max(T^½(0), 1)."""
    resolved = math.hypot(u_t, u_tau) > 1e-12 * max(float(w0), 1.0)  # math on numbers: numpy's scalar calls cost µs
    return math.degrees(math.atan2(u_tau, u_t)) if resolved else 0.0


def summary_change(summary: dict, other: dict, keys, velocity_keys, velocity_floor: float, mass_holdup: float) -> float:
    """Max relative change of ``keys`` between two summaries; the four ``u_*`` keys of ``velocity_keys``
    relative to the largest of them and the mass flows to the larger flow, each at least ``velocity_floor``
    T^½(0) (× m_t for flows): in a motionless bed u is zero only to the Newton tolerance."""
    floor = velocity_floor * summary["T_sqrt_base"]
    scale_u = max(max(abs(summary[k]) for k in velocity_keys if k.startswith("u_")), floor)
    scale_flow = max(abs(summary["mass_flow_t"]), abs(summary["mass_flow_tau"]), floor * mass_holdup)
    errs = [abs(summary[k] - other[k]) / max(abs(summary[k]), 1e-12) for k in keys]
    errs += [abs(summary[k] - other[k]) / (scale_flow if k.startswith("mass") else scale_u) for k in velocity_keys]
    return float(max(errs))


class Outputs(ABC):
    """Evaluate a collocation solution X of a model at any value of its coordinate or height."""

    def __init__(self, model, compiled, X, p, setup):
        self.model, self.compiled, self.X, self.p, self.setup = model, compiled, X, p, setup
        self.m_t, self.e = float(setup.mass_holdup), float(setup.restitution)

    @cached_property
    def _interp(self):
        """The collocation polynomials of X (:meth:`CollocationProblem.interpolant`), made on first use: a sweep
        point whose summary is compiled never evaluates them."""
        return self.compiled.interpolant(self.X)

    @property
    @abstractmethod
    def coordinate_top(self) -> float:
        """Largest coordinate value at which heights are finite (profiles end there)."""

    @abstractmethod
    def height(self, c) -> np.ndarray:
        """z at coordinate values c."""

    @abstractmethod
    def profile_fields(self, c) -> dict:
        """Every profile field (the keys of :meth:`profiles`) at coordinate values c."""

    @abstractmethod
    def summary(self) -> dict:
        """Every declared summary key (``model.summary_outputs``) as a float."""

    @abstractmethod
    def profiles(self) -> dict:
        """Every declared profile field (``model.profile_outputs``) on a dense grid from the floor up."""

    @abstractmethod
    def identities(self, profiles: dict) -> dict:
        """Relative residuals of the model's conservation identities, by name (``profiles`` as returned by
        :meth:`profiles`)."""

    @abstractmethod
    def local_state_at(self, c: float) -> dict:
        """ν, G, T, K̂ (3×3), ∇T, e at coordinate value c."""

    @abstractmethod
    def fields_at_mass(self, x, names) -> dict:
        """Fields ``names`` at mass fractions x < 1 (no heights: cheap)."""

    @abstractmethod
    def warm_start_fields(self, c):
        """The fields a model of the same kind warm-starts from, at coordinate values c."""

    @abstractmethod
    def pack_onto(self, compiled) -> np.ndarray:
        """This solution as unknowns of another discretisation of the same model."""

    # --- shared ---------------------------------------------------------------------------------
    def coordinate_at_height(self, z: float) -> float:
        """The coordinate value at height z (ValueError outside the solved bed)."""
        lo, hi = float(self.compiled.mesh[0]), float(self.coordinate_top)
        top = float(self.height(np.array([hi]))[0])
        if not 0.0 <= z <= top:
            raise ValueError(f"height z = {z:g} outside the solved bed [0, {top:.6g}]")
        if z == 0.0:
            return lo
        return float(brentq(lambda c: float(self.height(np.array([c]))[0]) - z, lo, hi, xtol=1e-14))

    def evaluate(self, name: str, z: np.ndarray) -> np.ndarray:
        """Profile field ``name`` at heights z (shape of z); KeyError listing the fields for an unknown name."""
        c = np.array([self.coordinate_at_height(float(v)) for v in np.ravel(z)])
        fields = self.profile_fields(c)
        if name not in fields:
            raise KeyError(f"no profile field '{name}'; fields: {', '.join(fields)}")
        return np.asarray(fields[name]).reshape(np.shape(z))

    def local_state(self, z: float) -> dict:
        """:meth:`local_state_at` the coordinate of height z."""
        return self.local_state_at(self.coordinate_at_height(z))
