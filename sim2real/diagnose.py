"""``diagnose(dataset)``: where the gap lies, which effect explains it, how far it shrinks.

0. The run is prepared (:func:`simgap.sim2real.signals.prepare`): a ``qd`` that lags
   ``dq/dt`` (a low-passed velocity) is replaced by differences of ``q``, with a note; the
   low-pass' edge rows are left out of every fit and test.
1. Where: :func:`simgap.sim2real.where.localise`.
2. Which: every candidate (:mod:`candidates`) is fitted on the training blocks
   (:mod:`fit`); residual-domain fits are screened by their held-out inverse-dynamics
   residual (a sensor bias also by the kinematic residual ``ee - FK(q)`` when the run
   has ``ee``), then the shortlist and the motor-side fits (backlash, joint elasticity:
   :mod:`motor_side`, on the joints whose residual stands above the noise floor, or on the
   one joint that carries :data:`LONE_JOINT_SHARE` of the gap when nothing else replays it) are
   replayed open loop on the held-out blocks (:mod:`rollout`). Score: held-out gap ratio
   times ``1 + PENALTY k`` (k fitted parameters). ``none`` when no candidate shrinks the
   held-out gap by :data:`MIN_SHRINK` and the residual by :data:`MIN_RESIDUAL_DROP` (or
   significantly, :func:`drop_test`; a sensor bias also when its block-by-block estimates
   agree, :func:`bias_consistency`). ``all`` joints (delay, friction) only when at least two joints
   carry the effect significantly on their own (a delay stays on ``all`` when the per-joint
   tests' choice replays more than :data:`DELAY_MOVE_TOLERANCE` times worse).
3. How far: ``gap_before``/``gap_after``/``shrink`` on the held-out blocks (joint and,
   with ``ee``, end-effector prediction error), and the same for the best two-effect model
   found by forward selection (:func:`_second_effect`) when a second effect is significant
   (a motor-side second effect is fitted by simulation on top of the first; two
   residual-domain ones are replayed as fitted and jointly refitted, the better kept; an
   encoder offset after a flexible boom is tested on what the boom's deflection leaves of
   ``ee``). A spring
   that replays poorly, or one fitted where nothing is named, is refitted on top of the
   residual-domain effect it may have absorbed (:func:`_spring_pair`).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from simgap.models import load_robot
from simgap.models.robot import Robot
from simgap.sim2real import elastic
from simgap.sim2real.candidates import Candidate, enumerate_candidates
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.fit import (
    RATTLE_REL,
    Fit,
    fit_backlash,
    fit_backlash_rattle,
    fit_candidate,
    fit_delay,
    rattle_index,
    rattling,
)
from simgap.sim2real.motor_side import fit_joint_elasticity, true_problem
from simgap.sim2real.rollout import (
    HORIZON,
    Hypothesis,
    gap,
    metric_errors,
    metric_gap,
    quiet_mujoco,
    window_starts,
)
from simgap.sim2real.signals import (
    Signals,
    ee_explained,
    free_link,
    prepare,
    residual_noise_floor,
)
from simgap.sim2real.where import localise

#: Effects fitted in the residual domain (:func:`fit_candidate` refits them jointly).
RESIDUAL_EFFECTS = ("joint_friction", "payload", "sensor_bias", "actuator_delay")
#: Complexity penalty per fitted parameter on the score (relative).
PENALTY = 0.02
#: Shortlist size after the residual-domain screening.
SHORTLIST = 6
#: Thresholds for naming an effect rather than ``none``.
MIN_SHRINK = 0.15
MIN_RESIDUAL_DROP = 0.3
#: An effect is also named (shrink above 2 %) when on its own joints it removes
#: ``MIN_RESIDUAL_DROP`` of the held-out residual with t >= ``PAIR_MIN_T`` and
#: ``NAMED_MIN_EXCESS`` times the noise floor.
NAMED_MIN_EXCESS = 5.0
#: A sensor bias is also named (shrink above 2 %) when its estimate holds across the run: fitted
#: on each of ``BIAS_BLOCKS`` consecutive blocks, the estimates' Student's t is at least
#: ``BIAS_MIN_T``. A wrist encoder offset moves the dynamics by a gravity term far under the
#: noise (a few % of the gap) that is yet the same in every block; the 14 clean arm6 runs of
#: ``sim2real-check``: |t| < 8, its q5 offsets of 0.017-0.028 rad: |t| 100-270.
BIAS_BLOCKS = 10
BIAS_MIN_T = 30.0
#: A second-effect bias that only the block test finds must cut the first effect's held-out
#: gap by this share (as a single one must shrink the gap by 2 %). On what a payload leaves
#: (sim2real-check case 191) a 0.03 rad q5 offset gives |t| = 173; on what the first effect
#: leaves in 17 single-effect arm6 cases (friction, payload, delay, bias), every joint's
#: |t| <= 7.6.
BIAS_MIN_GAIN = 0.02
#: Second effect (forward selection): the ``PAIR_SHORTLIST`` best residual-domain fits on
#: what the first leaves are refitted jointly with it; one is significant when it removes
#: ``PAIR_MIN_DROP`` of the held-out residual left, with Student's t over the held-out
#: blocks of at least ``PAIR_MIN_T`` and ``PAIR_MIN_EXCESS`` times the noise floor; the
#: replayed pair must leave under ``PAIR_GAIN`` of the single's gap (an elastic boom as
#: the second: ``SECOND_EFFECT_GAIN``).
PAIR_SHORTLIST = 4
#: A joint refit that moves a first-effect parameter by more than this share (of the larger
#: of the two values) has the pair as first fitted replayed as well, the better kept.
REFIT_MOVED = 0.1
#: The delay's location from the per-joint tests replaces the best-replaying one unless its
#: held-out score is more than this factor worse.
DELAY_MOVE_TOLERANCE = 1.5
#: A joint carrying this share of the multi-step error (``where``) while nothing replays the
#: run has its transmission (joint elasticity, backlash) fitted even below the noise floor.
LONE_JOINT_SHARE = 0.85
#: Fewer held-out blocks than this (a run under ~15 s) are tested in quarter blocks.
MIN_TEST_BLOCKS = 5
PAIR_MIN_DROP = 0.2
PAIR_MIN_T = 3.0
PAIR_MIN_EXCESS = 1.0
PAIR_GAIN = 0.9
SECOND_EFFECT_GAIN = 0.75
#: A spring that shrinks the gap by less than this (or one fitted where nothing is named)
#: is refitted on top of the ``SPRING_PAIR_FITS`` best residual-domain candidates for what it
#: leaves (:func:`_spring_pair`).
SPRING_PAIR_BELOW = 0.5
SPRING_PAIR_FITS = 2
#: ... and only those that leave at most this share of the held-out residual on the other
#: joints (penalised score: a second effect must show there; each refit costs seconds).
SPRING_PAIR_RESIDUAL = 0.95
#: ... of the kinds that change the load a spring deflects under (in sim2real-independent
#: case 33 two delays fitted with the spring's joint left out replayed 1.2 and 5.6 times
#: worse than the nominal model, and their refits found nothing).
SPRING_PAIR_EFFECTS = ("payload", "sensor_bias")
#: A bias is seen on ``ee`` when it leaves at most ``EE_MAX_RATIO`` of the held-out kinematic
#: residual and removes ``EE_MIN_EXCESS`` times its noise floor.
EE_MAX_RATIO = 0.5
EE_MIN_EXCESS = 25.0
#: The rattle path (backlash from a decoupled encoder) is taken only when no residual-domain
#: candidate leaves less than this fraction of the held-out residual.
RATTLE_MAX_RESIDUAL = 0.5
#: Motor-side fits (backlash, joint elasticity; seconds of simulation each) are tried on a
#: joint only when its held-out residual's mean square exceeds this many noise floors
#: (clean runs: 1.2-1.7).
MOTOR_SIDE_EXCESS = 5.0
#: Effects whose encoder reads a motor coupled to an unmeasured link.
MOTOR_SIDE = ("backlash", "joint_elasticity")
#: The nominal model the diagnosis compares against, per robot (crane: rigid, no PCD).
NOMINAL_PARAMS: dict[str, dict[str, Any]] = {"crane": {"pcd": 0}}

GAP_METRIC_EE = (
    "root-mean-square, over all held-out windows and time steps, of the open-loop prediction "
    "error of the model started from the low-passed measured state and driven by the "
    "recorded commands for {h:g} s per window, taken over the joint positions (rad for "
    "hinges, m for slides) and the three world coordinates of the end effector (its error "
    "against the low-passed measured ee, m, divided by the robot's largest lever {lev:.3g} m "
    "per rad: the largest RMS |dFK/dq_j|) together; held-out data: every third block of "
    "{b:g} s of the run"
)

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


def _id_ratio(sig: Signals, target: np.ndarray, yhat: np.ndarray,
              cols: list[int] | None = None) -> float:
    """Held-out weighted residual left by ``yhat`` over ``target``'s (on ``cols``)."""
    te = sig.test
    if cols is not None:
        target, yhat = target[:, cols], yhat[:, cols]
    w = 1.0 / (sig.scale if cols is None else sig.scale[cols])
    before = np.sum((target[te] * w) ** 2)
    return float(np.sum(((target[te] - yhat[te]) * w) ** 2) / max(before, 1e-300))


def _entry(fit: Fit, score: float, **extra: Any) -> dict[str, Any]:
    return {"effect": fit.candidate.effect, "location": fit.candidate.location,
            "score": float(score), "parameters": fit.parameters, **extra}


def _test_blocks(sig: Signals) -> list[np.ndarray]:
    """Row indices of each contiguous held-out block."""
    rows = np.flatnonzero(sig.test)
    if rows.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(rows) > 1) + 1
    blocks = [b for b in np.split(rows, cuts) if b.size > 1]
    if len(blocks) < MIN_TEST_BLOCKS:
        # a short run: quarter blocks, so that the t statistic has some samples
        blocks = [p for b in blocks for p in np.array_split(b, 4) if p.size > 1]
    return blocks


def drop_test(sig: Signals, before: np.ndarray, after: np.ndarray,
              cols: np.ndarray | list[int] | None = None) -> tuple[float, float, float]:
    """Held-out significance of a residual reduction ``before -> after`` (both (T-1, n)).

    Returns:
        ``(relative, t, excess)``: the weighted sum of squares removed on ``cols`` over the
        one before; Student's t of the per-block reductions (held-out blocks are the
        samples); the mean square removed per row over the noise floor's
        (:func:`residual_noise_floor`) on those joints.

    """
    cols = np.arange(sig.n) if cols is None else np.asarray(cols, int)
    w = 1.0 / sig.scale[cols]
    blocks = _test_blocks(sig)
    d = np.array([np.sum((before[b][:, cols] * w) ** 2 - (after[b][:, cols] * w) ** 2)
                  for b in blocks])
    te = sig.test
    tot = float(np.sum((before[te][:, cols] * w) ** 2))
    rel = float(d.sum() / max(tot, 1e-300))
    sd = float(np.std(d, ddof=1)) if d.size > 1 else np.inf
    t = float(d.mean() / (sd / np.sqrt(d.size))) if sd > 0 else (np.inf if d.mean() > 0 else 0.0)
    floor = float(np.sum(residual_noise_floor(sig)[cols] * w**2))
    excess = float(d.sum() / te.sum() / max(floor, 1e-300))
    return rel, t, excess


def _significant(rel: float, t: float, excess: float) -> bool:
    return rel >= PAIR_MIN_DROP and t >= PAIR_MIN_T and excess >= PAIR_MIN_EXCESS


def bias_consistency(sig: Signals, fit: Fit, target: np.ndarray | None = None) -> float:
    """Student's t of a sensor bias fitted block by block (:data:`BIAS_BLOCKS`), 0 for others.

    Each block's estimate is the least-squares scale of the fit's linearised signature
    (``yhat / bias``) on that block's residual (train and held-out rows, normalised by the
    actuator scales); ``target``: the residual a first effect leaves (default: the run's).
    """
    if fit.candidate.effect != "sensor_bias" or fit.yhat is None:
        return 0.0
    b = float(fit.parameters.get("bias", 0.0))
    if b == 0.0 or not np.any(fit.yhat):
        return 0.0
    x = fit.yhat / b / sig.scale
    y = (sig.ef if target is None else target) / sig.scale
    rows = np.flatnonzero(sig.train | sig.test)
    est = []
    for block in np.array_split(rows, BIAS_BLOCKS):
        xx, yy = x[block].ravel(), y[block].ravel()
        den = float(xx @ xx)
        if den <= 0.0:
            return 0.0
        est.append(float(xx @ yy) / den)
    spread = float(np.std(est, ddof=1))
    return float(np.mean(est) / (spread / np.sqrt(len(est)))) if spread > 0 else 0.0


def _ee_significant(sig: Signals, fit: Fit, base: Fit | None = None,
                    ) -> tuple[bool, float, float]:
    """Whether ``fit`` (a sensor bias) explains the measured ``ee`` beyond its noise floor.

    With ``base``, the test is of ``fit`` added to ``base``'s bias against ``base`` alone,
    on what ``base``'s end-effector shift (:attr:`Fit.ee_shift`) leaves of the measured ee.
    """
    if not sig.has_ee or fit.candidate.effect != "sensor_bias" or fit.hypothesis.bias is None:
        return False, 1.0, 0.0
    b0 = base.hypothesis.bias if base is not None else None
    both = fit.hypothesis.bias if b0 is None else fit.hypothesis.bias + b0
    # after a flexible link, the offset is tested on what its deflection leaves of ee
    ratio, excess = ee_explained(sig, both, b0, base.ee_shift if base is not None else None)
    return bool(ratio <= EE_MAX_RATIO and excess >= EE_MIN_EXCESS), ratio, excess


def _replay_gap(sig: Signals, hyp: Hypothesis, starts: np.ndarray, horizon: int) -> float:
    """The held-out gap of ``hyp`` (:data:`GAP_METRIC_EE` with ``ee``, else :data:`GAP_METRIC`)."""
    return metric_gap(sig, hyp, starts, horizon)


def _own_columns(sig: Signals, fit: Fit) -> list[int]:
    """The joints a fitted candidate acts on (all of them for a body or ``all``)."""
    names = sig.nominal.robot.joint_names
    loc = fit.candidate.location
    return [names.index(loc)] if loc in names else list(range(sig.n))


def delay_location(sig: Signals, target: np.ndarray) -> tuple[str, list[dict[str, Any]]]:
    """``all`` or one joint for a delay, from per-joint delay fits and held-out tests.

    Each joint's delay is fitted alone and tested (:func:`drop_test` on its column); the
    delay is on ``all`` joints when at least two joints have a significant delay and
    their delays agree within one sample, else on the most significant joint.
    """
    names = sig.nominal.robot.joint_names
    rows = []
    for j, name in enumerate(names):
        f = fit_delay(sig, target, name)
        rel, t, excess = drop_test(sig, target, target - f.yhat, [j])
        rows.append({"joint": name, "delay": f.parameters["delay"], "relative": rel, "t": t,
                     "excess": excess, "significant": _significant(rel, t, excess)})
    sig_rows = [r for r in rows if r["significant"]]
    if len(sig_rows) >= 2:
        ks = np.array([r["delay"] for r in sig_rows]) / sig.dt
        if np.max(ks) - np.min(ks) <= 1.0 + 1e-9:
            return "all", rows
    best = max(rows, key=lambda r: (r["significant"], r["relative"]))
    return best["joint"], rows


def _tier(entry: tuple[Fit, float, float], rattler: str | None, free: set[str],
          gap_before: float) -> int:
    """Rank class of a scored candidate, before its score.

    0: with a rattling joint, a motor-side model at it (backlash, joint elasticity) or an
    elastic link, when it shrinks the gap; 2: backlash on a joint that does not rattle;
    1: everything else.
    """
    fit, _, g = entry
    c = fit.candidate
    if rattler is not None and g < gap_before and (
            c.effect == "link_elasticity"
            or (c.effect in MOTOR_SIDE and c.location == rattler)):
        return 0
    if c.effect == "backlash" and c.location not in free:
        return 2
    return 1


def _friction_single(sig: Signals, fit_all: Fit) -> str | None:
    """The one joint of a friction-on-every-joint fit that is significant, if only one is.

    Each joint's column of the fit is tested on its own (:func:`drop_test`); friction on
    ``all`` joints stands when at least two are significant.
    """
    names = sig.nominal.robot.joint_names
    rel = []
    for j in range(sig.n):
        only = np.zeros_like(sig.ef)
        only[:, j] = fit_all.yhat[:, j]
        r, t, excess = drop_test(sig, sig.ef, sig.ef - only, [j])
        rel.append((_significant(r, t, excess), r))
    if sum(ok for ok, _ in rel) >= 2:
        return None
    return names[max(range(sig.n), key=lambda j: rel[j])]


def diagnose(ds: Dataset, robot: Robot | None = None, two_effects: bool = True,
             ) -> dict[str, Any]:
    """The CONTRACTS section 6 JSON object for ``ds``.

    Runs with BLAS on one thread (restored after): its matrices are a few joints wide, where
    a threaded BLAS only spins (``sim2real-independent`` case 13 on 2 cores: 10.4 s CPU for
    7.8 s wall threaded, 6.7-7.2 s for both on one thread), and ``cpu_seconds`` is one core's.

    Args:
        ds: the run.
        robot: its nominal model (default :func:`nominal_robot` of ``ds.robot``).
        two_effects: also look for the best pair of effects.

    Raises:
        ValueError: for an unknown robot, a joint mismatch or too short a run.

    """
    # (MuJoCo's instability warnings are swallowed: a diverging replay of a wrong hypothesis
    # is an expected outcome, which the fits score as such)
    with threadpool_limits(limits=1, user_api="blas"), quiet_mujoco():
        return _diagnose(ds, robot, two_effects)


def _diagnose(ds: Dataset, robot: Robot | None, two_effects: bool) -> dict[str, Any]:
    t0 = time.process_time()
    robot = robot or nominal_robot(ds.robot)
    nominal = NominalModel(robot)
    sig = prepare(ds, nominal)
    where = localise(sig)
    horizon = int(round(HORIZON / sig.dt))
    test_starts = window_starts(sig, sig.test, horizon)
    if len(test_starts) < 3:
        raise ValueError("inconclusive: fewer than 3 held-out windows")
    gap_before = _replay_gap(sig, Hypothesis(), test_starts, horizon)

    fits: list[tuple[Fit, float]] = []
    for cand in enumerate_candidates(sig):
        if cand.effect == "backlash":
            continue
        f = fit_candidate(sig, cand)
        fits.append((f, _id_ratio(sig, sig.ef, f.yhat)))
    fits.sort(key=lambda p: p[1] * (1 + PENALTY * p[0].n_params))
    best_id = fits[0][1]
    short = [f for f, _ in fits[:SHORTLIST]]
    # A bias on a joint the dynamics hardly see, but the measured ee does.
    ee_sig = {id(f): _ee_significant(sig, f) for f, _ in fits}
    short += [f for f, _ in fits[SHORTLIST:] if ee_sig[id(f)][0]]
    # Motor-side effects (the encoder reads the motor, the link is not measured): fitted by
    # simulation from an observer's link estimate, on the joints with the largest residual
    # share, when the residual-domain candidates leave most of the residual unexplained or
    # the best of them is a bias or friction on such a joint (gear play on a loaded joint
    # looks like an encoder offset of half its width).
    shares = sorted(robot.joint_names, key=lambda n: -where["joints"][n]["share"])
    torque_hf, rel_hf = rattle_index(sig)
    where["rattle"] = {n: {"torque_fraction": float(a), "relative": float(b)}
                       for n, a, b in zip(robot.joint_names, torque_hf, rel_hf, strict=True)}
    # A rattling encoder (its side moves faster than the nominal load allows) is a motor
    # crossing its gear play freely; a joint whose encoder moves no faster than the others'
    # has no free play to show, and gear play there is not named (joint elasticity or a
    # bias, which it then equals, explain the same data).
    rattler = rattling(sig)
    free = {n for n, r in zip(robot.joint_names, rel_hf, strict=True) if r > RATTLE_REL}
    # Only joints whose held-out residual stands above the noise floor are worth a fit.
    excess = np.mean(sig.ef[sig.test] ** 2, axis=0) / np.maximum(residual_noise_floor(sig),
                                                                 1e-300)
    loud = [n for n in shares[:2] if excess[robot.joint_names.index(n)] > MOTOR_SIDE_EXCESS]
    lead = fits[0][0].candidate
    # Gear play where an encoder rattles, else on the loud joints whose encoder is fast;
    # joint elasticity at the rattling joint, else at the loudest one.
    play_joints: list[str] = []
    if rattler is not None:
        play_joints = [rattler]
    elif best_id > RATTLE_MAX_RESIDUAL or (
            lead.effect in ("sensor_bias", "joint_friction") and lead.location in loud):
        play_joints = [j for j in loud if j in free]
    short += [fit_backlash_rattle(sig, j) if j == rattler else fit_backlash(sig, j)
              for j in play_joints]
    spring_joints = ([rattler] if rattler is not None else
                     loud[:1] if best_id > RATTLE_MAX_RESIDUAL else [])
    if not elastic.applicable(robot):
        # (a robot with a flexible boom has its own elastic candidate, the PCD model below)
        short += [fit_joint_elasticity(sig, j) for j in spring_joints]

    pcd_fits: dict[int, elastic.PcdFit] = {}
    if elastic.applicable(robot):
        # A flexible boom: the seed's one-PCD model, fitted and replayed with its observer.
        pcd_fits[1] = elastic.fit_pcd(sig, 1)
        short.append(pcd_fits[1].fit)

    scored: list[tuple[Fit, float, float]] = []
    for f in short:
        g = _replay_gap(sig, f.hypothesis, test_starts, horizon)
        ratio = g / gap_before if gap_before > 0 else 1.0
        scored.append((f, ratio * (1 + PENALTY * f.n_params), g))
    scored.sort(key=lambda p: (_tier(p, rattler, free, gap_before), p[1]))
    best, best_score, best_gap = scored[0]
    lone = shares[0] if where["joints"][shares[0]]["share"] >= LONE_JOINT_SHARE else None
    if (lone is not None and best_gap > (1.0 - MIN_SHRINK) * gap_before
            and not elastic.applicable(robot)):
        # Nothing replays a gap that lies on one joint: its transmission is tried even where
        # its residual is at the noise floor (a stiff spring's resonance sits near the
        # residual's cutoff; a loaded play shows only in the replay).
        tried = {f.candidate for f in short}
        for cand in (Candidate("joint_elasticity", lone), Candidate("backlash", lone)):
            if cand in tried:
                continue
            f = (fit_joint_elasticity(sig, lone) if cand.effect == "joint_elasticity"
                 else fit_backlash(sig, lone))
            g = _replay_gap(sig, f.hypothesis, test_starts, horizon)
            entry = (f, g / gap_before * (1 + PENALTY * f.n_params), g)
            if g <= (1.0 - MIN_SHRINK) * gap_before and entry[1] < scored[0][1]:
                scored.insert(0, entry)
            else:
                scored.append(entry)
        best, best_score, best_gap = scored[0]
    delay_tests = None
    if best.candidate.effect == "actuator_delay":
        loc, delay_tests = delay_location(sig, sig.ef)
        if loc != best.candidate.location:
            # The per-joint tests move the delay unless their choice replays far worse (a
            # short run's few held-out blocks can leave a real delay's joints short of
            # significance while the replay of the delay on all of them is near exact).
            alt = fit_candidate(sig, Candidate("actuator_delay", loc))
            alt_gap = _replay_gap(sig, alt.hypothesis, test_starts, horizon)
            alt_score = alt_gap / gap_before * (1 + PENALTY * alt.n_params)
            if alt_score <= DELAY_MOVE_TOLERANCE * best_score:
                best, best_gap, best_score = alt, alt_gap, alt_score
                scored.insert(0, (best, best_score, best_gap))
            else:
                scored.insert(1, (alt, alt_score, alt_gap))
    if best.candidate == Candidate("joint_friction", "all"):
        single = _friction_single(sig, best)
        if single is not None:
            # Friction on one joint only, unless friction on every joint replays better by
            # more than its extra parameters cost (a short run's few held-out blocks can
            # leave every per-joint test short of significance).
            one = fit_candidate(sig, Candidate("joint_friction", single))
            one_gap = _replay_gap(sig, one.hypothesis, test_starts, horizon)
            one_score = one_gap / gap_before * (1 + PENALTY * one.n_params)
            if one_score <= best_score:
                best, best_gap, best_score = one, one_gap, one_score
                scored.insert(0, (best, best_score, best_gap))
            else:
                scored.insert(1, (one, one_score, one_gap))
    id_ratio = {id(f): r for f, r in fits}
    if best.yhat is not None:
        id_ratio.setdefault(id(best), _id_ratio(sig, sig.ef, best.yhat))
    ranking = [_entry(f, s, gap_after=g, residual_ratio=id_ratio.get(id(f)))
               for f, s, g in scored]
    ranking += [_entry(f, r, residual_ratio=r) for f, r in fits[SHORTLIST:]
                if not ee_sig[id(f)][0]]

    shrink = 1.0 - best_gap / gap_before if gap_before > 0 else 0.0
    best_ee = _ee_significant(sig, best)
    best_res = id_ratio.get(id(best), 1.0)
    own = (drop_test(sig, sig.ef, sig.ef - best.yhat, _own_columns(sig, best))
           if best.yhat is not None else (0.0, 0.0, 0.0))
    own_ok = own[0] >= MIN_RESIDUAL_DROP and own[1] >= PAIR_MIN_T and own[2] >= NAMED_MIN_EXCESS
    bias_t = bias_consistency(sig, best)
    named = (shrink >= MIN_SHRINK or (best_res <= 1 - MIN_RESIDUAL_DROP and shrink > 0.02)
             or ((best_ee[0] or own_ok or abs(bias_t) >= BIAS_MIN_T) and shrink > 0.02)
             or (_tier((best, best_score, best_gap), rattler, free, gap_before) == 0
                 and rattler is not None and shrink > 0.02))
    out: dict[str, Any] = {
        "robot": ds.robot,
        "effect": best.candidate.effect if named else "none",
        "location": best.candidate.location if named else "-",
        "parameters": best.parameters if named else {},
        "identifiable": best.identifiable if named else {},
        "gap_before": gap_before,
        "gap_after": best_gap if named else gap_before,
        "shrink": shrink if named else 0.0,
        "gap_metric": (GAP_METRIC_EE if sig.has_ee else GAP_METRIC).format(
            h=HORIZON, b=1.0, lev=sig.ee_lever),
        "ranking": ranking,
        "where": where,
        "notes": list(best.notes) if named else [],
    }
    if named and abs(bias_t) >= BIAS_MIN_T and shrink < MIN_SHRINK:
        out["notes"].append(
            f"the {best.candidate.location} offset moves the replay little ({shrink:.1%} of the "
            f"gap) but holds across the run: fitted on {BIAS_BLOCKS} blocks apart, Student's "
            f"t = {bias_t:.0f}")
    if delay_tests is not None:
        out["delay_location_tests"] = delay_tests
    if named and best.candidate.aliases:
        out["location_aliases"] = list(best.candidate.aliases)
        out["notes"].append(f"{best.candidate.location} and {', '.join(best.candidate.aliases)} "
                            "are the same point: the data cannot tell them apart")
    blind = [f.candidate.location for f, _ in fits
             if f.candidate.effect == "sensor_bias" and not f.identifiable["bias"]]
    if blind:
        out["not_identifiable"] = [f"sensor_bias:{j}" for j in blind]
        src = ("the dynamics and the measured end-effector position" if sig.has_ee else
               "the dynamics (the run has no 'ee' column to measure it kinematically)")
        out["notes"].append(f"an encoder offset on {', '.join(blind)} is not identifiable: "
                            f"{src} do not depend on it; such a bias would go undetected")
    if named and two_effects:
        pair, search, on_kept = _second_effect(
            sig, best, best_gap, fits, test_starts, horizon,
            pcd_fits[1].fit if 1 in pcd_fits else None, rattler, frozenset(free))
        out["two_effect_search"] = search
        if pair is not None:
            f1, f2, g2 = pair
            out["two_effect"] = {
                "effects": [_entry(f1, best_score), _entry(f2, g2 / gap_before)],
                "gap_after": g2, "shrink": 1.0 - g2 / gap_before,
            }
            if on_kept is not None:
                names = robot.joint_names
                kept = [n for n in names if n not in (rattler, best.candidate.location)]
                out["two_effect"]["notes"] = [
                    f"{f2.candidate.effect}:{f2.candidate.location} hardly moves the whole "
                    f"held-out gap, which {best.candidate.effect}:{best.candidate.location} "
                    f"holds; on the joints it leaves free ({', '.join(kept)}) the pair "
                    f"replays at {on_kept[1] / on_kept[0]:.1%} of its gap "
                    f"({on_kept[1]:.3g} against {on_kept[0]:.3g})"]
    spring = next(((f, g) for f, _, g in scored if f.candidate.effect == "joint_elasticity"),
                  None)
    if (two_effects and spring is not None and "two_effect" not in out
            and (not named or (best is spring[0] and shrink < SPRING_PAIR_BELOW))):
        pair, search = _spring_pair(sig, spring[0], spring[1], test_starts, horizon, rattler)
        out["two_effect_search"] = out.get("two_effect_search", []) + search
        if pair is not None:
            f1, f2, g2, alone = pair
            if not named:
                # the pair explains what neither fit alone did: the single finding is the
                # one of the two that replays better on its own
                one, one_gap = (f2, alone) if alone < spring[1] else spring
                named = True
                out.update(effect=one.candidate.effect, location=one.candidate.location,
                           parameters=one.parameters, identifiable=one.identifiable,
                           gap_after=one_gap, shrink=1.0 - one_gap / gap_before,
                           notes=list(one.notes) + out["notes"])
                out["notes"].append(
                    f"named as one of a pair: alone it shrinks the held-out gap by "
                    f"{1.0 - one_gap / gap_before:.1%}, with joint_elasticity:"
                    f"{f1.candidate.location} fitted on top of {f2.candidate.effect}:"
                    f"{f2.candidate.location} by {1.0 - g2 / gap_before:.1%}")
            out["two_effect"] = {
                "effects": [_entry(f1, g2 / gap_before), _entry(f2, alone / gap_before)],
                "gap_after": g2, "shrink": 1.0 - g2 / gap_before,
            }
    if named and best.candidate.effect == "link_elasticity":
        out["link_elasticity_pcds"] = _pcd_table(sig, pcd_fits, test_starts, horizon,
                                                 gap_before)
        out["tip_gap_metric"] = TIP_METRIC.format(f=elastic.FIT_FRACTION)
    if sig.qd_note is not None:
        out["notes"].append(sig.qd_note)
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
        g = gap_before if k == 0 else _replay_gap(sig, pf.fit.hypothesis, starts, horizon)
        rows.append({"k": k, "gap_after": g, "shrink": 1.0 - g / gap_before,
                     "tip_gap_m": pf.tip_gap, "parameters": pf.fit.parameters,
                     "nfev": pf.summary.get("nfev", 0)})
    return rows


def _residual_seconds(sig: Signals, first: Fit, rattler: str | None,
                      ) -> tuple[list[tuple[Fit, float]], list[int], np.ndarray, Signals]:
    """Every residual-domain candidate fitted to what ``first`` leaves, best first.

    A motor-side first effect has no residual-domain model: its joint's residual is left
    out of the fits (zero weight) and of the ranking, as a rattling joint's is, and its link
    angle is left free on the measured ``ee`` (:func:`.signals.free_link`: an encoder offset
    is fitted and tested on what that angle cannot explain); where that joint rattles, its
    link motion is left free in the joint forces too.

    Returns:
        ``([(fit, held-out residual ratio on the kept joints)], kept joints, target, the
        signals the fits saw)``.

    """
    motor = first.candidate.effect in MOTOR_SIDE
    skip = {rattler} | ({first.candidate.location} if motor else set())
    cols = [j for j, n in enumerate(sig.nominal.robot.joint_names) if n not in skip]
    fit_sig = sig
    if motor:
        masked = np.array([n in skip for n in sig.nominal.robot.joint_names])
        fit_sig = free_link(sig, first.candidate.location,
                            forces=first.candidate.location == rattler)
        fit_sig.scale = np.where(masked, np.inf, sig.scale)
    same = (first.candidate.effect, first.candidate.location)
    base = first.yhat if first.yhat is not None else np.zeros_like(sig.ef)
    target = fit_sig.ef - base
    tried = []
    for cand in enumerate_candidates(sig):
        if cand.effect == "backlash" or (cand.effect, cand.location) == same:
            continue
        if first.candidate.location == "all" and cand.effect == first.candidate.effect:
            continue
        if cand.location == "all" and cand.effect == first.candidate.effect:
            continue
        f = fit_candidate(fit_sig, cand, target)
        r = _id_ratio(fit_sig, target, f.yhat, cols) if cols else 1.0
        tried.append((f, r))
    tried.sort(key=lambda p: p[1] * (1 + PENALTY * p[0].n_params))
    return tried, cols, target, fit_sig


def _spring_pair(sig: Signals, spring: Fit, spring_gap: float, starts: np.ndarray,
                 horizon: int, rattler: str | None,
                 ) -> tuple[tuple[Fit, Fit, float, float] | None, list[dict[str, Any]]]:
    """A spring refitted on top of the second effect it may have absorbed.

    A payload's gravity load deflects a transmission as a stiffer or softer spring would,
    so a spring fitted alone can take the payload's share and replay neither well
    (sim2real-check cases 10, 74). The residual-domain candidates are fitted with the
    spring's joint left out (:func:`_residual_seconds`); on each of the
    :data:`SPRING_PAIR_FITS` best payloads or offsets (:data:`SPRING_PAIR_EFFECTS`; that
    score under :data:`SPRING_PAIR_RESIDUAL`) the spring is fitted again by simulation, its
    line searches in the first fit's mode and the grid's.
    A pair is kept when it replays under :data:`SECOND_EFFECT_GAIN` of the spring's gap and
    of the second's own, and under :data:`PAIR_GAIN` of the refitted spring's without the
    second (the bar of a residual-domain second effect).

    Returns:
        ``((spring refitted, second, pair gap, second's own gap) or None, the search log)``.

    """
    joint = spring.candidate.location
    tried, _, _, _ = _residual_seconds(sig, spring, rattler)
    tried = [(f, r) for f, r in tried if f.candidate.effect in SPRING_PAIR_EFFECTS]
    best: tuple[Fit, Fit, float, float] | None = None
    log: list[dict[str, Any]] = []
    for f2, ratio in tried[:SPRING_PAIR_FITS]:
        if ratio * (1 + PENALTY * f2.n_params) > SPRING_PAIR_RESIDUAL:
            break  # (sorted by that score) nothing left for a second effect to explain
        alone = _replay_gap(sig, f2.hypothesis, starts, horizon)
        f1 = fit_joint_elasticity(sig, joint, f2.hypothesis, prior_mode=spring.mode)
        g = _replay_gap(sig, f1.hypothesis, starts, horizon)
        # the refitted spring without the second: a better spring alone is no pair
        bare = _replay_gap(sig, true_problem(sig, f1.effect).true_hypothesis(f1.mode),
                           starts, horizon)
        log.append({"effect": f2.candidate.effect, "location": f2.candidate.location,
                    "under": f"joint_elasticity:{joint}", "alone_gap": alone, "gap_after": g,
                    "spring": f1.parameters, "mode": f1.mode, "spring_alone_gap": bare})
        if (g < SECOND_EFFECT_GAIN * min(spring_gap, alone) and g < PAIR_GAIN * bare
                and (best is None or g < best[2])):
            best = (f1, f2, g, alone)
    return best, log


def _moved(before: dict[str, float], after: dict[str, float]) -> bool:
    """Whether a refit moved any parameter by more than :data:`REFIT_MOVED` of its size."""
    return any(abs(after[k] - v) > REFIT_MOVED * max(abs(v), abs(after[k]))
               for k, v in before.items() if k in after)


def _pair_entry(sig: Signals, f1: Fit, f2: Fit, target: np.ndarray, cols: list[int],
                motor: bool, fit_sig: Signals) -> dict[str, Any]:
    """Significance of ``f2`` on top of ``f1`` (``target``: what the first effect leaves).

    ``strong``: a held-out drop on ``f2``'s own joints (:func:`drop_test`) or a bias seen on
    ``ee``, both tested on ``fit_sig``, the signals the candidates were fitted on (after a
    motor-side effect, on what its joint's free link motion leaves,
    :func:`.signals.free_link`; where that frees the joint forces, on every kept joint);
    ``significant``: that, or a bias whose estimate holds block by block.
    """
    pair_hat = (f1.yhat if f1.yhat is not None else 0.0) + f2.yhat
    # where a link angle is free (:func:`.signals.free_link`) a signature spreads over joints
    own = cols if fit_sig.free_dirs is not None else [
        j for j in _own_columns(sig, f2) if j in cols]
    rel, t, excess = (drop_test(fit_sig, target, fit_sig.ef - pair_hat, own) if own
                      else (0, 0, 0))
    ee_ok, ee_ratio, ee_excess = _ee_significant(fit_sig, f2, f1)
    # an offset that holds block by block on what a residual-domain first effect leaves
    # (a wrist offset's gravity term, far under the noise): as for a single bias
    block_t = 0.0 if motor else bias_consistency(sig, f2, sig.ef - (
        f1.yhat if f1.yhat is not None else 0.0))
    strong = _significant(rel, t, excess) or ee_ok
    return {"effect": f2.candidate.effect, "location": f2.candidate.location,
            "relative_drop": rel, "t": t, "excess": excess, "ee_ratio": ee_ratio,
            "ee_excess": ee_excess, "block_t": block_t, "strong": strong,
            "significant": strong or abs(block_t) >= BIAS_MIN_T}


def _second_effect(sig: Signals, first: Fit, first_gap: float, fits: list[tuple[Fit, float]],
                   starts: np.ndarray, horizon: int, elastic_fit: Fit | None = None,
                   rattler: str | None = None, free: frozenset[str] = frozenset(),
                   ) -> tuple[tuple[Fit, Fit, float] | None, list[dict[str, Any]],
                              tuple[float, float] | None]:
    """Forward selection of a second effect on top of ``first``.

    Every residual-domain candidate is fitted to what ``first`` leaves; the best few are
    refitted jointly with ``first`` (alternating refits, both residual-domain models; where
    that moves ``first`` by over :data:`REFIT_MOVED`, the pair as first fitted is tried too),
    kept only when they remove a significant part of the held-out residual on the joints
    they act on (:func:`drop_test`: relative drop, t over held-out blocks, excess over
    the noise floor;
    a bias seen on ``ee``, after a flexible boom on what its deflection leaves of it:
    :func:`_ee_significant`), and the pair is replayed: it must
    leave under ``PAIR_GAIN`` of ``first``'s held-out gap. After a residual-domain first
    effect a bias whose estimate holds block by block on what the first leaves
    (:func:`bias_consistency`) is kept too when the pair cuts that gap by
    :data:`BIAS_MIN_GAIN`. ``elastic_fit`` (the crane's
    one-PCD model) is also tried. A rattling joint's own residual is left out of the tests.
    After a residual-domain first effect, the joint it leaves loudest (over
    ``MOTOR_SIDE_EXCESS`` noise floors; not one whose friction the first effect is) gets a
    motor-side fit on top of it (joint elasticity; gear play too where its encoder moves
    freely, ``free``), kept when the pair replays under ``SECOND_EFFECT_GAIN`` of
    ``first``'s gap.

    After a motor-side first effect the candidates are fitted and tested on what its free
    link motion leaves (:func:`.signals.free_link`; in the joint forces too where its joint
    rattles), and after one on a rattling joint a strong pair that does not pass
    ``PAIR_GAIN`` of the whole gap is kept when it passes it on the kept joints' replay
    alone (the rattling joint and the end effector left out: a motor rattling in its play
    holds them whatever is added), unless another pair passes on the whole gap.

    Returns:
        ``((first refitted, second, pair gap) or None, the search log, (first's, the
        pair's) gap on the kept joints where the pair was kept on them, else None)``.

    """
    motor = first.candidate.effect in MOTOR_SIDE
    tried, cols, target, fit_sig = _residual_seconds(sig, first, rattler)
    shortlist = [f for f, _ in tried[:PAIR_SHORTLIST]]
    shortlist += [f for f, _ in tried[PAIR_SHORTLIST:] if _ee_significant(fit_sig, f, first)[0]
                  or (not motor and abs(bias_consistency(sig, f, target)) >= BIAS_MIN_T)]
    log: list[dict[str, Any]] = []
    best: tuple[Fit, Fit, float] | None = None
    best_pen = np.inf
    # after gear play on a rattling joint, a pair may replay better only on the kept joints
    kept: tuple[Fit, Fit, float, tuple[float, float]] | None = None
    kept_pen = np.inf
    kept_gate = motor and bool(cols) and first.candidate.location == rattler
    first_kept: float | None = None  # replayed when a pair first needs it
    for f2_0 in shortlist:
        pairs = [(first, f2_0)]
        if first.yhat is not None and first.candidate.effect in RESIDUAL_EFFECTS:
            # joint refit of two residual-domain models: alternate once more. Where the
            # refit moves the first effect (:data:`REFIT_MOVED`), the pair as fitted is
            # replayed too: a residual-domain refit can trade one effect's share for the
            # other's (a viscous friction and a delay both lag the torque: sim2real-check
            # case 45's refit took q2's viscous friction from 0 to 9 kN m s/rad, moved a
            # delay on all joints to 12 ms and replayed 1.26 times worse than before it).
            f1 = fit_candidate(sig, first.candidate, sig.ef - f2_0.yhat)
            if f1.yhat is not None:
                refit = (f1, fit_candidate(sig, f2_0.candidate, sig.ef - f1.yhat))
                # a refit that kept the first effect is the only pair replayed
                pairs = [*pairs, refit] if _moved(first.parameters, f1.parameters) else [refit]
        entry: dict[str, Any] = {}
        for f1, f2 in pairs:
            e = _pair_entry(sig, f1, f2, target, cols, motor, fit_sig)
            strong = e.pop("strong")
            if e["significant"]:
                err = metric_errors(sig, f1.hypothesis.combine(f2.hypothesis), starts, horizon)
                g = gap(err)
                e["gap_after"] = g
                pen = g * (1 + PENALTY * f2.n_params)
                gain = PAIR_GAIN if strong else 1.0 - BIAS_MIN_GAIN
                if g < gain * first_gap and (best is None or pen < best_pen):
                    best, best_pen = (f1, f2, g), pen
                elif strong and kept_gate:
                    # a motor rattling in its play, which no replay follows, can hold the
                    # gap (its joint and the end effector it moves) whatever else is added:
                    # a strong second effect is judged on the joints its link leaves free
                    # (sim2real-check case 24: q1 play, 1.36 kg payload on link5)
                    if first_kept is None:
                        first_kept = gap(metric_errors(sig, first.hypothesis, starts,
                                                       horizon)[:, :, cols])
                    gk = gap(err[:, :, cols])
                    e["kept_gap_after"], e["kept_gap_first"] = gk, first_kept
                    pk = gk * (1 + PENALTY * f2.n_params)
                    if gk < PAIR_GAIN * first_kept and pk < kept_pen:
                        kept, kept_pen = (f1, f2, g, (first_kept, gk)), pk
            if not entry or e.get("gap_after", np.inf) < entry.get("gap_after", np.inf):
                entry = e
        log.append(entry)
    names = sig.nominal.robot.joint_names
    if not motor and not elastic.applicable(sig.nominal.robot):
        left = (np.mean(target[sig.test] ** 2, axis=0)
                / np.maximum(residual_noise_floor(sig), 1e-300))
        loudest = names[int(np.argmax(left))]
        # what a friction law leaves on its own joint is as likely its shape's error (a
        # Stribeck dip, a smoother sign) as a transmission: the spring's damping would fit it
        own_friction = (first.candidate.effect == "joint_friction"
                        and first.candidate.location in (loudest, "all"))
        if (float(np.max(left)) > MOTOR_SIDE_EXCESS and loudest != rattler
                and not own_friction):
            seconds = [fit_joint_elasticity(sig, loudest, first.hypothesis)]
            if loudest in free:
                seconds.append(fit_backlash(sig, loudest, first.hypothesis))
            for f2 in seconds:  # their hypotheses replay the first effect too
                g = _replay_gap(sig, f2.hypothesis, starts, horizon)
                log.append({"effect": f2.candidate.effect, "location": loudest,
                            "excess": float(np.max(left)), "gap_after": g})
                pen = g * (1 + PENALTY * f2.n_params)
                if g < SECOND_EFFECT_GAIN * first_gap and (best is None or pen < best_pen):
                    best, best_pen = (first, f2, g), pen
    on_kept = None
    if best is None and kept is not None:
        best, on_kept = kept[:3], kept[3]
    if elastic_fit is not None and first.candidate.effect != "link_elasticity":
        g = _replay_gap(sig, first.hypothesis.combine(elastic_fit.hypothesis), starts, horizon)
        log.append({"effect": "link_elasticity", "location": elastic_fit.candidate.location,
                    "gap_after": g})
        if g < SECOND_EFFECT_GAIN * first_gap and (best is None or g < best[2]):
            best, on_kept = (first, elastic_fit, g), None
    return best, log, on_kept
