"""``joint_elasticity``: a compliant transmission (harmonic drive, belt) between motor and link.

Built like :mod:`~simgap.models.effects.backlash`: for each elastic joint ``qj`` of body ``B``
the plant gets

* a rotor body ``B_qj_rotor``, a sibling of ``B`` at the same place, carrying a new joint
  named ``qj`` (same type, axis and anchor) whose inertia is the ``rotor`` armature. The
  actuator ``qj``, :attr:`Plant.qpos_idx` and the encoders all address the joint called
  ``qj``, now the motor side: **the encoder reads the motor side**;
* the original link joint, renamed ``qj_link``, keeps its range, spring and damping;
* a fixed tendon ``qj_elastic`` of length ``q_motor - q_link`` with spring ``stiffness``
  (rest length 0) and ``damping``: the torque passed to the link is
  ``stiffness (q_motor - q_link) + damping (qd_motor - qd_link)``.

The two sides start aligned (no deflection); under a static load ``tau`` the motor side
leads the link by ``tau / stiffness``. MuJoCo integrates the tendon's damping implicitly but
its spring explicitly, so a stiff spring on a light rotor gets a smaller physics timestep: it
is divided by the integer that brings ``sqrt(2 stiffness / rotor) timestep`` under
:data:`MAX_OMEGA_DT` (``Plant.substeps`` then steps it several times per nominal step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from simgap.models.effects.base import Effect, joint_locations, split_motor_link

if TYPE_CHECKING:
    from simgap.models.robot import Robot

#: Largest ``omega timestep`` of the motor-link oscillation (semi-implicit Euler is stable
#: under 2; under 0.5 it is also accurate); at most :data:`MAX_SUBSTEPS` substeps.
MAX_OMEGA_DT = 0.5
MAX_SUBSTEPS = 64


@dataclass(frozen=True)
class JointElasticity(Effect):
    """A torsional (or axial) spring-damper between motor and link on one joint (or ``all``).

    Args:
        location: a controlled joint, or ``"all"``.
        stiffness: N m / rad (N / m for a slide), > 0.
        damping: N m s / rad (N s / m for a slide), >= 0.
        rotor: motor-side inertia about the joint axis, kg m^2 (kg for a slide), > 0.

    """

    name: ClassVar[str] = "joint_elasticity"
    location: str = "all"
    stiffness: float = 5000.0
    damping: float = 10.0
    rotor: float = 0.05

    def validate(self, robot: Robot) -> None:
        """Check the joint exists, ``stiffness > 0``, ``damping >= 0`` and ``rotor > 0``."""
        super().validate(robot)
        joint_locations(self, robot)
        if self.stiffness <= 0:
            raise ValueError(f"{self.name}: stiffness must be > 0, got {self.stiffness}")
        if self.damping < 0:
            raise ValueError(f"{self.name}: damping must be >= 0, got {self.damping}")
        if self.rotor <= 0:
            raise ValueError(f"{self.name}: rotor must be > 0, got {self.rotor}")
        dt = float(robot.chain.timestep)
        if self.substeps(dt) > MAX_SUBSTEPS:
            raise ValueError(
                f"{self.name}: stiffness {self.stiffness:g} on rotor {self.rotor:g} oscillates at "
                f"{self.omega:.3g} rad/s, too fast for the {dt:g} s timestep even with "
                f"{MAX_SUBSTEPS} substeps; use a larger rotor or a smaller stiffness"
            )

    @property
    def omega(self) -> float:
        """Upper bound of the motor-against-link natural frequency, rad/s."""
        return float(np.sqrt(2.0 * self.stiffness / self.rotor))

    def substeps(self, timestep: float) -> int:
        """Physics steps per ``timestep`` (s) that keep ``omega dt`` under the limit."""
        return max(1, int(np.ceil(self.omega * timestep / MAX_OMEGA_DT)))

    def edit_spec(self, spec: mujoco.MjSpec, robot: Robot) -> None:
        """Split each joint into motor joint, link joint and a spring-damper tendon."""
        dt = float(robot.chain.timestep)
        spec.option.timestep = min(float(spec.option.timestep), dt / self.substeps(dt))
        for jname in joint_locations(self, robot):
            tendon = split_motor_link(spec, jname, self.rotor, f"{jname}_elastic")
            tendon.stiffness = [float(self.stiffness), 0.0, 0.0]
            tendon.damping = [float(self.damping), 0.0, 0.0]
            tendon.springlength = [0.0, 0.0]
