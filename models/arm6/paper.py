"""Seed 001's own formulas, written out as the paper prints them, for checks and reproduction.

These are deliberately independent of :mod:`simgap.models.chain`: tests compare the
generated models against them, and :func:`simgap.models.arm6.reproduce` replays the
paper's numerical experiment.
"""

from __future__ import annotations

import numpy as np

from simgap.models.arm6.params import Arm6Params

#: The paper's experiment: masses (kg), lengths (paper units, cm) and generalised forces.
PAPER_MASSES = {"m1": 200.0, "m2": 60.0, "m3": 30.0, "m4": 20.0, "m5": 20.0, "m6": 20.0}
PAPER_LENGTHS_CM = {"a1": 30.0, "a2": 20.0, "a3": 20.0, "a4": 30.0, "a5": 30.0, "a6": 20.0}
PAPER_Q = np.array([6000.0, 60000.0, 0.01, 20000.0, 0.01, 0.01])

# (A, w1, B, w2, C, D): q(t) = A cos(w1 t) + B cos(w2 t) + C sin(w1 t) + D sin(w2 t)
_SERIES = np.array([
    [-0.151594, 0.6971, 0.118335, 1.1278, 0.118849, 0.0117864],
    [-0.191824, 0.6664, 0.14823, 1.1331, 0.175084, 0.0104015],
    [-0.286225, 0.0831, 0.215533, 1.0636, 2.29318, 0.0294979],
    [-0.163246, 0.1301, 0.113956, 1.1341, 1.40722, -0.0162264],
    [-0.100686, 0.0961, 0.0700462, 1.141, 1.32824, -0.0194242],
    [-0.252572, 0.1992, 0.0145165, 1.8115, 1.32734, 0.108237],
])


def series_solution(t: np.ndarray) -> np.ndarray:
    """The paper's "method of transformations" series ``q1(t) .. q6(t)``: ``(...) -> (..., 6)``."""
    t = np.asarray(t, float)[..., None]
    a, w1, b, w2, c, d = (_SERIES[:, k] for k in range(6))
    return a * np.cos(w1 * t) + b * np.cos(w2 * t) + c * np.sin(w1 * t) + d * np.sin(w2 * t)


def closed_form_q56(t: np.ndarray, q5: float, q6: float, m5: float, m6: float) -> np.ndarray:
    """The paper's ``q5(t) = 100 t^2 Q5/(m5+m6)``, ``q6(t) = 100 t^2 Q6/m6``, shape (T, 2)."""
    t = np.asarray(t, float)
    return np.stack([100 * t**2 * q5 / (m5 + m6), 100 * t**2 * q6 / m6], axis=1)


def gripper_position(q: np.ndarray, p: Arm6Params) -> np.ndarray:
    """The paper's closed-form ``(x06, y06, z06)`` with ``x6 = y6 = z6 = 0``; ``q`` is (..., 6)."""
    q = np.asarray(q, float)
    c1, c2, c4 = np.cos(q[..., 0]), np.cos(q[..., 1]), np.cos(q[..., 3])
    s1, s2, s4 = np.sin(q[..., 0]), np.sin(q[..., 1]), np.sin(q[..., 3])
    q3 = q[..., 2]
    a1, a3, a4, a5, a6 = p.a1, p.a3, p.a4, p.a5, p.a6
    x = -a3 * c2 * s1 - a4 * c2 * s1 - q3 * s1 + (a5 + a6) * (-c2 * c4 * s1 + s1 * s2 * s4)
    y = a3 * c1 * c2 + a4 * c1 * c2 + c1 * q3 + (a5 + a6) * (c1 * c2 * c4 - c1 * s2 * s4)
    z = a1 + a3 * s2 + a4 * s2 + (a5 + a6) * (c4 * s2 + c2 * s4)
    return np.stack([x, y, z], axis=-1)


def potential_energy(q: np.ndarray, p: Arm6Params) -> np.ndarray:
    """The paper's total potential energy ``P(q)`` (J)."""
    q = np.asarray(q, float)
    m = (p.m1, p.m2, p.m3, p.m4, p.m5, p.m6)
    return p.gravity * (
        p.a1 * sum(m)
        + np.sin(q[..., 1] + q[..., 3]) * (p.a5 * m[4] + (p.a5 + p.a6) * m[5])
        + np.sin(q[..., 1]) * (p.a4 * (m[3] + m[4] + m[5]) + p.a3 * (m[2] + m[3] + m[4] + m[5]))
    )
