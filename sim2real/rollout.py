"""Multi-step (open-loop) prediction: the plant of a hypothesis replayed on recorded inputs.

From the low-passed measured state at the start of each window, the hypothesis' MuJoCo
plant is stepped ``horizon`` samples with the recorded commands (delayed by the
hypothesis' per-joint shift) and its encoder readings (plus the hypothesis' bias) are
compared with the low-passed measurements. No feedback: the recorded ``u`` is the input.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from simgap.models.effects import Effect, Plant
from simgap.models.robot import Robot
from simgap.sim2real.signals import Signals

#: Prediction horizon, s.
HORIZON = 0.1
#: Errors are clipped to this (rad or m) when a replay diverges.
DIVERGED = 10.0


@dataclass(frozen=True)
class Hypothesis:
    """A model to replay: effects compiled into the plant, a delay and a bias per joint.

    Args:
        effects: model-edit effects (friction, payload, backlash).
        shift: per-joint command delay, samples (None: none).
        bias: per-joint encoder offset, rad or m (None: none).
        robot: a replacement for the nominal robot with extra, unmeasured joints (the
            crane with k PCDs); None: the nominal robot.
        hidden: ``(qpos, qvel)`` of the replacement's full state per sample (T, nq) and
            (T, nv), estimated by an observer: each window starts its unmeasured joints
            there.

    """

    effects: tuple[Effect, ...] = ()
    shift: np.ndarray | None = None
    bias: np.ndarray | None = None
    label: str = field(default="nominal")
    robot: Robot | None = None
    hidden: tuple[np.ndarray, np.ndarray] | None = None

    def combine(self, other: Hypothesis) -> Hypothesis:
        """Both hypotheses at once (at most one of them may replace the robot)."""
        if self.robot is not None and other.robot is not None:
            raise ValueError("cannot combine two hypotheses that both replace the robot")
        shift = _add(self.shift, other.shift)
        bias = _add(self.bias, other.bias)
        keep = self if self.robot is not None else other
        return Hypothesis(self.effects + other.effects, shift, bias,
                          f"{self.label}+{other.label}", keep.robot, keep.hidden)


def _add(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def window_starts(sig: Signals, mask: np.ndarray, horizon: int) -> np.ndarray:
    """Non-overlapping window starts whose ``horizon + 1`` rows all lie in ``mask``."""
    ok = np.r_[mask, False]
    run = np.convolve(ok.astype(int), np.ones(horizon + 1, int), "valid") == horizon + 1
    starts, s = [], 0
    while s < run.size:
        if run[s]:
            starts.append(s)
            s += horizon
        else:
            s += 1
    return np.array(starts, int)


def rollout_errors(sig: Signals, hyp: Hypothesis, starts: np.ndarray,
                   horizon: int) -> np.ndarray:
    """Prediction errors ``(W, horizon, n)`` of ``hyp`` (rad or m), window by window."""
    robot = hyp.robot or sig.nominal.robot
    plant = Plant(robot, hyp.effects)
    n = sig.n
    n_sub = max(1, int(round(sig.dt / plant.model.opt.timestep)))
    u_all = sig.dataset.u
    if hyp.shift is not None and np.any(hyp.shift):
        u_all = u_all.copy()
        for j in np.flatnonzero(hyp.shift):
            k = int(hyp.shift[j])
            u_all[k:, j] = sig.dataset.u[:-k, j]
            u_all[:k, j] = 0.0
    bias = np.zeros(n) if hyp.bias is None else hyp.bias
    qf, qdf = sig.qf, sig.qdf
    out = np.zeros((len(starts), horizon, n))
    qidx = plant.qpos_idx
    rng = np.random.default_rng(0)
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_quiet)
    try:
        _replay(plant, starts, horizon, u_all, bias, qf, qdf, qidx, n_sub, rng, out, hyp.hidden)
    finally:
        mujoco.set_mju_user_warning(previous)
    return out


def _quiet(msg: str) -> None:
    """Swallow MuJoCo warnings: a diverging replay of a bad hypothesis is an expected outcome."""


def _replay(plant: Plant, starts: np.ndarray, horizon: int, u_all: np.ndarray, bias: np.ndarray,
            qf: np.ndarray, qdf: np.ndarray, qidx: np.ndarray, n_sub: int,
            rng: np.random.Generator, out: np.ndarray,
            hidden: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    data = plant.data
    m = plant.model
    free_q = np.setdiff1d(np.arange(m.nq), qidx)
    free_v = np.setdiff1d(np.arange(m.nv), plant.qvel_idx)
    for w, s in enumerate(starts):
        mujoco.mj_resetData(plant.model, data)
        if hidden is not None:
            data.qpos[free_q] = hidden[0][s, free_q]
            data.qvel[free_v] = hidden[1][s, free_v]
        plant.set_state(qf[s] - bias, qdf[s])
        plant.reset(rng)
        for k in range(horizon):
            plant.step(u_all[s + k], n_sub)
            out[w, k] = data.qpos[qidx] + bias - qf[s + k + 1]
        if not np.isfinite(out[w]).all() or np.abs(out[w]).max() > DIVERGED:
            out[w] = np.clip(np.nan_to_num(out[w], nan=DIVERGED), -DIVERGED, DIVERGED)


def gap(errors: np.ndarray) -> float:
    """RMS of prediction errors over windows, steps and joints."""
    return float(np.sqrt(np.mean(errors**2))) if errors.size else float("nan")
