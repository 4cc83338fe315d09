"""Boundary vibrations and their second moment β = B/(σg) (Sections 4.3 and 5.1).

Tensor components are ordered (t, τ, n) = (x1, x2, x3) throughout granmodel.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Discriminator, Field, Tag, field_validator

from granmodel.parameters.particles import STANDARD_GRAVITY, Particles
from granmodel.parameters.types import Dimensional, InputModel, Integer, Phase, Real

MAX_ENERGY = 1e6  # E = tr(β)/3: a drive a million times gravity's scale σg is beyond any model here

T, TAU, N = 0, 1, 2


def cosd(deg):
    """cos of degrees, exact (0, ±1) at multiples of 90° so that ξ = 90° gives exactly no drive."""
    if isinstance(deg, (int, float)) or np.ndim(deg) == 0:  # a number (isinstance first: np.ndim costs µs)
        deg = float(deg)
        quarter = round(deg / 90.0)
        if abs(deg - 90.0 * quarter) <= 1e-12:
            return (1.0, 0.0, -1.0, 0.0)[quarter % 4]
        return math.cos(math.radians(deg))
    return np.vectorize(cosd, otypes=[float])(deg)


def sind(deg):
    """sin of degrees, exact at multiples of 90°."""
    if isinstance(deg, (int, float)) or np.ndim(deg) == 0:
        return cosd(90.0 - float(deg))
    return cosd(90.0 - np.asarray(deg, float))


class StatisticalVibration(InputModel):
    """Total energy E = tr(β)/3 and its direction θ, φ (4.53)–(4.55), with phases ξ_nt, ξ_nτ.

    V_n² = 3E cos²θ, V_t² = 3E sin²θ cos²φ, V_τ² = 3E sin²θ sin²φ and, for vibrations at
    one frequency, β_ij = V_i V_j cos ξ_ij (5.8) with ξ_tτ = ξ_nτ − ξ_nt.
    """

    kind: Literal["statistical"] = Field("statistical", description="β from E, θ, φ and phases (4.53)–(4.55), (5.8)")
    energy: Real = Field(ge=0.0, le=MAX_ENERGY, description="E = V²/(σg), V² = tr(B)/3")
    theta_deg: Real = Field(ge=0.0, le=90.0, description="θ: 0 normal, 90 tangential (4.53)")
    phi_deg: Real = Field(0.0, ge=0.0, le=90.0, description="φ: 0 along t, 90 along τ (4.54)")
    phase_nt_deg: Phase = Field(90.0, description=(
        "ξ_nt, phase of n relative to t (any finite angle, reduced exactly into (−360, 360))"))
    phase_ntau_deg: Phase = Field(90.0, description=(
        "ξ_nτ, phase of n relative to τ (any finite angle, reduced exactly into (−360, 360))"))

    def beta(self, particles: Particles | None = None, gravity_m_s2: float = STANDARD_GRAVITY) -> np.ndarray:
        """β_ij = V_i V_j cos ξ_ij (5.8) in floats (a 3×3 of numpy element operations cost ~8 µs, once per
        validated problem: a sweep validates one per point), then one array."""
        th, ph = self.theta_deg, self.phi_deg
        scale, sin_th = math.sqrt(3.0 * self.energy), sind(th)
        v = (scale * (sin_th * cosd(ph)), scale * (sin_th * sind(ph)), scale * cosd(th))  # (t, τ, n)
        xnt, xnta = self.phase_nt_deg, self.phase_ntau_deg
        cos = [[1.0] * 3 for _ in range(3)]
        cos[N][T] = cos[T][N] = cosd(xnt)
        cos[N][TAU] = cos[TAU][N] = cosd(xnta)
        cos[T][TAU] = cos[TAU][T] = cosd(xnta - xnt)
        return np.array([[v[i] * v[j] * cos[i][j] for j in range(3)] for i in range(3)])


class HarmonicVibration(InputModel):
    """Sinusoidal floor motion ẋ_i = A_i d_i ω sin(d_i ω t + ξ_i) (4.51) mapped to B by (4.52).

    d_n = 1; d_t, d_τ are integer multipliers.  Needs ``particles.diameter_m``; g is ``bed.gravity_m_s2``.
    Frequencies and amplitudes are numbers in Hz and m, or quantities such as '40 Hz', '0.5 mm'.
    """

    kind: Literal["harmonic"] = Field("harmonic", description="β from a sinusoidal floor motion (4.51), (4.52)")
    frequency_hz: Dimensional("Hz") = Field(gt=0.0, le=1e6, description="ω/2π in Hz (or '40 Hz'), at most 1 MHz")
    amplitude_n_m: Dimensional("m") = Field(0.0, ge=0.0, le=1.0, description=(
        "A_n, normal amplitude in m (or '0.5 mm'), at most 1 m"))
    amplitude_t_m: Dimensional("m") = Field(0.0, ge=0.0, le=1.0, description=(
        "A_t, amplitude along t in m (or '0.8 mm'), at most 1 m"))
    amplitude_tau_m: Dimensional("m") = Field(0.0, ge=0.0, le=1.0, description=(
        "A_τ, amplitude along τ in m, at most 1 m"))
    multiplier_t: Integer = Field(1, ge=1, le=1000, description="d_1: the t motion has frequency d_1 ω (4.51)")
    multiplier_tau: Integer = Field(1, ge=1, le=1000, description="d_2: the τ motion has frequency d_2 ω (4.51)")
    phase_n_deg: Phase = Field(0.0, description="ξ_n (any finite angle, reduced exactly into (−360, 360))")
    phase_t_deg: Phase = Field(0.0, description="ξ_t (any finite angle, reduced exactly into (−360, 360))")
    phase_tau_deg: Phase = Field(0.0, description="ξ_τ (any finite angle, reduced exactly into (−360, 360))")

    def dimensional_B(self) -> np.ndarray:
        """B_ij = ½ A_i A_j d_i d_j ω² cos(ξ_i − ξ_j) if d_i = d_j, else 0 (4.52), in m²/s²."""
        omega = 2.0 * np.pi * self.frequency_hz
        amp = np.array([self.amplitude_t_m, self.amplitude_tau_m, self.amplitude_n_m])
        mult = np.array([self.multiplier_t, self.multiplier_tau, 1])
        phase = np.array([self.phase_t_deg, self.phase_tau_deg, self.phase_n_deg])
        vel = amp * mult * omega
        same = mult[:, None] == mult[None, :]
        return np.where(same, 0.5 * np.outer(vel, vel) * cosd(phase[:, None] - phase[None, :]), 0.0)

    def beta(self, particles: Particles | None = None, gravity_m_s2: float = STANDARD_GRAVITY) -> np.ndarray:
        if particles is None or particles.diameter_m is None:
            raise ValueError("harmonic vibration needs particles.diameter_m to form β = B/(σg)")
        return self.dimensional_B() / (particles.diameter_m * gravity_m_s2)


class TensorVibration(InputModel):
    """β = B/(σg) given directly as a symmetric positive semi-definite 3×3 matrix in (t, τ, n)."""

    kind: Literal["tensor"] = Field("tensor", description="β = B/(σg) given as a 3×3 matrix")
    beta_matrix: list[list[Real]] = Field(alias="beta", description=(
        f"3×3, rows/columns (t, τ, n); symmetric positive semi-definite, tr/3 <= {MAX_ENERGY:g}"))

    @field_validator("beta_matrix", mode="before")
    @classmethod
    def _three_by_three(cls, value):
        """The shape first (before every element is checked), so that no input is walked at length."""
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"beta must be a 3×3 list of lists of numbers, got a {type(value).__name__}")
        if len(value) != 3 or not all(isinstance(r, (list, tuple)) and len(r) == 3 for r in value):
            rows = [len(r) if isinstance(r, (list, tuple)) else type(r).__name__ for r in value[:10]]
            raise ValueError(f"beta must be a 3×3 list of lists of numbers, got {len(value)} rows {rows}")
        return value

    @field_validator("beta_matrix")
    @classmethod
    def _symmetric_psd(cls, value):
        b = np.asarray(value, float)
        if b.shape != (3, 3):
            raise ValueError(f"beta must be 3×3, got shape {b.shape}")
        if not np.all(np.isfinite(b)):
            raise ValueError("beta must be finite")
        if np.trace(b) / 3.0 > MAX_ENERGY:
            raise ValueError(f"beta must have tr(beta)/3 <= {MAX_ENERGY:g} (the energy E), got {np.trace(b) / 3.0:g}")
        scale = max(1.0, float(np.abs(b).max()))
        if np.abs(b - b.T).max() > 1e-12 * scale:
            raise ValueError("beta must be symmetric (B_ij = B_ji, (3.19))")
        low = float(np.linalg.eigvalsh(0.5 * (b + b.T)).min())
        if low < -1e-12 * scale:
            raise ValueError(
                f"beta must be positive semi-definite (a second moment, (3.19)); smallest eigenvalue {low:.3g}"
            )
        return value

    def beta(self, particles: Particles | None = None, gravity_m_s2: float = STANDARD_GRAVITY) -> np.ndarray:
        b = np.asarray(self.beta_matrix, float)
        return 0.5 * (b + b.T)


def _vibration_kind(value) -> str | None:
    if isinstance(value, dict):
        if "kind" in value:
            return value["kind"] if isinstance(value["kind"], str) else None  # None: "no valid kind"
        if "beta" in value or "beta_matrix" in value:
            return "tensor"
        if "frequency_hz" in value:
            return "harmonic"
        return "statistical"
    return getattr(value, "kind", "statistical")


Vibration = Annotated[
    Union[
        Annotated[StatisticalVibration, Tag("statistical")],
        Annotated[HarmonicVibration, Tag("harmonic")],
        Annotated[TensorVibration, Tag("tensor")],
    ],
    Discriminator(_vibration_kind),
]
