"""``payload``: an extra mass carried by a body (by default the gripper ``ee``), at an offset."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from simgap.models.effects.base import Effect, check_body

if TYPE_CHECKING:
    from simgap.models.robot import Robot

#: The payload is a solid sphere of this radius (m) centred on the body's origin; its
#: inertia ``2/5 m r^2`` is small next to the links', so mainly its weight matters.
PAYLOAD_RADIUS = 0.05


@dataclass(frozen=True)
class Payload(Effect):
    """A compact mass rigidly attached to body ``location``, centred at ``com`` in its frame.

    Added as a child body ``<location>_payload`` with an explicit inertial (the rest of the
    nominal model is untouched) and a massless, non-colliding sphere to show it.

    Args:
        location: a body of the robot (default the end effector ``ee``).
        mass: payload mass, kg (>= 0).
        com_x, com_y, com_z: its centre of mass in the body's frame, m (default: the
            body's origin).

    """

    name: ClassVar[str] = "payload"
    location: str = "ee"
    mass: float = 2.0
    com_x: float = 0.0
    com_y: float = 0.0
    com_z: float = 0.0

    @property
    def com(self) -> np.ndarray:
        """The centre of mass in the body's frame, m."""
        return np.array([self.com_x, self.com_y, self.com_z], float)

    def validate(self, robot: Robot) -> None:
        """Check the body exists and the mass is finite and >= 0."""
        super().validate(robot)
        check_body(self, robot)
        if self.mass < 0:
            raise ValueError(f"{self.name}: mass must be >= 0, got {self.mass}")

    def edit_spec(self, spec: mujoco.MjSpec, robot: Robot) -> None:
        """Add the payload body under ``location``."""
        if self.mass == 0:
            return
        body = spec.body(self.location).add_body(name=f"{self.location}_payload", pos=self.com)
        body.explicitinertial = True
        body.mass = float(self.mass)
        body.ipos = np.zeros(3)
        body.inertia = np.full(3, 0.4 * self.mass * PAYLOAD_RADIUS**2)
        body.add_geom(
            name=f"{self.location}_payload_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[PAYLOAD_RADIUS, 0, 0], rgba=[0.2, 0.7, 0.3, 1], contype=0, conaffinity=0,
            mass=0, density=0, group=2,
        )
