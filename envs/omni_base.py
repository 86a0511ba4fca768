"""What the omni robot's env reads from MuJoCo, the same on the nominal and the rollered plant.

:class:`BaseState` reads and sets the trunk (planar joints on the nominal model, a free
joint on the ``wheel_slip`` plant) and maps external forces into the seed's coordinates;
:class:`PadContacts` reads the box's contact wrenches on the palms (the seed's tactile
skin) and whether the box is held or on the floor.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from simgap.models.omni_dual_arm.mjcf import BASE_JOINTS
from simgap.models.omni_dual_arm.robot import ARM_JOINTS, OmniDualArmRobot


class BaseState:
    """The trunk's pose and twist, and external forces as the seed's generalised forces.

    Args:
        robot: the nominal robot (its ``A``, ``P`` and wheel radius).
        model, data: the plant's model and data.

    """

    def __init__(self, robot: OmniDualArmRobot, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.robot, self.model, self.data = robot, model, data
        self.trunk = model.body("trunk").id
        names = {model.joint(i).name for i in range(model.njnt)}
        self.free = "base" in names
        if self.free:
            j = model.joint("base")
            self.qadr = int(j.qposadr[0])
            self.base_dofs = np.arange(int(j.dofadr[0]), int(j.dofadr[0]) + 6)
        else:
            ids = [model.joint(n).id for n in BASE_JOINTS]
            self.qadr_planar = model.jnt_qposadr[ids]
            self.base_dofs = model.jnt_dofadr[ids]
        self.arm_dofs = model.jnt_dofadr[[model.joint(n).id for n in ARM_JOINTS]]
        self._vel = np.zeros(6)
        self._qfrc = np.zeros(model.nv)

    def set(self, pose: np.ndarray) -> None:
        """Put the trunk at ``(x, y, yaw)`` (m, rad), at rest, on the floor."""
        x, y, yaw = (float(v) for v in pose)
        d = self.data
        if self.free:
            d.qpos[self.qadr:self.qadr + 7] = (x, y, self.robot.params.wheel_radius,
                                               math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        else:
            d.qpos[self.qadr_planar] = (x, y, yaw)
        d.qvel[self.base_dofs] = 0.0

    def origin(self) -> np.ndarray:
        """``O_c`` in the world, m."""
        return self.data.xpos[self.trunk]

    def rotation(self) -> np.ndarray:
        """The trunk frame C's axes in the world (3 x 3)."""
        return self.data.xmat[self.trunk].reshape(3, 3)

    def pose(self) -> np.ndarray:
        """``(x, y, yaw)``: the seed's base pose, m and rad."""
        p, r = self.data.xpos[self.trunk], self.data.xmat[self.trunk]
        return np.array([p[0], p[1], math.atan2(r[3], r[0])])

    def twist(self) -> np.ndarray:
        """``V_c = (v_x, v_y, w_z)`` in C: m/s and rad/s."""
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self.trunk,
                                 self._vel, 1)
        return np.array([self._vel[3], self._vel[4], self._vel[2]])

    def push_force(self, bodies: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The seed's ``G^T F^E`` (17,) of ``xfrc_applied`` on ``bodies``, and those wrenches.

        On the rollered plant the wheel-spin part of a push on a wheel is left out (the
        seed's wheels have no such freedom).
        """
        d = self.data
        wrench = d.xfrc_applied[bodies]  # fancy indexing copies
        pushed = np.flatnonzero(wrench.any(axis=1))
        if pushed.size == 0:
            return np.zeros(17), wrench
        qfrc = self._qfrc
        qfrc[:] = 0.0
        mujoco.mj_comPos(self.model, d)  # the Jacobians of the state after the step
        for k in pushed:
            b = int(bodies[k])
            mujoco.mj_applyFT(self.model, d, wrench[k, :3], wrench[k, 3:], d.xipos[b], b, qfrc)
        base = qfrc[self.base_dofs]
        rot = self.rotation()
        if self.free:  # world force and body torque of the free joint
            planar = (rot.T @ base[:3])[:2]
            yaw = base[5]
        else:  # world-frame slides and the yaw hinge: C's force is R^T (f_x, f_y)
            planar = rot[:2, :2].T @ base[:2]
            yaw = base[2]
        p = self.robot.geometry.p_mat
        out = np.empty(17)
        out[:3] = p[0] * planar[0] + p[1] * planar[1] + p[2] * yaw  # P^T (f_x, f_y, m_z)
        out[3:] = qfrc[self.arm_dofs]
        return out, wrench


class PadContacts:
    """The box's contact wrenches on the palm pads, from MuJoCo's contacts.

    Args:
        model, data: a model with geoms ``box``, ``pad_left``, ``pad_right``, ``floor``.

    """

    #: Half thickness of a palm pad on the tool body, m.
    HALF = 0.01

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data
        self.box = model.geom("box").id
        self.floor = model.geom("floor").id
        self.pads = (model.geom("pad_left").id, model.geom("pad_right").id)
        self.tools = (model.body("ee_left").id, model.body("ee_right").id)
        self._force = np.zeros(6)
        self._out = np.zeros(12)

    def read(self) -> tuple[np.ndarray, bool, bool]:
        """``(pads (12,), held, on_floor)`` of the current contacts.

        ``pads``: the box's force and torque on each palm in its tool frame (N, N m about
        the tool origin); ``held``: both palms touched; ``on_floor``: the floor touched.
        In Python floats on purpose: it runs every step over a handful of contacts, where
        NumPy's per-call cost on 3-vectors would dominate.
        """
        d = self.data
        n = d.ncon
        acc = [[0.0] * 6, [0.0] * 6]  # per pad: world force and world moment about 0
        touched = [False, False]
        on_floor = False
        if n:
            con = d.contact
            box, floor, pads = self.box, self.floor, self.pads
            force = self._force
            for i, (g1, g2) in enumerate(con.geom[:n].tolist()):
                if g1 == box:
                    other = g2
                elif g2 == box:
                    other = g1
                else:
                    continue
                if other == floor:
                    on_floor = True
                    continue
                if other not in pads:
                    continue
                k = 0 if other == pads[0] else 1
                touched[k] = True
                mujoco.mj_contactForce(self.model, d, i, force)
                fx, fy, fz, tx, ty, tz = force.tolist()
                r = con.frame[i].tolist()  # rows: the contact axes in the world
                sign = 1.0 if g2 == other else -1.0  # the force acts on geom2
                wf = (sign * (r[0] * fx + r[3] * fy + r[6] * fz),
                      sign * (r[1] * fx + r[4] * fy + r[7] * fz),
                      sign * (r[2] * fx + r[5] * fy + r[8] * fz))
                px, py, pz = con.pos[i].tolist()
                a = acc[k]
                a[0] += wf[0]
                a[1] += wf[1]
                a[2] += wf[2]
                # moment about the world origin: torque + pos x force (shifted below)
                a[3] += sign * (r[0] * tx + r[3] * ty + r[6] * tz) + py * wf[2] - pz * wf[1]
                a[4] += sign * (r[1] * tx + r[4] * ty + r[7] * tz) + pz * wf[0] - px * wf[2]
                a[5] += sign * (r[2] * tx + r[5] * ty + r[8] * tz) + px * wf[1] - py * wf[0]
        out = self._out
        for k in (0, 1):
            if not touched[k]:
                out[6 * k:6 * k + 6] = 0.0
                continue
            fx, fy, fz, mx, my, mz = acc[k]
            tool = self.tools[k]
            ox, oy, oz = d.xpos[tool].tolist()
            # about the tool origin: M_o - o x F
            mx, my, mz = (mx - (oy * fz - oz * fy), my - (oz * fx - ox * fz),
                          mz - (ox * fy - oy * fx))
            m = d.xmat[tool].tolist()  # R (row-major): tool frame = R^T world
            out[6 * k:6 * k + 6] = (m[0] * fx + m[3] * fy + m[6] * fz,
                                    m[1] * fx + m[4] * fy + m[7] * fz,
                                    m[2] * fx + m[5] * fy + m[8] * fz,
                                    m[0] * mx + m[3] * my + m[6] * mz,
                                    m[1] * mx + m[4] * my + m[7] * mz,
                                    m[2] * mx + m[5] * my + m[8] * mz)
        return out.copy(), touched[0] and touched[1], on_floor
