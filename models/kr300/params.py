"""Parameters of the KUKA KR300 Quantec ultra of Weigand et al. (2021), in SI units.

Source: ``robot_model/model_KUKA_Quantec_Ultra_KR300.m`` of
https://github.com/JonasWeigand/Robot_Identification (MIT, commit ``9e403c0``), as
transcribed in ``realdata/kuka_kr300_weigand2021/nominal_model_KR300_quantec_ultra.csv``
(one row per link). Only the numbers are taken. The model is Corke's Robotics Toolbox
convention: standard DH ``A_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, base
``trotx(180 deg)``, tool ``troty(-90 deg)``; centre of mass and inertia about it in link
frame ``i``. The model file's friction (``B``, ``Tc``) is *not* part of this nominal model:
it is what the diagnosis must find (it is quoted in the results README for comparison).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

Vec6 = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Kr300Params:
    """Every physical parameter of the KR300 (kg, m, rad, N m), per link 1..6.

    Args:
        d, a, alpha, offset: standard DH per link, m and rad (CSV ``d_m a_m alpha_rad
            offset_rad``; link 6 has no offset in the file, read as 0).
        mass: link masses, kg (CSV ``mass_kg``). Link 6 includes the file's default 200 kg
            payload lumped at 100 mm (217.78 kg in all, no inertia).
        com: centre of mass in link frame i, m (CSV ``com_x/y/z_m``).
        inertia: inertia about the centre of mass in link frame i, kg m^2, in the file's
            order ``(Ixx, Iyy, Izz, Ixy, Iyz, Ixz)`` (Robotics Toolbox ``Link.I`` order);
            link 6 has none in the file (zeros).
        motor_inertia: rotor inertia ``Jm`` on the motor side, kg m^2 (CSV ``Jm``).
        gear_ratio: transmission ratio ``G`` motor/link (CSV ``gear_ratio``; equals the
            recording's ``u`` vector).
        q_range: joint limits, rad (CSV ``qlim``), except axis 2 (see ``q2_shift``).
        q2_shift: added to the file's axis-2 limits. The file's ``[-140, -5] deg`` is the
            KUKA controller's A2 convention (A2 = -90 deg: arm upright) while the model
            and the recordings use DH ``q2 = A2 + 90 deg`` (the recording starts at
            ``q2 = 0``, with the nominal gravity torques of the source's own model); so
            the limits become ``[-50, 85] deg``. Our reading, not stated by the source.
        inertia_floor: isotropic inertia, kg m^2, given to a link whose file inertia is all
            zero (link 6, a lumped point mass): MuJoCo rejects moving bodies without
            inertia. 1e-4 kg m^2 is 2.4e-6 of link 6's reflected rotor inertia (41 kg m^2).
        effort: actuator limits on the link side, N m. Not in the source: round numbers
            above the recorded peaks (2.4, 5.0, 4.9, 1.0, 0.9, 0.8 kN m). They are the
            per-joint torque scale the diagnosis weights its fits with.
        gravity: m/s^2. timestep: MuJoCo step, s (two steps per 4 ms sample).

    """

    d: Vec6 = (-0.675, -0.189, 0.189, -1.0, 0.0, -0.24)
    a: Vec6 = (0.35, 1.15, 0.041, 0.0, 0.0, 0.0)
    alpha: Vec6 = (1.57079633, 0.0, -1.57079633, 1.57079633, -1.57079633, 3.14159265)
    offset: Vec6 = (0.0, 0.0, 1.57079633, 0.0, 0.0, 0.0)
    mass: Vec6 = (395.4, 339.12, 105.21, 35.8, 31.46, 217.78)
    com: tuple[tuple[float, float, float], ...] = (
        (-0.353, 0.174, -0.004), (-0.709, -0.001, 0.023), (-0.018, -0.018, -0.076),
        (0.0, 0.236, 0.001), (0.0, -0.08, -0.009), (0.0, 0.0, 0.0877536964),
    )
    inertia: tuple[Vec6, ...] = (
        (16.733765, 29.799119, 32.814954, -1.703664, 0.129384, 4.404062),
        (7.507819, 88.886691, 88.673761, 0.430046, 0.173157, -4.396607),
        (10.783798, 10.186135, 1.943179, 0.118474, -0.606384, -0.10195),
        (0.425035, 0.217993, 0.428465, -4e-06, -0.011353, -2.7e-05),
        (0.283826, 0.229562, 0.258266, -4e-06, -0.019521, -0.00012),
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    )
    motor_inertia: Vec6 = (0.00923, 0.0118, 0.0118, 0.00173, 0.00173, 0.00173)
    gear_ratio: Vec6 = (256.857143, 267.428571, 252.333333, 221.0, 239.619048, 154.323134)
    q_range: tuple[tuple[float, float], ...] = (
        (-2.565634, 2.565634), (-2.44346095, -0.0872664626), (-1.95476876, 2.67035376),
        (-6.10865238, 6.10865238), (-2.13802833, 2.13802833), (-6.10865238, 6.10865238),
    )
    q2_shift: float = math.pi / 2
    inertia_floor: float = 1e-4
    effort: Vec6 = (5000.0, 8000.0, 8000.0, 2000.0, 2000.0, 1500.0)
    gravity: float = 9.81
    timestep: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            flat = _flatten(v)
            if not all(math.isfinite(x) for x in flat):
                raise ValueError(f"Kr300Params.{f.name} must be finite, got {v}")
        for name in ("d", "a", "alpha", "offset", "mass", "motor_inertia", "gear_ratio",
                     "effort", "com", "inertia", "q_range"):
            if len(getattr(self, name)) != 6:
                raise ValueError(f"Kr300Params.{name} needs one entry per link (6)")
        for name in ("mass", "gear_ratio", "effort"):
            if min(getattr(self, name)) <= 0:
                raise ValueError(f"Kr300Params.{name} must be > 0, got {getattr(self, name)}")
        if min(self.motor_inertia) < 0:
            raise ValueError("Kr300Params.motor_inertia must be >= 0")
        if self.inertia_floor <= 0:
            raise ValueError("Kr300Params.inertia_floor must be > 0")
        if self.gravity < 0 or self.timestep <= 0:
            raise ValueError("Kr300Params: gravity >= 0 and timestep > 0 required")
        for k, (lo, hi) in enumerate(self.q_range):
            if not lo < hi:
                raise ValueError(f"Kr300Params.q_range[{k}] is empty: {(lo, hi)}")

    @property
    def armature(self) -> tuple[float, ...]:
        """Rotor inertia reflected to the joint, ``Jm G^2``, kg m^2."""
        return tuple(j * g**2 for j, g in zip(self.motor_inertia, self.gear_ratio, strict=True))


def _flatten(v: object) -> list[float]:
    if isinstance(v, tuple):
        return [x for item in v for x in _flatten(item)]
    return [float(v)]  # type: ignore[arg-type]
