"""``link_elasticity`` on the crane: seed 000's k-PCD models fitted to a run, k = 0, 1, 2.

The candidate exists when the nominal model is the rigid crane (``pcd=0``). For each k,
the k-PCD model's ``alpha``, ``beta`` (per plane) and PCD locations are fitted by
:func:`simgap.models.crane.identify.fit_pcd_model` on the gripper trajectory ``ee`` of the
first ``cfg.pcd_fit_fraction`` of the run (decimated to ``cfg.pcd_fit_rate``); without
``ee`` the model keeps the nominal beam's defaults and its parameters are flagged
non-identifiable. The static tip compliance's 95 % interval comes from the fit's
linearised covariance.

The PCD joints are not measured. An observer gives their state: the k-PCD model driven by
the recorded commands plus a stiff PD that pulls ``q1 q2 q3`` onto the measurements (the
replay of ``identify``); the held-out open-loop windows of :mod:`rollout` start the PCD
joints there. Two gaps per k: that joint-space gap (comparable with every other
candidate) and, with ``ee``, the RMS gripper error of the observer replay on the part of
the run after the fitted part (never fitted).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from simgap.models.crane import identify
from simgap.models.effects.link_elasticity import ELASTIC_LINK, LinkElasticity
from simgap.models.robot import Robot
from simgap.sim2real.candidates import Candidate, Fit
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.rollout import Hypothesis, substeps
from simgap.sim2real.signals import Signals, forward_kinematics


def applicable(robot: Robot) -> bool:
    """Whether ``robot`` is a rigid crane, on which a flexible boom can be hidden."""
    p = getattr(robot, "params", None)
    return robot.name == "crane" and getattr(p, "pcd", None) == 0 and not p.flexible_segments


def _base_params(robot: Robot) -> dict:
    drop = ("pcd", "flexible_segments", "alpha", "beta", "pcd_positions")
    return {k: v for k, v in robot.params_dict().items() if k not in drop}


def _run(ds: Dataset, stop: int, step: int) -> identify.Run:
    sl = slice(0, stop, step)
    return identify.Run(ds.t[sl], ds.u[sl], ds.q[sl], ds.qd[sl], ds.ee[sl])


def observe(robot: Robot, ds: Dataset, track: float = 20.0,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Observer ``(qpos (T, nq), qvel (T, nv), ee (T, 3), tracking force (T, n))``.

    The tracking force (N m or N) is what the observer's PD adds to ``u``: what the model
    still lacks to follow the measurements (about minus its inverse-dynamics residual).

    ``robot`` runs from static equilibrium at ``q[0]`` on ``u`` plus a PD (bandwidth
    ``track`` rad/s, damping ratio 1) towards the measured ``q, qd`` of its controlled
    joints, which come first in its ``qpos``.
    """
    model = robot.model()
    data = mujoco.MjData(model)
    n = ds.q.shape[1]
    nsub = substeps(model, ds.dt)
    identify._equilibrium(model, data, ds.q[0])
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    inertia = np.diag(mass)[:n]
    kp, kd = inertia * track**2, 2 * inertia * track
    qpos, qvel = np.zeros((ds.n_samples, model.nq)), np.zeros((ds.n_samples, model.nv))
    ee = np.zeros((ds.n_samples, 3))
    force = np.zeros((ds.n_samples, n))
    ee_id = model.body("ee").id
    for i in range(ds.n_samples):
        qpos[i], qvel[i], ee[i] = data.qpos, data.qvel, data.xpos[ee_id]
        force[i] = kp * (ds.q[i] - data.qpos[:n]) + kd * (ds.qd[i] - data.qvel[:n])
        data.ctrl[:] = ds.u[i] + force[i]
        mujoco.mj_step(model, data, nstep=nsub)
        if not np.all(np.isfinite(data.qpos)):
            qpos[i:], qvel[i:], ee[i:], force[i:] = 0.0, 0.0, 1e3, 0.0
            break
    return qpos, qvel, ee, force


@dataclass
class PcdFit:
    """One k-PCD model fitted to a run: the fit, its summary and the observer's tip gap."""

    k: int
    fit: Fit
    summary: dict
    tip_gap: float | None


def fit_pcd(sig: Signals, k: int) -> PcdFit:
    """The k-PCD model of the run's crane (k >= 0), fitted on ``ee`` when the file has it."""
    cfg = sig.cfg
    ds = sig.dataset
    robot = sig.nominal.robot
    params = _base_params(robot)
    stop = int(cfg.pcd_fit_fraction * ds.n_samples)
    step = max(1, int(round(1.0 / (cfg.pcd_fit_rate * ds.dt))))
    fitted = ds.ee is not None and k > 0
    if fitted:
        model, summary = identify.fit_pcd_model(params, k, _run(ds, stop, step),
                                                cfg.pcd_max_nfev)
    else:
        model = identify._model(params, k, None)
        summary = {"k": k, "nfev": 0}
    return _pcd_fit(sig, model, k, summary, fitted)


def pcd_model(sig: Signals, parameters: dict) -> Robot:
    """The k-PCD crane of a fitted result's ``parameters``.

    They hold ``pcds`` (k), ``alpha_i`` and ``beta_i`` (2 k each) and ``s_i`` (k).
    """
    k = int(parameters["pcds"])
    theta = np.r_[np.log([parameters[f"alpha_{i + 1}"] for i in range(2 * k)]),
                  np.log([parameters[f"beta_{i + 1}"] for i in range(2 * k)]),
                  [parameters[f"s_{i + 1}"] for i in range(k)]]
    return identify._model(_base_params(sig.nominal.robot), k, theta)


def replay_pcd(sig: Signals, parameters: dict) -> PcdFit:
    """A fitted k-PCD model (its ``parameters``) replayed on ``sig``'s run, with its observer."""
    k = int(parameters["pcds"])
    return _pcd_fit(sig, pcd_model(sig, parameters), k, {"k": k, "nfev": 0}, True)


def _pcd_fit(sig: Signals, model: Robot, k: int, summary: dict, fitted: bool) -> PcdFit:
    ds = sig.dataset
    robot = sig.nominal.robot
    stop = int(sig.cfg.pcd_fit_fraction * ds.n_samples)
    qpos, qvel, ee, force = observe(model, ds, sig.cfg.pcd_track)
    tip = None
    if ds.ee is not None:
        err = np.linalg.norm(ee[stop:] - ds.ee[stop:], axis=1)
        tip = float(np.sqrt(np.mean(err**2)))
    p = model.params
    length = p.link_length
    cand = Candidate("link_elasticity", ELASTIC_LINK)
    if k == 0:
        hyp = Hypothesis(label="link_elasticity:pcd=0")
        return PcdFit(0, Fit(cand, {}, {}, 0, None, hyp, LinkElasticity()), summary, tip)
    elastic = model.chain.joints[len(robot.joint_names):]
    alpha = np.array([j.stiffness for j in elastic])
    beta = np.array([j.damping for j in elastic])
    pos = np.asarray(p.pcd_positions if p.pcd_positions is not None
                     else (np.arange(k) + 0.5) * length / k, float)
    # The one-PCD equivalent of section 5 (vertical plane): the hinge at ``pcd`` with the
    # same static tip compliance ``sum (L - s_j)^2 / alpha_j`` as the fitted model.
    compliance = float(np.sum((length - pos) ** 2 / alpha[0::2]))
    s_eq = float(pos[0]) if k == 1 else 0.5 * length
    stiffness = (length - s_eq) ** 2 / compliance
    damping = float(beta[0]) if k == 1 else float(np.mean(beta[0::2]))
    parameters = {"stiffness": stiffness, "damping": damping, "pcd": s_eq,
                  "tip_compliance": compliance, "pcds": k}
    parameters.update({f"alpha_{i + 1}": float(a) for i, a in enumerate(alpha)})
    parameters.update({f"beta_{i + 1}": float(b) for i, b in enumerate(beta)})
    parameters.update({f"s_{i + 1}": float(x) for i, x in enumerate(pos)})
    # Static tip compliance is what the gripper data pins down; stiffness and location
    # trade off along it, and the 2 % modal damping barely changes a 0.1 s prediction.
    ident = {key: False for key in parameters}
    ident.update(tip_compliance=fitted, pcds=True)
    eff = LinkElasticity(stiffness=stiffness, damping=damping, pcd=s_eq)
    hyp = Hypothesis(label=f"link_elasticity:{ELASTIC_LINK}:pcd={k}", robot=model,
                     hidden=(qpos, qvel))
    # What the model explains of the residual: all but what its observer still has to add.
    yhat = sig.ef + sig.lp(force[:-1])
    # The deflection the model puts on the gripper: what an encoder offset is tested against.
    shift = ee - forward_kinematics(sig.nominal, ds.q) if ds.ee is not None else None
    fit = Fit(cand, parameters, ident, 5 * k, yhat, hyp, eff, ee_shift=shift)
    fit.intervals["tip_compliance"] = _compliance_interval(summary, k, length, compliance)
    fit.test["tip_gap"] = tip
    if not fitted:
        fit.notes.append("no ee column: the PCD model keeps the nominal beam's stiffness and "
                         "damping (not identifiable from q, qd, u alone here)")
    return PcdFit(k, fit, summary, tip)


def _compliance_interval(summary: dict, k: int, length: float, compliance: float,
                         ) -> tuple[float, float]:
    """95 % interval of the static tip compliance from the PCD fit's covariance (delta method)."""
    if "theta_cov" not in summary:
        return (0.0, float("inf"))
    theta = np.asarray(summary["theta"], float)
    cov = np.asarray(summary["theta_cov"], float)
    alpha_v = np.exp(theta[0:2 * k:2])
    s = theta[4 * k:]
    grad = np.zeros(theta.size)
    grad[0:2 * k:2] = -(length - s) ** 2 / alpha_v
    grad[4 * k:] = -2.0 * (length - s) / alpha_v
    sd = float(np.sqrt(max(grad @ cov @ grad, 0.0)))
    return (max(compliance - 1.96 * sd, 0.0), compliance + 1.96 * sd)


def equivalent_stiffness(parameters: dict, pcd: float) -> float:
    """The fitted model's one-PCD stiffness at distance ``pcd`` (m) from the link root."""
    length = parameters["pcd"] + np.sqrt(parameters["stiffness"] * parameters["tip_compliance"])
    return float((length - pcd) ** 2 / parameters["tip_compliance"])
