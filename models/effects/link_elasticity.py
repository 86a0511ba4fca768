"""``link_elasticity``: the crane's last link as a distributed, flexible beam.

The nominal crane models the elastic last link as rigid (``pcd=0``) or with the seed's
lumped hinges (``pcd=k``). This effect builds the plant from the high-fidelity boom of
:mod:`simgap.models.crane.beam` instead (``load_robot("crane", pcd=0,
flexible_segments=N)``): N rigid segments joined by hinge pairs of Euler-Bernoulli
stiffness ``E I / l``. The controlled joints ``q1 q2 q3`` and the ``ee`` body keep their
names; the beam's stiff hinges need a smaller physics timestep (``Plant.substeps`` steps
per nominal timestep, so an env's control period does not change).

Parameters (CONTRACTS section 5: ``stiffness``, ``damping``, ``pcd``) are those of the
seed's one-PCD model that the beam is equivalent to, so a diagnosis that fits a k = 1
model reads them directly:

* ``stiffness`` (N m/rad) is the vertical-plane hinge stiffness ``alpha`` of one PCD at
  distance ``pcd`` (m) from the link root that gives the same static tip compliance as the
  beam: ``(L - pcd)^2 / alpha = L^3 / (3 E I)``. The beam therefore gets
  ``E I_v = stiffness L^3 / (3 (L - pcd)^2)``; Young's modulus is scaled by ``E I_v / (E
  I_v)_nominal``, so the lateral plane keeps its ratio to the vertical one and the mass is
  unchanged. At ``pcd = L/2`` this is the seed model's default ``alpha = 0.75 E I / L``.
* ``damping`` (N m s/rad) is that hinge's ``beta``. The beam's hinges get
  stiffness-proportional damping with the ratio ``zeta = damping omega_1 / (2 stiffness)``
  for its first vertical bending mode ``omega_1`` (the rule of
  :func:`simgap.models.crane.robot.default_beta`).
* ``None`` (the defaults) keeps the robot's own value: the steel box's ``E I``, its
  damping ratio, and ``pcd = L/2``. So ``effects=("link_elasticity",)`` changes the
  discretisation of the boom only, not its stiffness.
* ``segments`` is N (8: first two bending frequencies within 0.2 % and 0.8 % of the beam
  formula, see ``models/crane/README.md``).

Only the crane's last link (body ``link3``) can be made elastic; for other robots (arm6)
:meth:`LinkElasticity.validate` raises ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from simgap.models.effects.base import Effect, NotApplicable

if TYPE_CHECKING:
    from simgap.models.crane.params import CraneParams
    from simgap.models.robot import Robot

#: The body whose elasticity the effect models: the crane's last link.
ELASTIC_LINK = "link3"


@dataclass(frozen=True)
class LinkElasticity(Effect):
    """The crane's last link as an N-segment Euler-Bernoulli beam (see the module docstring).

    Args:
        location: the elastic link, ``"link3"`` (the crane's last link).
        stiffness: equivalent one-PCD hinge stiffness, N m/rad (> 0; None: the robot's).
        damping: equivalent one-PCD hinge damping, N m s/rad (>= 0; None: the robot's).
        pcd: distance of that PCD from the link root, m (0 <= pcd < L; None: L/2).
        segments: number of beam segments N (>= 1).

    """

    name: ClassVar[str] = "link_elasticity"
    location: str = ELASTIC_LINK
    stiffness: float | None = None
    damping: float | None = None
    pcd: float | None = None
    segments: int = 8

    def validate(self, robot: Robot) -> None:
        """Check the robot is the crane, the location its last link, and the parameters."""
        super().validate(robot)
        if robot.name != "crane":
            raise NotApplicable(
                f"{self.name}: not available for {robot.name} yet; only the crane's last link "
                f"({ELASTIC_LINK!r}) can be made a flexible beam"
            )
        if self.location != ELASTIC_LINK:
            raise ValueError(
                f"{self.name}: location must be the crane's last link {ELASTIC_LINK!r}, "
                f"got {self.location!r}"
            )
        if not (isinstance(self.segments, int) and self.segments >= 1):
            raise ValueError(f"{self.name}: segments must be an int >= 1, got {self.segments!r}")
        if self.stiffness is not None and not self.stiffness > 0:
            raise ValueError(f"{self.name}: stiffness must be > 0 N m/rad, got {self.stiffness}")
        if self.damping is not None and not self.damping >= 0:
            raise ValueError(f"{self.name}: damping must be >= 0 N m s/rad, got {self.damping}")
        length = robot.params.link_length
        if self.pcd is not None and not 0 <= self.pcd < length:
            raise ValueError(f"{self.name}: pcd must be in [0, {length}) m, got {self.pcd}")
        self.beam_params(robot.params)  # raises if the damping ratio comes out >= 1

    def equivalent_hinge(self, p: CraneParams) -> tuple[float, float, float]:
        """``(stiffness N m/rad, damping N m s/rad, pcd m)`` with the defaults filled in."""
        length = p.link_length
        s = 0.5 * length if self.pcd is None else float(self.pcd)
        ei_v = p.bending_stiffness[0]
        k = 3 * ei_v * (length - s) ** 2 / length**3 if self.stiffness is None else self.stiffness
        if self.damping is None:
            w1 = _first_vertical_frequency(p, k, s)
            return k, 2 * p.damping_ratio * k / w1, s
        return k, float(self.damping), s

    def beam_params(self, p: CraneParams) -> CraneParams:
        """The crane parameters of the beam plant for nominal parameters ``p``.

        Raises:
            ValueError: if the damping gives a damping ratio of 1 or more.

        """
        k, beta, s = self.equivalent_hinge(p)
        length = p.link_length
        ei_v = k * length**3 / (3 * (length - s) ** 2)
        scale = ei_v / p.bending_stiffness[0]
        w1 = _first_vertical_frequency(p, k, s)
        zeta = beta * w1 / (2 * k)
        if not zeta < 1:
            raise ValueError(
                f"{self.name}: damping {beta} N m s/rad gives a damping ratio {zeta:.3g} >= 1"
            )
        return dataclasses.replace(
            p, pcd=0, pcd_positions=None, alpha=None, beta=None,
            flexible_segments=self.segments, youngs_modulus=p.youngs_modulus * scale,
            damping_ratio=zeta,
        )

    def plant_robot(self, robot: Robot) -> Robot:
        """The crane with its last link as the beam (rigid or k-PCD nominal alike)."""
        from simgap.models.crane.robot import CraneRobot, crane_chain

        p = self.beam_params(robot.params)
        return CraneRobot(robot.name, p, crane_chain(p))


def _first_vertical_frequency(p: CraneParams, stiffness: float, pcd: float) -> float:
    """First vertical bending frequency (rad/s) of the loaded link with the equivalent ``E I``."""
    from simgap.models.crane.beam import beam_frequencies

    length = p.link_length
    ei_v = stiffness * length**3 / (3 * (length - pcd) ** 2)
    scaled = dataclasses.replace(p, youngs_modulus=p.youngs_modulus * ei_v / p.bending_stiffness[0])
    w1 = float(beam_frequencies(scaled, 1)[0, 0])
    if not math.isfinite(w1) or w1 <= 0:
        raise ValueError("link_elasticity: the beam has no finite first bending frequency")
    return w1
