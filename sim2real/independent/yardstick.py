"""Whether a case's hidden effects are detectable, judged from the plant itself.

A run holds evidence of an effect when the effect makes the *nominal* model predict it
worse: the nominal model's open-loop prediction gap of the run against that of its twin,
the same case simulated without the effect (same reference, same noise draws, same
nominal-parameter error). If even a perfect model of the effect could shrink the nominal
gap by less than :data:`DETECTABLE`, the run cannot show it, and ``none`` is as right an
answer as any. A pair's effect is detectable when removing it from the pair run shrinks the
gap by that much (the other effect stays).

The gap here is the benchmark's own, written independently of the diagnosis: from the
zero-phase low-passed measured state at the start of each 0.1 s window, the nominal MuJoCo
model is rolled out on the recorded commands (``mujoco.rollout``), and the RMS of its joint
position errors (with ``ee``: plus its gripper error over the robot's reach) is taken over
every window in the run's interior.
"""

from __future__ import annotations

import mujoco
import mujoco.rollout
import numpy as np
import scipy.signal

from simgap.models import load_robot
from simgap.sim2real.dataset import Dataset

#: A perfect model of the effect must be able to shrink the nominal gap by this share.
DETECTABLE = 0.15
#: Window length, s; the part of the run skipped at either end, s; state low-pass, Hz.
HORIZON = 0.1
EDGE = 0.5
CUTOFF = 30.0
#: Physics step of the replays, at most, s.
MAX_STEP = 0.002


def _lowpass(x: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    nyq = 0.5 / dt
    if cutoff >= 0.95 * nyq:
        return np.array(x, float)
    b, a = scipy.signal.butter(2, cutoff / nyq)
    return scipy.signal.filtfilt(b, a, x, axis=0)


def nominal_gap(ds: Dataset) -> float:
    """RMS open-loop prediction error of the nominal model on ``ds`` (rad, m; see module)."""
    robot = load_robot(ds.robot, **ds.robot_params)
    m = robot.model()
    d = mujoco.MjData(m)
    dt = ds.dt
    n_sub = max(1, int(np.ceil(dt / MAX_STEP - 1e-9)))
    m.opt.timestep = dt / n_sub
    qa = np.array([m.joint(n).qposadr[0] for n in robot.joint_names])
    va = np.array([m.joint(n).dofadr[0] for n in robot.joint_names])
    act = np.array([m.actuator(n).id for n in robot.joint_names])
    h = int(round(HORIZON / dt))
    qf, qdf = _lowpass(ds.q, dt, CUTOFF), _lowpass(ds.qd, dt, CUTOFF)
    edge = int(round(EDGE / dt))
    starts = np.arange(edge, ds.n_samples - edge - h - 1, h)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.zeros((len(starts), mujoco.mj_stateSize(m, spec)))
    for w, s in enumerate(starts):
        mujoco.mj_resetData(m, d)
        d.qpos[qa], d.qvel[va] = qf[s], qdf[s]
        mujoco.mj_forward(m, d)
        mujoco.mj_getState(m, d, x0[w], spec)
    rows = starts[:, None] + np.arange(h)[None]
    ctrl = np.zeros((len(starts), h, m.nu))
    ctrl[:, :, act] = ds.u[rows]
    ctrl = np.repeat(ctrl, n_sub, axis=1)
    state, _ = mujoco.rollout.rollout(m, d, x0, ctrl)
    qpos = state[:, n_sub - 1::n_sub, 1:1 + m.nq]
    err = qpos[:, :, qa] - qf[rows + 1]
    if ds.ee is not None:
        eef = _lowpass(ds.ee, dt, CUTOFF)
        ee_id = m.body("ee").id
        tip = np.zeros((*rows.shape, 3))
        for w in range(len(starts)):
            for k in range(h):
                d.qpos[:] = qpos[w, k]
                mujoco.mj_kinematics(m, d)
                tip[w, k] = d.xpos[ee_id]
        lever = _lever(m, d, qf[starts], qa, va, ee_id)
        err = np.concatenate([err, (tip - eef[rows + 1]) / lever], axis=2)
    err = np.clip(np.nan_to_num(err, nan=10.0), -10.0, 10.0)
    return float(np.sqrt(np.mean(err**2)))


def _lever(m: mujoco.MjModel, d: mujoco.MjData, qs: np.ndarray, qa: np.ndarray,
           va: np.ndarray, ee_id: int) -> float:
    """The largest RMS gripper displacement per unit joint motion, m per rad (or per m)."""
    jac = np.zeros((3, m.nv))
    gains = np.zeros(len(qa))
    picks = qs[:: max(1, len(qs) // 20)]
    for q in picks:
        d.qpos[qa] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacBody(m, d, jac, None, ee_id)
        gains += np.sum(jac[:, va] ** 2, axis=0)
    return float(max(np.sqrt(np.max(gains / len(picks))), 1e-6))


def detectability(gap_with: float, gap_without: float) -> float:
    """The shrink a perfect model of the effect could give: ``1 - gap_without / gap_with``."""
    return float(1.0 - gap_without / gap_with) if gap_with > 0 else 0.0
