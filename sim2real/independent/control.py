"""References and controllers of the independent runs (they see only the measurements).

References: random minimum-jerk via-points, a per-joint chirp, or a multi-sine, about the
middle of each joint's range within a torque budget. Controllers, at the file's rate on the
*measured* state, their command held over the sample: PD plus gravity compensation,
computed torque, PID (integrator preloaded with the holding torque) and the project's
NMPC (:class:`simgap.mpc.policy.MPCPolicy`, arm6 only) tracking the reference's gripper
path. The first three use the nominal model through raw ``mujoco``.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from simgap.models.robot import Robot
from simgap.sim2real.independent.cases import Case, link_inertia

#: Inertial torque budget of the excitation, share of each joint's limit.
TORQUE_FRACTION = 0.25
#: Highest chirp / multi-sine frequency per robot, Hz (the crane is slow and heavy).
TOP_FREQUENCY = {"arm6": 1.5, "crane": 0.6}
#: The MPC's shooting interval, s (it solves every interval and holds the input).
MPC_INTERVAL = 0.02


class Reference:
    """A smooth joint reference: ``(q, qd, qdd)`` at time ``t``."""

    def __init__(self, robot: Robot, kind: str, seconds: float, rng: np.random.Generator) -> None:
        lo, hi = robot.joint_range
        self.center, self.half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        self.inertia = link_inertia(robot)
        acc = TORQUE_FRACTION * np.asarray(robot.effort, float) / self.inertia
        self.kind = kind
        n = len(robot.joint_names)
        top = TOP_FREQUENCY[robot.name]
        self.start = self.center.copy()
        if kind == "chirp":
            self.f0, self.f1, self.T = 0.1, top, seconds
            self.amp = np.minimum(0.3 * self.half, acc / (2 * np.pi * self.f1) ** 2)
            self.phase = rng.uniform(0, 2 * np.pi, n)
        elif kind == "multisine":
            self.freqs = np.sort(rng.uniform(0.1, top, 5))
            w = 2 * np.pi * self.freqs
            self.amp = np.minimum((0.3 * self.half / 5)[:, None], acc[:, None] / 5 / w[None] ** 2)
            self.phase = rng.uniform(0, 2 * np.pi, self.amp.shape)
        else:
            self.times = [0.0]
            self.points = [self.center.copy()]
            while self.times[-1] < seconds + 2:
                dur = rng.uniform(0.6, 1.6)
                step = np.minimum(0.4 * self.half, acc * dur**2 / 5.8)
                nxt = np.clip(self.points[-1] + rng.uniform(-1, 1, n) * step,
                              self.center - 0.45 * self.half, self.center + 0.45 * self.half)
                self.times.append(self.times[-1] + dur)
                self.points.append(nxt)
        self.motion = self._motion(seconds)

    def _motion(self, seconds: float) -> np.ndarray:
        """Half the peak-to-peak swing of the reference on each joint."""
        q = np.array([self(t)[0] for t in np.linspace(0, seconds, 400)])
        return 0.5 * (q.max(axis=0) - q.min(axis=0))

    @staticmethod
    def _ramp(t: float, r: float = 2.0) -> tuple[float, float, float]:
        if t >= r:
            return 1.0, 0.0, 0.0
        return (0.5 * (1 - np.cos(np.pi * t / r)), 0.5 * np.pi / r * np.sin(np.pi * t / r),
                0.5 * (np.pi / r) ** 2 * np.cos(np.pi * t / r))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at ``t``."""
        if self.kind in ("chirp", "multisine"):
            g, dg, ddg = self._ramp(t)
            if self.kind == "chirp":
                rate = (self.f1 - self.f0) / self.T
                ph = 2 * np.pi * (self.f0 * t + 0.5 * rate * t * t) + self.phase
                w, dw = 2 * np.pi * (self.f0 + rate * t), 2 * np.pi * rate
                s, c = self.amp * np.sin(ph), self.amp * np.cos(ph)
                x, dx, ddx = s, w * c, dw * c - w * w * s
            else:
                w = 2 * np.pi * self.freqs[None]
                ph = w * t + self.phase
                s, c = self.amp * np.sin(ph), self.amp * np.cos(ph)
                x, dx, ddx = (s.sum(1), (w * c).sum(1), (-w * w * s).sum(1))
            return (self.center + g * x, dg * x + g * dx, ddg * x + 2 * dg * dx + g * ddx)
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        t0, t1 = self.times[k], self.times[k + 1]
        p0, p1 = self.points[k], self.points[k + 1]
        s = (t - t0) / (t1 - t0)
        b = 10 * s**3 - 15 * s**4 + 6 * s**5
        db = (30 * s**2 - 60 * s**3 + 30 * s**4) / (t1 - t0)
        ddb = (60 * s - 180 * s**2 + 120 * s**3) / (t1 - t0) ** 2
        return p0 + b * (p1 - p0), db * (p1 - p0), ddb * (p1 - p0)


class Feedback:
    """PD plus gravity, computed torque or PID on the nominal model (raw ``mujoco``)."""

    def __init__(self, robot: Robot, case: Case, ref: Reference) -> None:
        self.kind, self.ref = case.controller, ref
        self.m = robot.model()
        self.d = mujoco.MjData(self.m)
        self.qa = np.array([self.m.joint(n).qposadr[0] for n in robot.joint_names])
        self.da = np.array([self.m.joint(n).dofadr[0] for n in robot.joint_names])
        self.effort = np.asarray(robot.effort, float)
        wn = 2 * np.pi * case.bandwidth
        inertia = ref.inertia
        self.wn = wn
        self.kp, self.kd = inertia * wn**2, inertia * 2 * 0.8 * wn
        self.ki = self.kp * wn / 6.0
        self.integral: np.ndarray | None = None

    def _inverse(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        d = self.d
        d.qpos[self.qa], d.qvel[self.da], d.qacc[self.da] = q, qd, qdd
        mujoco.mj_inverse(self.m, d)
        return d.qfrc_inverse[self.da].copy()

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, dt: float) -> np.ndarray:
        """The command held over the next sample, N m or N."""
        qr, vr, ar = self.ref(t)
        e, ed = qr - q, vr - qd
        z = np.zeros_like(q)
        if self.kind == "computed_torque":
            u = self._inverse(q, qd, ar + self.wn**2 * e + 2 * 0.8 * self.wn * ed)
        elif self.kind == "pd_gravity":
            u = self._inverse(q, z, z) + self.kp * e + self.kd * ed
        else:  # PID, integrator preloaded with the holding torque (bumpless start)
            if self.integral is None:
                self.integral = self._inverse(q, z, z) / np.maximum(self.ki, 1e-12)
            self.integral = np.clip(self.integral + e * dt, -self.effort / self.ki,
                                    self.effort / self.ki)
            u = self.kp * e + self.ki * self.integral + self.kd * ed
        return np.clip(u, -self.effort, self.effort)


class MPCController:
    """The project's NMPC tracking the gripper path of the joint reference (arm6)."""

    def __init__(self, robot: Robot, ref: Reference, rate: float) -> None:
        from simgap.mpc.ocp import OCPConfig
        from simgap.mpc.policy import MPCPolicy

        m = robot.model()
        d = mujoco.MjData(m)
        qa = [m.joint(n).qposadr[0] for n in robot.joint_names]
        ee = m.body("ee").id

        def path(t: np.ndarray) -> np.ndarray:
            out = np.zeros((len(np.atleast_1d(t)), 3))
            for i, ti in enumerate(np.atleast_1d(t)):
                d.qpos[qa] = ref(float(ti))[0]
                mujoco.mj_kinematics(m, d)
                out[i] = d.xpos[ee]
            return out

        n = len(robot.joint_names)
        slices = {"q": slice(0, n), "qd": slice(n, 2 * n)}
        self.effort = np.asarray(robot.effort, float)
        self.policy = MPCPolicy(robot, slices, 1.0 / rate, "sqp",
                                OCPConfig(interval=MPC_INTERVAL), reference=path)
        self.policy.reset()

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, dt: float) -> np.ndarray:
        """The command held over the next sample, N m or N."""
        return self.policy.act(np.concatenate([q, qd])).astype(float) * self.effort


Controller = Callable[[float, np.ndarray, np.ndarray, float], np.ndarray]


def make_controller(robot: Robot, case: Case, ref: Reference) -> Controller:
    """The case's controller."""
    if case.controller == "mpc":
        return MPCController(robot, ref, case.rate)
    return Feedback(robot, case, ref)
