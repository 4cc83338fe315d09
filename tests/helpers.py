"""Helpers shared by tests (public API only)."""
import numpy as np


def least_second_moment(sol) -> float:
    """Smallest eigenvalue over the profile of the second moment T I + K̂ (t, τ, n), from the public profiles."""
    p = sol.profiles
    M = np.empty((len(p["z"]), 3, 3))
    M[:, 0, 0], M[:, 1, 1], M[:, 2, 2] = p["T_t"], p["T_tau"], p["T_n"]
    M[:, 0, 1] = M[:, 1, 0] = p["k12"]
    M[:, 0, 2] = M[:, 2, 0] = p["k13"]
    M[:, 1, 2] = M[:, 2, 1] = p["k23"]
    return float(np.min(np.linalg.eigvalsh(M)))
