"""The first-order wall momentum rate (3.29)–(3.32) against the exact integrand (3.26).

The exact rate is evaluated on the same collision rule with K = Tδ + K̂ and the slip
at the contact point v(k) = v − σ̄ (k_3 − 1) ∂u/∂z; the linearised rate must differ
from it by O(ε²) when K̂, v and ∇u are O(ε) — this fixes the sign of the
velocity-gradient term ((3.29) prints +, (4.25) and the Taylor expansion give −).
"""
import numpy as np
from scipy.special import erfc

from granmodel.boundaries.base import QuadratureOptions
from granmodel.boundaries.builtin import SquareArray
from granmodel.boundaries.transfer import momentum_rate

RULE = SquareArray(SquareArray.Parameters(kind="square", spacing_t=0.22, spacing_alpha=0.22, angle_deg=90.0, restitution=0.9,
                                          size_ratio=1.5)).collision_rule(QuadratureOptions())
BETA = np.array([[1.0, 0.0, 0.4], [0.0, 0.3, 0.0], [0.4, 0.0, 2.0]])
SIGMA_BAR = (1.0 + 1.5) / (2.0 * 1.5)


def exact_M(T, Khat, slip, du_dz, e_w=0.9):
    k, W = RULE.directions, RULE.weights
    KB = T * np.eye(3) + Khat + BETA
    s2 = np.einsum("qi,ij,qj->q", k, KB, k)
    v = slip[None, :] - SIGMA_BAR * (k[:, 2] - 1.0)[:, None] * du_dz[None, :]
    phi = np.einsum("qi,qi->q", v, k) / np.sqrt(2.0 * s2)
    bracket = np.sqrt(np.pi) * (0.5 + phi**2) * erfc(-phi) + phi * np.exp(-phi**2)
    return (1 + e_w) / np.sqrt(np.pi) * (W * s2 * bracket) @ k


def linear_M(T, Khat, slip, du_dz, e_w=0.9):
    return np.asarray(momentum_rate(RULE, 1.0, T, BETA, Khat, slip, du_dz, SIGMA_BAR, e_w)).ravel()


def test_linearised_momentum_rate_is_first_order_exact():
    T = 1.7
    K0 = np.array([[0.3, 0.1, -0.2], [0.1, -0.5, 0.15], [-0.2, 0.15, 0.2]])
    v0, g0 = np.array([0.6, -0.3, 0.0]), np.array([0.8, 0.5, 0.0])
    errors = []
    for eps in (2e-2, 1e-2, 5e-3):
        exact = exact_M(T, eps * K0, eps * v0, eps * g0)
        errors.append(np.max(np.abs(exact - linear_M(T, eps * K0, eps * v0, eps * g0))))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 3.5) and np.all(ratios < 4.5)  # O(ε²) remainder


def test_gradient_sign_matters():
    """With the printed + sign of (3.29) the remainder would be first order."""
    T, eps = 1.7, 1e-2
    g = np.array([0.8, 0.5, 0.0]) * eps
    zero = np.zeros(3)
    exact = exact_M(T, np.zeros((3, 3)), zero, g)
    right = linear_M(T, np.zeros((3, 3)), zero, g)
    wrong = 2 * linear_M(T, np.zeros((3, 3)), zero, zero) - right  # flips the gradient term
    assert np.max(np.abs(exact - right)) < 0.05 * np.max(np.abs(exact - wrong))
