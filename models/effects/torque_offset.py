"""``torque_offset``: a constant joint torque (force) that the nominal model lacks.

A weight-compensation spring or cylinder near its set point, a cable carrier's pull, a
torque sensor's zero offset: whatever adds the same generalised force to a joint at every
instant. It is a model edit: the joint's motor actuator becomes affine, its force
``ctrl + offset`` (the offset is not clipped with the command: it acts beside the motor),
so it costs nothing per step and batched envs run it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from simgap.models.effects.base import Effect, joint_locations

if TYPE_CHECKING:
    from simgap.models.robot import Robot


@dataclass(frozen=True)
class TorqueOffset(Effect):
    """A constant generalised force on one joint (or the same on ``all`` joints).

    Args:
        location: a controlled joint, or ``"all"``.
        offset: the torque, N m (N for a slide); positive along the joint's axis.

    """

    name: ClassVar[str] = "torque_offset"
    location: str = "q2"
    offset: float = 10.0

    def validate(self, robot: Robot) -> None:
        """Check the joint exists and the offset is finite."""
        super().validate(robot)
        joint_locations(self, robot)

    def edit_spec(self, spec: mujoco.MjSpec, robot: Robot) -> None:
        """Give each joint's motor the affine bias ``offset`` (added to its clipped ctrl)."""
        for jname in joint_locations(self, robot):
            act = spec.actuator(jname)
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            prm = np.array(act.biasprm, float)
            prm[0] += float(self.offset)
            act.biasprm = prm
