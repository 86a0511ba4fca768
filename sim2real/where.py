"""Where the nominal model is wrong: the gap per joint and per regime.

Two residuals of the nominal model driven by the recorded inputs:

* one-step: the velocity prediction error ``qd_{k+1} - qd_k - dt FD(q_k, qd_k, u_k)``
  (rad/s or m/s), i.e. ``dt M^-1 e_k`` with ``e`` the inverse-dynamics residual (N m / N),
  reported as torque too;
* multi-step: the open-loop position error after ``cfg.horizon_s`` (rad or m).

Regimes, per joint: speed (thirds of ``|qd_j|``), acceleration (below / above the median
``|a_j|``), gravity load (below / above the median ``|g_j(q)|``), velocity reversals
(``|qd_j|`` under 5 % of its peak), frequency bands of the residual's spectrum. Contact
is not in a section 4 file, so it is reported as not measured. With an ``ee`` column, the
kinematic residual ``ee - FK(q)`` (a constant part is an encoder offset) is reported too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.signal

from simgap.sim2real.rollout import Hypothesis, gap, rollout_errors, window_starts
from simgap.sim2real.signals import Signals

BANDS = ((0.0, 1.0), (1.0, 5.0), (5.0, 20.0), (20.0, np.inf))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else 0.0


def one_step_velocity(sig: Signals) -> np.ndarray:
    """One-step velocity prediction errors ``dt M(q)^-1 e`` (T-1, n)."""
    mm = sig.nominal.model.mass_matrix.map(sig.q.shape[0])
    m = np.asarray(mm(sig.q.T)).reshape(sig.n, sig.q.shape[0], sig.n).transpose(1, 0, 2)
    return sig.dt * np.linalg.solve(m, sig.e[..., None])[..., 0]


def localise(sig: Signals) -> dict[str, Any]:
    """The per-joint, per-regime breakdown (JSON-friendly) of the nominal model's gap."""
    names = sig.nominal.robot.joint_names
    rows = sig.train | sig.val | sig.test
    e = sig.ef
    r1 = one_step_velocity(sig)
    grav = sig.nominal.gravity(sig.q[rows])
    horizon = sig.horizon
    starts = window_starts(sig, rows, horizon)
    errs = rollout_errors(sig, Hypothesis(), starts, horizon, with_ee=True)
    ee_errs = errs[:, :, sig.n:]
    errs = errs[:, :, :sig.n]
    freqs, psd = scipy.signal.welch(sig.e[rows], fs=1.0 / sig.dt, nperseg=min(1024, rows.sum()),
                                    axis=0)
    total_ms = np.mean(e[rows] ** 2 / sig.scale**2, axis=0)
    share = total_ms / max(total_ms.sum(), 1e-300)
    joints: dict[str, Any] = {}
    for j, name in enumerate(names):
        ej, qd, a = e[rows, j], np.abs(sig.qdf[:-1][rows, j]), np.abs(sig.a[rows, j])
        g = np.abs(grav[:, j])
        t1, t2 = np.quantile(qd, [1 / 3, 2 / 3])
        bands = {}
        for lo, hi in BANDS:
            sel = (freqs >= lo) & (freqs < hi)
            bands[f"{lo:g}-{hi:g} Hz"] = float(np.sqrt(np.sum(psd[sel, j]) * (freqs[1] - freqs[0])))
        joints[name] = {
            "torque_rms": _rms(ej),
            "share": float(share[j]),
            "one_step_velocity_rms": _rms(r1[rows, j]),
            "multi_step_position_rms": gap(errs[:, :, j]),
            "speed": {"low": _rms(ej[qd <= t1]), "mid": _rms(ej[(qd > t1) & (qd <= t2)]),
                      "high": _rms(ej[qd > t2])},
            "acceleration": {"low": _rms(ej[a <= np.median(a)]),
                             "high": _rms(ej[a > np.median(a)])},
            "gravity_load": {"low": _rms(ej[g <= np.median(g)]),
                             "high": _rms(ej[g > np.median(g)])},
            "reversal": {"near": _rms(ej[qd < 0.05 * qd.max()]),
                         "away": _rms(ej[qd >= 0.05 * qd.max()])},
            "frequency_band": bands,
        }
    worst = max(names, key=lambda n: joints[n]["share"])
    out_ee: Any = "not measured (the run has no 'ee' column)"
    if sig.has_ee:
        rows_t = np.flatnonzero(rows)
        res = sig.ee_res[rows_t]
        out_ee = {
            "kinematic_residual_rms": [_rms(res[:, i]) for i in range(3)],
            "kinematic_residual_mean": [float(np.mean(res[:, i])) for i in range(3)],
            "noise_floor": sig.ee_noise,
            "multi_step_position_rms": gap(ee_errs),
        }
    return {
        "units": {"frequency_band": "N m (N), unfiltered residual RMS per band",
                  "torque_rms": "N m (N for slides), inverse-dynamics residual low-passed at "
                                f"{sig.cutoff:g} Hz",
                  "one_step_velocity_rms": "rad/s (m/s)",
                  "multi_step_position_rms": f"rad (m), open loop over {sig.cfg.horizon_s:g} s",
                  "ee": "m, world x y z: kinematic residual ee - FK(q) low-passed (RMS, mean), "
                        "its noise floor, and the open-loop ee prediction error"},
        "joints": joints,
        "largest_share": worst,
        "multi_step_position_rms": gap(errs),
        "contact": "not measured (a section 4 file has no contact signal)",
        "ee": out_ee,
    }
