"""Pieces shared by models: the logit map of the volume fraction and the wall's parameter blocks."""
from __future__ import annotations

from collections import OrderedDict

import casadi as ca
import numpy as np

from granmodel.geometry.quadrature import RuleArrays
from granmodel.layout import pairs_of, symmetric_2d_from_pairs, symmetric_from_pairs
from granmodel.memo import recall


def logit_packing(packing_limit: float, lam):
    """ν = ν_m/(1 + e^{−λ}) and 1 − ν/ν_m = 1/(1 + e^{λ}) (CasADi or numpy, real or complex)."""
    if isinstance(lam, (ca.SX, ca.MX)):
        return packing_limit / (1.0 + ca.exp(-lam)), 1.0 / (1.0 + ca.exp(lam))
    with np.errstate(over="ignore"):  # e^λ → ∞ gives the exact limits ν = ν_m, free = 0
        return packing_limit / (1.0 + np.exp(-lam)), 1.0 / (1.0 + np.exp(lam))


def wall_parameters(n_nodes: int) -> list:
    """Parameter blocks of a wall (shared by models that use the boundary's collision rule):
    e_w, β = B/(σg) (6, SYMMETRIC_PAIRS), the rule's monomials k_i k_j (N × 6, column-major), weights (N),
    μ_i = Σ W k_i (3), I_ilm = Σ W k_i k_l k_m (3 × 9, column-major), the tangential projector Π (3)."""
    n = n_nodes
    return [("e_w", 1), ("beta", 6), ("monomials", 6 * n), ("weights", n), ("mu", 3), ("I3", 27), ("projector", 3)]


_RULE_BLOCKS: OrderedDict = OrderedDict()  # id of a padded rule → (the rule, its flat blocks), the most recent few
RULE_BLOCKS_KEPT = 16


def _rule_blocks(rule) -> dict:
    """The rule's blocks of :func:`wall_parameters` as flat read-only vectors (monomials and I3 column-major), made
    once per (padded, memoised: one per geometry) rule rather than once per problem of a sweep."""
    def build():
        arr = rule.arrays()
        blocks = {"monomials": arr.monomials.ravel(order="F"), "weights": arr.weights, "mu": arr.mu,
                  "I3": arr.I3.ravel(order="F")}
        for value in blocks.values():
            value.flags.writeable = False
        return rule, blocks  # held: its id is not reused while kept

    return recall(_RULE_BLOCKS, id(rule), build, RULE_BLOCKS_KEPT, valid=lambda found: found[0] is rule)[1]


def wall_values(setup, n_nodes: int) -> dict:
    """Numeric values of :func:`wall_parameters` for a problem."""
    proj = setup.projector
    return {"e_w": setup.boundary.restitution, "beta": pairs_of(setup.beta), **_rule_blocks(setup.rule.padded(n_nodes)),
            "projector": [proj[0, 0], proj[1, 1], proj[0, 1]]}


def wall_symbols(P: dict, n_nodes: int):
    """(β 3×3, rule arrays, Π 2×2) from the unpacked symbolic parameters."""
    rule = RuleArrays(ca.reshape(P["monomials"], n_nodes, 6), P["weights"], P["mu"], ca.reshape(P["I3"], 3, 9))
    return symmetric_from_pairs(P["beta"]), rule, symmetric_2d_from_pairs(P["projector"])


def inclined_bed_parameters(n_nodes: int) -> list:
    """Parameter blocks of a bed on a wall, inclined by Φ: m_t, e, the wall's blocks, cos Φ, sin Φ and the
    contact distance σ̄ (the lever arm of the velocity-gradient term of M, (3.29), (3.32))."""
    return [("m_t", 1), ("e", 1)] + wall_parameters(n_nodes) + [("cos_phi", 1), ("sin_phi", 1),
                                                              ("contact_distance", 1)]


def inclined_bed_values(setup, n_nodes: int, inclination_rad: float | None = None) -> dict:
    """Values of :func:`inclined_bed_parameters` (Φ from the problem unless given, for continuation in Φ)."""
    phi = np.radians(setup.problem.bed.inclination_deg) if inclination_rad is None else inclination_rad
    return {"m_t": setup.mass_holdup, "e": setup.restitution, **wall_values(setup, n_nodes),
            "cos_phi": np.cos(phi), "sin_phi": np.sin(phi), "contact_distance": setup.boundary.contact_distance()}
