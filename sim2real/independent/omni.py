"""Independently made runs of the omni robot: another wheel, controller, rate and sensing.

``simgap sim2real independent --robot omni_dual_arm`` diagnoses these. Nothing here comes
from ``simgap.models.effects`` or the diagnosis (nor simgap's rollered plant,
``models/omni_dual_arm/rollers.py``); only the robot itself (its nominal ``MjSpec``: trunk,
wheel frames, arms, motors) is shared. What differs from simgap's own wheel-slip plant and
recorder:

* the wheels: 12 capsule rollers each (simgap's: 8 ellipsoids), so the trunk rides on a
  polygon and bumps by about 1.5 mm at each hand-over; pyramidal friction cones and a
  different contact (``solref`` 2 ms at a 0.5 ms step); tread friction 0.9; grip lost at
  a wheel scales its rollers' friction by ``1 - loss``;
* the physics rate 2 kHz (simgap's 500 Hz) and file rates 250, 500 or 1000 Hz;
* the controller: a PI loop on each wheel's rate about ``A V_ref`` of smooth via-point base
  moves or a multi-sine (no model feedforward), the arms on PD plus the plant's own gravity
  (``qfrc_bias`` at rest);
* the sensing: quantised wheel and arm encoders, rates from filtered differences, the base
  pose from a motion-capture system with noise, every mass and inertia of the plant off by
  up to 4 %;
* a clean run is the nominal model (rolling without slip by construction) under the same
  controller and sensing.

Detectability is judged from the plant's true states (:func:`detectable`): the hidden
effect's wheels must slip (true RMS slip speed) beyond what the same run on the plant
without it shows, by more than the measured residual's noise would hide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from simgap.models import load_robot
from simgap.models.omni_dual_arm.robot import ARM_JOINTS, OmniDualArmRobot
from simgap.sim2real.dataset import Dataset

PHYSICS_RATE = 2000.0
RATES = (250.0, 500.0, 1000.0)
KINDS = {"clean": 0.25, "as_built": 0.15, "one_wheel": 0.4, "all_wheels": 0.2}
LOSS = (0.4, 0.92)
ROLLERS = 12
ROLLER_RADIUS = 0.3  # of the wheel radius
TREAD = 0.9
SOLREF = (0.002, 1.0)
NOMINAL_ERROR = 0.04
ENCODER_COUNTS = 2**14
MOCAP_NOISE = (3e-4, 1e-3)  # m, rad
#: Detectable: the effect's wheels' true slip speed (RMS, m/s) exceeds that of the same run
#: without it by this factor and by this many times the measured residual's noise floor.
DETECT_RATIO = 1.5
DETECT_FLOOR = 1.0
WHEELS = ("wheel1", "wheel2", "wheel3")


@dataclass(frozen=True)
class OmniCase:
    """One omni run: its hidden effect (``loss`` of grip at ``wheels``), controller, sensing."""

    index: int
    seed: int
    seconds: float
    kind: str
    wheels: tuple[str, ...]
    loss: float
    rate: float
    reference: str
    mass_error: tuple[float, ...] = field(default=())

    @property
    def truth(self) -> tuple[str, str, float | None]:
        """The right answer: ``(effect, location, slip)``."""
        if self.kind == "clean":
            return "none", "-", None
        return "wheel_slip", "all" if len(self.wheels) == 3 else self.wheels[0], self.loss

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready copy."""
        return {"index": self.index, "seed": self.seed, "kind": self.kind,
                "wheels": list(self.wheels), "loss": self.loss, "rate": self.rate,
                "reference": self.reference}


def draw_omni_case(index: int, seed: int, seconds: float = 20.0) -> OmniCase:
    """Case ``index`` of ``seed`` (everything drawn from the two alone)."""
    rng = np.random.default_rng([seed, index, 2002])
    kind = str(rng.choice(list(KINDS), p=list(KINDS.values())))
    wheels: tuple[str, ...] = WHEELS
    loss = 0.0
    if kind == "one_wheel":
        wheels = (str(rng.choice(WHEELS)),)
    if kind in ("one_wheel", "all_wheels"):
        loss = round(float(rng.uniform(*LOSS)), 3)
    nb = len(load_robot("omni_dual_arm").spec().compile().body_mass)
    return OmniCase(index, seed, seconds, kind, wheels, loss, float(rng.choice(RATES)),
                    str(rng.choice(("viapoints", "multisine"))),
                    tuple(rng.uniform(-NOMINAL_ERROR, NOMINAL_ERROR, nb).round(4)))


# ---- the plant ----------------------------------------------------------------------------
def _capsule_wheel(spec: mujoco.MjSpec, wheel: str, radius: float, grip: float,
                   mass: float) -> None:
    """Hinge ``wheel`` to the trunk and give it 12 free capsule rollers on its rim."""
    body = spec.body(wheel)
    body.add_joint(name=wheel, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    r = ROLLER_RADIUS * radius
    centre = radius - r
    half = centre * math.tan(math.pi / ROLLERS)
    for k in range(ROLLERS):
        phi = 2 * math.pi * k / ROLLERS
        c, s = math.cos(phi), math.sin(phi)
        # roller axis tangent to the rim at angle phi (the wheel's x-y plane)
        roller = body.add_body(name=f"{wheel}_cap{k}", pos=[centre * c, centre * s, 0])
        roller.add_joint(name=f"{wheel}_cap{k}", type=mujoco.mjtJoint.mjJNT_HINGE,
                         axis=[-s, c, 0], damping=2e-5)
        roller.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[r, half, 0],
                        fromto=[s * half, -c * half, 0, -s * half, c * half, 0],
                        mass=0.5 * mass / ROLLERS, contype=4, conaffinity=0,
                        friction=[grip, 0.005, 1e-4], condim=3, solref=list(SOLREF))
    motor = spec.actuator(wheel)
    motor.trntype = mujoco.mjtTrn.mjTRN_JOINT
    motor.target = wheel
    motor.gear = [1, 0, 0, 0, 0, 0]


def build_plant(robot: OmniDualArmRobot, case: OmniCase) -> mujoco.MjModel:
    """The case's plant: the nominal model (clean) or on capsule-rollered wheels."""
    spec = robot.spec()
    spec.option.timestep = 1.0 / PHYSICS_RATE
    for i, body in enumerate(spec.bodies):
        if i < len(case.mass_error) and body.mass > 0:
            body.mass *= 1 + case.mass_error[i]
            body.inertia = [v * (1 + case.mass_error[i]) for v in body.inertia]
    if case.kind != "clean":
        for name in ("base_x", "base_y", "base_yaw"):
            spec.delete(spec.joint(name))
        spec.body("trunk").add_freejoint(name="base")
        p = robot.params
        for w in WHEELS:
            grip = TREAD * (1 - case.loss) if w in case.wheels and case.loss > 0 else TREAD
            _capsule_wheel(spec, w, p.wheel_radius, grip, p.wheel_mass)
            spec.body(w).mass = 0.5 * p.wheel_mass
        spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
        floor = spec.geom("floor")
        floor.contype, floor.conaffinity, floor.friction = 0, 4, [0.0, 0.0, 0.0]
    return spec.compile()


# ---- control and sensing ------------------------------------------------------------------
class BaseReference:
    """A body-twist reference: smooth via-point moves or a multi-sine, from rest."""

    def __init__(self, kind: str, seconds: float, rng: np.random.Generator) -> None:
        self.kind = kind
        if kind == "viapoints":
            n = max(2, int(seconds / 2.5))
            self.knots = np.linspace(0.0, seconds, n + 1)
            self.vel = np.r_["0,2", np.zeros(3), rng.uniform(-1, 1, (n - 1, 3)) * [0.5, 0.5, 1.0],
                             np.zeros(3)]
        else:
            self.w = 2 * np.pi * rng.uniform(0.1, 1.0, (3, 4))
            self.phase = rng.uniform(0, 2 * np.pi, (3, 4))
            self.amp = np.array([0.12, 0.12, 0.3])[:, None]

    def __call__(self, t: float) -> np.ndarray:
        """``V_ref(t)`` in the trunk frame (m/s, rad/s)."""
        if self.kind == "viapoints":  # smoothstep between knot velocities
            k = int(np.clip(np.searchsorted(self.knots, t) - 1, 0, len(self.knots) - 2))
            x = (t - self.knots[k]) / (self.knots[k + 1] - self.knots[k])
            s = x * x * (3 - 2 * x)
            return (1 - s) * self.vel[k] + s * self.vel[k + 1]
        ramp = min(t, 1.0)
        return ramp * (self.amp * np.sin(self.w * t + self.phase)).sum(axis=1)


def _stepped(model: mujoco.MjModel, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    ids = [model.joint(n).id for n in names]
    return model.jnt_qposadr[ids], model.jnt_dofadr[ids]


def generate_omni(case: OmniCase) -> tuple[Dataset, np.ndarray]:
    """Run the case; the dataset and the true slip speed per wheel and sample (T, 3), m/s."""
    robot = load_robot("omni_dual_arm")
    m = build_plant(robot, case)
    d = mujoco.MjData(m)
    rng = np.random.default_rng([case.seed, case.index, 7])
    ref = BaseReference(case.reference, case.seconds, rng)
    arm_q, arm_v = _stepped(m, ARM_JOINTS)
    free = case.kind != "clean"
    from simgap.envs.omni_dual_arm_carry_v0 import HOME

    home = np.asarray(HOME, float)
    a_mat, radius = robot.geometry.a_mat, robot.params.wheel_radius
    if free:
        j = m.joint("base")
        bq, bv = int(j.qposadr[0]), int(j.dofadr[0])
        wq, wv = _stepped(m, WHEELS)
        d.qpos[bq:bq + 7] = (0, 0, radius + 1e-3, 1, 0, 0, 0)
    else:
        pq, pv = _stepped(m, ("base_x", "base_y", "base_yaw"))
    d.qpos[arm_q] = home
    n_sub = int(round(PHYSICS_RATE / case.rate))
    dt = 1.0 / case.rate
    n_t = int(round(case.seconds * case.rate))
    # wheels: PI on the rate, its gain under J_w / dt (a free-spinning wheel stays stable),
    # plus a feedforward from a rough inertia (a third of the robot's mass at the rim)
    kp = min(0.5 * robot.params.wheel_spin_inertia / dt, 1.5)
    ti, j_guess = 0.5, 115.0 * radius**2 / 3
    # arms: PD at 2 Hz on the plant's own joint inertias at home, plus its gravity
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_forward(m, d)
    mujoco.mj_fullM(m, d, full)
    inertia = np.diag(full)[arm_v]
    wn = 2 * np.pi * 2.0
    arm_kp, arm_kd = inertia * wn**2, inertia * 2 * 0.8 * wn
    integ = np.zeros(3)
    theta_nom = np.zeros(3)
    qs, qds, us, bases, slip = (np.zeros((n_t, 17)), np.zeros((n_t, 17)), np.zeros((n_t, 17)),
                                np.zeros((n_t, 3)), np.zeros((n_t, 3)))
    q_prev = None
    quant = 2 * np.pi / ENCODER_COUNTS
    effort = np.asarray(robot.effort)
    for _ in range(int(0.3 * PHYSICS_RATE)):  # settle on the rollers, arms held
        d.ctrl[:] = np.r_[np.zeros(3), arm_kp * (home - d.qpos[arm_q]) - arm_kd * d.qvel[arm_v]
                          + d.qfrc_bias[arm_v]]
        mujoco.mj_step(m, d)
    for k in range(n_t):
        mujoco.mj_forward(m, d)
        if free:
            x, y = d.qpos[bq], d.qpos[bq + 1]
            w, qx, qy, qz = d.qpos[bq + 3:bq + 7]
            yaw = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            c, s = math.cos(yaw), math.sin(yaw)
            v = d.qvel[bv:bv + 6]
            v_c = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[5]])
            theta, rate = d.qpos[wq].copy(), d.qvel[wv].copy()
        else:
            x, y, yaw = d.qpos[pq]
            c, s = math.cos(yaw), math.sin(yaw)
            v = d.qvel[pv]
            v_c = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])
            rate = a_mat @ v_c
            theta = theta_nom.copy()
        slip[k] = radius * (rate - a_mat @ v_c)
        q_true = np.r_[theta, d.qpos[arm_q]]
        q = np.round(q_true / quant) * quant  # quantised encoders
        qd = np.zeros(17) if q_prev is None else (q - q_prev) / dt
        if k > 0:
            qd = 0.5 * qd + 0.5 * qds[k - 1]  # a first-order filtered difference
        q_prev = q
        pose = np.array([x, y, yaw]) + rng.normal(0, 1, 3) * np.r_[MOCAP_NOISE[0],
                                                                  MOCAP_NOISE[0], MOCAP_NOISE[1]]
        target = a_mat @ ref(k * dt)
        err = target - qd[:3]
        integ = np.clip(integ + err * dt, -10.0, 10.0)
        ff = j_guess * (a_mat @ ref((k + 1) * dt) - target) / dt
        grav = d.qfrc_bias[arm_v]
        u = np.r_[ff + kp * (err + integ / ti), arm_kp * (home - q[3:]) - arm_kd * qd[3:] + grav]
        u = np.clip(u, -effort, effort)
        qs[k], qds[k], us[k], bases[k] = q, qd, u, pose
        d.ctrl[:] = u
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
            if not free:
                yaw1 = d.qpos[pq][2]
                c1, s1 = math.cos(yaw1), math.sin(yaw1)
                v1 = d.qvel[pv]
                theta_nom += a_mat @ np.array([c1 * v1[0] + s1 * v1[1],
                                               -s1 * v1[0] + c1 * v1[1], v1[2]]) / PHYSICS_RATE
    bases[:, 2] = np.unwrap(bases[:, 2])
    meta = {"source": "simgap.sim2real.independent.omni", "case": case.as_dict(),
            "robot_params": {}}
    return Dataset("omni_dual_arm", np.arange(n_t) * dt, qs, qds, us, meta=meta,
                   base=bases), slip


def detectable(case: OmniCase, slip: np.ndarray, floor: float) -> bool | None:
    """Whether the hidden effect shows in the plant's true slip speed at its wheels.

    Against the same run without it: the as-built plant for a lost grip, the nominal model
    (no slip) for the as-built wheels. ``floor``: the noise the sensing leaves on the
    measured residual, m/s (:func:`noise_floor`, from the true slip; not the diagnosis'
    estimate).
    """
    if case.kind == "clean":
        return None
    cols = [WHEELS.index(w) for w in case.wheels]
    with_rms = float(np.sqrt(np.mean(slip[:, cols] ** 2)))
    if case.kind == "as_built":
        base = 0.0
    else:
        ref = OmniCase(case.index, case.seed, case.seconds, "as_built", WHEELS, 0.0, case.rate,
                       case.reference, case.mass_error)
        base = float(np.sqrt(np.mean(generate_omni(ref)[1][:, cols] ** 2)))
    return bool(with_rms >= DETECT_RATIO * base and with_rms - base > DETECT_FLOOR * floor)


# ---- the benchmark ------------------------------------------------------------------------
def noise_floor(ds: Dataset, slip: np.ndarray, cutoff: float = 15.0) -> float:
    """RMS (m/s) of what the sensing adds to the no-slip residual, from the true slip.

    The measured residual ``a (theta_dot - A V_c)`` (rates low-passed, the pose low-passed
    and differenced) minus the true one, over all wheels.
    """
    import scipy.signal

    robot = load_robot("omni_dual_arm")
    b, a = scipy.signal.butter(2, cutoff * 2 * ds.dt)
    base = scipy.signal.filtfilt(b, a, ds.base, axis=0)
    rate = scipy.signal.filtfilt(b, a, ds.qd[:, :3], axis=0)
    vel = np.vstack([np.zeros((1, 3)), np.diff(base, axis=0) / ds.dt])
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    v_c = np.c_[c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1], vel[:, 2]]
    meas = robot.params.wheel_radius * (rate - v_c @ robot.geometry.a_mat.T)
    true = scipy.signal.filtfilt(b, a, slip, axis=0)
    edge = int(0.5 / ds.dt)
    return float(np.sqrt(np.mean((meas - true)[edge:-edge] ** 2)))


def run_omni_case(index: int, seed: int, seconds: float) -> dict[str, Any]:
    """Generate, diagnose and score one omni case; its CSV row."""
    import time

    from simgap.sim2real.diagnose import diagnose

    case = draw_omni_case(index, seed, seconds)
    ds, slip = generate_omni(case)
    seen = detectable(case, slip, noise_floor(ds, slip))
    t0 = time.process_time()
    out = diagnose(ds)
    cpu = time.process_time() - t0
    effect, location, loss = case.truth
    found_slip = out["parameters"].get("slip")
    rel = ok = None
    flagged = not out.get("identifiable", {}).get("slip", True)
    if (effect == "wheel_slip" and out["effect"] == effect and loss and found_slip is not None
            and not flagged):
        rel = abs(found_slip - loss) / loss
        ok = bool(rel <= 0.2)
    return {"case": index, "seed": seed, "seconds": seconds, "kind": case.kind,
            "rate": case.rate, "reference": case.reference, "true_effect": effect,
            "true_location": location, "true_slip": loss if effect != "none" else None,
            "found_effect": out["effect"], "found_location": out["location"],
            "found_slip": found_slip, "effect_ok": out["effect"] == effect,
            "location_ok": (out["effect"], out["location"]) == (effect, location),
            "param_rel_error": rel, "param_ok": ok, "param_flagged": flagged,
            "detectable": seen,
            "gap_before": out["gap_before"], "gap_after": out["gap_after"],
            "shrink": out["shrink"], "cpu_s": cpu}


def summarise_omni(rows: list[dict[str, Any]]) -> str:
    """Markdown: per kind, named / located / slip within 20 %, shrink, CPU."""
    from simgap.sim2real.tables import frac

    effect = [r for r in rows if r["true_effect"] != "none"]
    seen = [r for r in effect if r["detectable"]]
    clean = [r for r in rows if r["true_effect"] == "none"]
    lost = [r for r in seen if r["kind"] in ("one_wheel", "all_wheels")]
    shr = [r["shrink"] for r in seen if r["effect_ok"]]
    def opt(v: Any) -> str:
        return "" if v is None else f"{v:g}"

    lines = "\n".join(
        f"| {r['case']} | {r['kind']} | {r['rate']:g} | {r['reference']} | "
        f"{r['true_location']} {opt(r['true_slip'])} | "
        f"{r['found_effect']}:{r['found_location']} {opt(r['found_slip'])} | "
        f"{r['detectable']} | {r['shrink']:.0%} |" for r in rows)
    cpu = [r["cpu_s"] for r in rows]
    return f"""## sim2real independent, omni robot: {len(rows)} cases

- wheel slip named on detectable cases: {frac(seen, 'effect_ok')}; located
  {frac(seen, 'location_ok')}
- grip lost (one wheel or all), detectable: slip within 20 % {frac(lost, 'param_ok')} of
  those the diagnosis calls identified; flagged (at the grid's edge):
  {sum(bool(r.get('param_flagged')) for r in lost)} of {len(lost)}
- all wheel-slip cases, detectable or not: named {frac(effect, 'effect_ok')}
- `none` on clean runs (the nominal model, its masses off by up to 4 %): {frac(clean, 'effect_ok')}
- median held-out shrink, named detectable cases: {np.median(shr) if shr else float('nan'):.1%}
- CPU per diagnosis: median {np.median(cpu):.1f} s, max {max(cpu):.1f} s

| case | kind | rate (Hz) | reference | truth | found | detectable | shrink |
| --- | --- | --- | --- | --- | --- | --- | --- |
{lines}
"""


def run_omni_independent(cases: int, seed: int, out: Any, seconds: float = 20.0,
                         workers: int = 1, backend: str | None = None,
                         address: str | None = None) -> str:
    """Run ``cases`` omni cases into ``out/omni.csv`` and ``omni.md`` (resumable)."""
    from functools import partial
    from pathlib import Path

    from simgap.sim2real.dataset import write_text_atomic
    from simgap.sim2real.tables import read_rows, run_cases, write_rows

    out = Path(out)

    def write(rows: list[dict[str, Any]]) -> str:
        write_rows(out / "omni.csv", rows)
        summary = summarise_omni(rows)
        cmd = (f"simgap sim2real independent --robot omni_dual_arm --cases {cases} "
               f"--seed {seed} --seconds {seconds:g}")
        write_text_atomic(out / "omni.md", f"Command: `{cmd}`\n\n{summary}")
        return summary

    rows = read_rows(out / "omni.csv", seed=seed, seconds=seconds)
    return run_cases(rows, cases, partial(run_omni_case, seed=seed, seconds=seconds), write,
                     workers, "sim2real independent omni", backend, address)
