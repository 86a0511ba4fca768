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

    def twist(self, qvel: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """``V_c = (v_x, v_y, w_z)`` in C (m/s, rad/s) of ``n`` envs: ``(n, 3)``.

        From the base joints' velocities (current after a step, unlike ``cvel``): the world
        velocity of C's origin (planar slides, or the free joint's linear part) rotated
        into C, and the yaw rate (the hinge, or the free joint's body-frame z rate).

        Args:
            qvel: ``(n, nv)`` joint velocities.
            rot: the trunk's axes in the world, ``(n, 3, 3)``.

        """
        v = qvel[:, self.base_dofs]
        lin = v[:, :3] if self.free else np.concatenate([v[:, :2], np.zeros((v.shape[0], 1))],
                                                        axis=1)
        out = rotate_back(rot, lin)
        out[:, 2] = v[:, 5] if self.free else v[:, 2]
        return out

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


def rotate(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``m @ v`` over leading axes (``m``: ``(..., 3, 3)``, ``v``: ``(..., 3)``).

    Written out element by element so that every row's result is the same bits whatever
    the batch size (NumPy's einsum and matmul pick their inner loop by shape).
    """
    return (m[..., :, 0] * v[..., None, 0] + m[..., :, 1] * v[..., None, 1]
            + m[..., :, 2] * v[..., None, 2])


def rotate_back(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``m^T @ v`` over leading axes, as :func:`rotate`."""
    return (m[..., 0, :] * v[..., None, 0] + m[..., 1, :] * v[..., None, 1]
            + m[..., 2, :] * v[..., None, 2])


def add_pad_sensors(spec: mujoco.MjSpec) -> None:
    """The box's contact sensors: each palm's net wrench and whether the floor is touched.

    MuJoCo sums each pair's contacts in C (``reduce="netforce"``: the net force and torque in
    the world frame, about the point ``pos`` it reports), so the single and the batched env
    read the same numbers from ``sensordata``.
    """
    field = mujoco.mjtConDataField
    wrench = sum(1 << int(f) for f in (field.mjCONDATA_FOUND, field.mjCONDATA_FORCE,
                                       field.mjCONDATA_TORQUE, field.mjCONDATA_POS))
    for other, data in (("pad_left", wrench), ("pad_right", wrench),
                        ("floor", 1 << int(field.mjCONDATA_FOUND))):
        spec.add_sensor(name=f"box_{other}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname="box",
                        reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=other,
                        intprm=[data, 3, 1])  # reduce 3: netforce, one result


class PadContacts:
    """The box's contact wrenches on the palm pads, from the sensors of :func:`add_pad_sensors`.

    Args:
        model: a model with geoms ``box``, ``pad_left``, ``pad_right``, ``floor`` and those
            sensors.

    """

    #: Half thickness of a palm pad on the tool body, m.
    HALF = 0.01

    def __init__(self, model: mujoco.MjModel) -> None:
        self.tools = np.array([model.body("ee_left").id, model.body("ee_right").id])
        adr = [int(model.sensor(f"box_{g}").adr[0]) for g in ("pad_left", "pad_right", "floor")]
        self.pad_adr, self.floor_adr = np.array(adr[:2]), adr[2]

    def read(self, sensordata: np.ndarray, xpos: np.ndarray, xmat: np.ndarray,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pads (n, 12), held (n,), on_floor (n,))`` of ``n`` envs' arrays.

        ``pads``: the box's force and torque on each palm in its tool frame (N, N m about
        the tool origin); ``held``: both palms touched; ``on_floor``: the floor touched.

        Args:
            sensordata: ``(n, nsensordata)``.
            xpos: body positions ``(n, nbody, 3)``.
            xmat: body orientations ``(n, nbody, 9)``.

        """
        cols = self.pad_adr[:, None] + np.arange(10)  # found, force, torque, pos
        raw = sensordata[:, cols]  # (n, 2, 10)
        force, torque, point = raw[..., 1:4], raw[..., 4:7], raw[..., 7:10]
        arm = point - xpos[:, self.tools]
        ax, ay, az = arm[..., 0], arm[..., 1], arm[..., 2]
        fx, fy, fz = force[..., 0], force[..., 1], force[..., 2]
        moment = torque + np.stack([ay * fz - az * fy, az * fx - ax * fz, ax * fy - ay * fx],
                                   axis=-1)  # arm x force (np.cross costs 20 us here)
        rot = xmat[:, self.tools].reshape(-1, 2, 3, 3)
        pads = np.concatenate([rotate_back(rot, force), rotate_back(rot, moment)], axis=2)
        found = raw[..., 0] > 0
        pads *= found[..., None]  # no contact, no wrench
        return (pads.reshape(-1, 12), found[:, 0] & found[:, 1],
                sensordata[:, self.floor_adr] > 0)
