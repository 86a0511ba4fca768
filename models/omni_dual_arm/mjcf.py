"""The nominal MuJoCo model of the omni dual-arm robot, built through ``MjSpec``.

MuJoCo has no non-holonomic constraints, so the seed's no-slip platform is built in the
coordinates where it is exact: the trunk moves on three planar joints ``base_x``,
``base_y`` (world axes) and ``base_yaw``, and the wheels, rigid with the trunk, are driven
through it. Wheel ``i``'s motor is an actuator on the trunk site ``base`` whose gear is
row ``i`` of the seed's ``A`` (eq. 7): its force ``A_i^T tau_i`` is the wrench a rolling
wheel applies, and its velocity ``A_i V_c`` is exactly ``theta_dot_i``. A wheel's spin
energy ``J_w theta_dot_i^2 / 2`` summed over the three wheels is ``V_c^T (J_w A^T A) V_c / 2``,
which for wheels 120 degrees apart is isotropic in translation, so it is the armature
``3 J_w / (2 a^2)`` of ``base_x`` and ``base_y`` and ``3 J_w d^2 / a^2`` of ``base_yaw``.
Everything else (wheel masses, trunk, both Pandas) is the seed's bodies, frame for frame:
MuJoCo's body ``left_link{i}`` is the seed's ``L_i``, ``ee_left`` its tool frame.
"""

from __future__ import annotations

import mujoco
import numpy as np

from simgap.models.mjcf import ROBOT_CONAFFINITY, ROBOT_CONTYPE, add_scene
from simgap.models.omni_dual_arm.kinematics import ARM_DOF, Geometry, dh_frames, mount
from simgap.models.omni_dual_arm.params import OmniDualArmParams

BASE_JOINTS = ("base_x", "base_y", "base_yaw")
_BLUE, _GREY, _DARK = [0.3, 0.45, 0.7, 1], [0.75, 0.75, 0.78, 1], [0.2, 0.2, 0.22, 1]


def _quat(rot: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).ravel())
    return quat


def wheel_armature(geo: Geometry, spin_inertia: float) -> tuple[float, float]:
    """The wheels' spin inertia as armature of the planar joints (translation, yaw)."""
    energy = spin_inertia * geo.a_mat.T @ geo.a_mat
    trans = energy[0, 0]
    if not np.allclose(energy, np.diag([trans, trans, energy[2, 2]]), atol=1e-12 * trans):
        raise ValueError("the wheels' spin energy is not isotropic: wheels must be 120 deg apart")
    return float(trans), float(energy[2, 2])


def _body(parent: mujoco.MjsBody, name: str, tf: np.ndarray) -> mujoco.MjsBody:
    return parent.add_body(name=name, pos=tf[:3, 3], quat=_quat(tf[:3, :3]))


def _geom(body: mujoco.MjsBody, **kw: object) -> None:
    body.add_geom(contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY, mass=0, density=0,
                  group=1, **kw)


def _add_platform(spec: mujoco.MjSpec, p: OmniDualArmParams, geo: Geometry) -> mujoco.MjsBody:
    trunk = spec.worldbody.add_body(name="trunk", pos=[0, 0, p.wheel_radius])
    arm_t, arm_yaw = wheel_armature(geo, p.wheel_spin_inertia)
    for name, axis, arm in zip(BASE_JOINTS, ([1, 0, 0], [0, 1, 0], [0, 0, 1]),
                               (arm_t, arm_t, arm_yaw), strict=True):
        kind = mujoco.mjtJoint.mjJNT_HINGE if name == "base_yaw" else mujoco.mjtJoint.mjJNT_SLIDE
        trunk.add_joint(name=name, type=kind, axis=axis, armature=arm,
                        limited=mujoco.mjtLimited.mjLIMITED_FALSE)
    trunk.explicitinertial = True
    trunk.mass = p.trunk_mass
    trunk.ipos = np.asarray(p.trunk_com, float)
    trunk.inertia = np.asarray(p.trunk_inertia, float)
    trunk.add_site(name="base", pos=[0, 0, 0], size=[0.02, 0, 0])
    ring = p.wheel_distance + 0.06
    _geom(trunk, name="plate", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, 0.08],
          size=[ring, 0.02, 0], rgba=_GREY)
    column = p.shoulder_left[2] - 0.1
    _geom(trunk, name="column", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, 0.1 + column / 2],
          size=[0.16, 0.18, column / 2], rgba=_GREY)
    _geom(trunk, name="shoulders", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
          fromto=[*p.shoulder_right, *p.shoulder_left], size=[0.07, 0, 0], rgba=_GREY)
    _geom(trunk, name="head", type=mujoco.mjtGeom.mjGEOM_SPHERE,
          pos=[0, 0, p.shoulder_left[2] + 0.2], size=[0.11, 0, 0], rgba=_GREY)
    for i, g0 in enumerate(geo.wheel_g0):
        wheel = _body(trunk, f"wheel{i + 1}", g0)
        wheel.explicitinertial = True
        wheel.mass = p.wheel_mass
        wheel.ipos = [0.0, 0.0, 0.0]  # (unset, MjSpec would take the body's pose again)
        wheel.inertia = [p.wheel_transverse_inertia, p.wheel_transverse_inertia,
                         p.wheel_spin_inertia]
        _geom(wheel, name=f"wheel{i + 1}_tyre", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
              size=[p.wheel_radius, 0.02, 0], rgba=_DARK)
    return trunk


def _add_arm(trunk: mujoco.MjsBody, p: OmniDualArmParams, side: str) -> None:
    frames, flange = dh_frames(p.arm)
    base = mount(p.shoulder_left if side == "left" else p.shoulder_right)
    parent, prev = trunk, np.eye(4)
    for k, frame in enumerate(frames):
        i = k + 1
        rel = np.linalg.inv(prev) @ base @ frame
        link = _body(parent, f"{side}_link{i}", rel)
        link.explicitinertial = True
        link.mass = getattr(p.arm, f"m{i}")
        link.ipos = np.asarray(getattr(p.arm, f"com{i}"), float)
        link.fullinertia = np.asarray(getattr(p.arm, f"inertia{i}"), float)
        link.add_joint(name=f"{side}_q{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=list(getattr(p.arm, f"q{i}_range")),
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE)
        start = base[:3, 3] if k == 0 else np.zeros(3)
        if np.linalg.norm(rel[:3, 3] - start) > 1e-9:
            _geom(parent, name=f"{side}_link{i}_bone", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  fromto=np.r_[start, rel[:3, 3]], size=[0.05, 0, 0], rgba=_BLUE)
        parent, prev = link, base @ frame
    tool = np.linalg.inv(frames[-1]) @ flange
    ee = _body(parent, f"ee_{side}", tool)
    _geom(parent, name=f"{side}_flange", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
          fromto=np.r_[np.zeros(3), tool[:3, 3]], size=[0.04, 0, 0], rgba=_BLUE)
    ee.add_site(name=f"ee_{side}", size=[0.02, 0, 0])


def build_spec(p: OmniDualArmParams, geo: Geometry) -> mujoco.MjSpec:
    """The nominal ``MjSpec``: the trunk on planar joints, 3 wheel and 14 arm motors.

    The arm motors have gear 1 on their joints; wheel ``i``'s acts on the trunk with row
    ``i`` of ``A``.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "omni_dual_arm"
    spec.option.timestep = p.timestep
    spec.option.gravity = [0.0, 0.0, -p.gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.compiler.degree = False
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    add_scene(spec, 6.0)
    trunk = _add_platform(spec, p, geo)
    for side in ("left", "right"):
        _add_arm(trunk, p, side)
    limited = mujoco.mjtLimited.mjLIMITED_TRUE
    for i, row in enumerate(geo.a_mat):
        spec.add_actuator(name=f"wheel{i + 1}", target="base", trntype=mujoco.mjtTrn.mjTRN_SITE,
                          gear=[row[0], row[1], 0, 0, 0, row[2]],
                          ctrlrange=[-p.wheel_effort, p.wheel_effort], ctrllimited=limited)
    for side in ("left", "right"):
        for i in range(1, ARM_DOF + 1):
            effort = getattr(p.arm, f"q{i}_effort")
            spec.add_actuator(name=f"{side}_q{i}", target=f"{side}_q{i}",
                              trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0],
                              ctrlrange=[-effort, effort], ctrllimited=limited)
    return spec
