"""Parameters of the Franka Emika Panda, in SI units, with their sources.

Sources (numbers transcribed, nothing else copied):

* Link masses, centres of mass and inertia tensors: the *feasible* identified parameters
  ``p-hat`` of C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic
  Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters
  Using Penalty-Based Optimization", IEEE RA-L 4(4):4147-4154, 2019, supplementary
  material Tables VIII-IX (column ``value_phat`` of
  ``realdata/panda_gaz2019/gaz2019_dynamic_parameters.csv``). Centres of mass are in the
  link frames, inertia tensors are about the centre of mass in the link frame's axes.
  Gaz's ``c1z`` is not identifiable (link 1 turns about its own z axis, so ``c1z`` enters
  neither kinetic nor potential energy) and is set to 0 here.
* Kinematics: Franka's published modified (Craig) Denavit-Hartenberg table, frame
  ``i`` reached from ``i-1`` by ``Rx(alpha_i) Tx(a_i) Rz(q_i) Tz(d_i)``, flange at
  ``d = 0.107`` m along ``z7`` (Franka Control Interface documentation, "Robot and
  interface specifications", https://frankaemika.github.io/docs/control_parameters.html).
* Joint position limits and torque limits: the same Franka page (``q_min``, ``q_max``,
  ``tau_max`` = 87 N m for joints 1-4, 12 N m for joints 5-7).

The model is rigid-body only: the identified friction of Gaz 2019 (supp. Table I) is
deliberately *not* part of the nominal model; it is what the diagnosis must find.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

Vec3 = tuple[float, float, float]
Inertia6 = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class PandaParams:
    """Every physical parameter of the Panda (kg, m, kg m^2, rad, N m, s).

    Inertia tensors are ``(ixx, iyy, izz, ixy, ixz, iyz)`` about the link's centre of mass
    in the link frame's axes (the tensor's own entries, as MuJoCo's ``fullinertia``).
    """

    # Link masses, kg (Gaz 2019 supp. Table VIII, p-hat m1..m7).
    m1: float = 4.970684
    m2: float = 0.646926
    m3: float = 3.228604
    m4: float = 3.587895
    m5: float = 1.225946
    m6: float = 1.666555
    m7: float = 0.735522
    # Centres of mass in the link frames, m (Gaz 2019 p-hat c_ix, c_iy, c_iz; c1z -> 0).
    com1: Vec3 = (3.875e-03, 2.081e-03, 0.0)
    com2: Vec3 = (-3.141e-03, -2.872e-02, 3.495e-03)
    com3: Vec3 = (2.7518e-02, 3.9252e-02, -6.6502e-02)
    com4: Vec3 = (-5.317e-02, 1.04419e-01, 2.7454e-02)
    com5: Vec3 = (-1.1953e-02, 4.1065e-02, -3.8437e-02)
    com6: Vec3 = (6.0149e-02, -1.4117e-02, -1.0517e-02)
    com7: Vec3 = (1.0517e-02, -4.252e-03, 6.1597e-02)
    # Inertia tensors about the CoM, kg m^2 (Gaz 2019 supp. Table IX, p-hat I_i),
    # order (ixx, iyy, izz, ixy, ixz, iyz).
    inertia1: Inertia6 = (7.0337e-01, 7.0661e-01, 9.1170e-03, -1.3900e-04, 6.7720e-03, 1.9169e-02)
    inertia2: Inertia6 = (7.9620e-03, 2.8110e-02, 2.5995e-02, -3.9250e-03, 1.0254e-02, 7.0400e-04)
    inertia3: Inertia6 = (3.7242e-02, 3.6155e-02, 1.0830e-02, -4.7610e-03, -1.1396e-02, -1.2805e-02)
    inertia4: Inertia6 = (2.5853e-02, 1.9552e-02, 2.8323e-02, 7.7960e-03, -1.3320e-03, 8.6410e-03)
    inertia5: Inertia6 = (3.5549e-02, 2.9474e-02, 8.6270e-03, -2.1170e-03, -4.0370e-03, 2.2900e-04)
    inertia6: Inertia6 = (1.9640e-03, 4.3540e-03, 5.4330e-03, 1.0900e-04, -1.1580e-03, 3.4100e-04)
    inertia7: Inertia6 = (1.2516e-02, 1.0027e-02, 4.8150e-03, -4.2800e-04, -1.1960e-03, -7.4100e-04)
    # Franka modified DH: a_i, d_i (m) and alpha_i (rad) of the move into frame i.
    dh_a: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088)
    dh_d: tuple[float, ...] = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0)
    dh_alpha: tuple[float, ...] = (0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2,
                                   math.pi / 2, math.pi / 2)
    # Flange (the ``ee`` body) along z7, m.
    d_flange: float = 0.107
    gravity: float = 9.81
    # Joint ranges, rad (Franka q_min, q_max).
    q1_range: tuple[float, float] = (-2.8973, 2.8973)
    q2_range: tuple[float, float] = (-1.7628, 1.7628)
    q3_range: tuple[float, float] = (-2.8973, 2.8973)
    q4_range: tuple[float, float] = (-3.0718, -0.0698)
    q5_range: tuple[float, float] = (-2.8973, 2.8973)
    q6_range: tuple[float, float] = (-0.0175, 3.7525)
    q7_range: tuple[float, float] = (-2.8973, 2.8973)
    # Torque limits, N m (Franka tau_max).
    q1_effort: float = 87.0
    q2_effort: float = 87.0
    q3_effort: float = 87.0
    q4_effort: float = 87.0
    q5_effort: float = 12.0
    q6_effort: float = 12.0
    q7_effort: float = 12.0
    # MuJoCo step, s: one step per sample of a 500 Hz run (the diagnosis replays a run
    # with round(dt / timestep) steps per sample, so the step must not exceed dt).
    timestep: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if not all(isinstance(x, int | float) and math.isfinite(x) for x in vals):
                raise ValueError(f"PandaParams.{f.name} must be finite, got {v}")
        for k in range(1, 8):
            if getattr(self, f"m{k}") <= 0:
                raise ValueError(f"PandaParams.m{k} must be > 0, got {getattr(self, f'm{k}')}")
            if len(getattr(self, f"com{k}")) != 3:
                raise ValueError(f"PandaParams.com{k} needs 3 values")
            if len(getattr(self, f"inertia{k}")) != 6:
                raise ValueError(f"PandaParams.inertia{k} needs 6 values "
                                 "(ixx, iyy, izz, ixy, ixz, iyz)")
            lo, hi = getattr(self, f"q{k}_range")
            if not lo < hi:
                raise ValueError(f"PandaParams.q{k}_range is empty: {(lo, hi)}")
            if getattr(self, f"q{k}_effort") <= 0:
                raise ValueError(f"PandaParams.q{k}_effort must be > 0")
        for name in ("dh_a", "dh_d", "dh_alpha"):
            if len(getattr(self, name)) != 7:
                raise ValueError(f"PandaParams.{name} needs 7 values")
        if self.timestep <= 0 or self.gravity < 0 or self.d_flange < 0:
            raise ValueError("PandaParams: timestep > 0, gravity >= 0 and d_flange >= 0 required")
