"""Identification as seed 000 does it: fit the k-PCD model to runs of the "real" flexible boom.

The plant is the crane with its last link as an N-segment beam (:mod:`simgap.models.crane.beam`).
A run: the controlled joints follow a smooth multi-sine about a working pose (a computed-
torque servo: rigid-model inverse dynamics plus PD, torques clipped to the actuator
limits), starting at rest in static equilibrium; the commanded torques ``u``, joint
states and the gripper position are recorded at the control rate.

A k-PCD model is replayed on the recorded torques plus a stiff PD on ``q1 q2 q3`` towards
the recorded joint trajectory (so the controlled joints follow the plant's and the
comparison isolates the elastic part). The seed's parameters, ``alpha`` and ``beta``
(diagonal, per plane and PCD) and the PCD locations, are fitted by
``scipy.optimize.least_squares`` on the gripper-trajectory error, and the tip error is
reported on the fitting run and on a second (validation) run with another seed.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import scipy.optimize

from simgap.files import write_csv
from simgap.models.crane.robot import CraneRobot, make_crane

#: Working pose (q1 rad, q2 rad, q3 m) the excitation moves about.
POSE = np.array([0.0, 0.35, 13.0])
#: Multi-sine frequencies (Hz) and acceleration budget per joint (rad/s^2, m/s^2).
FREQS = np.array([0.2, 0.5, 1.0, 1.6])
ACC_BUDGET = np.array([0.4, 0.4, 2.0])
RAMP = 1.0  # s, smooth start of the excitation


@dataclass(frozen=True)
class Run:
    """One recorded run at the control rate: time (T,), u, q, qd (T, 3) and gripper ee (T, 3)."""

    t: np.ndarray
    u: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    ee: np.ndarray


def reference(t: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Excitation ``q_ref, qd_ref, qdd_ref`` at ``t``: a ramped multi-sine about :data:`POSE`."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, (3, FREQS.size))
    w = 2 * np.pi * FREQS
    amp = ACC_BUDGET[:, None] / FREQS.size / w**2
    s = np.sin(w * t + phase)
    c = np.cos(w * t + phase)
    x, dx, ddx = (amp * s).sum(1), (amp * w * c).sum(1), (-amp * w**2 * s).sum(1)
    if t >= RAMP:
        g, dg, ddg = 1.0, 0.0, 0.0
    else:  # g = (1 - cos(pi t / RAMP)) / 2
        a = np.pi / RAMP
        g, dg, ddg = 0.5 * (1 - np.cos(a * t)), 0.5 * a * np.sin(a * t), 0.5 * a**2 * np.cos(a * t)
    x0 = (amp * np.sin(phase)).sum(1)  # so that q_ref(0) = POSE
    return (POSE + g * (x - x0), dg * (x - x0) + g * dx, ddg * (x - x0) + 2 * dg * dx + g * ddx)


def _equilibrium(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> None:
    """Put ``data`` at rest at controlled ``q`` with the elastic joints in static equilibrium."""
    data.qpos[:] = 0.0
    data.qpos[:3] = q
    data.qvel[:] = 0.0
    stiff = model.jnt_stiffness[3:]
    for _ in range(50):
        mujoco.mj_forward(model, data)
        data.qpos[3:] = -data.qfrc_bias[3:] / stiff
    mujoco.mj_forward(model, data)


def record_plant_run(plant: CraneRobot, duration: float = 6.0, seed: int = 0,
                     dt_ctrl: float = 0.01) -> Run:
    """Run the flexible ``plant`` under the servo for ``duration`` s and record it."""
    model = plant.model()
    data = mujoco.MjData(model)
    rigid = make_crane(**{**plant.params_dict(), "pcd": 0, "flexible_segments": 0})
    inv = rigid.analytic().inverse_dynamics
    nsub = round(dt_ctrl / model.opt.timestep)
    if abs(nsub * model.opt.timestep - dt_ctrl) > 1e-9:
        raise ValueError("dt_ctrl must be a multiple of the plant's timestep")
    _equilibrium(model, data, POSE)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    inertia = np.diag(mass)[:3]
    kp, kd = inertia * 3.0**2, 2 * 0.8 * inertia * 3.0
    steps = round(duration / dt_ctrl)
    out = {k: np.zeros((steps, 3)) for k in ("u", "q", "qd", "ee")}
    for i in range(steps):
        qr, dqr, ddqr = reference(i * dt_ctrl, seed)
        q, qd = data.qpos[:3].copy(), data.qvel[:3].copy()
        ff = inv(qr, dqr, ddqr).full().ravel()
        u = np.clip(ff + kp * (qr - q) + kd * (dqr - qd), -plant.effort, plant.effort)
        for k, v in (("u", u), ("q", q), ("qd", qd), ("ee", data.body("ee").xpos)):
            out[k][i] = v
        data.ctrl[:] = u
        mujoco.mj_step(model, data, nstep=nsub)
    return Run(np.arange(steps) * dt_ctrl, out["u"], out["q"], out["qd"], out["ee"])


def replay(robot: CraneRobot, run: Run, track: float = 20.0) -> np.ndarray:
    """Gripper trajectory (T, 3) of ``robot`` driven by the run's torques plus joint tracking.

    The tracking PD (bandwidth ``track`` rad/s, damping ratio 1) pulls ``q1 q2 q3``
    towards the recorded trajectory; it is not clipped.
    """
    model = robot.model()
    data = mujoco.MjData(model)
    dt_ctrl = run.t[1] - run.t[0]
    nsub = max(1, round(dt_ctrl / model.opt.timestep))
    _equilibrium(model, data, run.q[0])
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    inertia = np.diag(mass)[:3]
    kp, kd = inertia * track**2, 2 * inertia * track
    ee = np.zeros_like(run.ee)
    for i in range(run.t.size):
        ee[i] = data.body("ee").xpos
        err = run.q[i] - data.qpos[:3]
        data.ctrl[:] = run.u[i] + kp * err + kd * (run.qd[i] - data.qvel[:3])
        mujoco.mj_step(model, data, nstep=nsub)
        if not np.all(np.isfinite(data.qpos)):
            return np.full_like(run.ee, 1e3)
    return ee


def tip_error(ee: np.ndarray, run: Run) -> tuple[float, float]:
    """RMS and maximum of the gripper position error over the run, m."""
    dist = np.linalg.norm(ee - run.ee, axis=1)
    return float(np.sqrt(np.mean(dist**2))), float(dist.max())


def _model(params: dict, k: int, theta: np.ndarray | None) -> CraneRobot:
    if k == 0 or theta is None:
        return make_crane(**{**params, "pcd": k, "flexible_segments": 0})
    alpha, beta, pos = np.exp(theta[: 2 * k]), np.exp(theta[2 * k : 4 * k]), theta[4 * k :]
    return make_crane(**{**params, "pcd": k, "flexible_segments": 0,
                         "alpha": tuple(alpha), "beta": tuple(beta), "pcd_positions": tuple(pos)})


def fit_pcd_model(params: dict, k: int, run: Run, max_nfev: int = 40
                  ) -> tuple[CraneRobot, dict]:
    """Fit ``alpha``, ``beta`` and PCD locations of the k-PCD model to ``run``.

    PCD j is searched in the j-th k-th of the link, so the locations stay ordered.

    Returns:
        The fitted robot and a summary (``nfev``, parameters, tip error, seconds).

    """
    start = time.perf_counter()
    first = _model(params, k, None)
    default_rms = tip_error(replay(first, run), run)[0]
    if k == 0:
        rms, peak = tip_error(replay(first, run), run)
        return first, {"k": 0, "nfev": 1, "default_tip_rms_m": default_rms, "tip_rms_m": rms,
                       "tip_max_m": peak, "alpha": [], "beta": [], "pcd_positions": [],
                       "fit_s": time.perf_counter() - start}
    length = first.params.link_length
    elastic = first.chain.joints[3:]
    theta0 = np.r_[np.log([j.stiffness for j in elastic]), np.log([j.damping for j in elastic]),
                   (np.arange(k) + 0.5) * length / k]
    band = length / k
    lo = np.r_[theta0[: 4 * k] - 3.0, np.arange(k) * band]
    hi = np.r_[theta0[: 4 * k] + 3.0, (np.arange(k) + 1) * band - 0.05 * band]

    def residual(theta: np.ndarray) -> np.ndarray:
        return (replay(_model(params, k, theta), run) - run.ee).ravel()

    sol = scipy.optimize.least_squares(residual, theta0, bounds=(lo, hi), diff_step=1e-4,
                                       max_nfev=max_nfev, x_scale=np.r_[np.ones(4 * k),
                                                                          np.full(k, band)])
    robot = _model(params, k, sol.x)
    rms, peak = tip_error(replay(robot, run), run)
    # linearised covariance of theta: tip errors of one run are correlated in time, so the
    # samples are thinned to one per 0.1 s (the boom's sway period is ~1 s)
    dof = max(sol.fun.size - sol.x.size, 1)
    thin = max(1, int(round(0.1 / float(np.mean(np.diff(run.t))))))
    s2 = float(np.sum(sol.fun**2)) / dof
    cov = s2 * thin * np.linalg.pinv(sol.jac.T @ sol.jac)
    return robot, {
        "k": k, "nfev": int(sol.nfev), "default_tip_rms_m": default_rms, "tip_rms_m": rms,
        "tip_max_m": peak,
        "alpha": np.exp(sol.x[: 2 * k]).tolist(), "beta": np.exp(sol.x[2 * k : 4 * k]).tolist(),
        "pcd_positions": sol.x[4 * k :].tolist(), "fit_s": time.perf_counter() - start,
        "theta": sol.x.tolist(), "theta_cov": cov.tolist(),
    }


def pcd_convergence(out_dir: str | Path, segments: int = 10, duration: float = 6.0,
                    ks: tuple[int, ...] = (0, 1, 2, 3), max_nfev: int = 40,
                    plot: bool = True) -> list[dict]:
    """Tip error of the fitted k-PCD model as k grows; writes ``pcd_convergence.csv`` (+ ``.png``).

    Args:
        out_dir: folder for the results.
        segments: beam segments of the plant.
        duration: length of each run, s (one fitting run, seed 0; one validation run, seed 1).
        ks: PCD counts to fit.
        max_nfev: function-evaluation limit of each fit.
        plot: also write the figure.

    Returns:
        One row per k (the CSV's content).

    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plant = make_crane(pcd=0, flexible_segments=segments)
    params = {k: v for k, v in plant.params_dict().items()
              if k not in ("pcd", "flexible_segments", "alpha", "beta", "pcd_positions")}
    fit_run = record_plant_run(plant, duration, seed=0)
    val_run = record_plant_run(plant, duration, seed=1)
    rows, traces = [], {}
    for k in ks:
        robot, row = fit_pcd_model(params, k, fit_run, max_nfev)
        row["val_tip_rms_m"], row["val_tip_max_m"] = tip_error(replay(robot, val_run), val_run)
        traces[k] = replay(robot, val_run)
        rows.append(row)
    fields = ["k", "default_tip_rms_m", "tip_rms_m", "tip_max_m", "val_tip_rms_m",
              "val_tip_max_m", "nfev", "fit_s", "pcd_positions", "alpha", "beta"]
    write_csv(out / "pcd_convergence.csv",
              [{f: json.dumps(row[f]) if isinstance(row[f], list) else row[f] for f in fields}
               for row in rows], fields)
    if plot:
        _plot(out / "pcd_convergence.png", rows, val_run, traces)
    return rows


def _plot(path: Path, rows: list[dict], run: Run, traces: dict[int, np.ndarray]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    ks = [r["k"] for r in rows]
    ax1.semilogy(ks, [r["tip_rms_m"] for r in rows], "o-", label="fitting run")
    ax1.semilogy(ks, [r["val_tip_rms_m"] for r in rows], "s--", label="validation run")
    ax1.set_xlabel("points critical to deformation k")
    ax1.set_ylabel("RMS gripper error vs flexible boom (m)")
    ax1.set_xticks(ks)
    ax1.legend()
    ax1.grid(True, which="both", alpha=0.3)
    ax2.plot(run.t, run.ee[:, 2], "k", lw=2, label="flexible boom (plant)")
    for k, ee in traces.items():
        ax2.plot(run.t, ee[:, 2], lw=1, label=f"k = {k}")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("gripper height (m), validation run")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
