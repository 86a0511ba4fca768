"""``load_robot("omni_dual_arm")``: seed 002's robot and the map between its two models.

The seed's coordinates are ``q = (theta_1..3, q_l1..7, q_r1..7)`` with the base pose
``(x, y, alpha)`` a kinematic state integrated from ``V_c = P theta_dot``. MuJoCo's
nominal model (:mod:`.mjcf`) has ``qpos = (x, y, alpha, q_l, q_r)``: the wheel angles are
not configuration there (no dynamics term depends on them) and its velocities are

    qvel = S(alpha) q_dot,   S = blockdiag([R(alpha) P_v; P_w], I_14),

so MuJoCo's generalised forces map to the seed's as ``S^T qfrc`` and its accelerations
as ``qacc = S q_ddot + S_dot q_dot``. :class:`OmniDualArmRobot` provides these maps.

One term of the seed is beyond MJCF: the wheels' spin inertia is MuJoCo armature on the
world-frame slides, so MuJoCo accelerates it with the trunk's centripetal
``b alpha_dot J r_dot``, while a spinning wheel's momentum follows the body-frame rate
``d/dt (A V_c)`` only (the no-slip constraint is non-holonomic: no inertia of any MuJoCo
body reproduces it). :meth:`OmniDualArmRobot.spin_force` is that difference; whoever steps
the nominal model adds it to ``qfrc_applied`` (every plant does, once per control step),
and MuJoCo's forces then equal the seed's to rounding. It is about 0.5 % of the trunk's own
centripetal force.
"""

from __future__ import annotations

from functools import cached_property

import mujoco
import numpy as np

from simgap.models.chain import Chain
from simgap.models.effects.base import EffectRuntime
from simgap.models.omni_dual_arm.chain import omni_chain
from simgap.models.omni_dual_arm.kinematics import ARM_DOF, Geometry, geometry
from simgap.models.omni_dual_arm.mjcf import BASE_JOINTS, build_spec, wheel_armature
from simgap.models.omni_dual_arm.paper import OmniAnalyticModel, body_names, build_analytic
from simgap.models.omni_dual_arm.params import OmniDualArmParams
from simgap.models.robot import RobotBase

ARM_JOINTS = tuple(f"{side}_q{i}" for side in ("left", "right") for i in range(1, ARM_DOF + 1))
JOINT_NAMES = ("wheel1", "wheel2", "wheel3") + ARM_JOINTS
#: MuJoCo's joints of the nominal model, in ``qpos`` order.
MUJOCO_JOINTS = BASE_JOINTS + ARM_JOINTS


class OmniDualArmRobot(RobotBase):
    """Seed 002's robot: a parameter dataclass, its MuJoCo model and its analytic model."""

    def __init__(self, params: OmniDualArmParams) -> None:
        super().__init__("omni_dual_arm", params)
        self.geometry: Geometry = geometry(params)

    def __repr__(self) -> str:
        return f"OmniDualArmRobot(joints={list(self.joint_names)})"

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The driven joints (the seed's coordinates), in actuator order."""
        return JOINT_NAMES

    @property
    def ee_bodies(self) -> tuple[str, ...]:
        """The two tool bodies."""
        return ("ee_left", "ee_right")

    @property
    def timestep(self) -> float:
        """The physics timestep, s."""
        return float(self.params.timestep)

    @property
    def link_names(self) -> tuple[str, ...]:
        """Every body: the seed's eighteen and the two tools."""
        return body_names() + self.ee_bodies

    @property
    def mass_bodies(self) -> tuple[str, ...]:
        """The seed's bodies (all carry mass)."""
        return body_names()

    @property
    def state_joints(self) -> tuple[str, ...]:
        """The arm joints: the MuJoCo joints every omni plant has (the base is a body)."""
        return ARM_JOINTS

    @cached_property
    def spin_armature(self) -> float:
        """``b = 3 J_w / (2 a^2)``: the wheels' spin inertia on ``base_x``/``base_y``, kg."""
        return wheel_armature(self.geometry, self.params.wheel_spin_inertia)[0]

    def runtime(self, model: mujoco.MjModel) -> SpinCoupling:
        """The wheels' spin coupling (see the module docstring), set every control step."""
        return SpinCoupling(self.spin_armature)

    @property
    def body_names(self) -> tuple[str, ...]:
        """The seed's bodies, in the order of its stacked ``G`` and of wrench inputs."""
        return body_names()

    @property
    def effort(self) -> np.ndarray:
        """Actuator limits, N m, in actuator order."""
        arm = [getattr(self.params.arm, f"q{i}_effort") for i in range(1, ARM_DOF + 1)]
        return np.r_[np.full(3, self.params.wheel_effort), arm, arm]

    @property
    def joint_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Position limits, rad: the wheels turn freely, the arms have the Panda's limits."""
        lo, hi = zip(*[getattr(self.params.arm, f"q{i}_range") for i in range(1, ARM_DOF + 1)],
                     strict=True)
        return np.r_[np.full(3, -np.inf), lo, lo], np.r_[np.full(3, np.inf), hi, hi]

    def spec(self) -> mujoco.MjSpec:
        """A fresh ``MjSpec`` of the nominal (no-slip) model."""
        return build_spec(self.params, self.geometry)

    @cached_property
    def chain(self) -> Chain:
        """The nominal MuJoCo model's tree as a chain, in MuJoCo's coordinates.

        ``(base_x, base_y, base_yaw, arms)``, for recursive dynamics (see :mod:`.chain`).
        """
        return omni_chain(self.params, self.geometry)

    @cached_property
    def _analytic(self) -> OmniAnalyticModel:
        return build_analytic(self.geometry)

    def analytic(self) -> OmniAnalyticModel:
        """The seed's analytic model (CasADi functions), built once and cached."""
        return self._analytic

    # --- the seed's coordinates <-> MuJoCo's ------------------------------------------

    def velocity_map(self, alpha: float) -> np.ndarray:
        """``S(alpha)`` (17 x 17): MuJoCo's ``qvel = S q_dot`` at base heading ``alpha``."""
        c, s = np.cos(alpha), np.sin(alpha)
        out = np.eye(3 + 2 * ARM_DOF)
        p = self.geometry.p_mat
        out[:3, :3] = np.vstack([np.array([[c, -s], [s, c]]) @ p[:2], p[2:3]])
        return out

    def velocity_map_rate(self, alpha: float, alpha_dot: float) -> np.ndarray:
        """``dS/dt``: MuJoCo's ``qacc = S q_ddot + S_dot q_dot``."""
        c, s = np.cos(alpha), np.sin(alpha)
        out = np.zeros((3 + 2 * ARM_DOF,) * 2)
        out[:2, :3] = alpha_dot * np.array([[-s, -c], [c, -s]]) @ self.geometry.p_mat[:2]
        return out

    def to_mujoco(self, base: np.ndarray, q: np.ndarray, qd: np.ndarray,
                  qdd: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """MuJoCo's ``(qpos, qvel[, qacc])`` from the base pose and the seed's ``q, qd, qdd``."""
        base, q, qd = (np.asarray(v, float) for v in (base, q, qd))
        qpos = np.r_[base, q[3:]]
        s_map = self.velocity_map(base[2])
        qvel = s_map @ qd
        if qdd is None:
            return qpos, qvel
        qacc = s_map @ np.asarray(qdd, float) + self.velocity_map_rate(base[2], qvel[2]) @ qd
        return qpos, qvel, qacc

    def seed_velocity(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The seed's ``q_dot`` (wheel rates first) from MuJoCo's state."""
        c, s = np.cos(qpos[2]), np.sin(qpos[2])
        twist = np.r_[c * qvel[0] + s * qvel[1], -s * qvel[0] + c * qvel[1], qvel[2]]
        return np.r_[self.geometry.a_mat @ twist, qvel[3:]]

    def spin_force(self, qvel: np.ndarray) -> np.ndarray:
        """The wheels' non-holonomic spin coupling as a MuJoCo force, ``(..., 17)``.

        ``b alpha_dot (-y_dot, x_dot)`` on ``base_x, base_y`` with ``b = 3 J_w / (2 a^2)``,
        the translational armature; zero elsewhere. Batched over leading axes.
        """
        qvel = np.asarray(qvel, float)
        out = np.zeros_like(qvel)
        b = self.spin_armature
        out[..., 0] = -b * qvel[..., 2] * qvel[..., 1]
        out[..., 1] = b * qvel[..., 2] * qvel[..., 0]
        return out

    def seed_force(self, alpha: float, qfrc: np.ndarray) -> np.ndarray:
        """A MuJoCo generalised force as the seed's (``S^T qfrc``: equal power)."""
        return self.velocity_map(alpha).T @ np.asarray(qfrc, float)


class SpinCoupling(EffectRuntime):
    """Effect-runtime hook: :meth:`OmniDualArmRobot.spin_force` into ``qfrc_applied``.

    Set once per control step and held over its substeps, as the action is: the term is
    about 0.1 N and changes by a few percent in a 20 ms step, and holding it lets the
    plant run its substeps in one ``mj_step`` call (and a batch run them in C).

    Args:
        armature: the translational armature ``b`` of ``base_x``/``base_y``, kg.

    """

    def __init__(self, armature: float) -> None:
        self.b = float(armature)

    def before_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """``b alpha_dot (-y_dot, x_dot)`` on the planar slides."""
        x_dot, y_dot, alpha_dot = data.qvel[:3].tolist()  # Python floats: no NumPy scalars
        data.qfrc_applied[:2] = -self.b * alpha_dot * y_dot, self.b * alpha_dot * x_dot


def make_omni_dual_arm(**params: object) -> OmniDualArmRobot:
    """``load_robot("omni_dual_arm", **params)`` with ``params`` overriding the defaults."""
    return OmniDualArmRobot(OmniDualArmParams(**params))  # type: ignore[arg-type]
