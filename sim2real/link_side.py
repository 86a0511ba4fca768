"""Transmissions seen directly: a run with link-side (secondary) encoders, ``q_link``.

Where a joint has both encoders, its transmission's deflection ``d = q - q_link`` (motor
minus link) is measured. A spring carries what the motor torque does not spend on the
rotor: ``d = (u - J_r a_m) / k + d0`` (``d0``: the encoders' zero offset; the deflection
carries the encoders' noise, so it is the regressand), and ``u - J_r a_m - k d = b dd/dt +
e0``. A play adds a dead zone, ``d = tau_l / k + w/2 sign(tau_l) + d0``, with ``tau_l`` the
nominal inverse dynamics at the measured link positions; the rotor's inertia is what
``u - tau_l`` accelerates. All are linear regressions on the training rows
(:func:`fit_transmission`). The fitted spring (or play) is replayed from the *measured*
link state, so no observer is needed (:func:`link_fit`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.stats

from simgap.models.effects import Backlash, JointElasticity
from simgap.sim2real.candidates import Candidate, Fit
from simgap.sim2real.rollout import Hypothesis, cached_plant
from simgap.sim2real.signals import Signals


def link_joints(sig: Signals) -> list[str]:
    """Joints with a link-side encoder."""
    names = sig.nominal.robot.joint_names
    return [names[j] for j in sig.dataset.link_joints]


def _link_state(sig: Signals) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and accelerations with the link-side readings where there are."""
    ds = sig.dataset
    cols = ds.link_joints
    q = sig.qf.copy()
    q[:, cols] = sig.lp(ds.q_link[:, cols])
    qd = np.gradient(q, sig.dt, axis=0)
    qdd = np.gradient(qd, sig.dt, axis=0)
    return q, qd, qdd


def fit_transmission(sig: Signals, joint: str) -> dict[str, Any]:
    """Stiffness, damping, play and rotor of ``joint``'s transmission (see module).

    Returns:
        ``stiffness`` (N m/rad or N/m), ``damping``, ``width`` (the play, rad or m, 0 when
        its sign term is not significant at ``cfg.alpha``), ``rotor`` and their 95 %
        intervals, the deflection's RMS and its correlation with the link torque.

    """
    names = sig.nominal.robot.joint_names
    j = names.index(joint)
    q, qd, qdd = _link_state(sig)
    tau = sig.nominal.inverse_dynamics(q[:-1], qd[:-1], qdd[:-1])[:, j]
    defl = sig.lp(sig.dataset.q[:, j] - sig.dataset.q_link[:, j])[:-1]
    rate = np.gradient(defl, sig.dt)
    tr = sig.train
    c = min(1.0, 2 * sig.cutoff * sig.dt)
    # the transmission carries what the motor torque does not accelerate the rotor with:
    # d = (u - J_r a_m) / k + d0, so the compliance (and J_r / k) come from regressing the
    # deflection on u and the motor's acceleration (the deflection, a difference of two
    # encoders, carries the noise; the link's own model, which may miss a counterbalance
    # or a payload, is not needed); then the damping from u - J_r a_m - k d = b dd/dt + e0
    a_m = sig.lp(sig.a[:, j])
    u = sig.lp(sig.u[:, j])
    xc = np.stack([u, a_m, np.ones_like(u)], axis=1)[tr]
    thc, *_ = np.linalg.lstsq(xc, defl[tr], rcond=None)
    s2c = float(np.sum((defl[tr] - xc @ thc) ** 2)) / max(tr.sum() * c - 3, 1)
    se_c = float(np.sqrt(max((s2c / c * np.linalg.pinv(xc.T @ xc))[0, 0], 0.0)))
    comp = float(thc[0])
    k = 1.0 / comp if comp != 0 else 0.0
    se_k = se_c / comp**2 if comp != 0 else np.inf  # delta method
    carried = u - (-thc[1] / comp if comp != 0 else 0.0) * a_m
    xb = np.stack([rate, np.ones_like(rate)], axis=1)[tr]
    thb, *_ = np.linalg.lstsq(xb, carried[tr] - k * defl[tr], rcond=None)
    s2b0 = float(np.sum((carried[tr] - k * defl[tr] - xb @ thb) ** 2)) / max(tr.sum() * c - 2, 1)
    se_b = float(np.sqrt(max((s2b0 / c * np.linalg.pinv(xb.T @ xb))[0, 0], 0.0)))
    b = float(thb[0])
    se = np.array([se_k, se_b])
    # play: d = tau / k + (w / 2) sign(tau) + d0 (a dead zone the deflection crosses)
    scale = max(float(np.std(tau[tr])), 1e-12)
    xs = np.stack([tau, np.tanh(tau / (0.02 * scale)), np.ones_like(tau)], axis=1)[tr]
    th2, *_ = np.linalg.lstsq(xs, defl[tr], rcond=None)
    s2b = float(np.sum((defl[tr] - xs @ th2) ** 2)) / max(tr.sum() * c - 3, 1)
    se2 = np.sqrt(np.maximum(np.diag(s2b / c * np.linalg.pinv(xs.T @ xs)), 0.0))
    half = float(th2[1])
    play = half > 0 and scipy.stats.norm.sf(half / max(se2[1], 1e-300)) < sig.cfg.alpha
    # rotor: u - tau = J_r a_motor (+ what the motor's own friction adds)
    load = u - tau
    rotor = float(np.dot(a_m[tr], load[tr]) / max(np.dot(a_m[tr], a_m[tr]), 1e-300))
    corr = float(np.corrcoef(defl[tr], tau[tr])[0, 1]) if np.std(defl[tr]) > 0 else 0.0
    return {
        "joint": joint, "stiffness": k, "damping": b, "width": 2 * half if play else 0.0,
        "rotor": rotor,
        "intervals": {"stiffness": [k - 1.96 * se[0], k + 1.96 * se[0]],
                      "damping": [b - 1.96 * se[1], b + 1.96 * se[1]],
                      "width": [2 * (half - 1.96 * se2[1]), 2 * (half + 1.96 * se2[1])]},
        "deflection_rms": float(np.std(defl[tr])), "torque_correlation": corr,
        "stiffness_t": float(comp / se_c) if se_c > 0 else 0.0,
        # a transmission is seen when the deflection follows the link torque (positive
        # stiffness, one-sided test at cfg.alpha)
        # (the compliance's own test: a deflection that follows the torque)
        "significant": bool(comp > 0 and se_c > 0
                            and scipy.stats.norm.sf(comp / se_c) < sig.cfg.alpha),
    }


def link_started(sig: Signals, eff: Backlash | JointElasticity, joint: str,
                 link_q: np.ndarray, link_qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every row's plant state for ``eff``, the hidden states a replay starts from.

    The run's low-passed state, with ``joint``'s link side at ``link_q, link_qd`` (rad or m,
    per row).
    """
    plant = cached_plant(sig.nominal.robot, (eff,), sig.dt)
    m = plant.model
    link = m.joint(f"{joint}_link").id
    lq, lv = int(m.jnt_qposadr[link]), int(m.jnt_dofadr[link])
    rows = sig.qf.shape[0]
    qpos, qvel = np.zeros((rows, m.nq)), np.zeros((rows, m.nv))
    qpos[:, plant.qpos_idx], qvel[:, plant.qvel_idx] = sig.qf, sig.qdf
    qpos[:, lq], qvel[:, lv] = link_q, link_qd
    return qpos, qvel


def link_fit(sig: Signals, joint: str, found: dict[str, Any] | None = None) -> Fit | None:
    """The transmission of ``joint`` as a replayable fit, started from the measured link.

    A play where :func:`fit_transmission` finds one, else a spring; ``None`` where the
    stiffness is not positive (no transmission to replay).
    """
    t = found or fit_transmission(sig, joint)
    if not t["stiffness"] > 0:
        return None
    # a rotor the run cannot resolve (estimated at or below zero) is held where the motor
    # mode stays below ``cfg.motor_mode_nyquist`` of the encoder's Nyquist frequency, as
    # a simulated spring's is (:mod:`.motor_side`), and flagged
    nyquist = sig.cfg.motor_mode_nyquist * np.pi / sig.dt
    floor = max(t["stiffness"] / nyquist**2, 1e-6)
    rotor = max(t["rotor"], floor)
    if t["width"] > 0:
        eff = Backlash(location=joint, width=t["width"], rotor=rotor)
        names = ("width", "rotor")
    else:
        eff = JointElasticity(location=joint, stiffness=t["stiffness"],
                              damping=max(t["damping"], 0.0), rotor=rotor)
        names = ("stiffness", "damping", "rotor")
    j = sig.nominal.robot.joint_names.index(joint)
    q, qd, _ = _link_state(sig)
    qpos, qvel = link_started(sig, eff, joint, q[:, j], qd[:, j])
    params = {k: float(getattr(eff, k)) for k in names}
    hyp = Hypothesis((eff,), label=f"{eff.name}:{joint}", hidden=(qpos, qvel))
    ident = {k: True for k in params}
    ident["rotor"] = bool(t["rotor"] > floor)
    fit = Fit(Candidate(eff.name, joint), params, ident, len(params), None,
              hyp, eff, mode="link_encoder")
    fit.intervals = {k: tuple(t["intervals"][k]) for k in names if k in t["intervals"]}
    if not ident["rotor"]:
        fit.notes.append(f"{eff.name}:{joint}: rotor is not identifiable (its estimate "
                         f"{t['rotor']:.3g} is below what the encoder's rate resolves; held at "
                         f"{floor:.3g})")
    fit.notes.append(f"{eff.name}:{joint} measured by its link-side encoder: deflection "
                     f"{t['deflection_rms']:.3g} RMS, correlation with the link torque "
                     f"{t['torque_correlation']:.2f}")
    return fit
