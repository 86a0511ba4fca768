"""Parameters of the Staubli TX40 of the FIGAROH example, in SI units.

Source: ``models/staubli_tx40_description/urdf/tx40_mdh_modified.urdf`` of
https://github.com/thanhndv212/figaroh-plus (Apache-2.0, commit ``c3b5172``), copied as
``realdata/staubli_tx40_figaroh/tx40_mdh_modified.urdf``: joint origins (modified DH
written as URDF ``xyz``/``rpy``), link masses, centres of mass and inertias (rounded by
the file to 1e-3). Transmission ratios and the a-priori actuator inertias are from the
example's ``config/T40X_config.yaml`` as quoted in the data README. The URDF has no
friction, actuator inertia or torque offset: friction and offsets are what the diagnosis
must find (FIGAROH's identified values are quoted in the results README).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]
_HALF_PI = 1.57079632679


@dataclass(frozen=True)
class Tx40Params:
    """Every physical parameter of the TX40 (kg, m, rad, N m), per joint / link 1..6.

    Args:
        joint_xyz, joint_rpy: URDF ``<joint><origin>`` of joints 1..6 in the parent link,
            m and rad (roll, pitch, yaw about fixed x, y, z); each joint turns about its
            own z axis.
        mass: URDF link masses 1..6, kg (the fixed base link's 4.2 kg does not move and
            is left out).
        com, com_rpy: URDF ``<inertial><origin>``: centre of mass in the link frame, m,
            and the rotation of the inertia axes, rad.
        inertia: URDF ``ixx iyy izz ixy ixz iyz`` about the centre of mass in the inertia
            axes, kg m^2 (link 6's is all zero in the file).
        armature: actuator inertia on the joint side, kg m^2: the config's a-priori
            ``Ia = [0.362, 0.362, 0.0988, 0.0313, 0.0468, 0.0105]`` (no source given there).
            The wrist motor 6 also drives joint 5 through the coupling (``Iam6``, 0.0096
            kg m^2 on ``(qd5 + qd6)^2``): that off-diagonal term is not modelled.
        gear_ratio: motor/joint ratios ``diag(Nq) = (32, 32, 45, -48, 45, 32)``.
        wrist_coupling: ``Nq[6, 5] = 32``: motor 6 turns by ``32 (q5 + q6)``.
        q_range: URDF joint limits, rad. effort: URDF effort limits, N m.
        inertia_floor: isotropic inertia, kg m^2, for a link whose file inertia is all
            zero (link 6): MuJoCo rejects moving bodies without inertia.
        gravity: m/s^2. timestep: MuJoCo step, s (one step per 2 ms sample at 500 Hz).

    """

    joint_xyz: tuple[Vec3, ...] = (
        (0.0, 0.0, 0.320), (0.0, 0.0, 0.0), (0.225, 0.0, 0.035),
        (0.0, -0.225, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
    )
    joint_rpy: tuple[Vec3, ...] = (
        (0.0, 0.0, 0.0), (-_HALF_PI, 0.0, 0.0), (0.0, 0.0, 0.0),
        (_HALF_PI, 0.0, 0.0), (-_HALF_PI, 0.0, 0.0), (_HALF_PI, 3.14159265359, 0.0),
    )
    mass: Vec6 = (10.5, 3.6, 4.07, 3.62, 1.02, 0.2)
    com: tuple[Vec3, ...] = (
        (0.0, 0.020, -0.043), (0.109, -0.002, 0.134), (0.008, 0.006, 0.041),
        (-0.004, 0.002, -0.107), (-0.004, -0.003, -0.001), (0.0, 0.0, 0.042),
    )
    com_rpy: tuple[Vec3, ...] = (
        (0.0, 0.0, 0.0), (0.0, 0.0, -_HALF_PI), (0.0, 0.0, -_HALF_PI),
        (0.0, 0.0, _HALF_PI), (0.0, 0.0, -_HALF_PI), (0.0, 0.0, -_HALF_PI),
    )
    inertia: tuple[Vec6, ...] = (
        (0.055, 0.047, 0.035, 0.0, 0.0, 0.003),
        (0.009, 0.038, 0.040, 0.0, 0.002, 0.0),
        (0.012, 0.012, 0.004, 0.0, 0.001, -0.001),
        (0.013, 0.014, 0.004, 0.0, 0.0, 0.001),
        (0.001, 0.001, 0.001, 0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    )
    armature: Vec6 = (0.362, 0.362, 0.0988, 0.0313, 0.0468, 0.0105)
    gear_ratio: Vec6 = (32.0, 32.0, 45.0, -48.0, 45.0, 32.0)
    wrist_coupling: float = 32.0
    q_range: tuple[tuple[float, float], ...] = (
        (-3.14, 3.14), (-2.18, 2.18), (-2.40, 2.40), (-4.71, 4.71), (-2.09, 2.33), (-4.71, 4.71),
    )
    effort: Vec6 = (131.84, 131.84, 103.49, 46.08, 43.19, 30.72)
    inertia_floor: float = 1e-5
    gravity: float = 9.81
    timestep: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not all(math.isfinite(x) for x in _flatten(v)):
                raise ValueError(f"Tx40Params.{f.name} must be finite, got {v}")
        for name in ("joint_xyz", "joint_rpy", "mass", "com", "com_rpy", "inertia", "armature",
                     "gear_ratio", "q_range", "effort"):
            if len(getattr(self, name)) != 6:
                raise ValueError(f"Tx40Params.{name} needs one entry per joint (6)")
        for name in ("mass", "effort"):
            if min(getattr(self, name)) <= 0:
                raise ValueError(f"Tx40Params.{name} must be > 0, got {getattr(self, name)}")
        if min(self.armature) < 0:
            raise ValueError("Tx40Params.armature must be >= 0")
        if 0.0 in self.gear_ratio or self.wrist_coupling == 0:
            raise ValueError("Tx40Params: gear ratios and wrist_coupling must be non-zero")
        if self.inertia_floor <= 0 or self.gravity < 0 or self.timestep <= 0:
            raise ValueError("Tx40Params: inertia_floor > 0, gravity >= 0, timestep > 0 required")
        for k, (lo, hi) in enumerate(self.q_range):
            if not lo < hi:
                raise ValueError(f"Tx40Params.q_range[{k}] is empty: {(lo, hi)}")


def _flatten(v: object) -> list[float]:
    if isinstance(v, tuple):
        return [x for item in v for x in _flatten(item)]
    return [float(v)]  # type: ignore[arg-type]
