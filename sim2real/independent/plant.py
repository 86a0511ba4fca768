"""The benchmark's "real" plant: the nominal MJCF edited for one case, in raw ``mujoco``.

Written from CONTRACTS sections 4-5 alone; nothing here comes from ``simgap.models.effects``
or the diagnosis. The plant carries the case's nominal-parameter error (every body's mass
and inertia off by a few percent) and its hidden effects:

* ``joint_friction``: MuJoCo ``frictionloss`` plus damping; or a smooth ``tanh`` law; or a
  Stribeck law, whose breakaway force decays to the Coulomb level with speed;
* ``payload``: a new child body with an offset centre of mass and a full inertia;
* ``actuator_delay``: a FIFO of commands at the physics rate (any dead time);
* ``sensor_bias``: added by the sensing, not here;
* ``backlash`` and ``joint_elasticity``: a rotor (a free joint on the world with the rotor's
  inertia as armature) that the motor drives, coupled to the link by a stiff penalty spring
  with a dead zone, or by a spring-damper; the encoder reads the rotor;
* ``torque_offset``: a constant generalised force;
* ``wind`` (crane): a steady wind with first-order gusts, quadratic drag on the boom, the
  inner telescope and the carried element, at their centres;
* ``link_elasticity`` (crane): the last link as the distributed flexible beam of the
  crane's own model (``flexible_segments``), its Young's modulus scaled;
* out of the vocabulary: a position-periodic ripple (``cogging``), a time-periodic torque
  (``periodic_torque``), a position-dependent counterbalance (``counterbalance_spring``),
  and a differential wrist's motor friction coupling q5 and q6 (``coupled_friction``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from simgap.models import load_robot
from simgap.models.robot import Robot
from simgap.sim2real.independent.cases import PHYSICS_RATE, Case, Injected, nominal_params

#: Air density, kg/m^3, and drag coefficient of the boom's box sections and the element.
AIR_DENSITY = 1.225
DRAG_COEFFICIENT = 1.2
#: Exposed areas of the crane's bodies, m^2 (boom 9 m x 0.4 m, telescope 8 m x 0.25 m, the
#: 2.5 x 1.5 m element face on).
WIND_AREAS = {"link2": 3.6, "link3": 2.0, "ee": 3.75}


def plant_robot(case: Case) -> Robot:
    """The robot the plant is built from: the nominal one, or the crane with a flexible boom."""
    boom = [e for e in case.effects if e.effect == "link_elasticity"]
    if not boom:
        return load_robot(case.robot, **nominal_params(case.robot))
    e = load_robot("crane", pcd=0).params.youngs_modulus * boom[0].hidden["youngs_factor"]
    return load_robot("crane", pcd=0, flexible_segments=int(boom[0].hidden["segments"]),
                      youngs_modulus=float(e))


def steady_wind_force(eff: Injected) -> np.ndarray:
    """The steady (gust-free) drag of a ``wind`` effect summed over the bodies, world N."""
    speed = eff.params["speed"]
    direction = np.array([np.cos(eff.hidden["heading"]), np.sin(eff.hidden["heading"]), 0.0])
    total = sum(WIND_AREAS.values())
    return 0.5 * AIR_DENSITY * DRAG_COEFFICIENT * total * speed**2 * direction


class Machine:
    """The plant of ``case``, stepped at :data:`PHYSICS_RATE`.

    Args:
        case: the run.
        centre, half: centre and half-amplitude of the reference on each joint (the
            counterbalance is centred on the motion).

    """

    def __init__(self, case: Case, centre: np.ndarray, half: np.ndarray) -> None:
        self.case = case
        self.robot = plant_robot(case)
        names = self.robot.joint_names
        self.n = len(names)
        spec = self.robot.spec()
        spec.option.timestep = 1.0 / PHYSICS_RATE
        for body, err in case.mass_error.items():
            b = spec.body(body)
            if b is None:  # (a flexible boom's segments replace the rigid link)
                continue
            b.mass = b.mass * (1.0 + err)
            scale = 1.0 + case.inertia_error[body]
            if np.any(np.asarray(b.fullinertia)) and not np.isnan(b.fullinertia).any():
                b.fullinertia = np.asarray(b.fullinertia) * scale
            b.inertia = np.asarray(b.inertia) * scale
        self.rotor_of: dict[str, str] = {}
        for eff in case.effects:
            self._edit(spec, eff)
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
        self.centre, self.half = np.asarray(centre, float), np.asarray(half, float)
        self.time = 0.0
        delays = [e for e in case.effects if e.effect == "actuator_delay"]
        self.delay_steps = int(round(delays[0].params["delay"] * PHYSICS_RATE)) if delays else 0
        self.delayed = (np.ones(self.n, bool) if delays and delays[0].location == "all" else
                        np.array([n == delays[0].location for n in names])) if delays else None
        self.fifo: list[np.ndarray] = []
        self.gust = np.zeros(2)
        self.rng = np.random.default_rng(case.seed + 17)
        self.hooks = [e for e in case.effects if e.effect in (
            "backlash", "joint_elasticity", "torque_offset", "wind", "cogging",
            "periodic_torque", "counterbalance_spring", "coupled_friction")
            or (e.effect == "joint_friction" and e.hidden.get("law") != "frictionloss")]

    # ---- model edits -------------------------------------------------------------------
    def _edit(self, spec: mujoco.MjSpec, eff: Injected) -> None:
        p, loc = eff.params, eff.location
        if eff.effect == "joint_friction" and eff.hidden.get("law") == "frictionloss":
            jt = spec.joint(loc)
            jt.frictionloss = p["coulomb"]
            damping = np.array(jt.damping, float)
            damping[0] += p["viscous"]
            jt.damping = damping
        elif eff.effect == "payload":
            extra = spec.body(loc).add_body(name=f"indep_payload_{loc}", pos=eff.hidden["com"])
            extra.explicitinertial = True
            extra.mass = p["mass"]
            extra.fullinertia = eff.hidden["inertia"]
        elif eff.effect in ("backlash", "joint_elasticity"):
            link = spec.joint(loc)
            rotor = spec.worldbody.add_body(name=f"indep_rotor_{loc}", pos=[0, 0, -5.0])
            rotor.explicitinertial = True
            rotor.mass, rotor.inertia, rotor.gravcomp = 1e-4, [1e-8] * 3, 1.0
            inertia = p["rotor"] if eff.effect == "joint_elasticity" else eff.hidden["rotor"]
            rotor.add_joint(name=f"{loc}_motor", type=link.type, axis=[1, 0, 0],
                            armature=inertia)
            spec.actuator(loc).target = f"{loc}_motor"
            self.rotor_of[loc] = f"{loc}_motor"

    # ---- state -------------------------------------------------------------------------
    def set_rest(self, q: np.ndarray) -> None:
        """Place the links (and rotors) at ``q`` at rest; a spring starts preloaded."""
        d = self.data
        d.qpos[self.link_q] = q
        d.qpos[self.enc_q] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)
        for eff in self.case.effects:
            if eff.effect == "joint_elasticity":
                j = self.robot.joint_names.index(eff.location)
                tau = d.qfrc_bias[self.link_v[j]] - d.qfrc_passive[self.link_v[j]]
                d.qpos[self.enc_q[j]] = q[j] + tau / eff.params["stiffness"]
        self._settle_beam()
        mujoco.mj_forward(self.model, d)

    def _settle_beam(self) -> None:
        """Put a flexible boom's hinges in static equilibrium (fixed-point iteration)."""
        m, d = self.model, self.data
        own = set(self.link_q.tolist()) | set(self.enc_q.tolist())
        extra = [j for j in range(m.njnt) if m.jnt_qposadr[j] not in own
                 and m.jnt_stiffness[j] > 0]
        if not extra:
            return
        qa, da, k = m.jnt_qposadr[extra], m.jnt_dofadr[extra], m.jnt_stiffness[extra]
        for _ in range(60):
            mujoco.mj_forward(m, d)
            d.qpos[qa] = m.qpos_spring[qa] - d.qfrc_bias[da] / k

    def truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Encoder-side ``q, qd``, the link-side ``q`` and the true ``ee`` position."""
        d = self.data
        return (d.qpos[self.enc_q].copy(), d.qvel[self.enc_v].copy(), d.qpos[self.link_q].copy(),
                d.xpos[self.ee_id].copy())

    def full_state(self) -> np.ndarray:
        """The full physics state (for the yardstick's open-loop windows)."""
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        out = np.zeros(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, out, spec)
        return out

    # ---- dynamics ----------------------------------------------------------------------
    def _forces(self) -> None:
        """Every per-substep generalised force and body force of the hidden effects."""
        d = self.data
        d.qfrc_applied[:] = 0.0
        d.xfrc_applied[:] = 0.0
        names = self.robot.joint_names
        for eff in self.hooks:
            p = eff.params
            j = names.index(eff.location) if eff.location in names else None
            if eff.effect in ("backlash", "joint_elasticity"):
                dq = d.qpos[self.enc_q[j]] - d.qpos[self.link_q[j]]
                dv = d.qvel[self.enc_v[j]] - d.qvel[self.link_v[j]]
                if eff.effect == "joint_elasticity":
                    f = p["stiffness"] * dq + p["damping"] * dv
                else:
                    r = eff.hidden["rotor"]
                    k = r * (2 * np.pi * eff.hidden["contact_hz"]) ** 2
                    half = 0.5 * p["width"]
                    pen = dq - np.clip(dq, -half, half)
                    f = k * pen + (2 * 0.3 * np.sqrt(k * r) * dv if pen != 0 else 0.0)
                d.qfrc_applied[self.enc_v[j]] -= f
                d.qfrc_applied[self.link_v[j]] += f
            elif eff.effect == "joint_friction":
                qd = d.qvel[self.link_v[j]]
                v_s = eff.hidden["speed_scale"]
                c = p["coulomb"]
                if eff.hidden["law"] == "stribeck":
                    s, v_b = eff.hidden["breakaway"], eff.hidden["stribeck_speed"]
                    c = c + (s - c) * np.exp(-((qd / v_b) ** 2))
                d.qfrc_applied[self.link_v[j]] -= c * np.tanh(qd / v_s) + p["viscous"] * qd
            elif eff.effect == "torque_offset":
                d.qfrc_applied[self.link_v[j]] += p["offset"]
            elif eff.effect == "cogging":
                q = d.qpos[self.link_q[j]]
                d.qfrc_applied[self.link_v[j]] += p["amplitude"] * np.sin(
                    p["cycles"] * q + eff.hidden["phase"])
            elif eff.effect == "periodic_torque":
                d.qfrc_applied[self.link_v[j]] += p["amplitude"] * np.sin(
                    2 * np.pi * p["frequency"] * self.time + eff.hidden["phase"])
            elif eff.effect == "counterbalance_spring":
                q = d.qpos[self.link_q[j]]
                h = max(float(self.half[j]), 1e-3)
                centre = self.centre[j] + eff.hidden["centre_share"] * h
                d.qfrc_applied[self.link_v[j]] -= p["swing"] * (q - centre) / h
            elif eff.effect == "coupled_friction":
                a, b = (names.index(n) for n in eff.hidden["pair"])
                va, vb = d.qvel[self.link_v[a]], d.qvel[self.link_v[b]]
                motors = np.array([va, va + vb])  # a differential wrist's motor speeds
                f = (p["coulomb"] * np.tanh(motors / eff.hidden["speed_scale"])
                     + p["viscous"] * motors)
                d.qfrc_applied[self.link_v[a]] -= f[0] + f[1]
                d.qfrc_applied[self.link_v[b]] -= f[1]
            elif eff.effect == "wind":
                self._wind(eff)

    def _wind(self, eff: Injected) -> None:
        """Quadratic drag of the steady wind plus gusts, at the exposed bodies' centres."""
        d, m = self.data, self.model
        heading = eff.hidden["heading"]
        mean = eff.params["speed"] * np.array([np.cos(heading), np.sin(heading)])
        v = mean + self.gust
        force = 0.5 * AIR_DENSITY * DRAG_COEFFICIENT * np.linalg.norm(v) * v
        for body, area in WIND_AREAS.items():
            d.xfrc_applied[m.body(body).id, :2] += area * force

    def _gusts(self, dt: float) -> None:
        for eff in self.case.effects:
            if eff.effect == "wind":
                tau = eff.hidden["gust_tau"]
                sigma = eff.hidden["gust"] * eff.params["speed"]
                a = np.exp(-dt / tau)
                self.gust = a * self.gust + sigma * np.sqrt(1 - a * a) * self.rng.normal(size=2)

    def step(self, u: np.ndarray, substeps: int) -> None:
        """Hold command ``u`` for ``substeps`` physics steps."""
        self._gusts(substeps / PHYSICS_RATE)
        for _ in range(substeps):
            cmd = u
            if self.delayed is not None:
                if not self.fifo:
                    self.fifo = [u.copy()] * self.delay_steps
                self.fifo.append(u.copy())
                cmd = np.where(self.delayed, self.fifo.pop(0), u)
            self.data.ctrl[self.act] = cmd
            if self.hooks:
                self._forces()
            mujoco.mj_step(self.model, self.data)
            self.time += 1.0 / PHYSICS_RATE
