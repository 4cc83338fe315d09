"""From particle snapshots to the theory's profiles and summary, with block-average error bars (pure numpy).

Heights: z is the height of a particle's centre above the mean plane of the bump crowns (the
floor's mean position, about which it vibrates, (4.51)); centres below that plane (in a nest, or
pushed down with the floor) are counted in the first bin.  Fields are averages over particle
centres in horizontal slabs of width ``bin_width``:

* ν = (number of centres in the slab) (π/6) / (A · width), time averaged;
* u_i = ⟨c_i⟩, K_ij = ⟨c_i c_j⟩ − u_i u_j over the centres in the slab;  T = K_ii/3,
  T_t = K_tt, T_τ = K_ττ, T_n = K_nn;
* the *base* values (``*_base``, ``u_t``, ``u_tau``) are those of the first slab [0, width); the
  ``*_base_layer`` values (ν, T, T^½, T_n, T_t, u_t) average over the first particle diameter [0, 1) instead (the first slab
  holds only centres sitting in the nests between bumps, so its ν is far below the continuum's ν(0));
* ν_max is the largest slab ν and β_d the centre of that slab; β is the height below which 99 % of
  the mass lies (linear in the cumulative slab masses); mass_flow_t = Σ ν u_t · width = the mean
  momentum along t per unit floor area.

Each quantity is computed on every block (a whole number of periods) and on all blocks pooled; the
value is the pooled one and its error bar the standard error of the block values.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

PARTICLE_VOLUME = math.pi / 6.0
MASS_FRACTION = 0.99


class Accumulator:
    """Sums over samples of one block: counts, Σc_i, Σc_i c_j per slab (slabs added as needed)."""

    def __init__(self, bin_width: float):
        self.bin_width = float(bin_width)
        self.samples = 0
        self.count = np.zeros(0)
        self.sum_v = np.zeros((0, 3))
        self.sum_vv = np.zeros((0, 3, 3))
        self.momentum = np.zeros(3)
        self.below = 0
        self.particles = 0

    def grow(self, n: int) -> None:
        if n > len(self.count):
            extra = n - len(self.count)
            self.count = np.concatenate([self.count, np.zeros(extra)])
            self.sum_v = np.concatenate([self.sum_v, np.zeros((extra, 3))])
            self.sum_vv = np.concatenate([self.sum_vv, np.zeros((extra, 3, 3))])

    def add(self, z: np.ndarray, v: np.ndarray) -> None:
        """One snapshot: heights z (N,) above the crowns and velocities v (N, 3)."""
        z, v = np.asarray(z, float), np.asarray(v, float)
        idx = np.floor(z / self.bin_width).astype(int)
        self.below += int(np.count_nonzero(idx < 0))
        idx = np.clip(idx, 0, None)
        n = int(idx.max()) + 1 if len(idx) else 0
        self.grow(n)
        self.count[:n] += np.bincount(idx, minlength=n)
        for i in range(3):
            self.sum_v[:n, i] += np.bincount(idx, weights=v[:, i], minlength=n)
            for j in range(i, 3):
                s = np.bincount(idx, weights=v[:, i] * v[:, j], minlength=n)
                self.sum_vv[:n, i, j] += s
                if j != i:
                    self.sum_vv[:n, j, i] += s
        self.momentum += v.sum(axis=0)
        self.samples += 1
        self.particles += len(z)

    def merged(self, other: "Accumulator") -> "Accumulator":
        out = Accumulator(self.bin_width)
        n = max(len(self.count), len(other.count))
        out.grow(n)
        for acc in (self, other):
            m = len(acc.count)
            out.count[:m] += acc.count
            out.sum_v[:m] += acc.sum_v
            out.sum_vv[:m] += acc.sum_vv
            out.momentum += acc.momentum
            out.samples += acc.samples
            out.below += acc.below
            out.particles += acc.particles
        return out

    # --- persistence (checkpoints) ------------------------------------------------------------
    def to_arrays(self) -> dict:
        return {"bin_width": np.array(self.bin_width), "samples": np.array(self.samples), "count": self.count,
                "sum_v": self.sum_v, "sum_vv": self.sum_vv, "momentum": self.momentum,
                "below": np.array(self.below), "particles": np.array(self.particles)}

    @classmethod
    def from_arrays(cls, a: dict) -> "Accumulator":
        out = cls(float(a["bin_width"]))
        out.samples, out.below, out.particles = int(a["samples"]), int(a["below"]), int(a["particles"])
        out.count, out.sum_v, out.sum_vv = np.array(a["count"]), np.array(a["sum_v"]), np.array(a["sum_vv"])
        out.momentum = np.array(a["momentum"])
        return out

    # --- fields -------------------------------------------------------------------------------
    def profiles(self, area: float) -> dict:
        """Slab profiles (z at slab centres); NaN where a slab saw no centre."""
        bw = self.bin_width
        n = len(self.count)
        z = (np.arange(n) + 0.5) * bw
        nu = self.count * PARTICLE_VOLUME / (max(self.samples, 1) * area * bw)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = self.sum_v / self.count[:, None]
            K = self.sum_vv / self.count[:, None, None] - u[:, :, None] * u[:, None, :]
        T = np.trace(K, axis1=1, axis2=2) / 3.0
        return {"z": z, "nu": nu, "T": T, "T_sqrt": np.sqrt(T), "T_t": K[:, 0, 0], "T_tau": K[:, 1, 1],
                "T_n": K[:, 2, 2], "k12": K[:, 0, 1], "k13": K[:, 0, 2], "k23": K[:, 1, 2],
                "u_t": u[:, 0], "u_tau": u[:, 1], "u_n": u[:, 2]}

    def summary(self, area: float) -> dict:
        p = self.profiles(area)
        bw = self.bin_width
        nu = p["nu"]
        i_max = int(np.argmax(nu))
        mass = np.concatenate([[0.0], np.cumsum(nu * bw)])
        total = mass[-1]
        edges = np.arange(len(mass)) * bw
        beta = float(np.interp(MASS_FRACTION * total, mass, edges)) if total > 0 else math.nan
        per_area = PARTICLE_VOLUME / (max(self.samples, 1) * area)
        layer = min(len(nu), max(1, int(round(1.0 / bw))))  # the first particle diameter above the crowns
        n_layer = self.count[:layer].sum()
        with np.errstate(invalid="ignore", divide="ignore"):
            u_l = self.sum_v[:layer].sum(axis=0) / n_layer
            K_l = self.sum_vv[:layer].sum(axis=0) / n_layer - np.outer(u_l, u_l)
        out = {"T_sqrt_base": p["T_sqrt"][0], "T_base": p["T"][0], "T_n_base": p["T_n"][0],
               "T_t_base": p["T_t"][0], "T_tau_base": p["T_tau"][0], "nu_base": nu[0], "nu_max": nu[i_max],
               "beta_d": p["z"][i_max], "beta": beta, "u_t": p["u_t"][0], "u_tau": p["u_tau"][0],
               "slip": math.hypot(p["u_t"][0], p["u_tau"][0]), "u_t_base": p["u_t"][0],
               "u_tau_base": p["u_tau"][0], "mass_flow_t": self.momentum[0] * per_area,
               "mass_flow_tau": self.momentum[1] * per_area, "mass_holdup": total,
               "fraction_below_crowns": self.below / max(self.particles, 1),
               "nu_base_layer": nu[:layer].mean(), "T_base_layer": np.trace(K_l) / 3.0,
               "T_n_base_layer": K_l[2, 2], "T_t_base_layer": K_l[0, 0], "u_t_base_layer": u_l[0],
               "T_sqrt_base_layer": math.sqrt(np.trace(K_l) / 3.0) if n_layer else math.nan}
        return {k: float(v) for k, v in out.items()}


def block_statistics(blocks: list[Accumulator], area: float) -> tuple[dict, dict]:
    """(summary, profiles): each key's pooled value with the standard error of the block values."""
    pooled = blocks[0]
    for b in blocks[1:]:
        pooled = pooled.merged(b)
    nb = len(blocks)
    summ = pooled.summary(area)
    block_summ = [b.summary(area) for b in blocks]
    summary = {}
    for k, v in summ.items():
        vals = np.array([s[k] for s in block_summ])
        err = float(np.std(vals, ddof=1) / math.sqrt(nb)) if nb > 1 and np.all(np.isfinite(vals)) else math.nan
        summary[k] = {"value": v, "error": err}
    prof = pooled.profiles(area)
    n = len(prof["z"])
    block_prof = []
    for b in blocks:
        bp = b.profiles(area)
        block_prof.append({k: np.pad(np.asarray(bp[k], float), (0, n - len(bp[k])), constant_values=np.nan)
                           if k != "nu" else np.pad(bp[k], (0, n - len(bp[k]))) for k in bp})
    profiles = {}
    for k, v in prof.items():
        profiles[k] = v
        if k != "z":
            stack = np.array([bp[k] for bp in block_prof])
            with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                err = np.nanstd(stack, axis=0, ddof=1) / np.sqrt(np.sum(np.isfinite(stack), axis=0)) \
                    if nb > 1 else np.full(n, np.nan)
            profiles[k + "_err"] = err
    return summary, profiles
