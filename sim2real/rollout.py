"""Multi-step (open-loop) prediction: the plant of a hypothesis replayed on recorded inputs.

From the low-passed measured state at the start of each window, the hypothesis' MuJoCo
plant is stepped ``horizon`` samples with the recorded commands (delayed by the
hypothesis' per-joint shift) and its encoder readings (plus the hypothesis' bias) are
compared with the low-passed measurements. No feedback: the recorded ``u`` is the input.

A plant without effect runtimes (every hypothesis the diagnosis fits: its effects edit the
model; delays and offsets act on the inputs and readings here) replays all windows in one
``mujoco.rollout`` call, MuJoCo's C loop on one thread; the per-step Python loop is kept for
plants whose effects act every step, and as the reference (the two agree to 1e-12,
``tests/test_sim2real_rollout.py``; ``simgap sim2real bench`` times both).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field

import mujoco
import mujoco.rollout
import numpy as np

from simgap.models.effects import Effect, Plant
from simgap.models.robot import Robot
from simgap.sim2real.signals import Signals


def substeps(model: mujoco.MjModel, dt: float) -> int:
    """Physics steps per sample of ``dt`` s; sets ``model``'s timestep to ``dt / substeps``.

    The model's own timestep is an upper bound: a 1 kHz run on a 2 ms model is replayed
    at 1 ms (one step per sample), a 300 Hz run at 1.67 ms (two steps per sample).
    """
    n_sub = max(1, int(np.ceil(dt / model.opt.timestep - 1e-9)))
    model.opt.timestep = dt / n_sub
    return n_sub


@dataclass(frozen=True)
class Hypothesis:
    """A model to replay: effects compiled into the plant, a delay and a bias per joint.

    Args:
        effects: model-edit effects (friction, payload, backlash).
        shift: per-joint command delay, samples, fractional ones by linear interpolation
            (None: none).
        bias: per-joint encoder offset, rad or m (None: none).
        u_add: a generalised force (T, n) added to the recorded commands, evaluated along
            the measured run (a constant torque offset, a steady wind's load, a learned
            residual): over a 0.1 s window the replayed state stays near the measured
            one, so the force is taken where the robot was (None: none).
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
    u_add: np.ndarray | None = None

    def combine(self, other: Hypothesis) -> Hypothesis:
        """Both hypotheses at once (at most one of them may replace the robot)."""
        if self.robot is not None and other.robot is not None:
            raise ValueError("cannot combine two hypotheses that both replace the robot")
        shift = _add(self.shift, other.shift)
        bias = _add(self.bias, other.bias)
        keep = self if self.robot is not None else other
        # an observer's state (a replaced robot's, or a backlash's link side) is kept
        hidden = keep.hidden if keep.hidden is not None else (self.hidden or other.hidden)
        return Hypothesis(self.effects + other.effects, shift, bias,
                          f"{self.label}+{other.label}", keep.robot, hidden,
                          _add(self.u_add, other.u_add))


def _add(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def shifted_inputs(u: np.ndarray, shift: np.ndarray | None,
                   add: np.ndarray | None = None) -> np.ndarray:
    """Commands ``u`` (T, n), column ``j`` delayed by ``shift[j]`` samples, plus ``add``.

    A fractional delay interpolates linearly between the two samples around it; commands
    before the run's start are zero. ``add`` (T, n) or (T-1, n), a generalised force, is
    added after the delay (it is no command).
    """
    out = u
    if shift is not None and np.any(shift):
        out = u.copy()
        for j in np.flatnonzero(shift):
            k, f = int(np.floor(shift[j])), float(shift[j] - np.floor(shift[j]))
            late = np.zeros(u.shape[0])
            late[k:] = u[:u.shape[0] - k, j]
            if f > 0:
                later = np.zeros(u.shape[0])
                later[k + 1:] = u[:u.shape[0] - k - 1, j]
                late = (1.0 - f) * late + f * later
            out[:, j] = late
    if add is not None:
        out = out.copy() if out is u else out
        out[:add.shape[0]] += add
    return out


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


#: Compiled plants of the last few hypotheses: ``(id(robot), effects, dt) -> (robot, plant)``.
_PLANTS: dict[tuple[int, tuple[Effect, ...], float], tuple[Robot, Plant]] = {}
PLANT_CACHE = 8


def cached_plant(robot: Robot, effects: tuple[Effect, ...], dt: float) -> Plant:
    """A compiled :class:`Plant` of ``robot`` with ``effects`` for runs sampled every ``dt`` s.

    Reused while it is recent: a fit replays one hypothesis several times (an observer,
    then the windows), compiled once. Per ``dt``, as :func:`substeps` sets the model's
    timestep from it. Callers reset the data they step.
    """
    try:
        key = (id(robot), tuple(effects), float(dt))
        hit = _PLANTS.get(key)
    except TypeError:  # an effect with unhashable fields
        plant = Plant(robot, effects)
        plant.model.actuator_ctrllimited[:] = 0
        return plant
    if hit is not None and hit[0] is robot:
        return hit[1]
    plant = Plant(robot, effects)
    # the recorded commands are what the actuators gave: a replay does not clip them (nor
    # what a hypothesis adds to them)
    plant.model.actuator_ctrllimited[:] = 0
    if len(_PLANTS) >= PLANT_CACHE:
        _PLANTS.pop(next(iter(_PLANTS)))
    _PLANTS[key] = (robot, plant)
    return plant


def rollout_errors(sig: Signals, hyp: Hypothesis, starts: np.ndarray,
                   horizon: int, with_ee: bool = False) -> np.ndarray:
    """Prediction errors ``(W, horizon, n)`` of ``hyp`` (rad or m), window by window.

    Args:
        sig: the run.
        hyp: the model to replay.
        starts: window start rows.
        horizon: samples per window.
        with_ee: when the run measured ``ee``, append the end-effector position errors
            (m, world x y z of the replayed ``ee`` body minus the low-passed measured ``ee``)
            as three more columns: ``(W, horizon, n + 3)``.

    """
    plant = cached_plant(hyp.robot or sig.nominal.robot, hyp.effects, sig.dt)
    n = sig.n
    n_sub = substeps(plant.model, sig.dt)
    u_all = shifted_inputs(sig.dataset.u, hyp.shift, hyp.u_add)
    bias = np.zeros(n) if hyp.bias is None else hyp.bias
    qf, qdf = sig.qf, sig.qdf
    ee = sig.eef if with_ee and sig.has_ee else None
    out = np.zeros((len(starts), horizon, n + (3 if ee is not None else 0)))
    qidx = plant.qpos_idx
    rng = np.random.default_rng(0)
    with quiet_mujoco():
        if plant.runtimes:  # effects that act on the commands or the forces every step
            _replay(plant, starts, horizon, u_all, bias, qf, qdf, qidx, n_sub, rng, out,
                    hyp.hidden, ee)
        else:
            _replay_batched(plant, starts, horizon, u_all, bias, qf, qdf, n_sub, out,
                            hyp.hidden, ee)
    _clip_diverged(out, sig.cfg.diverged)
    return out


def _clip_diverged(out: np.ndarray, limit: float) -> None:
    """Clip the windows (axis 0) whose replay diverged (NaN or beyond ``limit``), in place."""
    bad = ~np.isfinite(out).all(axis=(1, 2)) | (np.abs(np.nan_to_num(out, nan=limit))
                                                .max(axis=(1, 2)) > limit)
    out[bad] = np.clip(np.nan_to_num(out[bad], nan=limit), -limit, limit)


@contextlib.contextmanager
def quiet_mujoco() -> Iterator[None]:
    """Swallow MuJoCo's warnings inside the block (restoring the previous handler after)."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_quiet)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _quiet(msg: str) -> None:
    """Swallow MuJoCo warnings: a diverging replay of a bad hypothesis is an expected outcome."""


def _replay(plant: Plant, starts: np.ndarray, horizon: int, u_all: np.ndarray, bias: np.ndarray,
            qf: np.ndarray, qdf: np.ndarray, qidx: np.ndarray, n_sub: int,
            rng: np.random.Generator, out: np.ndarray,
            hidden: tuple[np.ndarray, np.ndarray] | None = None,
            ee: np.ndarray | None = None) -> None:
    data = plant.data
    m = plant.model
    n = qidx.size
    ee_xpos = data.xpos[m.body("ee").id] if ee is not None else None
    free_q = np.setdiff1d(np.arange(m.nq), qidx)
    free_v = np.setdiff1d(np.arange(m.nv), plant.qvel_idx)
    for w, s in enumerate(starts):
        mujoco.mj_resetData(plant.model, data)
        plant.set_state(qf[s] - bias, qdf[s])
        if hidden is not None:  # after set_state: it would centre a backlash's link side
            data.qpos[free_q] = hidden[0][s, free_q]
            data.qvel[free_v] = hidden[1][s, free_v]
            mujoco.mj_forward(m, data)
        plant.reset(rng)
        for k in range(horizon):
            plant.step(u_all[s + k], n_sub)
            out[w, k, :n] = data.qpos[qidx] + bias - qf[s + k + 1]
            if ee is not None:
                mujoco.mj_kinematics(m, data)
                out[w, k, n:] = ee_xpos - ee[s + k + 1]


def start_states(plant: Plant, rows: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 hidden: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """MuJoCo full-physics states ``(len(rows), nstate)``: the controlled joints at ``q, qd``.

    The unmeasured joints (a link side, a PCD) at ``hidden``'s state of the same rows, else
    where :meth:`Plant.set_state` puts them (on their motor).
    """
    m, data = plant.model, plant.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    out = np.zeros((len(rows), mujoco.mj_stateSize(m, spec)))
    free_q = np.setdiff1d(np.arange(m.nq), plant.qpos_idx)
    free_v = np.setdiff1d(np.arange(m.nv), plant.qvel_idx)
    for w, s in enumerate(rows):
        mujoco.mj_resetData(m, data)
        plant.set_state(q[w], qd[w])
        if hidden is not None:  # after set_state: it would centre a backlash's link side
            data.qpos[free_q] = hidden[0][s, free_q]
            data.qvel[free_v] = hidden[1][s, free_v]
        mujoco.mj_getState(m, data, out[w], spec)
    return out


#: One single-threaded ``mujoco.rollout`` runner, reused (its creation is not free).
_ROLLOUT: mujoco.rollout.Rollout | None = None


def batched_rollout(plant: Plant, x0: np.ndarray, ctrl: np.ndarray, n_sub: int,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop rollouts in MuJoCo's C loop, one thread; ``(qpos, qvel)`` per sample.

    ``x0``: full-physics start states (B, nstate) (see :func:`start_states`); ``ctrl``:
    commands per sample (B, T, nu), each held for ``n_sub`` physics steps. Returns the states
    after each sample, (B, T, nq) and (B, T, nv). Only for plants without runtimes (effects
    that act on the commands or forces every step), which the C loop would not call.
    """
    global _ROLLOUT
    if plant.runtimes:
        raise ValueError("a plant with effect runtimes cannot be rolled out in batch")
    if _ROLLOUT is None:
        _ROLLOUT = mujoco.rollout.Rollout(nthread=0)
    m = plant.model
    if n_sub > 1:
        ctrl = np.repeat(ctrl, n_sub, axis=1)
    state, _ = _ROLLOUT.rollout(m, plant.data, x0, ctrl)
    return split_state(m, state[:, n_sub - 1::n_sub])


def split_state(model: mujoco.MjModel, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Views ``(qpos, qvel)`` of full-physics states (``mjSTATE_FULLPHYSICS``, last axis).

    Such a state is time, qpos, qvel, ... (``mjtState``'s bit order).
    """
    nq, nv = model.nq, model.nv
    return states[..., 1:1 + nq], states[..., 1 + nq:1 + nq + nv]


def _replay_batched(plant: Plant, starts: np.ndarray, horizon: int, u_all: np.ndarray,
                    bias: np.ndarray, qf: np.ndarray, qdf: np.ndarray, n_sub: int,
                    out: np.ndarray, hidden: tuple[np.ndarray, np.ndarray] | None = None,
                    ee: np.ndarray | None = None) -> None:
    """:func:`_replay` for a plant without runtimes, every window in one batched rollout."""
    n = plant.qpos_idx.size
    if len(starts) == 0:
        return
    starts = np.asarray(starts, int)
    rows = starts[:, None] + np.arange(horizon)[None, :]
    x0 = start_states(plant, starts, qf[starts] - bias, qdf[starts], hidden)
    qpos, _ = batched_rollout(plant, x0, u_all[rows], n_sub)
    out[:, :, :n] = qpos[:, :, plant.qpos_idx] + bias - qf[rows + 1]
    if ee is not None:
        m, data = plant.model, plant.data
        ee_xpos = data.xpos[m.body("ee").id]
        for w in range(len(starts)):
            for k in range(horizon):
                data.qpos[:] = qpos[w, k]
                mujoco.mj_kinematics(m, data)
                out[w, k, n:] = ee_xpos - ee[rows[w, k] + 1]


def metric_errors(sig: Signals, hyp: Hypothesis, starts: np.ndarray, horizon: int,
                  ) -> np.ndarray:
    """The errors :func:`metric_gap` takes the RMS of: ``(W, horizon, n [+ 3])``.

    Joint errors (rad or m), then, when the run measured ``ee``, the end-effector error
    (m) divided by the robot's largest lever.
    """
    err = rollout_errors(sig, hyp, starts, horizon, with_ee=True)
    err[:, :, sig.n:] /= sig.ee_lever
    return err


def metric_gap(sig: Signals, hyp: Hypothesis, starts: np.ndarray, horizon: int) -> float:
    """The diagnosis' gap of ``hyp`` on windows ``starts`` (rad or m).

    RMS joint error, with the end-effector error (m) divided by the robot's largest lever as
    more columns when the run measured ``ee`` (``gap_metric`` of the diagnosis' JSON says it
    in words).
    """
    return gap(metric_errors(sig, hyp, starts, horizon))


def gap(errors: np.ndarray) -> float:
    """RMS of prediction errors over windows, steps and joints."""
    return float(np.sqrt(np.mean(errors**2))) if errors.size else float("nan")
