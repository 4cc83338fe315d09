"""Boundary vibrations and their second moment β = B/(σg) (Sections 4.3 and 5.1).

Tensor components are ordered (t, τ, n) = (x1, x2, x3) throughout granmodel.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator

from granmodel.parameters.particles import Particles

T, TAU, N = 0, 1, 2


def cosd(deg):
    """cos of degrees, exact (0, ±1) at multiples of 90° so that ξ = 90° gives exactly no drive."""
    if np.ndim(deg) == 0:
        deg = float(deg)
        quarter = round(deg / 90.0)
        if abs(deg - 90.0 * quarter) <= 1e-12:
            return (1.0, 0.0, -1.0, 0.0)[quarter % 4]
        return math.cos(math.radians(deg))
    return np.vectorize(cosd, otypes=[float])(deg)


def sind(deg):
    """sin of degrees, exact at multiples of 90°."""
    return cosd(90.0 - np.asarray(deg, float)) if np.ndim(deg) else cosd(90.0 - float(deg))


class StatisticalVibration(BaseModel):
    """Total energy E = tr(β)/3 and its direction θ, φ (4.53)–(4.55), with phases ξ_nt, ξ_nτ.

    V_n² = 3E cos²θ, V_t² = 3E sin²θ cos²φ, V_τ² = 3E sin²θ sin²φ and, for vibrations at
    one frequency, β_ij = V_i V_j cos ξ_ij (5.8) with ξ_tτ = ξ_nτ − ξ_nt.
    """

    model_config = ConfigDict(extra="forbid")

    kind: Literal["statistical"] = "statistical"
    energy: float = Field(ge=0.0, description="E = V²/(σg), V² = tr(B)/3")
    theta_deg: float = Field(ge=0.0, le=90.0, description="θ: 0 normal, 90 tangential (4.53)")
    phi_deg: float = Field(0.0, ge=0.0, le=90.0, description="φ: 0 along t, 90 along τ (4.54)")
    phase_nt_deg: float = Field(90.0, description="ξ_nt, phase of n relative to t")
    phase_ntau_deg: float = Field(90.0, description="ξ_nτ, phase of n relative to τ")

    def beta(self, particles: Particles | None = None) -> np.ndarray:
        th, ph = self.theta_deg, self.phi_deg
        v = np.sqrt(3.0 * self.energy) * np.array([sind(th) * cosd(ph), sind(th) * sind(ph), cosd(th)])
        xnt, xnta = self.phase_nt_deg, self.phase_ntau_deg
        cos = np.ones((3, 3))
        cos[N, T] = cos[T, N] = cosd(xnt)
        cos[N, TAU] = cos[TAU, N] = cosd(xnta)
        cos[T, TAU] = cos[TAU, T] = cosd(xnta - xnt)
        return np.outer(v, v) * cos


class HarmonicVibration(BaseModel):
    """Sinusoidal floor motion ẋ_i = A_i d_i ω sin(d_i ω t + ξ_i) (4.51) mapped to B by (4.52).

    d_n = 1; d_t, d_τ are integer multipliers.  Needs ``particles.diameter_m``.
    """

    model_config = ConfigDict(extra="forbid")

    kind: Literal["harmonic"] = "harmonic"
    frequency_hz: float = Field(gt=0.0, description="ω/2π")
    amplitude_n_m: float = Field(0.0, ge=0.0)
    amplitude_t_m: float = Field(0.0, ge=0.0)
    amplitude_tau_m: float = Field(0.0, ge=0.0)
    multiplier_t: int = Field(1, ge=1, description="d_1")
    multiplier_tau: int = Field(1, ge=1, description="d_2")
    phase_n_deg: float = 0.0
    phase_t_deg: float = 0.0
    phase_tau_deg: float = 0.0
    gravity_m_s2: float = Field(9.81, gt=0.0)

    def dimensional_B(self) -> np.ndarray:
        """B_ij = ½ A_i A_j d_i d_j ω² cos(ξ_i − ξ_j) if d_i = d_j, else 0 (4.52), in m²/s²."""
        omega = 2.0 * np.pi * self.frequency_hz
        amp = np.array([self.amplitude_t_m, self.amplitude_tau_m, self.amplitude_n_m])
        mult = np.array([self.multiplier_t, self.multiplier_tau, 1])
        phase = np.array([self.phase_t_deg, self.phase_tau_deg, self.phase_n_deg])
        vel = amp * mult * omega
        same = mult[:, None] == mult[None, :]
        return np.where(same, 0.5 * np.outer(vel, vel) * cosd(phase[:, None] - phase[None, :]), 0.0)

    def beta(self, particles: Particles | None = None) -> np.ndarray:
        if particles is None or particles.diameter_m is None:
            raise ValueError("harmonic vibration needs particles.diameter_m to form β = B/(σg)")
        return self.dimensional_B() / (particles.diameter_m * self.gravity_m_s2)


class TensorVibration(BaseModel):
    """β = B/(σg) given directly as a symmetric positive semi-definite 3×3 matrix in (t, τ, n)."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["tensor"] = "tensor"
    beta_matrix: list[list[float]] = Field(alias="beta", description="3×3, rows/columns (t, τ, n)")

    @field_validator("beta_matrix")
    @classmethod
    def _symmetric_psd(cls, value):
        b = np.asarray(value, float)
        if b.shape != (3, 3):
            raise ValueError(f"beta must be 3×3, got shape {b.shape}")
        if not np.all(np.isfinite(b)):
            raise ValueError("beta must be finite")
        scale = max(1.0, float(np.abs(b).max()))
        if np.abs(b - b.T).max() > 1e-12 * scale:
            raise ValueError("beta must be symmetric (B_ij = B_ji, (3.19))")
        low = float(np.linalg.eigvalsh(0.5 * (b + b.T)).min())
        if low < -1e-12 * scale:
            raise ValueError(
                f"beta must be positive semi-definite (a second moment, (3.19)); smallest eigenvalue {low:.3g}"
            )
        return value

    def beta(self, particles: Particles | None = None) -> np.ndarray:
        b = np.asarray(self.beta_matrix, float)
        return 0.5 * (b + b.T)


def _vibration_kind(value) -> str:
    if isinstance(value, dict):
        if "kind" in value:
            return value["kind"]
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
