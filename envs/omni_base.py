"""What the omni robot's env reads from MuJoCo, the same on the nominal and the rollered plant.

:class:`BaseState` reads and sets the trunk (planar joints on the nominal model, a free
joint on the ``wheel_slip`` plant) and maps external forces into the seed's coordinates;
:class:`PadContacts` reads the box's contact wrenches on the palms (the seed's tactile
skin) and whether the box is held or on the floor.

Their math is written over *columns*: each number is one per env, a Python float for the
single env or an ``(n,)`` array for the batched one, and the few ops beyond ``+ - * /`` and
comparisons come from a namespace, :data:`SCALAR` or :data:`ARRAYS`. The same body then
gives the same bits in both (each op is IEEE exact, or one and the same function per env)
and one env pays no NumPy call per op.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np

from simgap.models.omni_dual_arm.mjcf import BASE_JOINTS
from simgap.models.omni_dual_arm.robot import ARM_JOINTS, OmniDualArmRobot


class ScalarOps:
    """The number ops of a column formula on Python floats (one env)."""

    sqrt = staticmethod(math.sqrt)
    copysign = staticmethod(math.copysign)
    not_ = staticmethod(operator.not_)

    @staticmethod
    def any(c: bool) -> bool:
        """Whether ``c`` holds (for the env)."""
        return c

    @staticmethod
    def mask(c: bool, xs: list[float]) -> list[float]:
        """The columns ``xs`` where ``c`` holds, else 0.0."""
        return xs if c else [0.0] * len(xs)

    @staticmethod
    def unit(x: float, y: float) -> tuple[float, float]:
        """``(x, y) / |(x, y)|``; ``(1, 0)`` for a zero vector (as ``atan2(0, 0) = 0``)."""
        h = math.sqrt(x * x + y * y)
        return (x / h, y / h) if h != 0.0 else (1.0, 0.0)

    @staticmethod
    def per_row(fn: Callable[..., float], *cols: float) -> float:
        """``fn`` of the env's numbers (for a function that is not IEEE exact)."""
        return fn(*cols)


class ArrayOps:
    """The same ops on ``(n,)`` arrays: element for element the bits of :class:`ScalarOps`."""

    sqrt = staticmethod(np.sqrt)
    copysign = staticmethod(np.copysign)
    not_ = staticmethod(np.logical_not)

    @staticmethod
    def any(c: np.ndarray) -> bool:
        """Whether ``c`` holds for any env."""
        return bool(c.any())

    @staticmethod
    def mask(c: np.ndarray, xs: list[Any]) -> list[Any]:
        """The columns ``xs`` where ``c`` holds, else 0.0, per env."""
        return xs if c.all() else [np.where(c, x, 0.0) for x in xs]

    @staticmethod
    def unit(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(x, y) / |(x, y)|`` per env; ``(1, 0)`` for a zero vector."""
        h = np.sqrt(x * x + y * y)
        zero = h == 0.0
        if zero.any():
            x, y, h = np.where(zero, 1.0, x), np.where(zero, 0.0, y), np.where(zero, 1.0, h)
        return x / h, y / h

    @staticmethod
    def per_row(fn: Callable[..., float], *cols: np.ndarray) -> np.ndarray:
        """``fn`` called once per env on Python floats, as :class:`ScalarOps` calls it."""
        rows = zip(*(c.tolist() for c in cols), strict=True)
        return np.array([fn(*row) for row in rows], dtype=float)


#: The ops of one env (Python floats) and of a batch (``(n,)`` arrays).
SCALAR, ARRAYS = ScalarOps(), ArrayOps()
#: A column formula's numbers: Python floats, or ``(n,)`` arrays (e.g. rows of a ``(k, n)``).
Cols = Sequence[Any]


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
        self._xfrc = data.xfrc_applied  # a live view
        self._xfrc_bytes = memoryview(self._xfrc).cast("B")
        self._no_xfrc = bytes(self._xfrc_bytes.nbytes)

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

    def twist(self, rot: Cols, v: Cols) -> tuple[Any, Any, Any]:
        """``V_c = (v_x, v_y, w_z)`` in C (m/s, rad/s), as columns (see the module).

        From the base joints' velocities (current after a step, unlike ``cvel``): the world
        velocity of C's origin (planar slides, or the free joint's linear part) rotated
        into C, and the yaw rate (the hinge, or the free joint's body-frame z rate).

        Args:
            rot: the trunk's ``xmat`` (9, row major: C's axes are its columns).
            v: ``qvel`` at :attr:`base_dofs` (3 planar or 6 free).

        """
        r00, r01, _, r10, r11, _, r20, r21, _ = rot
        if self.free:
            lx, ly, lz, _, _, wz = v
            return r00 * lx + r10 * ly + r20 * lz, r01 * lx + r11 * ly + r21 * lz, wz
        lx, ly, wz = v
        return r00 * lx + r10 * ly, r01 * lx + r11 * ly, wz

    def pushed(self) -> bool:
        """Whether ``xfrc_applied`` has any bit set (else :meth:`push_force` is 0); in C."""
        return self._xfrc_bytes.tobytes() != self._no_xfrc

    def push_force(self, bodies: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The seed's ``G^T F^E`` (17,) of ``xfrc_applied`` on ``bodies``, and those wrenches.

        On the rollered plant the wheel-spin part of a push on a wheel is left out (the
        seed's wheels have no such freedom).
        """
        d = self.data
        wrench = self._xfrc[bodies]  # fancy indexing copies
        if not wrench.any():
            return np.zeros(17), wrench
        pushed = np.flatnonzero(wrench.any(axis=1))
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
        #: flat indices into ``sensordata``, ``xpos``, ``xmat`` of both palms' :meth:`columns`
        self.sensor_ix = (self.pad_adr[:, None] + np.arange(10)).ravel()
        self.pos_ix = (3 * self.tools[:, None] + np.arange(3)).ravel()
        self.mat_ix = (9 * self.tools[:, None] + np.arange(9)).ravel()

    @staticmethod
    def columns(ops: Any, sensor: Cols, pos: Cols, mat: Cols) -> tuple[list[Any], Any]:
        """One palm's 6 wrench columns (force, torque in its tool frame) and ``found``.

        No contact, no wrench (0.0); nothing to compute when no env has one.

        Args:
            ops: :data:`SCALAR` or :data:`ARRAYS`.
            sensor: its sensor's 10 numbers (found, world force, torque, point).
            pos: its tool body's ``xpos`` (3).
            mat: its tool body's ``xmat`` (9, row major).

        """
        found = sensor[0] > 0
        if not ops.any(found):  # nothing to compute
            return ops.mask(found, [0.0] * 6), found
        _, fx, fy, fz, tx, ty, tz, px, py, pz = sensor
        ax, ay, az = px - pos[0], py - pos[1], pz - pos[2]
        # the torque about the tool origin: torque + arm x force
        mx, my, mz = tx + (ay * fz - az * fy), ty + (az * fx - ax * fz), tz + (ax * fy - ay * fx)
        m00, m01, m02, m10, m11, m12, m20, m21, m22 = mat
        wrench = [m00 * fx + m10 * fy + m20 * fz, m01 * fx + m11 * fy + m21 * fz,
                  m02 * fx + m12 * fy + m22 * fz, m00 * mx + m10 * my + m20 * mz,
                  m01 * mx + m11 * my + m21 * mz, m02 * mx + m12 * my + m22 * mz]
        return ops.mask(found, wrench), found

    def holding(self, sensordata: np.ndarray) -> bool:
        """Whether both palms touch the box, from one env's ``sensordata``."""
        left, right = self.pad_adr
        return bool(sensordata[left] > 0 and sensordata[right] > 0)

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
        n = sensordata.shape[0]
        sens = sensordata[:, self.sensor_ix].T
        pos, mat = xpos.reshape(n, -1)[:, self.pos_ix].T, xmat.reshape(n, -1)[:, self.mat_ix].T
        left, found_l = self.columns(ARRAYS, sens[:10], pos[:3], mat[:9])
        right, found_r = self.columns(ARRAYS, sens[10:], pos[3:], mat[9:])
        return (np.array(left + right).T, found_l & found_r,
                sensordata[:, self.floor_adr] > 0)
