"""``backlash``: a dead zone (gear play) between a motor and its link, modelled physically.

For each backlashed joint ``qj`` of body ``B`` the plant gets:

* a rotor body ``B_qj_rotor``, a sibling of ``B`` at the same place, carrying a new joint
  named ``qj`` (same type, axis and anchor) whose inertia is the ``rotor`` armature. The
  actuator ``qj`` still targets the joint called ``qj``, which is now the motor side, and
  so do :attr:`Plant.qpos_idx` and the encoders: **the encoder reads the motor side**.
* the original link joint, renamed ``qj_link``, keeps its range, spring and damping;
* a fixed tendon ``qj_backlash`` of length ``q_motor - q_link``, limited to
  ``[-width/2, width/2]``: while the play is open no torque passes; at either end the
  tendon's limit constraint transmits the motor torque to the link.

The two sides start aligned (gap centred). The contact at the ends of the play is MuJoCo's
soft limit with a time constant of ``max(0.005, 2 timestep)`` s and near-hard impedance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco

from simgap.models.effects.base import Effect, joint_locations, split_motor_link

if TYPE_CHECKING:
    from simgap.models.robot import Robot

#: Near-hard impedance of the end stops: with MuJoCo's default (0.9, 0.95) arm6's q2 sinks
#: 0.05 rad past a stop under gravity; with this, about 5e-4 rad under 300 N m.
_SOLIMP_STOP = (0.999, 0.9999, 0.001, 0.5, 2.0)


@dataclass(frozen=True)
class Backlash(Effect):
    """Gear play of total ``width`` between motor and link on one joint (or ``all``).

    Args:
        location: a controlled joint, or ``"all"``.
        width: total play, rad (m for a slide), >= 0; 0 leaves the model nominal.
        rotor: motor-side inertia about the joint axis, kg m^2 (kg for a slide), > 0.

    """

    name: ClassVar[str] = "backlash"
    location: str = "all"
    width: float = 0.01
    rotor: float = 0.01

    def validate(self, robot: Robot) -> None:
        """Check the joint exists, ``width >= 0`` and ``rotor > 0``."""
        super().validate(robot)
        joint_locations(self, robot)
        if self.width < 0:
            raise ValueError(f"{self.name}: width must be >= 0, got {self.width}")
        if self.rotor <= 0:
            raise ValueError(f"{self.name}: rotor must be > 0, got {self.rotor}")

    def edit_spec(self, spec: mujoco.MjSpec, robot: Robot) -> None:
        """Split each joint into motor joint, link joint and a limited coupling tendon."""
        if self.width == 0:
            return
        timeconst = max(0.005, 2.0 * spec.option.timestep)
        for jname in joint_locations(self, robot):
            tendon = split_motor_link(spec, jname, self.rotor, f"{jname}_backlash")
            tendon.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            tendon.range = [-0.5 * self.width, 0.5 * self.width]
            tendon.solref_limit = [timeconst, 1.0]
            tendon.solimp_limit = list(_SOLIMP_STOP)
