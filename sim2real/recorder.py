"""Record a plant run under an exciting controller: :func:`record` returns a :class:`Dataset`.

The default controller, :class:`ExcitingController`, tracks a smooth multi-sine reference
about the middle of each joint's range with PD feedback plus gravity compensation from the
nominal model, on the *measured* (noisy, possibly biased) state, and clips to the torque
limits: a closed loop, so ``u`` is correlated with the encoder noise, as on a real robot.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from simgap.models.effects import Effect, Plant, resolve
from simgap.models.effects.spec import to_spec
from simgap.models.omni_dual_arm.robot import OmniDualArmRobot
from simgap.models.robot import Robot
from simgap.sim2real.dataset import Dataset

#: A controller: ``u = controller(t, q_measured, qd_measured)`` in actuator order, N m / N.
Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Excitation:
    """Multi-sine reference settings.

    Args:
        freqs: sine frequencies, Hz (each joint gets all of them, random phases).
        range_fraction: peak amplitude as a fraction of each joint's half-range.
        torque_fraction: inertial torque budget as a fraction of each joint's limit.
        ramp: smooth start, s.
        bandwidth: closed-loop PD natural frequency, Hz.

    """

    freqs: tuple[float, ...] = (0.15, 0.35, 0.7, 1.1, 1.7)
    range_fraction: float = 0.35
    torque_fraction: float = 0.25
    ramp: float = 1.0
    bandwidth: float = 3.0


class ExcitingController:
    """PD tracking of a multi-sine reference with gravity compensation (nominal model).

    Args:
        robot: the nominal robot (its analytic model gives ``M`` and gravity).
        seed: random phases of the multi-sine.
        excitation: reference and gain settings.

    """

    def __init__(self, robot: Robot, seed: int = 0, excitation: Excitation | None = None) -> None:
        ex = excitation or Excitation()
        self.ex = ex
        self.robot = robot
        self.model = robot.analytic()
        lo, hi = robot.joint_range
        self.center = 0.5 * (lo + hi)
        inertia = np.diag(np.asarray(self.model.mass_matrix(self.center))).copy()
        self.effort = np.asarray(robot.effort, float)
        rng = np.random.default_rng(seed)
        w = 2 * np.pi * np.asarray(ex.freqs)
        nf = w.size
        half = 0.5 * (hi - lo)
        acc_budget = ex.torque_fraction * self.effort / inertia
        self.w = w
        self.amp = np.minimum((ex.range_fraction * half / nf)[:, None],
                              acc_budget[:, None] / nf / w[None, :] ** 2)
        self.phase = rng.uniform(0, 2 * np.pi, self.amp.shape)
        wn = 2 * np.pi * ex.bandwidth
        self.kp = inertia * wn**2
        self.kd = inertia * 2 * 0.7 * wn

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference position and velocity at ``t`` (ramped in, equal to the centre at 0)."""
        s = np.sin(self.w * t + self.phase)
        c = np.cos(self.w * t + self.phase)
        x = (self.amp * (s - np.sin(self.phase))).sum(1)
        dx = (self.amp * self.w * c).sum(1)
        r = self.ex.ramp
        if t >= r:
            g, dg = 1.0, 0.0
        else:
            g, dg = 0.5 * (1 - np.cos(np.pi * t / r)), 0.5 * np.pi / r * np.sin(np.pi * t / r)
        return self.center + g * x, dg * x + g * dx

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Torques ``g(q) + Kp (q_ref - q) + Kd (qd_ref - qd)``, clipped to the limits."""
        q_ref, qd_ref = self.reference(t)
        z = np.zeros_like(q)
        grav = np.asarray(self.model.inverse_dynamics(q, z, z)).ravel()
        u = grav + self.kp * (q_ref - q) + self.kd * (qd_ref - qd)
        return np.clip(u, -self.effort, self.effort)


def settle_springs(plant: Plant, iterations: int = 50) -> None:
    """Put the unmeasured spring joints (a flexible boom's hinges) in static equilibrium.

    Joints that are neither controlled nor the link side of a controlled joint and have a
    stiffness are set to ``q = -bias / stiffness`` by fixed-point iteration, at rest.
    """
    m, d = plant.model, plant.data
    controlled = set(plant.qpos_idx.tolist()) | set(plant._follow_qpos.tolist())
    extra = [j for j in range(m.njnt) if m.jnt_qposadr[j] not in controlled
             and m.jnt_stiffness[j] > 0 and m.jnt_type[j] in (2, 3)]  # slide, hinge
    if not extra:
        return
    qa, da = m.jnt_qposadr[extra], m.jnt_dofadr[extra]
    stiff = m.jnt_stiffness[extra]
    d.qvel[da] = 0.0
    for _ in range(iterations):
        mujoco.mj_forward(m, d)
        d.qpos[qa] = m.qpos_spring[qa] - d.qfrc_bias[da] / stiff
    mujoco.mj_forward(m, d)


def sampling(plant: Plant, rate: float | None, seconds: float,
             *noises: float) -> tuple[float, int, int]:
    """A recording's sample rate (Hz), physics steps per sample and sample count.

    ``rate`` defaults to the nominal model's physics rate (a flexible boom substeps it, see
    :attr:`Plant.substeps`).

    Raises:
        ValueError: for a rate that does not divide the physics rate, fewer than three
            samples, or a negative noise level.

    """
    timestep = float(plant.model.opt.timestep)
    rate = 1.0 / (timestep * plant.substeps) if rate is None else float(rate)
    n_sub = int(round(1.0 / (rate * timestep)))
    if not (rate > 0 and n_sub >= 1 and abs(n_sub * rate * timestep - 1) < 1e-6):
        raise ValueError(f"rate {rate} Hz must divide the physics rate {1 / timestep:g} Hz")
    if not (np.isfinite(seconds) and seconds * rate >= 3):
        raise ValueError(f"seconds must give at least 3 samples, got {seconds}")
    if not all(v >= 0 for v in noises):
        raise ValueError("noise levels must be >= 0")
    return rate, n_sub, int(round(seconds * rate))


def record(
    robot: Robot,
    effects: Sequence[str | Effect] = (),
    controller: Controller | None = None,
    seconds: float = 20.0,
    rate: float | None = None,
    seed: int = 0,
    noise_q: float = 0.0,
    noise_qd: float = 0.0,
    noise_base: float = 0.0,
) -> Dataset:
    """Run ``robot`` plus ``effects`` under ``controller`` and record it.

    The omni robot's runs are :func:`~simgap.sim2real.omni_runs.record_omni`'s (its wheel
    encoders, arm encoders and measured base pose, under its own exciting controller).

    Args:
        robot: the nominal robot.
        effects: effect names, SPEC strings or objects (CONTRACTS section 5).
        controller: ``u = controller(t, q, qd)`` on measurements; default
            :class:`ExcitingController` with ``seed``.
        seconds: duration, s.
        rate: sample (control) rate, Hz; default the nominal model's physics rate (``1 /
            (timestep substeps)`` of the plant); it must divide the plant's physics rate.
        seed: seeds the reference phases, the effects' randomness and the noise.
        noise_q: encoder noise standard deviation on positions, rad or m.
        noise_qd: standard deviation on velocities, rad/s or m/s.
        noise_base: a mobile robot's base-pose noise (m and rad); 0 for an arm.

    Returns:
        The run; ``meta`` names the nominal model (``robot_params``: ``robot``'s parameters
        that differ from ``load_robot``'s defaults), the effects (SPEC strings), controller,
        noise and seed.

    Raises:
        ValueError: for a bad duration, rate, noise level or effect.

    """
    if isinstance(robot, OmniDualArmRobot):
        from simgap.sim2real.omni_runs import record_omni  # it builds on this module

        return record_omni(robot, effects, controller, seconds, rate, seed,  # type: ignore[arg-type]
                           noise_q, noise_qd, noise_base)
    if noise_base:
        raise ValueError(f"noise_base: {robot.name!r} has no measured base")
    effs = resolve(robot, tuple(effects))
    plant = Plant(robot, effs)
    rate, n_sub, n_t = sampling(plant, rate, seconds, noise_q, noise_qd)
    ctrl = controller if controller is not None else ExcitingController(robot, seed)
    rng = np.random.default_rng(seed + 7919)
    n = len(robot.joint_names)
    q0 = ctrl.reference(0.0)[0] if isinstance(ctrl, ExcitingController) else plant.joint_state()[0]
    plant.set_state(q0, np.zeros(n))
    settle_springs(plant)
    plant.reset(rng)
    ts = np.arange(n_t) / rate
    qs, qds, us, ees = (np.zeros((n_t, n)), np.zeros((n_t, n)), np.zeros((n_t, n)),
                        np.zeros((n_t, 3)))
    ee_xpos = plant.data.xpos[plant.model.body("ee").id]
    for k in range(n_t):
        q, qd = plant.measure()
        if noise_q:
            q = q + rng.normal(0.0, noise_q, n)
        if noise_qd:
            qd = qd + rng.normal(0.0, noise_qd, n)
        mujoco.mj_kinematics(plant.model, plant.data)
        ees[k] = ee_xpos
        u = np.asarray(ctrl(ts[k], q, qd), float)
        qs[k], qds[k], us[k] = q, qd, u
        plant.step(u, n_sub)
    meta = {
        "source": "simgap.sim2real.recorder", "robot_params": robot.overrides(),
        "effects": [to_spec(e) for e in effs],
        "controller": type(ctrl).__name__, "seed": seed, "noise_q": noise_q,
        "noise_qd": noise_qd, "rate": rate
    }
    return Dataset(robot.name, ts, qs, qds, us, ees, meta)

