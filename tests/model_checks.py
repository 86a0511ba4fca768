"""Shared helpers of the model tests: MuJoCo's dynamics terms, random states, errors."""

import mujoco
import numpy as np


def mujoco_terms(model, qadr, vadr, q, qd, qdd):
    """MuJoCo's mass matrix, bias forces and inverse dynamics at one state, in joint order."""
    data = mujoco.MjData(model)
    data.qpos[qadr], data.qvel[vadr], data.qacc[vadr] = q, qd, qdd
    mujoco.mj_inverse(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return full[np.ix_(vadr, vadr)], data.qfrc_bias[vadr].copy(), data.qfrc_inverse[vadr].copy()


def rel_err(a, b):
    """Largest absolute difference over the largest reference entry (CasADi or numpy ``a``)."""
    a = a.full() if hasattr(a, "full") else a
    a, b = np.asarray(a, float).reshape(np.shape(b)), np.asarray(b, float)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12)


def random_states(robot, n, seed=0, qd_std=1.5, qdd_std=3.0):
    """``n`` states ``(q, qd, qdd)`` inside 90 % of each joint's range."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([j.range for j in robot.chain.joints]).T
    margin = 0.05 * (hi - lo)
    dof = len(lo)
    for _ in range(n):
        yield (rng.uniform(lo + margin, hi - margin), rng.normal(0, qd_std, dof),
               rng.normal(0, qdd_std, dof))
