"""Closed-loop runs made independently of simgap's recorder and effects library.

A second implementation of the data a real robot would give, following only CONTRACTS
section 4 and section 5's vocabulary: the nominal MJCF of a robot (``Robot.spec()``), raw
``mujoco`` and effect injections written here from scratch:

* ``joint_friction``: MuJoCo ``frictionloss`` plus linear damping on the joint, or (variant
  ``tanh``) a smooth ``coulomb tanh(qd / 0.01) + viscous qd`` torque applied each substep;
* ``payload``: a point mass in a new child body at the origin of a body;
* ``actuator_delay``: a FIFO of commands at the physics rate (any delay, not a sample
  multiple), pre-filled with the first command;
* ``sensor_bias``: a constant offset added to the encoder reading (the controller sees it);
* ``backlash``: a motor-side rotor (a free hinge/slide on the world with the rotor's
  inertia as armature) coupled to the link by a stiff penalty spring with a dead zone of
  ``width`` (full play), the encoder on the rotor;
* ``joint_elasticity``: the same rotor coupled by a linear spring-damper.

The physics runs at :data:`PHYSICS_RATE`; a controller (computed torque on random
minimum-jerk via-points, PID on a chirp, or PD plus gravity on via-points) runs at the file's
rate on the *measured* state and its command is held over the sample. Positions carry encoder
noise and quantisation; velocities come from a noisy velocity sensor or from differencing the
measured positions (raw or low-passed); ``ee`` is absent or carries noise.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np

from simgap.models import load_robot
from simgap.models.robot import Robot
from simgap.sim2real.dataset import Dataset

#: Physics rate, Hz (every file rate below divides it).
PHYSICS_RATE = 4000.0
RATES = (250.0, 500.0, 1000.0)
QD_SOURCES = ("sensor", "diff", "diff_lp")
EE_MODES = ("none", "noisy")
CONTROLLERS = ("computed_torque", "pid_chirp", "pd_viapoints")
EFFECTS = ("none", "joint_friction", "payload", "actuator_delay", "sensor_bias", "backlash",
           "joint_elasticity")
#: Bodies a payload may sit on (at the body origin).
PAYLOAD_BODIES = {"arm6": ("link2", "link3", "link4", "link5", "ee"), "crane": ("link3", "ee")}
PAYLOAD_MASS = {"arm6": (0.3, 8.0), "crane": (30.0, 800.0)}
CRANE_PROBABILITY = 0.3
#: Final chirp frequency per robot, Hz (the crane is slow and heavy).
CHIRP_TOP = {"arm6": 1.5, "crane": 0.6}
#: Torque budget of the excitation, fraction of each joint's limit.
TORQUE_FRACTION = 0.25


def nominal(name: str) -> Robot:
    """The nominal robot a file of ``name`` is compared with (the crane rigid, pcd=0)."""
    return load_robot("crane", pcd=0) if name == "crane" else load_robot(name)


@dataclass(frozen=True)
class Case:
    """Everything that defines one generated run.

    Args:
        robot: ``arm6`` or ``crane``.
        effect: a section 5 name (``none`` for a clean run).
        location: joint, body, ``all`` or ``-``.
        params: the effect's section 5 parameters, SI.
        hidden: implementation details that are not section 5 parameters (e.g. the
            backlash rotor inertia, the friction model).
        rate: file sample rate, Hz.
        qd_source: ``sensor``, ``diff`` or ``diff_lp``.
        ee: ``none`` (no column) or ``noisy``.
        controller: one of :data:`CONTROLLERS`.
        noise_q, quantum_q: encoder noise std and resolution, rad (slides: a tenth, m).
        noise_qd: velocity sensor noise std, rad/s.
        noise_ee: end-effector noise std, m.
        bandwidth: closed-loop natural frequency, Hz.
        seconds: duration, s.
        seed: seeds the reference and the noise.

    """

    robot: str
    effect: str
    location: str
    params: dict[str, float]
    rate: float
    qd_source: str
    ee: str
    controller: str
    noise_q: float
    quantum_q: float
    noise_qd: float
    noise_ee: float
    bandwidth: float
    seconds: float
    seed: int
    hidden: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return asdict(self)


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _slides(robot: Robot) -> np.ndarray:
    """True for prismatic controlled joints."""
    m = robot.model()
    return np.array([m.jnt_type[m.joint(n).id] == mujoco.mjtJoint.mjJNT_SLIDE
                     for n in robot.joint_names])


def link_inertia(robot: Robot) -> np.ndarray:
    """Diagonal of the nominal mass matrix at mid-range, actuator order, kg m^2 or kg."""
    m = robot.model()
    d = mujoco.MjData(m)
    lo, hi = robot.joint_range
    qa = [m.joint(n).qposadr[0] for n in robot.joint_names]
    da = [m.joint(n).dofadr[0] for n in robot.joint_names]
    d.qpos[qa] = 0.5 * (lo + hi)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    return np.diag(full)[da].copy()


def bias_observable(robot: Robot, joint: str, step: float = 0.05) -> bool:
    """Whether an offset of ``joint`` changes the mass matrix, bias forces or ``ee`` at all.

    arm6's ``q6`` turns a link whose mass sits on its axis with isotropic inertia, and ``ee``
    lies on that axis: a bias there cannot be seen in ``q, qd, u`` or ``ee``.
    """
    m = robot.model()
    d = mujoco.MjData(m)
    qa = [m.joint(n).qposadr[0] for n in robot.joint_names]
    j = robot.joint_names.index(joint)
    rng = np.random.default_rng(0)
    lo, hi = robot.joint_range
    change = 0.0
    for _ in range(5):
        q = rng.uniform(lo, hi)
        d.qvel[:] = rng.normal(size=m.nv)
        rows = []
        for dq in (0.0, step):
            d.qpos[qa] = q
            d.qpos[qa[j]] += dq
            mujoco.mj_forward(m, d)
            full = np.zeros((m.nv, m.nv))
            mujoco.mj_fullM(m, d, full)
            rows.append(np.r_[full.ravel(), d.qfrc_bias, d.xpos[m.body("ee").id]])
        change = max(change, float(np.abs(rows[1] - rows[0]).max()))
    return change > 1e-9


def draw_effect(kind: str, robot: Robot, rng: np.random.Generator
                ) -> tuple[str, dict[str, float], dict[str, Any]]:
    """Location, section 5 parameters and hidden details of a random ``kind`` effect."""
    names = robot.joint_names
    j = int(rng.integers(len(names)))
    slide = bool(_slides(robot)[j])
    lim = float(robot.effort[j])
    if kind == "none":
        return "-", {}, {}
    if kind == "joint_friction":
        c = lim * _loguniform(rng, 0.004, 0.06)
        v = lim * _loguniform(rng, 0.002, 0.03)
        r = rng.random()
        c, v = (0.0, v) if r < 0.15 else (c, 0.0) if r < 0.3 else (c, v)
        impl = "tanh" if rng.random() < 0.5 else "frictionloss"
        return names[j], {"coulomb": c, "viscous": v}, {"model": impl}
    if kind == "payload":
        body = str(rng.choice(PAYLOAD_BODIES[robot.name]))
        return body, {"mass": _loguniform(rng, *PAYLOAD_MASS[robot.name])}, {}
    if kind == "actuator_delay":
        loc = "all" if rng.random() < 0.25 else names[j]
        return loc, {"delay": float(rng.uniform(0.002, 0.04))}, {}
    if kind == "sensor_bias":
        lo, hi = (0.001, 0.03) if slide else (0.002, 0.08)
        bias = float(rng.choice([-1, 1])) * _loguniform(rng, lo, hi)
        return names[j], {"bias": bias}, {"observable": bias_observable(robot, names[j])}
    inertia = float(link_inertia(robot)[j])
    if kind == "backlash":
        lo, hi = (0.0005, 0.01) if slide else (0.001, 0.03)
        rotor = inertia * _loguniform(rng, 0.01, 0.1)
        return names[j], {"width": _loguniform(rng, lo, hi)}, {"rotor": rotor,
                                                             "contact_hz": 250.0}
    if kind == "joint_elasticity":
        rotor = inertia * _loguniform(rng, 0.02, 0.3)
        f = _loguniform(rng, 2.0, 20.0)  # link-side natural frequency, Hz
        k = inertia * (2 * np.pi * f) ** 2
        zeta = rng.uniform(0.02, 0.2)
        c = 2 * zeta * np.sqrt(k * inertia * rotor / (inertia + rotor))
        return names[j], {"stiffness": k, "damping": c, "rotor": rotor}, {"link_hz": f}
    raise ValueError(f"unknown effect {kind!r}; expected one of {EFFECTS}")


def draw_case(index: int, seed: int, seconds: float = 20.0) -> Case:
    """The ``index``-th random case of ``seed`` (robot, effect, controller, sensing)."""
    rng = np.random.default_rng([seed, index, 4242])
    name = "crane" if rng.random() < CRANE_PROBABILITY else "arm6"
    robot = nominal(name)
    kind = str(rng.choice(EFFECTS))
    loc, params, hidden = draw_effect(kind, robot, rng)
    return Case(
        robot=name, effect=kind, location=loc, params=params, hidden=hidden,
        rate=float(rng.choice(RATES)), qd_source=str(rng.choice(QD_SOURCES)),
        ee=str(rng.choice(EE_MODES)), controller=str(rng.choice(CONTROLLERS)),
        noise_q=_loguniform(rng, 5e-6, 1e-4),
        quantum_q=float(2 * np.pi / 2 ** rng.integers(16, 21)),
        noise_qd=_loguniform(rng, 3e-4, 5e-3), noise_ee=_loguniform(rng, 2e-4, 2e-3),
        bandwidth=float(rng.uniform(1.5, 3.0)), seconds=seconds,
        seed=int(rng.integers(1 << 30)),
    )


class _Machine:
    """The plant: the nominal MJCF edited for one effect, stepped at :data:`PHYSICS_RATE`."""

    def __init__(self, robot: Robot, case: Case) -> None:
        self.case = case
        names = robot.joint_names
        spec = robot.spec()
        spec.option.timestep = 1.0 / PHYSICS_RATE
        eff, loc, p = case.effect, case.location, case.params
        self.rotor_of: dict[str, str] = {}
        if eff == "joint_friction" and case.hidden.get("model") == "frictionloss":
            jt = spec.joint(loc)
            jt.frictionloss = p["coulomb"]
            damping = np.array(jt.damping, float)
            damping[0] += p["viscous"]
            jt.damping = damping
        elif eff == "payload":
            extra = spec.body(loc).add_body(name=f"indep_payload_{loc}")
            extra.explicitinertial = True
            extra.mass = p["mass"]
            extra.inertia = [1e-6 * p["mass"]] * 3
        elif eff in ("backlash", "joint_elasticity"):
            link = spec.joint(loc)
            rotor = spec.worldbody.add_body(name=f"indep_rotor_{loc}", pos=[0, 0, -5.0])
            rotor.explicitinertial = True
            rotor.mass, rotor.inertia, rotor.gravcomp = 1e-4, [1e-8] * 3, 1.0
            inertia = p["rotor"] if eff == "joint_elasticity" else case.hidden["rotor"]
            rotor.add_joint(name=f"{loc}_motor", type=link.type, axis=[1, 0, 0],
                            armature=inertia)
            spec.actuator(loc).target = f"{loc}_motor"
            self.rotor_of[loc] = f"{loc}_motor"
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.act = np.array([m.actuator(n).id for n in names])
        self.link_q = np.array([m.joint(n).qposadr[0] for n in names])
        self.link_v = np.array([m.joint(n).dofadr[0] for n in names])
        enc = [self.rotor_of.get(n, n) for n in names]
        self.enc_q = np.array([m.joint(n).qposadr[0] for n in enc])
        self.enc_v = np.array([m.joint(n).dofadr[0] for n in enc])
        self.ee_id = m.body("ee").id
        self.j = names.index(loc) if loc in names else None
        steps = int(round(p.get("delay", 0.0) * PHYSICS_RATE)) if eff == "actuator_delay" else 0
        self.delay_steps = steps
        self.delayed = (np.ones(len(names), bool) if loc == "all" else
                        np.arange(len(names)) == self.j) if steps else None
        self.fifo: list[np.ndarray] = []
        if eff == "backlash":
            r = case.hidden["rotor"]
            self.k_contact = r * (2 * np.pi * case.hidden["contact_hz"]) ** 2
            self.c_contact = 2 * 0.3 * np.sqrt(self.k_contact * r)

    def set_rest(self, q: np.ndarray) -> None:
        """Place the link (and rotor) joints at ``q`` at rest; a spring starts preloaded."""
        d = self.data
        d.qpos[self.link_q] = q
        d.qpos[self.enc_q] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)
        if self.case.effect == "joint_elasticity":
            # the static deflection holding the link against gravity (link side at q)
            tau = d.qfrc_bias[self.link_v[self.j]] - d.qfrc_passive[self.link_v[self.j]]
            d.qpos[self.enc_q[self.j]] = q[self.j] + tau / self.case.params["stiffness"]
            mujoco.mj_forward(self.model, d)

    def _coupling(self) -> None:
        """Rotor-link torque of a backlash or an elastic joint, into ``qfrc_applied``."""
        d, p, j = self.data, self.case.params, self.j
        dq = d.qpos[self.enc_q[j]] - d.qpos[self.link_q[j]]
        dv = d.qvel[self.enc_v[j]] - d.qvel[self.link_v[j]]
        if self.case.effect == "joint_elasticity":
            f = p["stiffness"] * dq + p["damping"] * dv
        else:
            half = 0.5 * p["width"]
            pen = dq - np.clip(dq, -half, half)
            f = self.k_contact * pen + (self.c_contact * dv if pen != 0 else 0.0)
        d.qfrc_applied[self.enc_v[j]] = -f
        d.qfrc_applied[self.link_v[j]] = f

    def _friction(self) -> None:
        p, dof = self.case.params, self.link_v[self.j]
        qd = self.data.qvel[dof]
        self.data.qfrc_applied[dof] = -p["coulomb"] * np.tanh(qd / 0.01) - p["viscous"] * qd

    def step(self, u: np.ndarray, substeps: int) -> None:
        """Hold command ``u`` for ``substeps`` physics steps."""
        eff = self.case.effect
        for _ in range(substeps):
            cmd = u
            if self.delayed is not None:
                if not self.fifo:
                    self.fifo = [u.copy()] * self.delay_steps
                self.fifo.append(u.copy())
                cmd = np.where(self.delayed, self.fifo.pop(0), u)
            self.data.ctrl[self.act] = cmd
            if eff in ("backlash", "joint_elasticity"):
                self._coupling()
            elif eff == "joint_friction" and self.case.hidden.get("model") == "tanh":
                self._friction()
            mujoco.mj_step(self.model, self.data)

    def truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Encoder-side positions and velocities and the true ``ee`` position."""
        d = self.data
        return d.qpos[self.enc_q].copy(), d.qvel[self.enc_v].copy(), d.xpos[self.ee_id].copy()


class _Reference:
    """Smooth reference: random minimum-jerk via-points or a per-joint chirp."""

    def __init__(self, robot: Robot, kind: str, seconds: float, rng: np.random.Generator
                 ) -> None:
        lo, hi = robot.joint_range
        self.center, self.half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        self.inertia = link_inertia(robot)
        acc = TORQUE_FRACTION * np.asarray(robot.effort, float) / self.inertia
        self.kind = kind
        n = len(robot.joint_names)
        if kind == "chirp":
            self.f0, self.f1, self.T = 0.1, CHIRP_TOP[robot.name], seconds
            self.amp = np.minimum(0.3 * self.half, acc / (2 * np.pi * self.f1) ** 2)
            self.phase = rng.uniform(0, 2 * np.pi, n)
            self.start = self.center
            return
        self.times = [0.0]
        self.points = [self.center.copy()]
        while self.times[-1] < seconds + 2:
            dur = rng.uniform(0.6, 1.6)
            step = np.minimum(0.4 * self.half, acc * dur**2 / 5.8)
            nxt = np.clip(self.points[-1] + rng.uniform(-1, 1, n) * step,
                          self.center - 0.45 * self.half, self.center + 0.45 * self.half)
            self.times.append(self.times[-1] + dur)
            self.points.append(nxt)
        self.start = self.center

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at ``t``."""
        if self.kind == "chirp":  # blended in from rest over RAMP s (cosine ramp g)
            r = 2.0
            g, dg, ddg = ((1.0, 0.0, 0.0) if t >= r else
                          (0.5 * (1 - np.cos(np.pi * t / r)),
                           0.5 * np.pi / r * np.sin(np.pi * t / r),
                           0.5 * (np.pi / r) ** 2 * np.cos(np.pi * t / r)))
            rate = (self.f1 - self.f0) / self.T
            ph = 2 * np.pi * (self.f0 * t + 0.5 * rate * t * t) + self.phase
            w, dw = 2 * np.pi * (self.f0 + rate * t), 2 * np.pi * rate
            s, c = self.amp * np.sin(ph), self.amp * np.cos(ph)
            x, dx, ddx = s, w * c, dw * c - w * w * s
            return (self.center + g * x, dg * x + g * dx, ddg * x + 2 * dg * dx + g * ddx)
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        t0, t1 = self.times[k], self.times[k + 1]
        p0, p1 = self.points[k], self.points[k + 1]
        s = (t - t0) / (t1 - t0)
        b = 10 * s**3 - 15 * s**4 + 6 * s**5
        db = (30 * s**2 - 60 * s**3 + 30 * s**4) / (t1 - t0)
        ddb = (60 * s - 180 * s**2 + 120 * s**3) / (t1 - t0) ** 2
        return p0 + b * (p1 - p0), db * (p1 - p0), ddb * (p1 - p0)


class _Controller:
    """Feedback on the measured state with the nominal model (MuJoCo, not CasADi)."""

    def __init__(self, robot: Robot, case: Case, ref: _Reference) -> None:
        self.kind, self.ref = case.controller, ref
        self.m = robot.model()
        self.d = mujoco.MjData(self.m)
        self.qa = np.array([self.m.joint(n).qposadr[0] for n in robot.joint_names])
        self.da = np.array([self.m.joint(n).dofadr[0] for n in robot.joint_names])
        self.effort = np.asarray(robot.effort, float)
        wn = 2 * np.pi * case.bandwidth
        J = ref.inertia
        self.wn = wn
        self.kp, self.kd = J * wn**2, J * 2 * 0.8 * wn
        self.ki = self.kp * wn / 6.0
        self.integral: np.ndarray | None = None

    def _inverse(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        d = self.d
        d.qpos[self.qa], d.qvel[self.da], d.qacc[self.da] = q, qd, qdd
        mujoco.mj_inverse(self.m, d)
        return d.qfrc_inverse[self.da].copy()

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, dt: float) -> np.ndarray:
        """The held command for the next sample, N m or N."""
        qr, vr, ar = self.ref(t)
        e, ed = qr - q, vr - qd
        z = np.zeros_like(q)
        if self.kind == "computed_torque":
            u = self._inverse(q, qd, ar + self.wn**2 * e + 2 * 0.8 * self.wn * ed)
        elif self.kind == "pd_viapoints":
            u = self._inverse(q, z, z) + self.kp * e + self.kd * ed
        else:  # PID, integrator preloaded with the holding torque (bumpless start)
            if self.integral is None:
                self.integral = self._inverse(q, z, z) / np.maximum(self.ki, 1e-12)
            self.integral = np.clip(self.integral + e * dt, -self.effort / self.ki,
                                    self.effort / self.ki)
            u = self.kp * e + self.ki * self.integral + self.kd * ed
        return np.clip(u, -self.effort, self.effort)


def generate(case: Case) -> Dataset:
    """Simulate ``case`` and return its CONTRACTS section 4 run.

    Raises:
        ValueError: for a rate that does not divide :data:`PHYSICS_RATE` or a run that
            leaves the joint range or diverges.

    """
    substeps = int(round(PHYSICS_RATE / case.rate))
    if substeps < 1 or abs(substeps * case.rate - PHYSICS_RATE) > 1e-6:
        raise ValueError(f"rate {case.rate} Hz must divide {PHYSICS_RATE:g} Hz")
    robot = nominal(case.robot)
    rng = np.random.default_rng(case.seed)
    ref = _Reference(robot, "chirp" if case.controller == "pid_chirp" else "viapoints",
                     case.seconds, rng)
    ctrl = _Controller(robot, case, ref)
    plant = _Machine(robot, case)
    plant.set_rest(ref.start)
    n, dt = len(robot.joint_names), 1.0 / case.rate
    n_t = int(round(case.seconds * case.rate))
    slide = _slides(robot)
    quantum = np.where(slide, 0.1 * case.quantum_q, case.quantum_q)
    sigma_q = np.where(slide, 0.1 * case.noise_q, case.noise_q)
    bias = np.zeros(n)
    if case.effect == "sensor_bias":
        bias[robot.joint_names.index(case.location)] = case.params["bias"]
    qs, qds, us = (np.zeros((n_t, n)) for _ in range(3))
    ees = np.zeros((n_t, 3))
    prev_q, filt = None, np.zeros(n)
    alpha = dt / (dt + 1.0 / (2 * np.pi * 80.0))  # first-order low-pass at 80 Hz
    for k in range(n_t):
        q, qd, ee = plant.truth()
        qm = np.round((q + bias + rng.normal(0, 1, n) * sigma_q) / quantum) * quantum
        if case.qd_source == "sensor":
            qdm = qd + rng.normal(0, case.noise_qd, n)
        else:
            raw = np.zeros(n) if prev_q is None else (qm - prev_q) / dt
            filt = raw if case.qd_source == "diff" else filt + alpha * (raw - filt)
            qdm = filt.copy()
        prev_q = qm
        u = ctrl(k * dt, qm, qdm, dt)
        qs[k], qds[k], us[k], ees[k] = qm, qdm, u, ee
        plant.step(u, substeps)
        if not np.isfinite(plant.data.qpos).all():
            raise ValueError(f"run diverged at t = {k * dt:.3f} s ({case.effect})")
    ee_out = None
    if case.ee == "noisy":
        ee_out = ees + rng.normal(0, case.noise_ee, ees.shape)
    meta = {"source": "simgap.sim2real.independent", "case": case.as_dict()}
    return Dataset(case.robot, np.arange(n_t) * dt, qs, qds, us, ee_out, meta)
