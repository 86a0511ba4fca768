"""The omni robot's diagnosis: is the gap wheel slip, at which wheel, and how much.

Seed 002's model assumes the wheels roll without slip, ``theta_dot = A V_c``. A real omni
wheel rolls on rollers in friction contact; where its tread has lost grip it slips once the
traction it is asked for exceeds what friction gives. The candidates are the ``wheel_slip``
plants (:class:`~simgap.models.effects.WheelSlip`): the rollered wheels as built (slip 0,
no parameter), and ``slip`` of the tread's grip lost at one wheel or at all three. The
stages are the arm pipeline's (:mod:`.diagnose`) for this one effect family:

1. :func:`prepare_wheels` (``Dataset -> WheelRun``): low-passed signals, the block split of
   :func:`~.signals.split` (train / validation / train / test), replay windows per role,
   the measured base twist, the measured no-slip residual and its noise floor.
2. :func:`no_slip_residual`: where the gap is: ``a (theta_dot - A V_c)`` per wheel against
   its noise floor (:func:`slip_noise_floor`).
3. :func:`fit_location`: per location, the grid slip (``cfg.wheel_slip_grid``) that fits the
   training windows best, refined between its grid neighbours, with a 95 % interval
   (:func:`refine`).
4. :func:`select_wheels`: the candidates tested against the nominal model on the
   validation windows; a fitted slip must also beat the as-built wheels.
5. :func:`diagnose_wheels`: the CONTRACTS section 6 object, gaps on the test windows.

The replay asks what odometry asks: given how the wheels turned and what the motors gave,
where did the base go? Per window of ``cfg.wheel_horizon_s``, each model starts from the
measured state (its unmeasured trunk tilt settled under the first command) and is driven
by the recorded commands. The nominal model's wheels turn as ``A V_c``; a rollered plant's
follow their measured rates through a weak servo on top of the recorded torques
(:func:`_servo_plant`: a spinning wheel is a free inertia of a few g m^2, which recorded
torques alone would let run away), and its grip decides how far the base is carried.
Errors in metres: the base position (x, y) and its heading times the wheel distance
``d``, against the low-passed measured base.

A model's cost on windows is ``sum_w log MSE_w`` (:func:`window_cost`): minus twice the
profile log-likelihood of Gaussian errors with a scale per window, so a window where every
model is far off weighs no more than a quiet one. The tests are one-sided Student's t over
windows of the per-window log ratio of squared errors (each window one independent
observation), at ``cfg.alpha`` over the number of candidates (Bonferroni). A run needs its
measured base pose (``base``). The arms are not diagnosed here: an omni run's arm effects
are roadmap work.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import scipy.optimize
import scipy.stats

from simgap.models.effects import Plant
from simgap.models.effects.wheel_slip import WHEELS, WheelSlip
from simgap.models.omni_dual_arm.robot import OmniDualArmRobot
from simgap.sim2real.config import DiagnosisConfig
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.dynamics import lowpass
from simgap.sim2real.numbers import plain, round_to_interval
from simgap.sim2real.omni_runs import OmniSensors, place, rest_height
from simgap.sim2real.rollout import batched_rollout, cached_plant, substeps, window_starts
from simgap.sim2real.scoring import t_test
from simgap.sim2real.signals import split, usable_velocity

LOCATIONS = (*WHEELS, "all")
GAP_METRIC = (
    "geometric mean over the test windows of each window's RMS open-loop prediction error "
    "(m) of the platform, started from the low-passed measured state and driven by the "
    "recorded commands for {h:g} s: {cols}; test data: every fourth block of {b:g} s of the "
    "run, which no choice of the diagnosis saw"
)


@dataclass
class WheelRun:
    """A run of the omni robot prepared for the wheel diagnosis.

    Attributes:
        qf, qdf: low-passed ``q``/``qd`` (T, 17), wheels first.
        base: low-passed base pose (T, 3).
        twist_world: the base's world twist ``(x_dot, y_dot, yaw_rate)`` per row (T, 3).
        train, val, test: window start rows per role.
        horizon: samples per window.
        slip: the measured no-slip residual (T, 3), m/s.
        floor: its noise floor's mean square per wheel (3,), (m/s)^2.
        null: the nominal model's replays of the validation and test windows.
        qd_note: why ``dataset.qd`` is differences of ``q`` (a lagging ``qd``), or ``None``.

    """

    dataset: Dataset
    robot: OmniDualArmRobot
    cfg: DiagnosisConfig
    qf: np.ndarray
    qdf: np.ndarray
    base: np.ndarray
    twist_world: np.ndarray
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray
    horizon: int
    block: float
    edge: int
    slip: np.ndarray
    floor: np.ndarray
    null: dict[str, np.ndarray] = field(default_factory=dict)
    qd_note: str | None = None

    columns = ("base_x", "base_y", "d*yaw")

    def measured_slip(self, starts: np.ndarray) -> np.ndarray:
        """Mean square of the measured no-slip residual per window and wheel (W, 3)."""
        rows = starts[:, None] + np.arange(self.horizon)[None, :]
        return np.mean(self.slip[rows] ** 2, axis=1)


def body_twist(base: np.ndarray, twist_world: np.ndarray) -> np.ndarray:
    """``V_c`` (..., 3) from the world twist and the heading (last axis: x, y, yaw)."""
    c, s = np.cos(base[..., 2]), np.sin(base[..., 2])
    vx, vy = twist_world[..., 0], twist_world[..., 1]
    return np.stack([c * vx + s * vy, -s * vx + c * vy, twist_world[..., 2]], axis=-1)


def backward_rate(x: np.ndarray, dt: float) -> np.ndarray:
    """``(x_k - x_(k-1)) / dt`` along axis 0 (the first row repeats the second's).

    The rate a semi-implicit integrator, or an encoder sampled at the end of each step,
    pairs with the position it reached: a central difference would lead it by half a
    sample, ``dt / 2`` times the acceleration.
    """
    out = np.empty_like(x)
    out[1:] = np.diff(x, axis=0) / dt
    out[0] = out[1]
    return out


def slip_rates(robot: OmniDualArmRobot, qd: np.ndarray, base: np.ndarray, dt: float,
               cutoff: float) -> np.ndarray:
    """The no-slip residual ``a (theta_dot - A V_c)`` (T, 3), m/s, low-passed at ``cutoff``.

    ``qd``: wheel rates (T, 3); ``base``: the pose (T, 3), differentiated after the low-pass
    (:func:`backward_rate`).
    """
    bf = lowpass(base, dt, cutoff)
    v_c = body_twist(bf, backward_rate(bf, dt))
    return robot.params.wheel_radius * (lowpass(qd, dt, cutoff) - v_c @ robot.geometry.a_mat.T)


def _white(x: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    """Per column, the standard deviation of white noise with ``x``'s part above ``2 cutoff``.

    A median absolute deviation: robust to bursts.
    """
    hp = x - lowpass(x, dt, 2 * cutoff)
    sigma = 1.4826 * np.median(np.abs(hp - np.median(hp, axis=0)), axis=0)
    kept = min(1.0, 4 * cutoff * dt)
    return sigma / np.sqrt(max(1.0 - kept, 1e-3))


def slip_noise_floor(ds: Dataset, robot: OmniDualArmRobot, cfg: DiagnosisConfig,
                     edge: int, draws: int = 4) -> np.ndarray:
    """Mean square (3,) that :func:`slip_rates` makes of the run's sensor noise alone.

    The noise of the wheel rates and of the base pose is taken as white at the levels of
    their high-frequency parts (:func:`_white`); the same pipeline (low-pass,
    differentiation, rotation, ``A``) is run on ``draws`` seeded draws of it: the floor of
    a residual that differentiates a pose is blue, not white.
    """
    assert ds.base is not None
    s_qd = _white(ds.qd[:, :3], ds.dt, cfg.cutoff_hz)
    s_b = _white(ds.base, ds.dt, cfg.cutoff_hz)
    rng = np.random.default_rng(0)
    clean = slip_rates(robot, np.zeros((ds.n_samples, 3)), ds.base, ds.dt, cfg.cutoff_hz)
    out = np.zeros(3)
    for _ in range(draws):
        nq = rng.normal(0.0, 1.0, (ds.n_samples, 3)) * s_qd
        nb = ds.base + rng.normal(0.0, 1.0, (ds.n_samples, 3)) * s_b
        noise = slip_rates(robot, nq, nb, ds.dt, cfg.cutoff_hz) - clean
        out += np.mean(noise[edge:-edge] ** 2, axis=0) / draws
    return out


# ---- 1. the run ----------------------------------------------------------------------------
def prepare_wheels(ds: Dataset, robot: OmniDualArmRobot,
                   cfg: DiagnosisConfig | None = None) -> WheelRun:
    """Stage 1: filtering, the split, the windows, the base twist, the no-slip residual.

    Raises:
        ValueError: for a joint mismatch or a run too short for two windows per role.

    """
    cfg = cfg or DiagnosisConfig()
    dt, n_t = ds.dt, ds.n_samples
    n = len(robot.joint_names)
    if ds.q.shape[1] != n:
        raise ValueError(f"dataset: {ds.robot!r} runs have {n} joints "
                         f"({', '.join(robot.joint_names)}), got {ds.q.shape[1]} columns")
    if n_t * dt < cfg.min_seconds:
        raise ValueError(f"the run is {n_t * dt:.2f} s long; the diagnosis needs at least "
                         f"{cfg.min_seconds:g} s")
    if ds.base is None:
        raise ValueError(f"dataset: diagnosing an {ds.robot!r} run needs its measured base pose "
                         "('base', (T, 3): x, y, yaw; CONTRACTS section 4): wheel slip is the "
                         "difference between how the wheels turn and how the base moves")
    ds, qd_note = usable_velocity(ds, cfg, min(cfg.cutoff_hz, 0.2 / dt))
    qf, qdf = lowpass(ds.q, dt, cfg.cutoff_hz), lowpass(ds.qd, dt, cfg.cutoff_hz)
    base = lowpass(ds.base, dt, cfg.cutoff_hz)
    twist = backward_rate(base, dt)
    role, block = split(n_t, dt, cfg)
    horizon = max(2, int(round(cfg.wheel_horizon_s / dt)))
    edge = int(np.ceil(cfg.edge_periods / (cfg.cutoff_hz * dt)))
    inside = np.zeros(n_t, bool)
    inside[edge:n_t - edge] = True
    starts = [window_starts(None, inside & (role == r), horizon)  # type: ignore[arg-type]
              for r in (0, 1, 2)]
    if min(len(s) for s in starts) < 2:
        raise ValueError(f"the run ({n_t * dt:.1f} s) is too short for the wheel diagnosis's "
                         f"{cfg.wheel_horizon_s:g} s windows: fewer than two per role")
    run = WheelRun(ds, robot, cfg, qf, qdf, base, twist, *starts, horizon, block, edge,
                   slip_rates(robot, ds.qd[:, :3], ds.base, dt, cfg.cutoff_hz),
                   slip_noise_floor(ds, robot, cfg, edge), qd_note=qd_note)
    run.null = {role: replay(run, (), getattr(run, role)) for role in ("val", "test")}
    return run


# ---- the replays ---------------------------------------------------------------------------
def replay(run: WheelRun, effects: tuple[WheelSlip, ...], starts: np.ndarray) -> np.ndarray:
    """Base pose errors ``(W, horizon, 3)`` (m) of the plant with ``effects``: :attr:`columns`.

    From the measured state at each window's start, driven by the recorded commands. The
    nominal model's wheels turn as ``A V_c`` (it has no other state for them); a rollered
    plant's start at their measured rates and follow them through a weak rate servo on top
    of the recorded torques (:func:`_servo_plant`).
    """
    plant = _servo_plant(run, effects) if effects else cached_plant(run.robot, (),
                                                                     run.dataset.dt)
    n_sub = substeps(plant.model, run.dataset.dt)
    sensors = OmniSensors(run.robot, plant)
    run_windows = _rollered if sensors.free else _nominal
    pose = run_windows(run, plant, sensors, starts, n_sub)
    rows = starts[:, None] + np.arange(1, run.horizon + 1)[None, :]
    err = pose - run.base[rows]
    err[..., 2] = run.robot.params.wheel_distance * np.angle(
        np.exp(1j * (pose[..., 2] - run.base[rows, 2])))
    err[~np.isfinite(err)] = run.cfg.diverged
    return np.clip(err, -run.cfg.diverged, run.cfg.diverged)


def _nominal(run: WheelRun, plant: Plant, sensors: OmniSensors, starts: np.ndarray,
             n_sub: int) -> np.ndarray:
    """The nominal model's base poses, stepped one by one (its spin coupling acts every step)."""
    h, u = run.horizon, run.dataset.u
    pose = np.zeros((len(starts), h, 3))
    for w, s in enumerate(starts):
        mujoco.mj_resetData(plant.model, plant.data)
        place(plant, sensors, run.base[s], run.twist_world[s], run.qf[s], run.qdf[s])
        for k in range(h):
            plant.step(u[s + k], n_sub)
            pose[w, k] = sensors.pose()
    return pose


#: Servo-driven rollered plants of the last few hypotheses.
_SERVO: dict[tuple[int, tuple[WheelSlip, ...], float, float], tuple[OmniDualArmRobot, Plant]] = {}


def _servo_plant(run: WheelRun, effects: tuple[WheelSlip, ...]) -> Plant:
    """The rollered plant whose wheel motors add ``kv (measured rate - rate)`` to the torque.

    ``kv = cfg.wheel_servo_gain``: stiff for a wheel that spins free (its own few g m^2:
    a time constant of milliseconds), negligible for one that grips (the robot's inertia
    behind it: about a second). So a slipping wheel follows its measured rate, as the
    robot's own wheel controller made it, instead of running away under recorded torques
    that fed back on it; the plant's grip then decides how far the base is carried. Cached.
    """
    robot, dt, kv = run.robot, run.dataset.dt, run.cfg.wheel_servo_gain
    key = (id(robot), effects, float(dt), float(kv))
    hit = _SERVO.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1]
    plant = Plant(robot, effects)
    m = plant.model
    m.actuator_ctrllimited[:] = 0  # the recorded torques are what the motors gave
    for i in range(3):
        m.actuator_gainprm[i, 0] = kv
        m.actuator_biastype[i] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_biasprm[i, :3] = (0.0, 0.0, -kv)
    if len(_SERVO) >= 8:
        _SERVO.pop(next(iter(_SERVO)))
    _SERVO[key] = (robot, plant)
    return plant


def _rest(plant: Plant) -> float:
    """A rollered plant's resting trunk height, cached on the plant."""
    cached = getattr(plant, "_rest_height", None)
    if cached is None:
        cached = plant._rest_height = rest_height(plant)  # type: ignore[attr-defined]
    return cached


def _rollered(run: WheelRun, plant: Plant, sensors: OmniSensors, starts: np.ndarray,
              n_sub: int) -> np.ndarray:
    """Every window of a servo-driven rollered plant in one batched rollout: base poses.

    Each start lets the unmeasured trunk tilt settle under the first command
    (:func:`~.omni_runs.settle_tilt`, ``cfg.wheel_settle_steps``).
    """
    m, d = plant.model, plant.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.zeros((len(starts), mujoco.mj_stateSize(m, spec)))
    rows = starts[:, None] + np.arange(run.horizon)[None, :]
    u = run.dataset.u[rows]  # the servo's command: measured rate + torque / kv
    ctrl = np.concatenate([run.qdf[rows + 1, :3] + u[..., :3] / run.cfg.wheel_servo_gain,
                           u[..., 3:]], axis=-1)
    for w, s in enumerate(starts):
        mujoco.mj_resetData(m, d)
        place(plant, sensors, run.base[s], run.twist_world[s], run.qf[s], run.qdf[s],
              _rest(plant), ctrl[w, 0], run.cfg.wheel_settle_steps)
        mujoco.mj_getState(m, d, x0[w], spec)
    qpos, _ = batched_rollout(plant, x0, ctrl, n_sub)
    b = sensors.base_q
    quat = qpos[..., b + 3:b + 7]
    yaw = np.arctan2(2 * (quat[..., 0] * quat[..., 3] + quat[..., 1] * quat[..., 2]),
                     1 - 2 * (quat[..., 2] ** 2 + quat[..., 3] ** 2))
    return np.concatenate([qpos[..., b:b + 2], yaw[..., None]], axis=-1)


def window_cost(err: np.ndarray) -> float:
    """``sum_w log MSE_w`` over windows (axis 0; module docstring)."""
    return float(np.sum(np.log(np.maximum(np.mean(err**2, axis=(1, 2)), 1e-300))))


def replay_test(err: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    """The RMS gain over ``ref``, and the one-sided t and p of ``err`` beating it.

    The statistic is each window's log ratio of squared errors (reference over model).
    """
    se, sr = np.sum(err**2, axis=(1, 2)), np.sum(ref**2, axis=(1, 2))
    t, p = t_test(np.log(np.maximum(sr, 1e-300) / np.maximum(se, 1e-300)))
    gain = 1.0 - float(np.sqrt(se.sum() / sr.sum())) if sr.sum() > 0 else 0.0
    return gain, t, p


def geometric_gap(err: np.ndarray) -> float:
    """The gap metric: geometric mean over windows (axis 0) of each window's RMS error."""
    return float(np.exp(np.mean(0.5 * np.log(np.maximum(np.mean(err**2, axis=(1, 2)),
                                                        1e-300)))))


# ---- 2. where ------------------------------------------------------------------------------
def no_slip_residual(run: WheelRun) -> dict[str, Any]:
    """Stage 2: the measured ``a (theta_dot - A V_c)`` per wheel on the validation windows.

    Per wheel: its RMS (m/s), the noise floor's, and the
    one-sided t / p of the per-window log ratio of its mean square to the floor's (a
    residual of noise alone has a non-positive mean log ratio, by Jensen's inequality: the
    test is conservative); significant at ``cfg.alpha / 3``.
    """
    ms = run.measured_slip(run.val)
    out: dict[str, Any] = {}
    for i, w in enumerate(WHEELS):
        t, p = t_test(np.log(np.maximum(ms[:, i], 1e-300) / max(run.floor[i], 1e-300)))
        out[w] = {"rms": float(np.sqrt(ms[:, i].mean())),
                  "noise_floor": float(np.sqrt(run.floor[i])), "t": t, "p": p,
                  "significant": bool(p < run.cfg.alpha / len(WHEELS))}
    return out


# ---- 3. fit --------------------------------------------------------------------------------
@dataclass
class WheelFit:
    """One location's fit: its slip, 95 % interval and the training cost profile."""

    location: str
    slip: float
    interval: tuple[float, float]
    profile: list[tuple[float, float]]

    @property
    def effect(self) -> WheelSlip:
        """The fitted effect."""
        return WheelSlip(self.location, self.slip)


def fit_location(run: WheelRun, location: str, built: float) -> WheelFit:
    """Stage 3: the grid slip (> 0) at ``location`` that fits the training windows best.

    Best by :func:`window_cost`; the 95 % interval holds the slips (0 included: the
    as-built wheels, training cost ``built``) whose cost is within ``chi2_1(0.95)`` of the
    best, interpolated linearly between grid points.
    """
    grid = np.asarray(run.cfg.wheel_slip_grid, float)
    cost = np.array([built if s == 0 else
                     window_cost(replay(run, (WheelSlip(location, float(s)),), run.train))
                     for s in grid])
    k = int(np.argmin(np.where(grid > 0, cost, np.inf)))
    level = cost[k] + scipy.stats.chi2.ppf(0.95, 1)
    lo, hi = _crossing(grid, cost, k, level, -1), _crossing(grid, cost, k, level, 1)
    return WheelFit(location, float(grid[k]), (lo, hi),
                    [(float(s), float(c)) for s, c in zip(grid, cost, strict=True)])


def refine(run: WheelRun, fit: WheelFit) -> WheelFit:
    """The slip between ``fit``'s grid neighbours that fits best (bounded Brent search).

    Its 95 % interval is the profile's (:func:`fit_location`) over every slip evaluated,
    the grid's and the search's.
    """
    grid = np.array([s for s, _ in fit.profile])
    k = int(np.flatnonzero(grid == fit.slip)[0])
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    seen: dict[float, float] = dict(fit.profile)

    def cost(slip: float) -> float:
        if slip not in seen:
            seen[slip] = window_cost(replay(run, (WheelSlip(fit.location, float(slip)),),
                                            run.train))
        return seen[slip]

    scipy.optimize.minimize_scalar(cost, bounds=(max(lo, 1e-3), hi), method="bounded",
                                   options={"xatol": run.cfg.wheel_slip_xatol})
    slips, costs = (np.array(v) for v in zip(*sorted(seen.items()), strict=True))
    k = int(np.argmin(np.where(slips > 0, costs, np.inf)))
    level = costs[k] + scipy.stats.chi2.ppf(0.95, 1)
    interval = (_crossing(slips, costs, k, level, -1), _crossing(slips, costs, k, level, 1))
    best = float(slips[k])
    return WheelFit(fit.location, float(best), interval, sorted(seen.items()))


def _crossing(grid: np.ndarray, cost: np.ndarray, k: int, level: float, step: int) -> float:
    """Where the profile first rises above ``level`` walking from ``k`` by ``step``."""
    j = k
    while 0 <= j + step < grid.size:
        if cost[j + step] > level:
            f = (level - cost[j]) / (cost[j + step] - cost[j])
            return float(grid[j] + f * (grid[j + step] - grid[j]))
        j += step
    return float(grid[j])


# ---- 4. select -----------------------------------------------------------------------------
@dataclass
class WheelChoice:
    """What :func:`select_wheels` decided."""

    verdict: str
    best: WheelFit | None
    ranking: list[dict[str, Any]]


def select_wheels(run: WheelRun, built: WheelFit, fits: list[WheelFit],
                  residual: dict[str, Any]) -> WheelChoice:
    """Stage 4: the rollered wheels as built, or with grip lost at a location, or nothing.

    Each candidate is tested against the nominal model on the validation windows at
    ``cfg.alpha`` over the number of candidates. The best located fit (by
    :func:`window_cost`) is named when it is supported and either the as-built wheels are
    not or it also beats them (the same test, at ``cfg.alpha``: a fitted slip must earn its
    parameter); else the as-built wheels when supported. Nothing supported:
    ``unexplained`` when the no-slip residual is significant, else ``none``.
    """
    null = run.null["val"]
    cands = [built, *fits]
    errs = [replay(run, (f.effect,), run.val) for f in cands]
    level = run.cfg.alpha / len(cands)
    ranking = []
    for f, err in zip(cands, errs, strict=True):
        gain, t, p = replay_test(err, null)
        ranking.append({"effect": "wheel_slip", "location": f.location, "slip": f.slip,
                        "score": float(np.exp((window_cost(err) - window_cost(null))
                                              / (2 * len(run.val)))),
                        "validation_gain": gain, "t": t, "p": p, "supported": bool(p < level)})
    k = 1 + int(np.argmin([window_cost(e) for e in errs[1:]]))
    _, t_nest, p_nest = replay_test(errs[k], errs[0])
    ranking[k].update(t_vs_as_built=t_nest, p_vs_as_built=p_nest)
    ordered = [ranking[i] for i in sorted(range(len(cands)), key=lambda i: ranking[i]["score"])]
    if ranking[k]["supported"] and (not ranking[0]["supported"] or p_nest < run.cfg.alpha):
        return WheelChoice("named", cands[k], ordered)
    if ranking[0]["supported"]:
        return WheelChoice("named", built, ordered)
    slipping = any(v["significant"] for v in residual.values())
    return WheelChoice("unexplained" if slipping else "none", cands[k], ordered)


def true_shrink(run: WheelRun, effects: tuple[WheelSlip, ...],
                reference: tuple[WheelSlip, ...] = ()) -> float:
    """``1 - gap(true plant) / gap(reference)`` on the test windows: the benchmarks' yardstick.

    The case's true ``wheel_slip`` (its true parameters) replayed as the diagnosis replays
    its candidates, against the nominal model (``reference`` empty) or another plant (the
    rollered wheels as built, for a lost grip); 0 without effects. The diagnosis never
    sees it.
    """
    if not effects:
        return 0.0
    before = geometric_gap(run.null["test"] if not reference else
                           replay(run, reference, run.test))
    return 1.0 - geometric_gap(replay(run, effects, run.test)) / before


# ---- 5. the report -------------------------------------------------------------------------
def diagnose_wheels(ds: Dataset, robot: OmniDualArmRobot,
                    cfg: DiagnosisConfig | None = None) -> dict[str, Any]:
    """The CONTRACTS section 6 object for an omni robot run (the stages above)."""
    cpu0 = time.process_time()
    run = prepare_wheels(ds, robot, cfg)
    cfg = run.cfg
    residual = no_slip_residual(run)
    built_cost = window_cost(replay(run, (WheelSlip("all", 0.0),), run.train))
    built = WheelFit("all", 0.0, (0.0, 0.0), [(0.0, built_cost)])
    fits = [refine(run, fit_location(run, loc, built_cost)) for loc in LOCATIONS]
    choice = select_wheels(run, built, fits, residual)
    null_test = run.null["test"]
    gap_before = geometric_gap(null_test)
    out: dict[str, Any] = {
        "robot": ds.robot, "nominal": dict(ds.robot_params), "effect": "none", "location": "-",
        "parameters": {}, "intervals": {}, "identifiable": {}, "gap_before": gap_before,
        "gap_after": gap_before, "shrink": 0.0,
        "gap_metric": GAP_METRIC.format(h=cfg.wheel_horizon_s, b=run.block,
                                        cols=", ".join(run.columns)),
        "ranking": choice.ranking,
        "where": {"base_rms": dict(zip(run.columns, np.sqrt(np.mean(
                      null_test**2, axis=(0, 1))).tolist(), strict=True)),
                  "no_slip_residual": residual},
        "notes": [],
    }
    best = choice.best
    if choice.verdict == "named" and best is not None:
        after = geometric_gap(replay(run, (best.effect,), run.test))
        # an estimate at the grid's top is a bound, not an identification
        at_edge = best.slip >= max(cfg.wheel_slip_grid) - cfg.wheel_slip_xatol
        out.update(effect="wheel_slip", location=best.location,
                   parameters={"slip": round_to_interval(best.slip, best.interval)},
                   intervals={"slip": [round_to_interval(v, best.interval)
                                       for v in best.interval]},
                   identifiable={"slip": not at_edge}, gap_after=after,
                   shrink=1.0 - after / gap_before if gap_before > 0 else 0.0,
                   slip_profile=best.profile)
        if best.slip == 0:
            out["notes"].append("the rollered wheels as built explain the gap: they slip "
                                "under load as omni wheels do, with no grip lost")
        if at_edge:
            out["notes"].append(f"the slip is at the top of the searched grid "
                                f"({max(cfg.wheel_slip_grid):g}): the wheels slip at least "
                                "this much; the value is a bound, not identified")
    elif choice.verdict == "unexplained":
        loud = max(residual, key=lambda w: residual[w]["rms"] / max(residual[w]["noise_floor"],
                                                                    1e-300))
        out.update(effect="unexplained", location=loud)
        out["unexplained"] = {"joint": loud, "best_rejected": choice.ranking[0]}
        out["notes"].append(f"the wheels slip (the no-slip residual is significant, loudest at "
                            f"{loud}) but no wheel_slip plant replays the validation windows "
                            "better than the nominal model")
    else:
        out["notes"].append("no wheel_slip plant fits the validation windows significantly "
                            "better than the nominal model")
    if run.qd_note is not None:
        out["notes"].append(run.qd_note)
    out["cpu_seconds"] = time.process_time() - cpu0
    return plain(out)
