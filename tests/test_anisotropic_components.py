"""1-D components (Section 4.1) from the tensor core against the printed (4.2), (4.4), (4.6), (4.7)–(4.24)."""
from math import pi, sqrt

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granmodel.closures.anisotropic import AnisotropicKhat, DenseLimit
from granmodel.closures.radial import LunSavage
from granmodel.models.anisotropic.components import FIELDS, balance, components

SQ = sqrt(pi)
CLOSURES = [AnisotropicKhat(LunSavage()), DenseLimit(LunSavage())]


@st.composite
def states(draw):
    s = {k: draw(st.floats(-0.3, 0.3)) for k in FIELDS}
    s["nu"] = draw(st.floats(0.02, 0.6))
    s["w"] = draw(st.floats(0.3, 3.0))
    dq = np.array(draw(st.lists(st.floats(-1, 1), min_size=9, max_size=9))).reshape(3, 3)
    return s, 0.5 * (dq + dq.T), draw(st.floats(0.55, 1.0)), draw(st.sampled_from(CLOSURES))


def printed_constitutive(s, e, G, a, b):
    nu, w = s["nu"], s["w"]
    k22, k33, k12, k23, k13, ut, uta = (s[k] for k in ("khat22", "khat33", "k12", "k23", "k13", "dut", "dutau"))
    dw, d22, d33, d12, d23, d13 = (s[k] for k in ("dw", "dkhat22", "dkhat33", "dk12", "dk23", "dk13"))
    pref, cq = 6 * (1 + e) * nu * G * w**3 / SQ, -4 * (1 + e) * nu * G * w / (5 * SQ)
    return {
        "S_nt": nu * (1 + 4 * (1 + e) * G / 5) * k13 - 4 * (1 + e) * nu * G * w / (5 * SQ) * ut,  # (4.2)
        "S_ntau": nu * (1 + 4 * (1 + e) * G / 5) * k23 - 4 * (1 + e) * nu * G * w / (5 * SQ) * uta,  # (4.4)
        "P_nn": nu * w**2 * (1 + 2 * (1 + e) * G) + nu * k33 * (1 + 4 * (1 + e) * G / 5),  # (4.6)
        "Y_ii": 6 * (1 - e) * (1 + e) * nu * G * w**3 / SQ * (  # (4.13)
            -4 - (ut**2 + uta**2) / (5 * w**2) + 2 * SQ / (5 * w**3) * (k23 * uta + k13 * ut)
            - 2 / (5 * w**4) * (k22**2 + k33**2 + k22 * k33 + k12**2 + k23**2 + k13**2)),
        "Yh22": pref * (-4 * (3 - e) / (5 * w**2) * k22 - 2 * (2 - e) / (105 * w**2) * (uta**2 - 2 * ut**2)  # (4.14)
                        + 2 * SQ * (5 - 2 * e) / (105 * w**3) * (k23 * uta - 2 * k13 * ut)
                        - 4 * (3 - e) / (105 * w**4) * (k22**2 - 2 * k33**2 - 2 * k22 * k33 + k12**2 + k23**2
                                                         - 2 * k13**2)),
        "Yh33": pref * (-4 * (3 - e) / (5 * w**2) * k33 - 2 * (2 - e) / (105 * w**2) * (uta**2 + ut**2)  # (4.15)
                        + 2 * SQ * (5 - 2 * e) / (105 * w**3) * (k23 * uta + k13 * ut)
                        - 4 * (3 - e) / (105 * w**4) * (-2 * k22**2 + k33**2 - 2 * k22 * k33 - 2 * k12**2 + k23**2
                                                         + k13**2)),
        "Y23": pref * (-4 * (3 - e) / (5 * w**2) * k23 + SQ * (2 - e) / (5 * w) * uta  # (4.16)
                       + SQ * (5 - 2 * e) / (35 * w**3) * ((k22 + k33) * uta + k12 * ut)
                       - 4 * (3 - e) / (35 * w**4) * ((k22 + k33) * k23 + k12 * k13)),
        "Y13": pref * (-4 * (3 - e) / (5 * w**2) * k13 + SQ * (2 - e) / (5 * w) * ut  # (4.17)
                       + SQ * (5 - 2 * e) / (35 * w**3) * (k12 * uta - k22 * ut)
                       - 4 * (3 - e) / (35 * w**4) * (-k22 * k13 + k23 * k12)),
        "Y12": pref * (-4 * (3 - e) / (5 * w**2) * k12 - 2 * (2 - e) / (35 * w**2) * ut * uta  # (4.18)
                       + SQ * (5 - 2 * e) / (35 * w**3) * (k13 * uta + k23 * ut)
                       - 4 * (3 - e) / (35 * w**4) * (-k33 * k12 + k23 * k13)),
        "q_ii": cq * (2 * w * (3 * a + 2 * b) * dw + (1 + 3 * e) * d33),  # (4.19)
        "qh22": cq * (-4 / 3 * w * b * dw + (1 + 3 * e) / 7 * d22 - 4 * (1 + 3 * e) / 21 * d33),  # (4.20)
        "qh33": cq * (8 / 3 * w * b * dw + 11 * (1 + 3 * e) / 21 * d33),  # (4.21)
        "q23": -12 * (1 + e) * (1 + 3 * e) * nu * G * w / (35 * SQ) * d23,  # (4.22)
        "q13": -12 * (1 + e) * (1 + 3 * e) * nu * G * w / (35 * SQ) * d13,  # (4.23)
        "q12": -4 * (1 + e) * (1 + 3 * e) * nu * G * w / (35 * SQ) * d12,  # (4.24)
    }


@given(states())
def test_constitutive_components_match_printed_4_2_to_4_24(x):
    s, _, e, closure = x
    G = float(closure.radial.G(s["nu"]))
    a, b = closure.alpha_beta(G, e)
    out = components(closure, s, e)
    P, q, gam = (np.asarray(out[k], float) for k in ("P", "q", "gamma"))
    gh, qt = gam - np.trace(gam) / 3 * np.eye(3), np.trace(q)
    ours = {"S_nt": P[2, 0], "S_ntau": P[2, 1], "P_nn": P[2, 2], "Y_ii": np.trace(gam), "Yh22": gh[1, 1],
            "Yh33": gh[2, 2], "Y23": gam[1, 2], "Y13": gam[0, 2], "Y12": gam[0, 1], "q_ii": qt,
            "qh22": q[1, 1] - qt / 3, "qh33": q[2, 2] - qt / 3, "q23": q[1, 2], "q13": q[0, 2], "q12": q[0, 1]}
    for key, value in printed_constitutive(s, e, G, a, b).items():
        assert ours[key] == pytest.approx(value, rel=1e-9, abs=1e-11), key


@given(states())
def test_balances_match_printed_4_7_to_4_12(x):
    s, dq, e, closure = x
    nu, w = s["nu"], s["w"]
    G = float(closure.radial.G(nu))
    out = components(closure, s, e)
    P, Y = np.asarray(out["P"], float), np.asarray(out["gamma"], float)
    f = np.asarray(balance(closure, s, dq, e), float)
    fd = f - np.trace(f) / 3 * np.eye(3)
    k22, k33, k12, k23, k13, ut, uta = (s[k] for k in ("khat22", "khat33", "k12", "k23", "k13", "dut", "dutau"))
    Snt, Snta, Yii, dqii = P[2, 0], P[2, 1], np.trace(Y), np.trace(dq)
    printed = {
        "4.7": 0.5 * dqii + Snta * uta + Snt * ut - 0.5 * Yii,
        "4.8": 0.5 * (dq[1, 1] - dqii / 3) + (0.5 * Snta + 1.5 * nu * k23) * uta / 3 - Snt * ut / 3
        - 0.5 * (Y[1, 1] - Yii / 3),
        "4.9": 0.5 * (dq[2, 2] - dqii / 3) - (-0.5 * Snta + 1.5 * nu * k23) * uta / 3
        - (-0.5 * Snt + 1.5 * nu * k13) * ut / 3 - 0.5 * (Y[2, 2] - Yii / 3),
        "4.10": 0.5 * dq[1, 2] + (0.5 * nu * (w**2 + k33) + (1 + e) * nu * G * (w**2 + (k22 + k33) / 5)) * uta
        + (1 + e) * nu * G * k12 * ut / 5 - 0.5 * Y[1, 2],
        "4.11": 0.5 * dq[0, 2] + (0.5 * nu * (w**2 + k33) + (1 + e) * nu * G * (w**2 - k22 / 5)) * ut
        + (1 + e) * nu * G * k12 * uta / 5 - 0.5 * Y[0, 2],
        "4.12": 0.5 * dq[0, 1] + 0.25 * (Snt + nu * k13) * uta + 0.25 * (Snta + nu * k23) * ut - 0.5 * Y[0, 1],
    }
    ours = {"4.7": -0.5 * np.trace(f), "4.8": -0.5 * fd[1, 1], "4.9": -0.5 * fd[2, 2], "4.10": -0.5 * f[1, 2],
            "4.11": -0.5 * f[0, 2], "4.12": -0.5 * f[0, 1]}
    for key, value in printed.items():
        assert ours[key] == pytest.approx(value, rel=1e-9, abs=1e-10), key
