"""``wheel_slip``: omni wheels that roll on rollers in friction contact instead of without slip.

The nominal omni robot's wheels roll without slip by construction (seed 002's assumption).
This effect builds the plant on real omni wheels (:mod:`simgap.models.omni_dual_arm.rollers`):
the trunk on a free joint, hinged wheels, passive rollers touching the floor, so the tread
slips a little under load, the rollers bump, and a wheel whose tread has lost grip
(``slip`` > 0: oil, dust, a worn tyre) spins faster than the base moves.

Parameters: ``location`` a wheel (``wheel1``..``wheel3``) or ``all``; ``slip`` in [0, 1)
the fraction of the tread's friction lost there (0: the rollered wheels as built, friction
0.8; 0.75: friction 0.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco

from simgap.models.effects.base import Effect, NotApplicable

if TYPE_CHECKING:
    from simgap.models.robot import RobotBase

WHEELS = ("wheel1", "wheel2", "wheel3")
#: The rollers' friction with full grip.
TREAD_FRICTION = 0.8


@dataclass(frozen=True)
class WheelSlip(Effect):
    """Rollered omni wheels in friction contact; ``slip`` of the tread's grip lost at ``location``.

    Args:
        location: ``wheel1``, ``wheel2``, ``wheel3`` or ``all``.
        slip: fraction of the tread friction lost, in [0, 1).

    """

    name: ClassVar[str] = "wheel_slip"
    location: str = "all"
    slip: float = 0.0

    def wheels(self) -> tuple[str, ...]:
        """The wheels whose grip is reduced."""
        return WHEELS if self.location == "all" else (self.location,)

    def validate(self, robot: RobotBase) -> None:
        """The robot must have omni wheels, the location be one, the slip in [0, 1)."""
        super().validate(robot)
        if robot.name != "omni_dual_arm":
            raise NotApplicable(f"{self.name}: only the omni_dual_arm robot has omni wheels, "
                             f"not {robot.name!r}")
        if self.location not in (*WHEELS, "all"):
            raise ValueError(f"{self.name}: location must be one of {[*WHEELS, 'all']}, "
                             f"got {self.location!r}")
        if not (math.isfinite(self.slip) and 0 <= self.slip < 1):
            raise ValueError(f"{self.name}: slip must be in [0, 1), got {self.slip}")

    def plant_robot(self, robot: RobotBase) -> RobotBase:
        """The same robot on rollered wheels."""
        from simgap.models.omni_dual_arm.rollers import RolleredOmniRobot

        if isinstance(robot, RolleredOmniRobot):
            return robot
        return RolleredOmniRobot(robot.params, friction=TREAD_FRICTION)

    def edit_spec(self, spec: mujoco.MjSpec, robot: RobotBase) -> None:
        """Lower the located wheels' roller friction.

        The floor's is zeroed: MuJoCo takes the larger of two geoms' coefficients, so the
        rollers' own decide.
        """
        floor = spec.geom("floor")
        floor.friction = [0.0, 0.0, 0.0]
        grip = TREAD_FRICTION * (1.0 - self.slip)
        for geom in spec.geoms:
            if any(geom.name.startswith(f"{w}_roller") for w in self.wheels()):
                geom.friction = [grip, geom.friction[1], geom.friction[2]]
