"""Runs of seed 002's omni robot: what its sensors read, an exciting controller, a recording.

Sensors (the same on the nominal model and on the rollered ``wheel_slip`` plant):

* the wheel encoders: angle and rate of ``wheel1..3``. On the rollered plant they are the
  wheel hinges; the nominal model has no wheel joints (its wheels turn as ``A V_c`` by
  construction), so their rate is ``A V_c`` and their angle its trapezoidal integral;
* the arms' encoders, ``left_q1..7``, ``right_q1..7``;
* the base pose ``(x, y, yaw)`` from an external localisation (a motion-capture system, a
  laser tracker): the dataset's ``base`` column, without which wheel slip is invisible to
  everything but the wheels' own dynamics.

:class:`OmniExciter` drives the base along a multi-sine body twist (each wheel's rate fed back
to ``A V_ref``) and holds the arms at the carry env's home pose with PD plus the analytic
model's gravity; :func:`record_omni` runs it on a plant (``recorder.record`` sends an omni
robot here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from simgap.envs.omni_dual_arm_carry_v0 import HOME
from simgap.models.effects import Effect, Plant, resolve
from simgap.models.effects.spec import to_spec
from simgap.models.omni_dual_arm.mjcf import BASE_JOINTS
from simgap.models.omni_dual_arm.robot import ARM_JOINTS, OmniDualArmRobot
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.recorder import sampling

WHEELS = ("wheel1", "wheel2", "wheel3")


def yaw_of(quat: np.ndarray) -> float:
    """The heading of a unit quaternion ``(w, x, y, z)``, rad."""
    w, x, y, z = (float(v) for v in quat)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class OmniSensors:
    """Reads the omni robot's sensors from a plant (nominal or rollered).

    Args:
        robot: the nominal robot (``A`` for the nominal model's wheel rates).
        plant: the plant stepped.

    """

    def __init__(self, robot: OmniDualArmRobot, plant: Plant) -> None:
        m = plant.model
        self.robot, self.plant = robot, plant
        names = {m.joint(i).name for i in range(m.njnt)}
        self.free = "base" in names
        arm = [m.joint(n).id for n in ARM_JOINTS]
        self.arm_q, self.arm_v = m.jnt_qposadr[arm], m.jnt_dofadr[arm]
        if self.free:
            j = m.joint("base")
            self.base_q, self.base_v = int(j.qposadr[0]), int(j.dofadr[0])
            wheels = [m.joint(n).id for n in WHEELS]
            self.wheel_q, self.wheel_v = m.jnt_qposadr[wheels], m.jnt_dofadr[wheels]
            self._roller_of = {m.geom(n).id: (int(m.joint(n).dofadr[0]), m.body(n).id)
                               for i in range(m.njnt)
                               if (n := m.joint(i).name).startswith(WHEELS) and "_roller" in n}
            self.roller_dofs = np.array(sorted(d for d, _ in self._roller_of.values()), int)
            self._jac = np.zeros((3, m.nv))
        else:
            planar = [m.joint(n).id for n in BASE_JOINTS]
            self.planar_q, self.planar_v = m.jnt_qposadr[planar], m.jnt_dofadr[planar]
        self.theta = np.zeros(3)  # the nominal model's integrated wheel angles
        self._rate = np.zeros(3)

    def roll_rollers(self) -> None:
        """Spin each roller touching the floor so its contact point does not slide sideways.

        A state set from measurements has its rollers at rest; on a base moving along a
        wheel's axis a touching roller then starts sliding, a kick no real run has. Its rate
        is chosen so the contact point's velocity along the direction the roller's spin
        moves it is zero (after ``mj_forward``: contacts and velocities current). Rollers off
        the floor stay at rest: what they spun at when they left it is not measured.
        """
        m, d = self.plant.model, self.plant.data
        for c in d.contact[:d.ncon]:
            roller = self._roller_of.get(int(c.geom1)) or self._roller_of.get(int(c.geom2))
            if roller is None:
                continue
            dof, body = roller
            mujoco.mj_jac(m, d, self._jac, None, c.pos, body)
            col = self._jac[:, dof]
            norm = float(col @ col)
            if norm > 0:
                d.qvel[dof] -= float(col @ (self._jac @ d.qvel)) / norm

    def pose(self) -> np.ndarray:
        """``(x, y, yaw)`` of the trunk, m and rad (yaw in (-pi, pi])."""
        qpos = self.plant.data.qpos
        if self.free:
            p = qpos[self.base_q:self.base_q + 7]
            return np.array([p[0], p[1], yaw_of(p[3:7])])
        return qpos[self.planar_q].copy()

    def twist(self) -> np.ndarray:
        """``V_c = (v_x, v_y, w_z)`` in the trunk frame C (m/s, rad/s)."""
        d = self.plant.data
        yaw = self.pose()[2]
        c, s = math.cos(yaw), math.sin(yaw)
        if self.free:
            v = d.qvel[self.base_v:self.base_v + 6]
            return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[5]])
        v = d.qvel[self.planar_v]
        return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])

    def wheels(self) -> tuple[np.ndarray, np.ndarray]:
        """Wheel angles and rates, rad and rad/s."""
        d = self.plant.data
        if self.free:
            return d.qpos[self.wheel_q].copy(), d.qvel[self.wheel_v].copy()
        return self.theta.copy(), self.robot.geometry.a_mat @ self.twist()

    def start(self, theta: np.ndarray) -> None:
        """Start the nominal model's wheel-angle integral at ``theta``."""
        self.theta = np.asarray(theta, float).copy()
        self._rate = self.robot.geometry.a_mat @ self.twist()

    def advance(self, dt: float) -> None:
        """After a step of ``dt`` s: integrate the nominal model's wheel angles (trapezoid)."""
        if not self.free:
            rate = self.robot.geometry.a_mat @ self.twist()
            self.theta += 0.5 * dt * (self._rate + rate)
            self._rate = rate

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q`` and ``qd`` in ``joint_names`` order (wheels, then arms) and the base pose."""
        d = self.plant.data
        theta, rate = self.wheels()
        return (np.r_[theta, d.qpos[self.arm_q]], np.r_[rate, d.qvel[self.arm_v]], self.pose())


class OmniExciter:
    """The base along a multi-sine body twist, the arms held at home.

    Torques are the nominal model's inverse dynamics along the reference (wheel rates
    ``A V_ref``, accelerations ``A dV_ref``; arms at rest at home) plus feedback: on each
    wheel's rate, a gain below ``J_w / dt`` so that the loop stays stable even on a wheel
    that has lost its grip and spins free (its own inertia ``J_w`` only: a stiffer rate loop
    chatters there, sampled); PD on the arms.

    Args:
        robot: the nominal robot.
        seed: the sines' phases.
        speed: peak body speeds ``(v_x, v_y, w_z)``, m/s and rad/s.
        freqs: the sines' frequencies, Hz (each twist axis gets all, random phases).
        wheel_gain: wheel torque per rad/s of rate error, N m s.
        arm_bandwidth: the arms' PD natural frequency, Hz (damping ratio 0.7).
        ramp: smooth start, s.

    """

    def __init__(self, robot: OmniDualArmRobot, seed: int = 0,
                 speed: tuple[float, float, float] = (0.45, 0.45, 1.0),
                 freqs: tuple[float, ...] = (0.13, 0.31, 0.59, 0.97), wheel_gain: float = 0.3,
                 arm_bandwidth: float = 2.0, ramp: float = 1.0) -> None:
        self.robot = robot
        self.model = robot.analytic()
        rng = np.random.default_rng(seed)
        self.w = 2 * np.pi * np.asarray(freqs, float)
        self.amp = np.asarray(speed, float)[:, None] / len(freqs)
        self.phase = rng.uniform(0, 2 * np.pi, (3, len(freqs)))
        self.a_mat = robot.geometry.a_mat
        self.wheel_gain, self.ramp = float(wheel_gain), float(ramp)
        self.home = np.asarray(HOME, float)
        q0 = np.r_[np.zeros(3), self.home]
        inertia = np.diag(np.asarray(self.model.mass_matrix(q0)))[3:]
        wn = 2 * np.pi * arm_bandwidth
        self.kp, self.kd = inertia * wn**2, inertia * 2 * 0.7 * wn
        self.effort = np.asarray(robot.effort, float)

    def twist(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference body twist ``V_ref(t)`` and its rate (ramped in from rest)."""
        x = min(t / self.ramp, 1.0) if self.ramp > 0 else 1.0
        ramp = 0.5 * (1 - math.cos(math.pi * x))
        dramp = 0.5 * math.pi * math.sin(math.pi * x) / self.ramp if x < 1.0 else 0.0
        arg = self.w * t + self.phase
        v = (self.amp * np.sin(arg)).sum(axis=1)
        dv = (self.amp * self.w * np.cos(arg)).sum(axis=1)
        return ramp * v, ramp * dv + dramp * v

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Wheel torques then arm torques, N m, clipped to the limits."""
        v, dv = self.twist(t)
        rate = self.a_mat @ v
        ref_qd = np.r_[rate, np.zeros(self.home.size)]
        ref_qdd = np.r_[self.a_mat @ dv, np.zeros(self.home.size)]
        ff = np.asarray(self.model.inverse_dynamics(np.r_[q[:3], self.home], ref_qd,
                                                    ref_qdd)).ravel()
        fb = np.r_[self.wheel_gain * (rate - qd[:3]),
                   self.kp * (self.home - q[3:]) - self.kd * qd[3:]]
        return np.clip(ff + fb, -self.effort, self.effort)


def rest_height(plant: Plant, seconds: float = 0.3) -> float:
    """The trunk's height on a rollered plant once it has settled on its rollers, m."""
    sensors = OmniSensors(plant.robot, plant)  # type: ignore[arg-type]
    if not sensors.free:
        return 0.0
    d = plant.data
    mujoco.mj_resetData(plant.model, d)
    place(plant, sensors, np.zeros(3), np.zeros(3), np.r_[np.zeros(3), HOME], np.zeros(17))
    for _ in range(int(round(seconds / plant.model.opt.timestep))):
        d.ctrl[:] = 0.0
        mujoco.mj_step(plant.model, d)
    return float(d.qpos[sensors.base_q + 2])


def place(plant: Plant, sensors: OmniSensors, pose: np.ndarray, twist_world: np.ndarray,
          q: np.ndarray, qd: np.ndarray, height: float | None = None,
          ctrl: np.ndarray | None = None, settle: int = 0) -> None:
    """Put the robot at ``pose`` moving with ``twist_world`` = (x_dot, y_dot, yaw_rate).

    ``q``, ``qd`` in ``joint_names`` order: the arms, and on a rollered plant the wheel
    hinges (on the nominal the wheel rates follow the twist). ``height``: the trunk's
    height on a rollered plant (default: the wheel radius). On a rollered plant the
    touching rollers spin with the floor (:meth:`OmniSensors.roll_rollers`), and
    ``settle`` > 0 steps under ``ctrl`` let the unmeasured tilt and height find the loads
    of the moment (:func:`settle_tilt`).
    """
    d = plant.data
    x, y, yaw = (float(v) for v in pose)
    d.qpos[sensors.arm_q], d.qvel[sensors.arm_v] = q[3:], qd[3:]
    if sensors.free:
        z = plant.robot.params.wheel_radius if height is None else height  # type: ignore[attr-defined]
        d.qpos[sensors.base_q:sensors.base_q + 7] = (x, y, z, math.cos(yaw / 2), 0, 0,
                                                     math.sin(yaw / 2))
        d.qvel[sensors.base_v:sensors.base_v + 6] = (twist_world[0], twist_world[1], 0, 0, 0,
                                                     twist_world[2])
        d.qpos[sensors.wheel_q], d.qvel[sensors.wheel_v] = q[:3], qd[:3]
        mujoco.mj_forward(plant.model, d)
        sensors.roll_rollers()
        if settle > 0 and ctrl is not None:
            settle_tilt(plant, sensors, ctrl, settle)
    else:
        d.qpos[sensors.planar_q], d.qvel[sensors.planar_v] = (x, y, yaw), twist_world
    mujoco.mj_forward(plant.model, d)
    sensors.start(q[:3])


def settle_tilt(plant: Plant, sensors: OmniSensors, ctrl: np.ndarray, steps: int) -> None:
    """Let a rollered trunk's height, roll and pitch settle under ``ctrl``, the rest held.

    A measured state has no tilt, and the contact is stiff: a trunk set level while its
    loads (accelerating, the arms' reaction) tilt it by a few 1e-4 rad starts with a kick.
    Each step keeps what the step did to the trunk's height, roll, pitch and their rates
    (halved: a damped relaxation) and to the rollers' spins, and puts everything measured
    back (position, heading, their rates, wheels, arms).
    """
    m, d = plant.model, plant.data
    b, v = sensors.base_q, sensors.base_v
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    spin = np.zeros(4)
    rollers = sensors.roller_dofs
    for _ in range(steps):
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d)
        z, vz, wxy = d.qpos[b + 2], d.qvel[v + 2], d.qvel[v + 3:v + 5] * 0.5
        turn = yaw_of(qpos[b + 3:b + 7]) - yaw_of(d.qpos[b + 3:b + 7])
        mujoco.mju_mulQuat(spin, np.array([math.cos(turn / 2), 0, 0, math.sin(turn / 2)]),
                           d.qpos[b + 3:b + 7].copy())
        roll = d.qvel[rollers].copy()
        d.qpos[:], d.qvel[:] = qpos, qvel
        d.qpos[b + 2], d.qpos[b + 3:b + 7] = z, spin
        d.qvel[v + 2], d.qvel[v + 3:v + 5] = 0.5 * vz, wxy
        d.qvel[rollers] = roll
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
    d.time = 0.0
    mujoco.mj_forward(m, d)
    sensors.roll_rollers()


def record_omni(robot: OmniDualArmRobot, effects: Sequence[str | Effect] = (),
                controller: OmniExciter | None = None, seconds: float = 20.0,
                rate: float | None = None, seed: int = 0, noise_q: float = 0.0,
                noise_qd: float = 0.0, noise_base: float = 0.0) -> Dataset:
    """Run the omni robot plus ``effects`` under ``controller``; the run with its ``base``.

    Args:
        robot: the nominal robot.
        effects: effect names, SPEC strings or objects (CONTRACTS section 5).
        controller: default :class:`OmniExciter` with ``seed``.
        seconds: duration, s.
        rate: sample (control) rate, Hz; default the physics rate. It must divide it.
        seed: seeds the reference phases, the effects' randomness and the noise.
        noise_q: encoder noise standard deviation on positions, rad.
        noise_qd: standard deviation on velocities, rad/s.
        noise_base: standard deviation of the localisation noise on ``x``, ``y`` (m) and
            yaw (rad).

    Raises:
        ValueError: for a bad duration, rate, noise level or effect.

    """
    effs = resolve(robot, tuple(effects))
    plant = Plant(robot, effs)
    timestep = float(plant.model.opt.timestep)
    rate, n_sub, n_t = sampling(plant, rate, seconds, noise_q, noise_qd, noise_base)
    ctrl = controller if controller is not None else OmniExciter(robot, seed)
    rng = np.random.default_rng(seed + 7919)
    sensors = OmniSensors(robot, plant)
    height = rest_height(plant)
    mujoco.mj_resetData(plant.model, plant.data)
    place(plant, sensors, np.zeros(3), np.zeros(3), np.r_[np.zeros(3), HOME], np.zeros(17),
          height or None)
    plant.reset(rng)
    n = len(robot.joint_names)
    ts = np.arange(n_t) / rate
    qs, qds, us, bases = (np.zeros((n_t, n)), np.zeros((n_t, n)), np.zeros((n_t, n)),
                          np.zeros((n_t, 3)))
    for k in range(n_t):
        q, qd, pose = sensors.read()
        q = q + rng.normal(0.0, noise_q, n) if noise_q else q
        qd = qd + rng.normal(0.0, noise_qd, n) if noise_qd else qd
        pose = pose + rng.normal(0.0, noise_base, 3) if noise_base else pose
        u = np.asarray(ctrl(ts[k], q, qd), float)
        qs[k], qds[k], us[k], bases[k] = q, qd, u, pose
        for _ in range(n_sub):  # the nominal's wheel angles integrate per physics step
            plant.step(u, 1)
            sensors.advance(timestep)
    bases[:, 2] = np.unwrap(bases[:, 2])
    meta = {"source": "simgap.sim2real.omni_runs", "robot_params": robot.overrides(),
            "effects": [to_spec(e) for e in effs], "controller": type(ctrl).__name__,
            "seed": seed, "noise_q": noise_q, "noise_qd": noise_qd, "noise_base": noise_base,
            "rate": rate}
    return Dataset(robot.name, ts, qs, qds, us, meta=meta, base=bases)
