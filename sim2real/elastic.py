"""``link_elasticity`` on the crane: seed 000's k-PCD models fitted to a run, k = 0, 1, 2.

The candidate exists when the nominal model is the rigid crane (``pcd=0``). For each k,
the k-PCD model's ``alpha``, ``beta`` (per plane) and PCD locations are fitted by
:func:`simgap.models.crane.identify.fit_pcd_model` on the gripper trajectory ``ee`` of the
first :data:`FIT_FRACTION` of the run (decimated to :data:`FIT_RATE`); without ``ee`` the
model keeps the nominal beam's defaults and its parameters are flagged non-identifiable.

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
from simgap.sim2real.candidates import Candidate
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.fit import Fit
from simgap.sim2real.rollout import Hypothesis, substeps
from simgap.sim2real.signals import Signals, forward_kinematics

#: PCD counts whose gap the diagnosis reports (k = 0 is the rigid nominal model).
PCD_COUNTS = (0, 1, 2)
#: Share of the run (from its start) the ``ee`` fit uses; the rest is the held-out tip data.
FIT_FRACTION = 0.4
#: Sample rate the fitted part is decimated to, Hz; function evaluations per fit.
FIT_RATE = 100.0
MAX_NFEV = 15
#: Bandwidth of the observer's joint tracking, rad/s (``identify.replay``'s default).
TRACK = 20.0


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


def observe(robot: Robot, ds: Dataset, track: float = TRACK,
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
    ds = sig.dataset
    robot = sig.nominal.robot
    params = _base_params(robot)
    stop = int(FIT_FRACTION * ds.n_samples)
    step = max(1, int(round(1.0 / (FIT_RATE * ds.dt))))
    fitted = ds.ee is not None and k > 0
    if fitted:
        model, summary = identify.fit_pcd_model(params, k, _run(ds, stop, step), MAX_NFEV)
    else:
        model = identify._model(params, k, None)
        summary = {"k": k, "nfev": 0}
    qpos, qvel, ee, force = observe(model, ds)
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
    # Static tip compliance is what the gripper data pins down; stiffness and location
    # trade off along it, and the 2 % modal damping barely changes a 0.1 s prediction.
    ident = {"stiffness": False, "damping": False, "pcd": False, "tip_compliance": fitted,
             "pcds": True}
    eff = LinkElasticity(stiffness=stiffness, damping=damping, pcd=s_eq)
    hyp = Hypothesis(label=f"link_elasticity:{ELASTIC_LINK}:pcd={k}", robot=model,
                     hidden=(qpos, qvel))
    # What the model explains of the residual: all but what its observer still has to add.
    yhat = sig.ef + sig.lp(force[:-1])
    # The deflection the model puts on the gripper: what an encoder offset is tested against.
    shift = ee - forward_kinematics(sig.nominal, ds.q) if ds.ee is not None else None
    fit = Fit(cand, parameters, ident, 5 * k, yhat, hyp, eff, ee_shift=shift)
    if not fitted:
        fit.notes.append("no ee column: the PCD model keeps the nominal beam's stiffness and "
                         "damping (not identifiable from q, qd, u alone here)")
    return PcdFit(k, fit, summary, tip)


def equivalent_stiffness(parameters: dict, pcd: float) -> float:
    """The fitted model's one-PCD stiffness at distance ``pcd`` (m) from the link root."""
    length = parameters["pcd"] + np.sqrt(parameters["stiffness"] * parameters["tip_compliance"])
    return float((length - pcd) ** 2 / parameters["tip_compliance"])
