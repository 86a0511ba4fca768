"""What one independently generated run is: :class:`Case`, drawn by :func:`draw_case`.

A case fixes the robot, the plant's nominal-parameter error, its hidden effects (none, one,
a pair, or one that no vocabulary word describes), the controller and reference, the rate
and the sensing. Everything is drawn from ``(seed, index)`` alone, so a case can be rebuilt
anywhere. The effect magnitudes run from below what a run can show to well above it; whether
a case is detectable is judged afterwards from the plant itself (:mod:`.yardstick`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np

from simgap.models import load_robot
from simgap.models.robot import Robot

#: Physics rate of every plant, Hz (each file rate below divides it).
PHYSICS_RATE = 4000.0
RATES = (250.0, 400.0, 500.0, 800.0, 1000.0)
ROBOTS = {"arm6": 0.7, "crane": 0.3}
#: Share of the categories: a clean run, one effect, a pair, one out-of-vocabulary effect.
CATEGORIES = {"clean": 0.15, "single": 0.55, "pair": 0.18, "oov": 0.12}
#: In-vocabulary effects each robot may carry (CONTRACTS section 5 names).
VOCABULARY = {
    "arm6": ("joint_friction", "payload", "actuator_delay", "sensor_bias", "backlash",
             "joint_elasticity", "torque_offset"),
    "crane": ("joint_friction", "payload", "actuator_delay", "sensor_bias", "joint_elasticity",
              "torque_offset", "wind", "link_elasticity"),
}
#: Effects outside the vocabulary (the right answer is ``unexplained`` where detectable).
OUT_OF_VOCABULARY = {
    "arm6": ("cogging", "periodic_torque", "counterbalance_spring", "coupled_friction"),
    "crane": ("cogging", "periodic_torque", "counterbalance_spring"),
}
CONTROLLERS = {"arm6": ("pd_gravity", "computed_torque", "pid", "mpc"),
               "crane": ("pd_gravity", "computed_torque", "pid")}
REFERENCES = ("viapoints", "chirp", "multisine")
NOISE_KINDS = ("white", "coloured", "quantised")
QD_SOURCES = ("tachometer", "diff", "diff_lp")
#: Bodies a payload may sit on, its mass as a share of its host's (the body, or the first
#: massive body up its chain) and its centre offset (m). The smallest share is three times
#: the nominal mass error below: a payload inside that error is a mass error, which no
#: recording can tell from the nominal model's own.
PAYLOAD_BODIES = {"arm6": ("link2", "link3", "link4", "link5", "ee"), "crane": ("link3", "ee")}
PAYLOAD_SHARE = (0.12, 0.5)
PAYLOAD_OFFSET = {"arm6": 0.08, "crane": 0.6}
#: Nominal-parameter error of every plant: each body's mass and inertia scaled by
#: ``1 + e``, ``e`` uniform in +-this.
NOMINAL_ERROR = 0.04
#: Share of arm6 runs with link-side encoders on some of q1-q3 (as the KUKA KR300 has).
LINK_ENCODER_PROBABILITY = 0.15


def nominal_params(robot: str) -> dict[str, Any]:
    """The ``load_robot`` parameters of a robot's nominal model in this benchmark."""
    return {"pcd": 0} if robot == "crane" else {}


def nominal(robot: str) -> Robot:
    """The nominal model a run of ``robot`` is diagnosed against."""
    return load_robot(robot, **nominal_params(robot))


@dataclass(frozen=True)
class Injected:
    """One hidden effect of a case.

    Args:
        effect: a section 5 name, or an out-of-vocabulary kind (:data:`OUT_OF_VOCABULARY`).
        location: joint, body, ``all`` or ``world``.
        params: its section 5 parameters (the scored ones), SI.
        hidden: implementation details that are no section 5 parameter (a friction law,
            a rotor, a payload's centre and inertia, a gust level, ...).

    """

    effect: str
    location: str
    params: dict[str, float]
    hidden: dict[str, Any] = field(default_factory=dict)

    @property
    def in_vocabulary(self) -> bool:
        """Whether a section 5 word describes it."""
        return not any(self.effect in v for v in OUT_OF_VOCABULARY.values())


@dataclass(frozen=True)
class Case:
    """Everything that defines one generated run (JSON-ready through :meth:`as_dict`).

    Args:
        robot: ``arm6`` or ``crane``.
        category: ``clean``, ``single``, ``pair`` or ``oov``.
        effects: the hidden effects (empty for a clean run).
        mass_error, inertia_error: per body, the relative error of the plant's mass and
            rotational inertia against the nominal model's.
        rate: file sample rate, Hz.
        controller: one of :data:`CONTROLLERS`; ``reference`` one of :data:`REFERENCES`.
        bandwidth: closed-loop natural frequency, Hz.
        noise: ``white``, ``coloured`` or ``quantised`` encoder noise; ``noise_q`` its
            white part (rad; slides a tenth, m), ``noise_colour`` the coloured part's std
            and ``noise_tau`` its correlation time (s), ``quantum_q`` the resolution.
        qd_source: ``tachometer`` (velocity sensor with a first-order filter at
            ``qd_filter_hz``), ``diff`` (backward differences) or ``diff_lp`` (differences
            low-passed at ``qd_filter_hz``); ``noise_qd`` the tachometer's noise, rad/s.
        ee_noise: end-effector position noise, m; ``None``: no ``ee`` column.
        link_encoders: joints with a link-side encoder (``q_link``), may be empty.
        seconds: duration, s; ``seed`` seeds the reference and every noise.

    """

    robot: str
    category: str
    effects: tuple[Injected, ...]
    mass_error: dict[str, float]
    inertia_error: dict[str, float]
    rate: float
    controller: str
    reference: str
    bandwidth: float
    noise: str
    noise_q: float
    noise_colour: float
    noise_tau: float
    quantum_q: float
    qd_source: str
    qd_filter_hz: float
    noise_qd: float
    ee_noise: float | None
    link_encoders: tuple[str, ...]
    seconds: float
    seed: int

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return asdict(self)

    @property
    def truth(self) -> list[tuple[str, str]]:
        """``(effect, location)`` of every hidden effect (``[("none", "-")]`` if clean)."""
        return [(e.effect, e.location) for e in self.effects] or [("none", "-")]

    def without(self, k: int) -> Case:
        """The same case with its ``k``-th effect removed (a twin run's case)."""
        rest = tuple(e for i, e in enumerate(self.effects) if i != k)
        return _replace(self, effects=rest, category="clean" if not rest else "single")


def _replace(case: Case, **changes: Any) -> Case:
    from dataclasses import replace

    return replace(case, **changes)


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def slides(robot: Robot) -> np.ndarray:
    """True for the prismatic controlled joints."""
    return np.array([robot.chain.joint_kind(n) == "slide" for n in robot.joint_names])


def host_mass(robot: Robot, body: str) -> float:
    """Mass of ``body``, or of the first body up its chain that has one, kg."""
    m = robot.model()
    b = m.body(body).id
    while m.body_mass[b] <= 0.0 and b > 0:
        b = m.body_parentid[b]
    return float(m.body_mass[b])


def link_inertia(robot: Robot) -> np.ndarray:
    """Diagonal of the nominal mass matrix at mid-range, actuator order, kg m^2 or kg."""
    m = robot.model()
    d = mujoco.MjData(m)
    lo, hi = robot.joint_range
    qa = [m.joint(n).qposadr[0] for n in robot.joint_names]
    da = [m.joint(n).dofadr[0] for n in robot.joint_names]
    d.qpos[qa] = 0.5 * (lo + hi)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    return np.diag(full)[da].copy()


def _box_inertia(mass: float, size: np.ndarray, rng: np.random.Generator) -> list[float]:
    """Full inertia (MuJoCo order xx yy zz xy xz yz) of a box of ``size`` m, randomly turned."""
    a, b, c = size
    diag = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    full = rot @ np.diag(diag) @ rot.T
    return [float(full[0, 0]), float(full[1, 1]), float(full[2, 2]), float(full[0, 1]),
            float(full[0, 2]), float(full[1, 2])]


def draw_effect(kind: str, robot: Robot, rng: np.random.Generator,
                avoid: tuple[str, ...] = ()) -> Injected:
    """A random ``kind`` effect on ``robot`` (its location not among ``avoid``)."""
    names = robot.joint_names
    free = [n for n in names if n not in avoid] or list(names)
    j = names.index(str(rng.choice(free)))
    slide = bool(slides(robot)[j])
    lim = float(robot.effort[j])
    inertia = float(link_inertia(robot)[j])
    loc = names[j]
    if kind == "joint_friction":
        c = lim * _loguniform(rng, 0.004, 0.06)
        v = lim * _loguniform(rng, 0.002, 0.03)
        r = rng.random()
        c, v = (0.0, v) if r < 0.1 else (c, 0.0) if r < 0.2 else (c, v)
        law = str(rng.choice(["frictionloss", "tanh", "stribeck"]))
        hidden: dict[str, Any] = {"law": law}
        if law != "frictionloss":
            hidden["speed_scale"] = _loguniform(rng, 0.005, 0.05)
        if law == "stribeck":
            hidden["breakaway"] = c * rng.uniform(1.3, 2.0)
            hidden["stribeck_speed"] = _loguniform(rng, 0.02, 0.15)
        return Injected(kind, loc, {"coulomb": c, "viscous": v}, hidden)
    if kind == "payload":
        body = str(rng.choice([b for b in PAYLOAD_BODIES[robot.name] if b not in avoid]
                              or PAYLOAD_BODIES[robot.name]))
        mass = host_mass(robot, body) * _loguniform(rng, *PAYLOAD_SHARE)
        offset = rng.normal(size=3)
        offset *= PAYLOAD_OFFSET[robot.name] * rng.uniform(0, 1) / np.linalg.norm(offset)
        size = rng.uniform(0.3, 1.0, 3) * (0.15 if robot.name == "arm6" else 1.5)
        return Injected(kind, body, {"mass": mass},
                        {"com": offset.tolist(), "inertia": _box_inertia(mass, size, rng)})
    if kind == "actuator_delay":
        where = "all" if rng.random() < 0.25 else loc
        return Injected(kind, where, {"delay": float(rng.uniform(0.002, 0.04))})
    if kind == "sensor_bias":
        lo, hi = (0.001, 0.03) if slide else (0.002, 0.08)
        return Injected(kind, loc, {"bias": float(rng.choice([-1, 1])) * _loguniform(rng, lo, hi)})
    if kind == "backlash":
        lo, hi = (0.0005, 0.01) if slide else (0.001, 0.03)
        return Injected(kind, loc, {"width": _loguniform(rng, lo, hi)},
                        {"rotor": inertia * _loguniform(rng, 0.01, 0.1),
                         "contact_hz": float(rng.uniform(150.0, 400.0))})
    if kind == "joint_elasticity":
        rotor = inertia * _loguniform(rng, 0.02, 0.3)
        f = _loguniform(rng, 2.0, 25.0)  # link-side natural frequency, Hz
        k = inertia * (2 * np.pi * f) ** 2
        zeta = rng.uniform(0.02, 0.2)
        c = 2 * zeta * np.sqrt(k * inertia * rotor / (inertia + rotor))
        return Injected(kind, loc, {"stiffness": k, "damping": c, "rotor": rotor},
                        {"link_hz": f})
    if kind == "torque_offset":
        return Injected(kind, loc, {"offset": float(rng.choice([-1, 1]))
                                    * lim * _loguniform(rng, 0.005, 0.1)})
    if kind == "wind":
        speed = float(rng.uniform(4.0, 16.0))
        return Injected(kind, "world", {"speed": speed},
                        {"heading": float(rng.uniform(0, 2 * np.pi)),
                         "gust": float(rng.uniform(0.1, 0.3)),
                         "gust_tau": float(rng.uniform(1.0, 4.0))})
    if kind == "link_elasticity":
        # the telescope as a flexible beam of the crane's own model, Young's modulus scaled;
        # scored on the cantilever's static tip compliance L^3 / (3 E I) (vertical plane)
        factor = float(np.exp(rng.uniform(-0.7, 0.7)))
        p = robot.params
        compliance = p.link_length**3 / (3 * p.youngs_modulus * factor * p.second_moment_vertical)
        return Injected(kind, "link3", {"tip_compliance": float(compliance)},
                        {"youngs_factor": factor, "segments": 8})
    # out of the vocabulary
    hinge = [n for n, s in zip(names, slides(robot), strict=True) if not s and n not in avoid]
    if kind == "cogging":
        loc = str(rng.choice(hinge))
        lim = float(robot.effort[names.index(loc)])
        return Injected(kind, loc, {"amplitude": lim * _loguniform(rng, 0.01, 0.06),
                                    "cycles": int(rng.integers(6, 37))},
                        {"phase": float(rng.uniform(0, 2 * np.pi))})
    if kind == "periodic_torque":
        return Injected(kind, loc, {"amplitude": lim * _loguniform(rng, 0.01, 0.08),
                                    "frequency": _loguniform(rng, 0.3, 6.0)},
                        {"phase": float(rng.uniform(0, 2 * np.pi))})
    if kind == "counterbalance_spring":
        loc = "q2"  # the loaded luffing joint of both robots
        lim = float(robot.effort[names.index(loc)])
        return Injected(kind, loc, {"swing": lim * _loguniform(rng, 0.03, 0.2)},
                        {"centre_share": float(rng.uniform(-0.3, 0.3))})
    if kind == "coupled_friction":
        lim = float(robot.effort[names.index("q5")])
        return Injected(kind, "q5", {"coulomb": lim * _loguniform(rng, 0.02, 0.2),
                                     "viscous": lim * _loguniform(rng, 0.005, 0.05)},
                        {"pair": ["q5", "q6"], "speed_scale": 0.01})
    raise ValueError(f"unknown effect kind {kind!r}")


def _weighted(rng: np.random.Generator, table: dict[str, float]) -> str:
    keys = list(table)
    p = np.array([table[k] for k in keys])
    return str(rng.choice(keys, p=p / p.sum()))


def draw_case(index: int, seed: int, seconds: float = 20.0) -> Case:
    """The ``index``-th case of benchmark ``seed`` (robot, effects, control, sensing)."""
    rng = np.random.default_rng([seed, index, 4243])
    name = _weighted(rng, ROBOTS)
    robot = nominal(name)
    category = _weighted(rng, CATEGORIES)
    effects: list[Injected] = []
    if category == "oov":
        effects.append(draw_effect(str(rng.choice(OUT_OF_VOCABULARY[name])), robot, rng))
    elif category != "clean":
        kinds = list(rng.choice(VOCABULARY[name], size=2 if category == "pair" else 1,
                                replace=False))
        for kind in kinds:
            effects.append(draw_effect(str(kind), robot, rng,
                                       avoid=tuple(e.location for e in effects)))
    bodies = [f.name for f in robot.chain.frames if f.mass > 0]
    mass_error = {b: float(rng.uniform(-NOMINAL_ERROR, NOMINAL_ERROR)) for b in bodies}
    inertia_error = {b: float(rng.uniform(-NOMINAL_ERROR, NOMINAL_ERROR)) for b in bodies}
    noise = str(rng.choice(NOISE_KINDS))
    white = _loguniform(rng, 5e-6, 1e-4)
    quantum = float(2 * np.pi / 2 ** (rng.integers(14, 17) if noise == "quantised"
                                      else rng.integers(17, 21)))
    qd_source = str(rng.choice(QD_SOURCES))
    links: tuple[str, ...] = ()
    if name == "arm6" and rng.random() < LINK_ENCODER_PROBABILITY:
        links = tuple(str(j) for j in ("q1", "q2", "q3") if rng.random() < 0.7) or ("q2",)
    return Case(
        robot=name, category=category, effects=tuple(effects), mass_error=mass_error,
        inertia_error=inertia_error, rate=float(rng.choice(RATES)),
        controller=str(rng.choice(CONTROLLERS[name])), reference=str(rng.choice(REFERENCES)),
        bandwidth=float(rng.uniform(1.5, 3.0)), noise=noise,
        noise_q=0.0 if noise == "quantised" else white,
        noise_colour=white * rng.uniform(1.0, 4.0) if noise == "coloured" else 0.0,
        noise_tau=float(rng.uniform(0.02, 0.3)), quantum_q=quantum, qd_source=qd_source,
        qd_filter_hz=float(rng.uniform(100.0, 400.0) if qd_source == "tachometer"
                           else rng.uniform(40.0, 150.0)),
        noise_qd=_loguniform(rng, 3e-4, 5e-3),
        ee_noise=_loguniform(rng, 2e-4, 2e-3) if rng.random() < 0.5 else None,
        link_encoders=links, seconds=seconds, seed=int(rng.integers(1 << 30)),
    )
