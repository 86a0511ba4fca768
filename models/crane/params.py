"""Parameters of the building-mounting robot of seed 000 (the elastic crane), in SI units.

The paper gives the structure (slew ``q1``, boom inclination ``q2``, telescope ``q3``, an
elastic last link with fictitious joints ``q4``, ``q5``) but no numbers. Every value here
is an engineering estimate for a truck-mounted telescopic mounting crane that places
facade elements; where a value follows a published figure or a handbook rule, the module
``README.md`` names it. Sizes are in the range of telescopic handlers (Manitou MRT 2550:
25 m lift height, 5 t) and mounting cranes with 15-20 m reach: the elastic last link is
an 8 m steel box 250 x 150 x 6 mm of high-strength steel (S690), carrying a 150 kg vacuum
lifter and a 300 kg curtain-wall unit (2.5 x 1.5 m).

Coordinates: ``q3`` is the reach, the distance along the boom from the luffing pivot to
the gripper (the paper's rigid-model ``q_r3``). The elastic last link (length
``link_length``) slides with ``q3``; its root, where it leaves the stiff base section, is
at ``q3 - link_length`` from the pivot. Points critical to deformation (PCD) are given as
distances from that root.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

_POSITIVE = (
    "a_r1", "d_r1", "turret_mass", "turret_radius", "boom_mass", "boom_length", "link_length",
    "section_height", "section_width", "section_wall", "youngs_modulus", "density", "slider_mass",
    "gripper_mass", "element_mass", "gravity", "timestep",
)


@dataclass(frozen=True)
class CraneParams:
    """Every physical parameter of the crane (kg, m, rad, N m, N, Pa) and the model options.

    Model options: ``pcd`` is the number k of points critical to deformation (0 = rigid,
    1 = the seed's model); ``pcd_positions`` their distances from the last link's root
    (None: the rigid-finite-element rule ``(j - 1/2) L / k``); ``alpha`` and ``beta`` the
    diagonals of the seed's stiffness and dissipation matrices in joint order
    ``q4, q5, q6, ...`` (None: from the beam, see :mod:`simgap.models.crane.robot`);
    ``flexible_segments`` N > 0 replaces the last link by the distributed beam of
    :mod:`simgap.models.crane.beam` (only with ``pcd = 0``).
    """

    # Base pose T_br: rotation phi_br about the vertical, then position x_br (m).
    phi_br: float = 0.0
    x_br: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # R(a_r1, d_r1, pi/2, q1): luffing pivot offset from the slew axis and height, m.
    a_r1: float = 0.6
    d_r1: float = 2.2
    # Slewing turret (cab, hydraulics, counterweight share), kg; radius of gyration, m.
    turret_mass: float = 4000.0
    turret_radius: float = 1.0
    # Stiff base boom section, pivot to head, m; its mass, kg (centre at half length).
    boom_mass: float = 1800.0
    boom_length: float = 9.0
    # Elastic last link (inner telescope): steel box section, m, Pa, kg/m^3.
    link_length: float = 8.0
    section_height: float = 0.25
    section_width: float = 0.15
    section_wall: float = 0.006
    youngs_modulus: float = 2.1e11
    density: float = 7850.0
    # Slide pads, extension-cylinder rod end and the overlap of the inner section, at its root, kg.
    slider_mass: float = 80.0
    # Payload at the boom tip: vacuum lifter and building element (kg; element box, m).
    gripper_mass: float = 150.0
    element_mass: float = 300.0
    element_size: tuple[float, float, float] = (1.5, 2.5, 0.1)
    # Structural damping ratio of the first bending modes (steel booms: 0.5-2 %).
    damping_ratio: float = 0.02
    gravity: float = 9.81
    # Joint ranges (rad; q3 in m).
    q1_range: tuple[float, float] = (-math.pi, math.pi)
    q2_range: tuple[float, float] = (math.radians(-10.0), math.radians(75.0))
    q3_range: tuple[float, float] = (10.0, 16.5)
    # Actuator limits (N m; q3 in N): gravity at full reach needs about half of q2's.
    q1_effort: float = 1.0e5
    q2_effort: float = 4.0e5
    q3_effort: float = 1.5e4
    # Viscous friction of the drives (N m s/rad; q3 N s/m), estimates.
    q1_damping: float = 2.0e4
    q2_damping: float = 5.0e4
    q3_damping: float = 2.0e3
    # Range of every fictitious / beam hinge, rad (far beyond real deflections).
    elastic_range: float = 0.5
    # Model options.
    pcd: int = 1
    pcd_positions: tuple[float, ...] | None = None
    alpha: tuple[float, ...] | None = None
    beta: tuple[float, ...] | None = None
    flexible_segments: int = 0
    timestep: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None or isinstance(v, bool):
                continue
            vals = v if isinstance(v, tuple) else (v,)
            if not all(isinstance(x, int | float) and math.isfinite(x) for x in vals):
                raise ValueError(f"CraneParams.{f.name} must be finite numbers, got {v}")
        for name in _POSITIVE:
            if getattr(self, name) <= 0:
                raise ValueError(f"CraneParams.{name} must be > 0, got {getattr(self, name)}")
        if len(self.x_br) != 3 or len(self.element_size) != 3:
            raise ValueError("CraneParams.x_br and element_size need 3 components")
        if 2 * self.section_wall >= min(self.section_height, self.section_width):
            raise ValueError("CraneParams.section_wall is too thick for the section")
        for k in (1, 2, 3):
            lo, hi = getattr(self, f"q{k}_range")
            if not lo < hi:
                raise ValueError(f"CraneParams.q{k}_range is empty: {(lo, hi)}")
            if getattr(self, f"q{k}_effort") <= 0 or getattr(self, f"q{k}_damping") < 0:
                raise ValueError(f"CraneParams.q{k}: effort must be > 0 and damping >= 0")
        lo3, hi3 = self.q3_range
        if lo3 <= self.link_length or hi3 - self.link_length > self.boom_length:
            raise ValueError(
                "CraneParams.q3_range must keep the last link's root on the base boom: "
                f"link_length < q3 < link_length + boom_length, got {self.q3_range}"
            )
        if not 0 <= self.damping_ratio < 1 or self.elastic_range <= 0:
            raise ValueError("CraneParams: 0 <= damping_ratio < 1 and elastic_range > 0 required")
        self._check_model_options()

    def _check_model_options(self) -> None:
        if not isinstance(self.pcd, int) or self.pcd < 0:
            raise ValueError(f"CraneParams.pcd must be an integer >= 0, got {self.pcd!r}")
        if not isinstance(self.flexible_segments, int) or self.flexible_segments < 0:
            raise ValueError("CraneParams.flexible_segments must be an integer >= 0")
        if self.flexible_segments and self.pcd:
            raise ValueError("CraneParams: flexible_segments needs pcd=0 (the beam replaces PCDs)")
        if self.pcd_positions is not None:
            s = self.pcd_positions
            if len(s) != self.pcd:
                raise ValueError(f"CraneParams.pcd_positions needs {self.pcd} values, got {len(s)}")
            increasing = all(a < b for a, b in zip(s, s[1:], strict=False))
            if s and (not increasing or s[0] < 0 or s[-1] >= self.link_length):
                raise ValueError(
                    "CraneParams.pcd_positions must increase within [0, link_length), "
                    f"got {s}"
                )
        for name in ("alpha", "beta"):
            v = getattr(self, name)
            if v is not None and (len(v) != 2 * self.pcd or any(x < 0 for x in v)):
                raise ValueError(f"CraneParams.{name} needs {2 * self.pcd} values >= 0, got {v}")
        if self.alpha is not None and any(x == 0 for x in self.alpha):
            raise ValueError("CraneParams.alpha must be > 0")

    # Section properties of the thin-walled box (exact for the rectangular hollow section).
    @property
    def section_area(self) -> float:
        """Cross-section area, m^2."""
        h, b, t = self.section_height, self.section_width, self.section_wall
        return h * b - (h - 2 * t) * (b - 2 * t)

    @property
    def mass_per_length(self) -> float:
        """Mass per metre of the last link, kg/m."""
        return self.density * self.section_area

    @property
    def second_moment_vertical(self) -> float:
        """Area moment for bending in the vertical plane (about the lateral axis), m^4."""
        h, b, t = self.section_height, self.section_width, self.section_wall
        return (b * h**3 - (b - 2 * t) * (h - 2 * t) ** 3) / 12

    @property
    def second_moment_lateral(self) -> float:
        """Area moment for bending in the horizontal plane, m^4."""
        h, b, t = self.section_height, self.section_width, self.section_wall
        return (h * b**3 - (h - 2 * t) * (b - 2 * t) ** 3) / 12

    @property
    def bending_stiffness(self) -> tuple[float, float]:
        """``(E I_vertical, E I_lateral)``, N m^2."""
        e = self.youngs_modulus
        return e * self.second_moment_vertical, e * self.second_moment_lateral

    @property
    def payload_mass(self) -> float:
        """Gripper plus building element, kg."""
        return self.gripper_mass + self.element_mass

    @property
    def payload_inertia(self) -> tuple[float, float, float]:
        """Principal inertia of the element (a box of ``element_size``) about the tip, kg m^2."""
        a, b, c = self.element_size
        m = self.element_mass
        return (m * (b**2 + c**2) / 12, m * (a**2 + c**2) / 12, m * (a**2 + b**2) / 12)
