"""``joint_friction``: Coulomb and viscous friction on controlled joints, as MuJoCo model edits."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from simgap.models.effects.base import Effect, joint_index, joint_locations

if TYPE_CHECKING:
    from simgap.models.robot import Robot

#: Defaults relative to each joint's torque limit when a parameter is left ``None``:
#: Coulomb 2 % of the limit, viscous 1 % of the limit per rad/s (per m/s for a slide).
COULOMB_FRACTION = 0.02
VISCOUS_FRACTION = 0.01
#: MuJoCo's friction loss is a soft constraint; with its default impedance a joint held
#: below the Coulomb level creeps (about 3e-3 rad/s on arm6's q2). This near-hard setting
#: brings the creep under 1e-5 rad/s; the time constant stays >= 2 timesteps for stability.
_SOLIMP_FRICTION = (0.999, 0.9999, 0.001, 0.5, 2.0)


@dataclass(frozen=True)
class JointFriction(Effect):
    """Dry (Coulomb) plus viscous friction on one joint or on ``all`` controlled joints.

    Implemented as MuJoCo joint ``frictionloss`` (Coulomb) and ``damping`` (viscous), added
    to whatever the nominal model has, so it costs nothing per step.

    Args:
        location: a controlled joint name, or ``"all"``.
        coulomb: Coulomb friction torque, N m (N for a slide); ``None``: 2 % of the limit.
        viscous: viscous coefficient, N m s/rad (N s/m); ``None``: 1 % of the limit per unit speed.

    """

    name: ClassVar[str] = "joint_friction"
    location: str = "all"
    coulomb: float | None = None
    viscous: float | None = None

    def validate(self, robot: Robot) -> None:
        """Check the joint exists and the coefficients are finite and >= 0."""
        super().validate(robot)
        joint_locations(self, robot)
        for key in ("coulomb", "viscous"):
            v = getattr(self, key)
            if v is not None and v < 0:
                raise ValueError(f"{self.name}: {key} must be >= 0, got {v}")

    def values(self, robot: Robot) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """Joints, Coulomb and viscous coefficients (SI), with ``None`` filled from the limits."""
        joints = joint_locations(self, robot)
        effort = robot.effort[joint_index(robot, joints)]
        coulomb = (np.full(len(joints), self.coulomb) if self.coulomb is not None
                   else COULOMB_FRACTION * effort)
        viscous = (np.full(len(joints), self.viscous) if self.viscous is not None
                   else VISCOUS_FRACTION * effort)
        return joints, coulomb, viscous

    def edit_spec(self, spec: mujoco.MjSpec, robot: Robot) -> None:
        """Add ``frictionloss`` and ``damping`` to the joints."""
        joints, coulomb, viscous = self.values(robot)
        timeconst = max(0.02, 2.0 * spec.option.timestep)
        for jname, c, v in zip(joints, coulomb, viscous, strict=True):
            joint = spec.joint(jname)
            joint.frictionloss = joint.frictionloss + float(c)
            damping = np.array(joint.damping, float)  # MuJoCo 4: [linear, v|v|, v^3 terms]
            damping[0] += float(v)
            joint.damping = damping
            joint.solref_friction = [timeconst, 1.0]
            joint.solimp_friction = list(_SOLIMP_FRICTION)
