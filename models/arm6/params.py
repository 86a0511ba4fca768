"""Parameters of seed 001's six-degree manipulator, in SI units.

Masses and lengths are the paper's (its lengths are in cm: ``a1 = 30`` is 0.30 m). The
paper models each link as a mass point at the origin of its frame ``O_i``; its equations
carry a rotational term ``0.005 m_i`` on every joint, which we read as an isotropic
inertia ``I_i = 0.005 m_i`` kg m^2 about the mass point (radius of gyration 7.1 cm).
``a2`` is listed by the paper but enters none of its transition matrices, so it is kept
for completeness and used only for drawing. Joint ranges and torque limits are not in
the paper; ours are chosen so that gravity at full stretch needs about half the torque
limit on ``q2`` and ``q4``, and so that the gripper stays above the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

_POSITIVE = ("m1", "m2", "m3", "m4", "m5", "m6", "a1", "a3", "a4", "a5", "a6")


@dataclass(frozen=True)
class Arm6Params:
    """Every physical parameter of arm6 (kg, m, rad, N m, N)."""

    # Link masses, kg (paper: 200, 60, 30, 20, 20, 20).
    m1: float = 200.0
    m2: float = 60.0
    m3: float = 30.0
    m4: float = 20.0
    m5: float = 20.0
    m6: float = 20.0
    # Link lengths, m (paper: 30, 20, 20, 30, 30, 20 cm).
    a1: float = 0.30
    a2: float = 0.20
    a3: float = 0.20
    a4: float = 0.30
    a5: float = 0.30
    a6: float = 0.20
    # Isotropic link inertia per unit mass, m^2 (the paper's 0.005 m_i terms).
    inertia_per_mass: float = 0.005
    gravity: float = 9.81
    # Joint ranges (rad; q3 in m).
    q1_range: tuple[float, float] = (-math.pi, math.pi)
    q2_range: tuple[float, float] = (-math.pi / 6, math.pi / 2)
    q3_range: tuple[float, float] = (0.0, 0.4)
    q4_range: tuple[float, float] = (-2.0, 2.0)
    q5_range: tuple[float, float] = (-math.pi, math.pi)
    q6_range: tuple[float, float] = (-2.0, 2.0)
    # Actuator limits (N m; q3 in N).
    q1_effort: float = 400.0
    q2_effort: float = 1200.0
    q3_effort: float = 600.0
    q4_effort: float = 400.0
    q5_effort: float = 5.0
    q6_effort: float = 5.0
    timestep: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if not all(math.isfinite(x) for x in vals):
                raise ValueError(f"Arm6Params.{f.name} must be finite, got {v}")
        for name in _POSITIVE:
            if getattr(self, name) <= 0:
                raise ValueError(f"Arm6Params.{name} must be > 0, got {getattr(self, name)}")
        if self.a2 < 0 or self.inertia_per_mass <= 0 or self.timestep <= 0:
            raise ValueError("Arm6Params: a2 >= 0, inertia_per_mass > 0 and timestep > 0 required")
        for k in range(1, 7):
            lo, hi = getattr(self, f"q{k}_range")
            if not lo < hi:
                raise ValueError(f"Arm6Params.q{k}_range is empty: {(lo, hi)}")
            if getattr(self, f"q{k}_effort") <= 0:
                raise ValueError(f"Arm6Params.q{k}_effort must be > 0")
