"""``diagnose(dataset)``: where the gap lies, which effect explains it, how far it shrinks.

1. Where: :func:`simgap.sim2real.where.localise`.
2. Which: every candidate (:mod:`candidates`) is fitted on the training blocks
   (:mod:`fit`); residual-domain fits are screened by their held-out inverse-dynamics
   residual, then the shortlist and every backlash fit are replayed open loop on the
   held-out blocks (:mod:`rollout`). Score: held-out gap ratio times ``1 + PENALTY k``
   (k fitted parameters). ``none`` when no candidate shrinks the held-out gap by
   :data:`MIN_SHRINK` and the residual by :data:`MIN_RESIDUAL_DROP`.
3. How far: ``gap_before``/``gap_after``/``shrink`` on the held-out blocks, and the same
   for the best two-effect model when the best single effect leaves a large gap.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from simgap.models import load_robot
from simgap.models.robot import Robot
from simgap.sim2real import elastic
from simgap.sim2real.candidates import enumerate_candidates
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.fit import (
    Fit,
    fit_backlash,
    fit_backlash_rattle,
    fit_candidate,
    rattle_index,
    rattling,
)
from simgap.sim2real.rollout import HORIZON, Hypothesis, gap, rollout_errors, window_starts
from simgap.sim2real.signals import Signals, prepare
from simgap.sim2real.where import localise

#: Complexity penalty per fitted parameter on the score (relative).
PENALTY = 0.02
#: Shortlist size after the residual-domain screening.
SHORTLIST = 6
#: Thresholds for naming an effect rather than ``none``.
MIN_SHRINK = 0.15
MIN_RESIDUAL_DROP = 0.3
#: A second effect is sought when the best single effect leaves more than this fraction of
#: the gap; it is kept when the pair's gap is under ``SECOND_EFFECT_GAIN`` times the
#: single's and it removes ``MIN_RESIDUAL_DROP`` of the residual the first one leaves.
SECOND_EFFECT_LEFT = 0.1
SECOND_EFFECT_GAIN = 0.75
#: The rattle path (backlash from a decoupled encoder) is taken only when no residual-domain
#: candidate leaves less than this fraction of the held-out residual.
RATTLE_MAX_RESIDUAL = 0.5
#: The nominal model the diagnosis compares against, per robot (crane: rigid, no PCD).
NOMINAL_PARAMS: dict[str, dict[str, Any]] = {"crane": {"pcd": 0}}

GAP_METRIC = (
    "root-mean-square, over all held-out windows, time steps and joints, of the open-loop "
    "position prediction error (rad for hinges, m for slides) of the model started from the "
    "low-passed measured state and driven by the recorded commands for {h:g} s per window; "
    "held-out data: every third block of {b:g} s of the run"
)

TIP_METRIC = (
    "tip_gap_m: RMS gripper position error (m) of the k-PCD model's observer replay (recorded "
    "commands plus a stiff PD onto the measured q1 q2 q3) against the recorded ee, over the "
    "part of the run after the first {f:.0%} (the part the PCD parameters are fitted on)"
)


def nominal_robot(name: str) -> Robot:
    """The nominal model of a dataset's robot (raises ``ValueError`` for an unknown one)."""
    return load_robot(name, **NOMINAL_PARAMS.get(name, {}))


def _id_ratio(sig: Signals, target: np.ndarray, yhat: np.ndarray) -> float:
    te = sig.test
    w = 1.0 / sig.scale
    before = np.sum((target[te] * w) ** 2)
    return float(np.sum(((target[te] - yhat[te]) * w) ** 2) / max(before, 1e-300))


def _entry(fit: Fit, score: float, **extra: Any) -> dict[str, Any]:
    return {"effect": fit.candidate.effect, "location": fit.candidate.location,
            "score": float(score), "parameters": fit.parameters, **extra}


def diagnose(ds: Dataset, robot: Robot | None = None, two_effects: bool = True,
             ) -> dict[str, Any]:
    """The CONTRACTS section 6 JSON object for ``ds``.

    Args:
        ds: the run.
        robot: its nominal model (default :func:`nominal_robot` of ``ds.robot``).
        two_effects: also look for the best pair of effects.

    Raises:
        ValueError: for an unknown robot, a joint mismatch or too short a run.

    """
    t0 = time.process_time()
    robot = robot or nominal_robot(ds.robot)
    nominal = NominalModel(robot)
    sig = prepare(ds, nominal)
    where = localise(sig)
    horizon = int(round(HORIZON / sig.dt))
    test_starts = window_starts(sig, sig.test, horizon)
    if len(test_starts) < 3:
        raise ValueError("inconclusive: fewer than 3 held-out windows")
    base_err = rollout_errors(sig, Hypothesis(), test_starts, horizon)
    gap_before = gap(base_err)

    fits: list[tuple[Fit, float]] = []
    for cand in enumerate_candidates(sig):
        if cand.effect == "backlash":
            continue
        f = fit_candidate(sig, cand)
        fits.append((f, _id_ratio(sig, sig.ef, f.yhat)))
    fits.sort(key=lambda p: p[1] * (1 + PENALTY * p[0].n_params))
    best_id = fits[0][1]
    short = [f for f, _ in fits[:SHORTLIST]]
    # Backlash: fitted by simulation on the joints whose residual share is largest, when
    # the residual-domain candidates leave most of the residual unexplained.
    if best_id > RATTLE_MAX_RESIDUAL:
        shares = sorted(robot.joint_names, key=lambda n: -where["joints"][n]["share"])
        short += [fit_backlash(sig, j) for j in shares[:2]]

    pcd_fits: dict[int, elastic.PcdFit] = {}
    if elastic.applicable(robot):
        # A flexible boom: the seed's one-PCD model, fitted and replayed with its observer.
        pcd_fits[1] = elastic.fit_pcd(sig, 1)
        short.append(pcd_fits[1].fit)

    scored: list[tuple[Fit, float, float]] = []
    for f in short:
        g = gap(rollout_errors(sig, f.hypothesis, test_starts, horizon))
        ratio = g / gap_before if gap_before > 0 else 1.0
        scored.append((f, ratio * (1 + PENALTY * f.n_params), g))
    torque_hf, rel_hf = rattle_index(sig)
    where["rattle"] = {n: {"torque_fraction": float(a), "relative": float(b)}
                       for n, a, b in zip(robot.joint_names, torque_hf, rel_hf, strict=True)}
    rattler = rattling(sig) if best_id > RATTLE_MAX_RESIDUAL else None
    if rattler is not None:
        # A decoupled (rattling) encoder side: backlash at the worst joint, whatever the
        # replays say (its internal state cannot be replayed from the measurements).
        f = fit_backlash_rattle(sig, rattler)
        g = gap(rollout_errors(sig, f.hypothesis, test_starts, horizon))
        scored.append((f, 0.0, g))
    scored.sort(key=lambda p: p[1])
    best, best_score, best_gap = scored[0]
    id_ratio = {id(f): r for f, r in fits}
    ranking = [_entry(f, s, gap_after=g, residual_ratio=id_ratio.get(id(f)))
               for f, s, g in scored]
    ranking += [_entry(f, r, residual_ratio=r) for f, r in fits[SHORTLIST:]]

    shrink = 1.0 - best_gap / gap_before if gap_before > 0 else 0.0
    named = (shrink >= MIN_SHRINK or (best_id <= 1 - MIN_RESIDUAL_DROP and shrink > 0.02)
             or rattler is not None)
    out: dict[str, Any] = {
        "robot": ds.robot,
        "effect": best.candidate.effect if named else "none",
        "location": best.candidate.location if named else "-",
        "parameters": best.parameters if named else {},
        "identifiable": best.identifiable if named else {},
        "gap_before": gap_before,
        "gap_after": best_gap if named else gap_before,
        "shrink": shrink if named else 0.0,
        "gap_metric": GAP_METRIC.format(h=HORIZON, b=1.0),
        "ranking": ranking,
        "where": where,
        "notes": list(best.notes) if named else [],
    }
    if named and best.candidate.aliases:
        out["location_aliases"] = list(best.candidate.aliases)
        out["notes"].append(f"{best.candidate.location} and {', '.join(best.candidate.aliases)} "
                            "are the same point: the data cannot tell them apart")
    if named and two_effects and best_gap > SECOND_EFFECT_LEFT * gap_before:
        pair = _second_effect(sig, best, test_starts, horizon,
                              pcd_fits[1].fit if 1 in pcd_fits else None)
        if pair is not None and pair[1] < SECOND_EFFECT_GAIN * best_gap:
            f2, g2 = pair
            out["two_effect"] = {
                "effects": [_entry(best, best_score), _entry(f2, g2 / gap_before)],
                "gap_after": g2, "shrink": 1.0 - g2 / gap_before,
            }
    if named and best.candidate.effect == "link_elasticity":
        out["link_elasticity_pcds"] = _pcd_table(sig, pcd_fits, test_starts, horizon,
                                                 gap_before)
        out["tip_gap_metric"] = TIP_METRIC.format(f=elastic.FIT_FRACTION)
    if not named:
        out["notes"].append(
            f"no candidate shrinks the held-out gap by {MIN_SHRINK:.0%} (best: "
            f"{best.candidate.effect}:{best.candidate.location}, {shrink:.1%})"
        )
    out["cpu_seconds"] = time.process_time() - t0
    return _plain(out)


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays turned into Python ones (JSON-ready)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def _pcd_table(sig: Signals, pcd_fits: dict[int, elastic.PcdFit], starts: np.ndarray,
               horizon: int, gap_before: float) -> list[dict[str, Any]]:
    """The gap as PCDs are added (seed 000's k = 0, 1, 2), joint-space and at the gripper."""
    rows = []
    for k in elastic.PCD_COUNTS:
        pf = pcd_fits.get(k) or elastic.fit_pcd(sig, k)
        g = gap_before if k == 0 else gap(rollout_errors(sig, pf.fit.hypothesis, starts,
                                                          horizon))
        rows.append({"k": k, "gap_after": g, "shrink": 1.0 - g / gap_before,
                     "tip_gap_m": pf.tip_gap, "parameters": pf.fit.parameters,
                     "nfev": pf.summary.get("nfev", 0)})
    return rows


def _second_effect(sig: Signals, first: Fit, starts: np.ndarray, horizon: int,
                   elastic_fit: Fit | None = None) -> tuple[Fit, float] | None:
    """Best second effect on top of ``first``: refit on what ``first`` leaves, replay the pair.

    ``elastic_fit`` (the crane's one-PCD model, fitted alone) is also tried as the second.
    """
    target = sig.ef - first.yhat if first.yhat is not None else sig.ef
    fits = []
    for cand in enumerate_candidates(sig):
        if cand.effect == "backlash" or (cand.effect, cand.location) == (
                first.candidate.effect, first.candidate.location):
            continue
        f = fit_candidate(sig, cand, target)
        fits.append((f, _id_ratio(sig, target, f.yhat)))
    fits.sort(key=lambda p: p[1])
    best: tuple[Fit, float] | None = None
    for f, r in fits[:3]:
        if r > 1 - MIN_RESIDUAL_DROP:
            continue
        g = gap(rollout_errors(sig, first.hypothesis.combine(f.hypothesis), starts, horizon))
        if best is None or g < best[1]:
            best = (f, g)
    if elastic_fit is not None and first.candidate.effect != "link_elasticity":
        g = gap(rollout_errors(sig, first.hypothesis.combine(elastic_fit.hypothesis), starts,
                               horizon))
        if best is None or g < best[1]:
            best = (elastic_fit, g)
    return best


