"""``diagnose(dataset)``: where the gap lies, which effect explains it, how far it shrinks.

The pipeline, each stage a function with one data type in and one out:

1. :func:`prepare_run` (``Dataset -> Run``): the nominal model (``meta.robot_params``), the
   residuals, the train / validation / test blocks, the nominal model's replays.
2. :func:`locate` (``Run -> dict``): where the gap is, per joint and regime (:mod:`.where`).
3. :func:`screen` (``Run -> list[Screened]``): every residual-domain candidate of the
   registry (:mod:`.registry`) fitted on the training blocks with the nominal model's
   inertial tolerance (:mod:`.nuisance`), and tested on the validation blocks: its
   tolerance test (do its parameters stand out against what a few percent of mass error
   and the noise would fit?), its residual test (does it remove the validation residual
   above the noise?) and, for an encoder offset with ``ee``, the kinematic test.
4. :func:`fit_candidates` (``Run, list[Screened] -> list[Fit]``): the screening's shortlist
   plus the simulation-domain candidates where the residual points to them: the motor-side
   transmissions (backlash, joint elasticity; from a link-side encoder where the run has
   one) at the joints the best residual-domain candidate leaves loudest; with a measured
   ``ee``, the transmissions whose link lag the kinematic residual shows (:mod:`.ee_side`);
   the flexible boom.
5. :func:`score_candidates` (``Run, fits -> list[Scored]``): each replayed open loop on the
   validation windows; one score (:func:`.scoring.score`); supported when its tolerance
   test passes and a replay, residual or kinematic test passes at ``cfg.alpha`` (divided
   by the number of candidates) with a relevant effect size; a transmission proposed from
   ``ee`` only when its own kinematic test passes.
6. :func:`select` (``Run, list[Scored] -> Choice``): the best supported candidate, or
   ``none``; the generic residual model (:mod:`.generic`) is scored the same way, and when
   the vocabulary explains less than ``cfg.explained_share`` of what it explains, the
   answer is ``unexplained`` (with the best candidate it rejected). A candidate with more
   parameters than a supported simpler one must beat it on the validation windows' replay
   or, with ``ee``, on their kinematic residual (:func:`parsimonious`).
7. :func:`add_second_effect` (``Run, Choice -> Choice``): forward selection of a second
   effect on top of the first, with the same tests on what the first leaves.
8. :func:`report` (``Run, Choice, where -> dict``): the CONTRACTS section 6 object, its
   gaps and shrink measured on the test blocks, which no choice above has seen.

Every tunable number is a :class:`~simgap.sim2real.config.DiagnosisConfig` field. A run of
the omni robot (a mobile base: its gap is in how the wheels carry it) goes through the same
stages specialised to wheel slip, :mod:`simgap.sim2real.wheels`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from simgap.models import load_robot
from simgap.models.effects.base import Effect
from simgap.models.omni_dual_arm.robot import OmniDualArmRobot
from simgap.models.robot import Robot
from simgap.sim2real import ee_side, elastic, link_side, registry
from simgap.sim2real.candidates import Candidate, Fit
from simgap.sim2real.config import DiagnosisConfig
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.fit import rattle_index, rattling
from simgap.sim2real.generic import GROUPS, fit_generic
from simgap.sim2real.nuisance import null_fit
from simgap.sim2real.numbers import plain as _plain
from simgap.sim2real.numbers import round_to_interval
from simgap.sim2real.rollout import (
    Hypothesis,
    gap,
    metric_errors,
    quiet_mujoco,
    window_starts,
)
from simgap.sim2real.scoring import (
    ReplayTest,
    ResidualTest,
    kinematic_test,
    replay_test,
    residual_test,
    score,
)
from simgap.sim2real.signals import (
    Signals,
    free_link,
    kinematic_rows,
    prepare,
    residual_noise_floor,
)
from simgap.sim2real.wheels import diagnose_wheels
from simgap.sim2real.where import localise

GAP_METRIC_EE = (
    "root-mean-square, over all test windows and time steps, of the open-loop prediction "
    "error of the model started from the low-passed measured state and driven by the "
    "recorded commands for {h:g} s per window, taken over the joint positions (rad for "
    "hinges, m for slides) and the three world coordinates of the end effector (its error "
    "against the low-passed measured ee, m, divided by the robot's largest lever {lev:.3g} m "
    "per rad: the largest RMS |dFK/dq_j|) together; test data: every fourth block of "
    "{b:g} s of the run, which no choice of the diagnosis saw"
)
GAP_METRIC = (
    "root-mean-square, over all test windows, time steps and joints, of the open-loop "
    "position prediction error (rad for hinges, m for slides) of the model started from the "
    "low-passed measured state and driven by the recorded commands for {h:g} s per window; "
    "test data: every fourth block of {b:g} s of the run, which no choice of the diagnosis saw"
)
TIP_METRIC = (
    "tip_gap_m: RMS gripper position error (m) of the k-PCD model's observer replay (recorded "
    "commands plus a stiff PD onto the measured q1 q2 q3) against the recorded ee, over the "
    "part of the run after the first {f:.0%} (the part the PCD parameters are fitted on)"
)
MOTOR_SIDE = ("backlash", "joint_elasticity")


def nominal_robot(ds: Dataset | str, params: dict[str, Any] | None = None) -> Robot:
    """The nominal model of a run: ``load_robot(ds.robot, **ds.robot_params)``.

    Raises:
        ValueError: for an unknown robot or parameter.

    """
    if isinstance(ds, str):
        return load_robot(ds, **(params or {}))
    return load_robot(ds.robot, **ds.robot_params)


# ---- 1. the run ----------------------------------------------------------------------------
@dataclass
class Run:
    """A run prepared for the stages: signals, windows and the nominal model's replays."""

    sig: Signals
    robot: Robot
    nominal_params: dict[str, Any]
    val: np.ndarray
    test: np.ndarray
    null_val: np.ndarray
    null_test: np.ndarray
    null_resid: np.ndarray
    rattler: str | None
    free: set[str]
    #: validation replay errors per fit (``id``), each hypothesis replayed once
    replays: dict[Any, np.ndarray] = field(default_factory=dict)

    @property
    def cfg(self) -> DiagnosisConfig:
        """The diagnosis' settings."""
        return self.sig.cfg

    @property
    def horizon(self) -> int:
        """Samples per replay window."""
        return self.sig.horizon


def prepare_run(ds: Dataset, robot: Robot | None = None,
                cfg: DiagnosisConfig | None = None) -> Run:
    """Stage 1: the nominal model, signals, windows and the nominal model's replays.

    Raises:
        ValueError: for an unknown robot, a model with unmeasured joints, a joint
            mismatch or too short a run.

    """
    cfg = cfg or DiagnosisConfig()
    params = ds.robot_params
    robot = robot or nominal_robot(ds)
    try:
        nominal = NominalModel(robot)
    except ValueError as err:
        raise ValueError(f"{err}; a {ds.robot!r} file names its nominal model in meta "
                         f"'robot_params' (got {params or 'none: load_robot defaults'})") from None
    sig = prepare(ds, nominal, cfg)
    h = sig.horizon
    val, test = window_starts(sig, sig.val, h), window_starts(sig, sig.test, h)
    if len(val) < 3 or len(test) < 3:
        raise ValueError("inconclusive: fewer than 3 validation or test windows")
    null_val = metric_errors(sig, Hypothesis(), val, h)
    null_test = metric_errors(sig, Hypothesis(), test, h)
    _, rel = rattle_index(sig)
    free = {n for n, r in zip(robot.joint_names, rel, strict=True) if r > cfg.rattle_rel}
    return Run(sig, robot, params, val, test, null_val, null_test, sig.ef - null_fit(sig),
               rattling(sig), free)


def disturbance_reference(run: Run, base: Fit | None = None,
                          lookback: int | None = None) -> np.ndarray:
    """Validation replay errors of ``base`` (or the nominal model), seeing the past.

    The reference has the same access to the past as a model whose hidden state (a
    transmission's link side, a boom's deflection) starts each window from the run before
    it: that state can carry any slow disturbance, whatever the model's physics. The fair
    reference is the model it is compared with, driven over each window by the constant
    force that the residual it leaves had over the ``lookback`` samples before (a
    disturbance observer's estimate; default one window, as an observer has seen; a
    pre-rolled start has seen ``cfg.preroll_s``).
    """
    sig, h = run.sig, run.horizon
    back = h if lookback is None else max(int(lookback), 1)
    key = ("reference", id(base), back)
    if key not in run.replays:
        left = sig.ef - (0.0 if base is None or base.yhat is None else base.yhat)
        add = np.zeros_like(sig.dataset.u)
        for s in run.val:
            add[s:s + h] = -np.mean(left[max(s - back, 0):s], axis=0)
        hyp = Hypothesis(u_add=add) if base is None else base.hypothesis.combine(
            Hypothesis(u_add=add))
        run.replays[key] = metric_errors(sig, hyp, run.val, h)
    return run.replays[key]


def validation_errors(run: Run, fit: Fit) -> np.ndarray:
    """``fit``'s validation replay errors (W, h, n [+ 3]), replayed once per fit."""
    key = id(fit)
    if key not in run.replays:
        run.replays[key] = metric_errors(run.sig, fit.hypothesis, run.val, run.horizon)
    return run.replays[key]


# ---- 2. where ------------------------------------------------------------------------------
def locate(run: Run) -> dict[str, Any]:
    """Stage 2: the per-joint, per-regime breakdown of the nominal model's gap."""
    where = localise(run.sig)
    torque, rel = rattle_index(run.sig)
    where["rattle"] = {n: {"torque_fraction": float(a), "relative": float(b)}
                       for n, a, b in zip(run.robot.joint_names, torque, rel, strict=True)}
    return where


# ---- 3. screening --------------------------------------------------------------------------
@dataclass
class Screened:
    """A residual-domain fit, its training evidence and its validation tests.

    ``train_drop``: the share of the training residual's energy above the noise floor, on
    every joint, that it removes (what the shortlist is chosen on); ``residual``,
    ``kinematic``: the validation tests against what it is compared with.
    """

    fit: Fit
    residual: ResidualTest
    tolerance_p: float
    kinematic: ResidualTest | None = None
    train_drop: float = 0.0


def own_columns(sig: Signals, cand: Candidate) -> list[int]:
    """The joints a candidate acts on (all of them for a body, ``all`` or ``world``)."""
    names = sig.nominal.robot.joint_names
    return [names.index(cand.location)] if cand.location in names else list(range(sig.n))


def _after(sig: Signals, target: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """What a signature leaves of ``target``, with the inertial tolerance refitted on top."""
    left = target - yhat
    return left - null_fit(sig, left)


def _screened(sig: Signals, f: Fit, target: np.ndarray,
              base_bias: np.ndarray | None = None, shift: np.ndarray | None = None,
              ) -> Screened:
    """Validation tests of ``f`` fitted to ``target``, the nuisance fitted alongside it.

    Tests ``target`` without and with ``f``'s signature.
    """
    nuisance = f.nuisance if f.nuisance is not None else null_fit(sig, target - f.yhat)
    before = target - nuisance
    after = before - f.yhat
    cols = own_columns(sig, f.candidate)
    res = residual_test(sig, before, after, cols, sig.val)
    # on every joint, so that one joint's candidate and a body's rank on one scale
    train = residual_test(sig, before, after, list(range(sig.n)), sig.train).drop
    kin = None
    if f.candidate.effect == "sensor_bias" and sig.has_ee and f.hypothesis.bias is not None:
        both = f.hypothesis.bias + (0.0 if base_bias is None else base_bias)
        ref, new = kinematic_rows(sig, base_bias, shift), kinematic_rows(sig, both, shift)
        kin = kinematic_test(sig, ref, new, sig.val)
        train = max(train, kinematic_test(sig, ref, new, sig.train).drop)
    return Screened(f, res, float(f.test.get("p", 1.0)), kin, train)


def screen(run: Run) -> list[Screened]:
    """Stage 3: every residual-domain candidate, fitted and tested on the validation blocks."""
    sig = run.sig
    return [_screened(sig, registry.fit_candidate(sig, c), sig.ef)
            for c in registry.residual_candidates(sig)]


# ---- 4. fits -------------------------------------------------------------------------------
def _level(run: Run, count: int) -> float:
    """The level of one of ``count`` tests of a family: ``alpha / count`` (Bonferroni)."""
    return run.cfg.alpha / max(count, 1)


def _passes(run: Run, s: Screened, level: float) -> bool:
    """Whether a screened fit stands out and removes a relevant share of the residual."""
    cfg = run.cfg
    residual = s.residual.p < level and s.residual.drop >= cfg.min_residual_drop
    kinematic = (s.kinematic is not None and s.kinematic.p < level
                 and s.kinematic.drop >= cfg.min_residual_drop)
    return s.tolerance_p < level and (residual or kinematic)


def shortlist(run: Run, screened: list[Screened]) -> list[Screened]:
    """The residual candidates worth a replay, chosen on training evidence alone.

    Those whose tolerance test passes first, then by the share of the training residual
    they remove; ``cfg.shortlist`` of them.
    """
    level = _level(run, len(screened))
    ranked = sorted(screened, key=lambda s: (s.tolerance_p >= level or s.train_drop <= 0,
                                            -s.train_drop))
    return ranked[:run.cfg.shortlist]


def motor_joints(run: Run, left: np.ndarray, replayed: np.ndarray,
                 base: Fit | None = None) -> list[str]:
    """Joints whose transmission is worth a simulation fit, most suspect first.

    Given what the best residual-domain candidate leaves (``left``, the residual;
    ``replayed``, its validation replay errors):

    * the rattling joint (its encoder moves faster than any torque moves the nominal link);
    * the joints whose residual still exceeds ``cfg.motor_excess`` noise floors once the
      generic model, with the accelerations as features, has taken what is a static
      function of the measured state (a friction law's shape, a ripple, a sampling
      artefact): a transmission's deflection leaves a *dynamic* residual;
    * the joint holding most (over half) of the replay error left, where that error is
      dynamic: a disturbance observer on ``base`` (:func:`disturbance_reference`) leaves
      over half of it (a stiff spring or a loaded play moves the replay more than the
      residual; a slow torque error, which the observer takes, is none).

    Only joints where the candidate leaves over ``cfg.motor_replay_left`` of the nominal
    model's replay error; at most ``cfg.motor_joints``.
    """
    sig, cfg = run.sig, run.cfg
    names = run.robot.joint_names
    floor = np.maximum(residual_noise_floor(sig), 1e-300)
    out = [run.rattler] if run.rattler else []
    left_ms = np.mean(replayed[:, :, :sig.n] ** 2, axis=(0, 1))
    null_ms = np.mean(run.null_val[:, :, :sig.n] ** 2, axis=(0, 1))
    keep = np.sqrt(left_ms / np.maximum(null_ms, 1e-300)) > cfg.motor_replay_left
    excess = np.mean(left[sig.val] ** 2, axis=0) / floor
    if np.any((excess > cfg.motor_excess) & keep):
        dynamic = left - fit_generic(sig, left, acceleration=True).yhat
        excess = np.minimum(excess, np.mean(dynamic[sig.val] ** 2, axis=0) / floor)
        out += [names[j] for j in np.argsort(-excess) if excess[j] > cfg.motor_excess
                and keep[j]]
    share = left_ms / max(float(left_ms.sum()), 1e-300)
    j = int(np.argmax(share))
    if share[j] > 0.5 and keep[j]:
        slow = np.mean(disturbance_reference(run, base)[:, :, j] ** 2)
        if slow > 0.25 * left_ms[j]:  # the observer leaves over half of its RMS
            out.append(names[j])
    return list(dict.fromkeys(out))[:cfg.motor_joints]


def _transmissions(run: Run, joints: list[str], base: Hypothesis | None = None) -> list[Fit]:
    """Spring and play fits at ``joints`` on top of ``base``.

    A play is fitted where the encoder moves freely (the joint rattles) or where
    ``cfg.play_everywhere`` says so. A joint with a link-side encoder gets its transmission
    measured instead (:mod:`.link_side`).
    """
    sig = run.sig
    linked = set(link_side.link_joints(sig))
    out: list[Fit] = []
    for j in joints:
        if j in linked and base is None:
            f = link_side.link_fit(sig, j)
            if f is not None:
                out.append(f)
            continue
        out.append(registry.fit_candidate(sig, Candidate("joint_elasticity", j), None, base))
        if run.cfg.play_everywhere or j in run.free or j == run.rattler:
            out.append(registry.fit_candidate(sig, Candidate("backlash", j), None, base))
    return out


def fit_candidates(run: Run, screened: list[Screened]) -> tuple[list[Fit], dict[str, Any]]:
    """Stage 4: the shortlist of residual fits and the simulation-domain fits.

    The transmissions seen through ``ee`` (:mod:`.ee_side`) come with a kinematic test
    each, appended to ``screened`` (whose size is the level's divisor).

    Returns:
        ``(fits, log)``: the fits to replay and what was tried where (for the JSON).

    """
    sig = run.sig
    short = shortlist(run, screened)
    # the lead: the shortlisted candidate that replays the validation windows best
    null = gap(run.null_val)
    lead = min(short, key=lambda s: score(gap(validation_errors(run, s.fit)) / null,
                                          s.fit.n_params, run.cfg.penalty), default=None)
    if lead is not None and gap(validation_errors(run, lead.fit)) < null:
        joints = motor_joints(run, _after(sig, sig.ef, lead.fit.yhat),
                              validation_errors(run, lead.fit), lead.fit)
    else:
        joints = motor_joints(run, run.null_resid, run.null_val)
    fits = [s.fit for s in short] + _transmissions(run, joints)
    seen, deflections = ee_side.ee_fits(sig, exclude=set(link_side.link_joints(sig)))
    fits += [f for f, _ in seen]
    # their kinematic tests join the screening's family (the level divides by it); no
    # tolerance test (p = 0): no inertial error of the nominal model moves ee - FK(q)
    screened += [Screened(f, ResidualTest(0.0, 0.0, 1.0, 0.0), 0.0, kin) for f, kin in seen]
    for cand in registry.model("link_elasticity").locations(sig):
        fits.append(registry.fit_candidate(sig, cand))
    return fits, {"motor_side_joints": joints,
                  "link_encoders": link_side.link_joints(sig),
                  "ee_deflections": deflections.as_dict() if deflections else None,
                  "ee_transmissions": [f.key for f, _ in seen],
                  "shortlist": [s.fit.key for s in short]}


# ---- 5. scoring ----------------------------------------------------------------------------
@dataclass
class Scored:
    """A fit replayed on the validation windows, with every test that decides it."""

    fit: Fit
    replay: ReplayTest
    score: float
    residual: ResidualTest | None = None
    kinematic: ResidualTest | None = None
    tolerance_p: float = 0.0
    supported: bool = False
    channels: list[str] = field(default_factory=list)
    errors: np.ndarray | None = None

    @property
    def key(self) -> str:
        """``effect:location``."""
        return self.fit.key


def _support(run: Run, s: Scored, levels: tuple[float, float], min_gain: float,
             floor: float | None = None) -> Scored:
    """Set ``s.supported`` and ``s.channels`` (which held-out tests it passes).

    ``levels``: the level of the replay tests (``alpha`` over the candidates replayed) and
    of the screening's tests (over the candidates screened). ``floor``: the replay gain it
    needs whatever channel supports it (default ``cfg.min_replay_gain``).
    """
    cfg = run.cfg
    replay_level, screen_level = levels
    ch = []
    if s.replay.p < replay_level and s.replay.gain >= min_gain:
        ch.append("replay")
    if (s.residual is not None and s.residual.p < screen_level
            and s.residual.drop >= cfg.min_residual_drop):
        ch.append("residual")
    if (s.kinematic is not None and s.kinematic.p < screen_level
            and s.kinematic.drop >= cfg.min_residual_drop):
        ch.append("kinematic")
    s.channels = ch
    # a transmission proposed by ee - FK(q) on the training blocks must show there on the
    # validation blocks too: a replay alone cannot tell a link's lag from added inertia
    confirmed = s.fit.mode != "ee_deflection" or "kinematic" in ch
    s.supported = (confirmed and bool(ch) and s.tolerance_p < screen_level
                   and s.replay.gain >= (cfg.min_replay_gain if floor is None else floor))
    return s


def _score_one(run: Run, f: Fit, ref: np.ndarray, screened: Screened | None,
               levels: tuple[float, float], min_gain: float, hyp: Hypothesis | None = None,
               n_params: int | None = None, base: Fit | None = None,
               observed_only: bool = False, floor: float | None = None) -> Scored:
    """Replay ``f`` (or ``hyp``) on the validation windows and test it against ``ref``.

    A model whose hidden state starts each window from an observer has seen the run's past:
    it is tested against ``ref`` or the disturbance-observer reference of ``base``
    (:func:`disturbance_reference`), whichever replays better (an observer's estimate can
    replay worse than the model it corrects; a named effect must beat both). Its
    past-free variant (``f.past_free``, each window's link started from its loaded
    equilibrium after a short pre-roll) is tested the same way, against the observer with
    the pre-roll's look-back; the better-scored of the two is kept.
    """
    sig = run.sig
    if hyp is None and f.past_free is not None and not observed_only:
        alt = replace(f, hypothesis=f.past_free, mode="preroll", past_free=None)
        one = _score_one(run, alt, ref, screened, levels, min_gain, n_params=n_params,
                         floor=floor)
        two = _score_one(run, f, ref, screened, levels, min_gain, n_params=n_params, base=base,
                         observed_only=True, floor=floor)
        kept = min((one, two), key=lambda s: (not s.supported, s.score))
        if kept is two:  # ``alt`` is dropped: its id may be reused, so is its cached replay
            run.replays.pop(id(alt), None)
        return kept
    err = (validation_errors(run, f) if hyp is None
           else metric_errors(sig, hyp, run.val, run.horizon))
    # a measured link (or one the window's first row puts) has not seen the run's past; one
    # that has must beat both ``ref`` and an observer that has seen as much of it
    if f.hypothesis.hidden is not None and f.mode not in ("link_encoder", "ee_deflection"):
        back = round(run.cfg.preroll_s / sig.dt) if f.mode == "preroll" else None
        observer = disturbance_reference(run, base, back)
        ref = observer if gap(observer) < gap(ref) else ref
    rt = replay_test(sig, err, ref, run.val, sig.val)
    ratio = rt.gap / max(gap(run.null_val), 1e-300)
    k = f.n_params if n_params is None else n_params
    s = Scored(f, rt, score(ratio, k, run.cfg.penalty),
               screened.residual if screened else None,
               screened.kinematic if screened else None,
               screened.tolerance_p if screened else 0.0, errors=err)
    return _support(run, s, levels, min_gain, floor)


def score_candidates(run: Run, fits: list[Fit], screened: list[Screened]) -> list[Scored]:
    """Stage 5: every fit replayed on the validation windows and decided by its tests."""
    levels = (_level(run, len(fits) + 1), _level(run, len(screened)))
    by_fit = {id(s.fit): s for s in screened}
    cfg = run.cfg
    out = [_score_one(run, f, run.null_val, by_fit.get(id(f)), levels, cfg.min_shrink,
                      floor=cfg.min_shrink) for f in fits]
    return sorted(out, key=lambda s: (not s.supported, s.score))


# ---- 6. selection --------------------------------------------------------------------------
@dataclass
class Choice:
    """What the diagnosis names: ``named``, ``none`` or ``unexplained``."""

    verdict: str
    best: Scored | None
    scored: list[Scored]
    generic: Scored | None
    level: float
    pair: tuple[Fit, Scored, Hypothesis] | None = None
    search: list[dict[str, Any]] = field(default_factory=list)
    residual_left: dict[str, Any] | None = None


def _generic_where(run: Run, g: Any, base: np.ndarray | None) -> dict[str, Any]:
    """Where the generic model finds structure: joint, kind (group) and frequency band."""
    sig = run.sig
    names = run.robot.joint_names
    val = sig.val
    w2 = 1.0 / sig.scale**2
    energy = np.sum(g.yhat[val] ** 2, axis=0) * w2
    j = int(np.argmax(energy))
    groups = {grp: float(np.sum(g.by_group[grp][val, j] ** 2)) for grp in GROUPS}
    kind = max(groups, key=groups.get)
    detail = ""
    if kind == "position-periodic":
        detail = f", strongest harmonic {g.top_harmonic.get(j, 0)} cycles per rad"
    elif kind == "time-periodic" and g.lines.get(j):
        detail = f", lines at {', '.join(f'{f:.3g}' for f in g.lines[j])} Hz"
    x = g.yhat[:, j]
    spec = np.abs(np.fft.rfft(x - x.mean())) ** 2
    freqs = np.fft.rfftfreq(x.size, sig.dt)
    bands = ((0, 1), (1, 5), (5, 20), (20, np.inf))
    power = [float(spec[(freqs >= lo) & (freqs < hi)].sum()) for lo, hi in bands]
    band = bands[int(np.argmax(power))]
    total = sum(groups.values()) or 1.0
    return {"joint": names[j], "regime": kind + detail,
            "group_shares": {k: v / total for k, v in groups.items()},
            "band": f"{band[0]:g}-{band[1]:g} Hz",
            "joint_shares": {n: float(e / max(energy.sum(), 1e-300))
                             for n, e in zip(names, energy, strict=True)}}


def _kinematic_left(run: Run, f: Fit) -> np.ndarray | None:
    """The low-passed kinematic residual ``f`` leaves (T, 3), or ``None`` without ``ee``."""
    sig = run.sig
    if not sig.has_ee:
        return None
    return kinematic_rows(sig, f.hypothesis.bias, f.ee_shift)


def parsimonious(run: Run, supported: list[Scored]) -> Scored | None:
    """The best-scored supported candidate, or a simpler one it does not beat significantly.

    Among the candidates with fewer fitted parameters than the best, the best-scored one
    is taken when the best does not replay the validation windows better than it at
    ``cfg.alpha`` (two explanations the data cannot tell apart: the simpler one). With a
    measured ``ee``, the best is also kept when its kinematic residual on the validation
    rows is smaller than the simpler one's; the two tests then share ``cfg.alpha``.
    """
    if not supported:
        return None
    sig = run.sig
    best = supported[0]
    simpler = [s for s in supported[1:] if s.fit.n_params < best.fit.n_params]
    kin_best = _kinematic_left(run, best.fit)
    level = run.cfg.alpha / (2 if kin_best is not None else 1)
    for s in sorted(simpler, key=lambda s: s.score):
        if replay_test(sig, best.errors, s.errors, run.val, sig.val).p < level:
            continue
        if kin_best is not None and kinematic_test(
                sig, _kinematic_left(run, s.fit), kin_best, sig.val).p < level:
            continue
        return s
    return best


def select(run: Run, scored: list[Scored]) -> Choice:
    """Stage 6: the best supported candidate, ``none``, or ``unexplained``."""
    cfg = run.cfg
    # one pre-stated model, one test each: "is there structure at all?" and "does it beat
    # the best vocabulary model?" are taken at alpha itself
    level = cfg.alpha
    supported = [s for s in scored if s.supported]
    best = parsimonious(run, supported)
    g = fit_generic(run.sig)
    gfit = Fit(Candidate("unexplained", "-"), {}, {}, 0, g.yhat, g.hypothesis, Effect())
    before = run.null_resid
    gres = residual_test(run.sig, before, _after(run.sig, run.sig.ef, g.yhat),
                         list(range(run.sig.n)), run.sig.val)
    gs = _score_one(run, gfit, run.null_val, Screened(gfit, gres, 0.0), (level, level),
                    cfg.min_unexplained_gain, n_params=0)
    gs.supported = gs.supported and gs.replay.gain >= cfg.min_unexplained_gain
    where = _generic_where(run, g, None)
    where["gain"] = gs.replay.gain
    where["residual_drop"] = gres.drop
    if best is None:
        verdict = "unexplained" if gs.supported else "none"
        return Choice(verdict, None, scored, gs, level, residual_left=where)
    # the vocabulary must explain most of what the generic model does (and not be beaten
    # by it significantly)
    versus = replay_test(run.sig, gs.errors, best.errors, run.val, run.sig.val)
    weak = best.replay.gain < cfg.explained_share * gs.replay.gain
    if gs.supported and weak and versus.p < level:
        return Choice("unexplained", best, scored, gs, level, residual_left=where)
    return Choice("named", best, scored, gs, level, residual_left=where)


# ---- 7. a second effect --------------------------------------------------------------------
def _second_candidates(run: Run, first: Fit) -> tuple[Signals, np.ndarray, list[Candidate]]:
    """The signals, target and candidates a second effect is fitted on after ``first``.

    After a motor-side first effect its joint's link motion is left free
    (:func:`~simgap.sim2real.signals.free_link`: the kinematic residual, and where the joint
    rattles also the joint forces, are taken orthogonal to what that motion explains).
    """
    sig = run.sig
    same = first.key
    cands = [c for c in registry.residual_candidates(sig)
             if c.key != same and not (c.effect == first.candidate.effect
                                       and "all" in (c.location, first.candidate.location))]
    if first.candidate.effect in MOTOR_SIDE:
        fsig = free_link(sig, first.candidate.location,
                         forces=first.candidate.location == run.rattler)
        return fsig, fsig.ef, cands
    base = first.yhat if first.yhat is not None else np.zeros_like(sig.ef)
    return sig, sig.ef - base, cands


def add_second_effect(run: Run, choice: Choice) -> Choice:
    """Stage 7: forward selection of a second effect on top of the first.

    Every residual-domain candidate is fitted to what the first leaves and tested like a
    first (tolerance, residual, kinematic tests on that); the best few are refitted jointly
    with a residual-domain first (one alternation) and replayed as a pair, which must beat
    the first on the validation windows by ``cfg.min_pair_gain`` (or pass the residual or
    kinematic test on what the first leaves). A motor-side second is fitted by simulation on
    top of the first at the joints the first leaves loudest.
    """
    if choice.verdict != "named" or choice.best is None:
        return choice
    sig, cfg = run.sig, run.cfg
    first = choice.best.fit
    fsig, target, cands = _second_candidates(run, first)
    base_bias = first.hypothesis.bias
    tried: list[Screened] = []
    for c in cands:
        f2 = registry.fit_candidate(fsig, c, target)
        tried.append(_screened(fsig, f2, target, base_bias, first.ee_shift))
    short = shortlist(run, tried)
    extra: list[Fit] = []
    if first.yhat is not None and first.candidate.effect != "link_elasticity":
        left = _after(sig, sig.ef, first.yhat)
        joints = [j for j in motor_joints(run, left, choice.best.errors, first)
                  if j != first.candidate.location]
        extra = _transmissions(run, joints, first.hypothesis)
    levels = (_level(run, len(short) + len(extra)), _level(run, len(tried)))
    pairs: list[tuple[Fit, Scored, Hypothesis]] = []
    for s in short:
        f2 = s.fit
        f1 = first
        if first.yhat is not None and first.candidate.effect not in MOTOR_SIDE \
                and first.candidate.effect != "link_elasticity":
            f1 = registry.fit_candidate(sig, first.candidate, sig.ef - f2.yhat)
            f2 = registry.fit_candidate(sig, f2.candidate, sig.ef - f1.yhat)
        hyp = f1.hypothesis.combine(f2.hypothesis)
        sc = _score_one(run, f2, choice.best.errors, s, levels, cfg.min_pair_gain, hyp,
                        n_params=f1.n_params + f2.n_params)
        choice.search.append({"effect": f2.candidate.effect, "location": f2.candidate.location,
                              "gain_over_first": sc.replay.gain, "t": sc.replay.t,
                              "residual_drop": s.residual.drop, "tolerance_p": s.tolerance_p,
                              "channels": sc.channels, "supported": sc.supported})
        if sc.supported:
            pairs.append((f1, sc, hyp))
    for f2 in extra:  # their hypotheses replay the first effect too
        sc = _score_one(run, f2, choice.best.errors, None, levels, cfg.min_pair_gain,
                        n_params=first.n_params + f2.n_params, base=first)
        choice.search.append({"effect": f2.candidate.effect, "location": f2.candidate.location,
                              "gain_over_first": sc.replay.gain, "t": sc.replay.t,
                              "channels": sc.channels, "supported": sc.supported})
        if sc.supported:
            pairs.append((first, sc, f2.hypothesis))
    if pairs:
        choice.pair = min(pairs, key=lambda p: p[1].score)
    return choice


# ---- 8. the report -------------------------------------------------------------------------
def _entry(fit: Fit, **extra: Any) -> dict[str, Any]:
    params = {k: round_to_interval(v, fit.intervals.get(k)) for k, v in fit.parameters.items()}
    out = {"effect": fit.candidate.effect, "location": fit.candidate.location,
           "parameters": params,
           "intervals": {k: [round_to_interval(lo, (lo, hi)), round_to_interval(hi, (lo, hi))]
                         for k, (lo, hi) in fit.intervals.items()},
           "identifiable": dict(fit.identifiable)}
    if fit.mode is not None:
        out["mode"] = fit.mode
    return {**out, **extra}


def _test_gap(run: Run, hyp: Hypothesis) -> float:
    return gap(metric_errors(run.sig, hyp, run.test, run.horizon))


def report(run: Run, choice: Choice, where: dict[str, Any], search: dict[str, Any],
           cpu0: float) -> dict[str, Any]:
    """Stage 8: the CONTRACTS section 6 object, gaps on the test blocks."""
    sig, cfg = run.sig, run.cfg
    gap_before = gap(run.null_test)
    ranking = [{"effect": s.fit.candidate.effect, "location": s.fit.candidate.location,
                "score": s.score, "validation_gain": s.replay.gain, "t": s.replay.t,
                "supported": s.supported, "channels": s.channels,
                "tolerance_p": s.tolerance_p} for s in choice.scored]
    out: dict[str, Any] = {
        "robot": sig.dataset.robot, "nominal": run.nominal_params,
        "effect": "none", "location": "-", "parameters": {}, "intervals": {},
        "identifiable": {}, "gap_before": gap_before, "gap_after": gap_before, "shrink": 0.0,
        "gap_metric": (GAP_METRIC_EE if sig.has_ee else GAP_METRIC).format(
            h=cfg.horizon_s, b=sig.block, lev=sig.ee_lever),
        "ranking": ranking, "where": where, "notes": [],
    }
    best = choice.best
    if choice.verdict == "named" and best is not None:
        after = _test_gap(run, best.fit.hypothesis)
        out.update(_entry(best.fit))
        out.update(gap_after=after, shrink=1.0 - after / gap_before if gap_before > 0 else 0.0,
                   notes=list(best.fit.notes), channels=best.channels)
        if best.fit.candidate.aliases:
            out["location_aliases"] = list(best.fit.candidate.aliases)
            out["notes"].append(f"{best.fit.candidate.location} and "
                                f"{', '.join(best.fit.candidate.aliases)} are the same point: "
                                "the data cannot tell them apart")
        g = choice.generic
        if g is not None and choice.residual_left is not None and g.supported \
                and best.replay.gain < g.replay.gain:
            left = choice.residual_left
            out["notes"].append(
                f"a structured residual remains at {left['joint']} ({left['regime']}, "
                f"{left['band']}): the generic model replays the validation windows "
                f"{g.replay.gain:.0%} better than the nominal one, "
                f"{best.fit.candidate.effect}:{best.fit.candidate.location} {best.replay.gain:.0%}")
    elif choice.verdict == "unexplained":
        left = dict(choice.residual_left or {})
        out.update(effect="unexplained", location=left.get("joint", "-"))
        rejected = None
        if best is not None:
            rejected = {"effect": best.fit.candidate.effect,
                        "location": best.fit.candidate.location,
                        "validation_gain": best.replay.gain,
                        "parameters": _entry(best.fit)["parameters"]}
        out["unexplained"] = {**left, "best_rejected": rejected}
        out["notes"].append(
            f"a significant gap that no candidate explains: the generic residual model "
            f"replays the validation windows {choice.generic.replay.gain:.0%} better than the "
            f"nominal model, the best candidate "
            + (f"{rejected['effect']}:{rejected['location']} {rejected['validation_gain']:.0%}"
               if rejected else "none at all") + f"; it lies at {left.get('joint')} "
            f"({left.get('regime')}, {left.get('band')})")
    else:
        top = choice.scored[0] if choice.scored else None
        out["notes"].append("no candidate explains a significant part of the gap" + (
            f" (best: {top.key}, validation gain {top.replay.gain:.1%})" if top else ""))
    if choice.pair is not None and best is not None:
        f1, s2, hyp = choice.pair
        after2 = _test_gap(run, hyp)
        out["two_effect"] = {"effects": [_entry(f1), _entry(s2.fit)], "gap_after": after2,
                             "shrink": 1.0 - after2 / gap_before if gap_before > 0 else 0.0,
                             "channels": s2.channels}
    if choice.search:
        out["two_effect_search"] = choice.search
    if out["effect"] == "link_elasticity":
        out["link_elasticity_pcds"] = _pcd_table(run, best)
        out["tip_gap_metric"] = TIP_METRIC.format(f=cfg.pcd_fit_fraction)
    blind = [s.fit.candidate.location for s in choice.scored
             if s.fit.candidate.effect == "sensor_bias"
             and not s.fit.identifiable.get("bias", True) and s.fit.parameters["bias"] == 0]
    if blind:
        out["not_identifiable"] = [f"sensor_bias:{j}" for j in blind]
    linked = link_side.link_joints(sig)
    if linked:
        out["link_side"] = {j: link_side.fit_transmission(sig, j) for j in linked}
    if sig.qd_note is not None:
        out["notes"].append(sig.qd_note)
    out["search"] = search
    changed = {f.name: getattr(cfg, f.name) for f in fields(cfg)
               if getattr(cfg, f.name) != f.default}
    out["config"] = {k: list(v) if isinstance(v, tuple) else v for k, v in changed.items()}
    out["cpu_seconds"] = time.process_time() - cpu0
    return _plain(out)


def _pcd_table(run: Run, one: Scored) -> list[dict[str, Any]]:
    """The gap as PCDs are added (seed 000's k = 0, 1, 2), joint-space and at the gripper.

    k = 1 is the named fit; the others are fitted here.
    """
    rows = []
    for k in run.cfg.pcd_counts:
        pf = None if k == 1 else elastic.fit_pcd(run.sig, k)
        fit = one.fit if k == 1 else pf.fit
        g = gap(run.null_test) if k == 0 else _test_gap(run, fit.hypothesis)
        rows.append({"k": k, "gap_after": g, "shrink": 1.0 - g / gap(run.null_test),
                     "tip_gap_m": (pf.tip_gap if pf is not None else fit.test.get("tip_gap")),
                     "parameters": {p: v for p, v in fit.parameters.items()
                                    if p in ("stiffness", "damping", "pcd", "tip_compliance")},
                     "nfev": pf.summary.get("nfev", 0) if pf is not None else None})
    return rows


# ---- the pipeline --------------------------------------------------------------------------
def diagnose(ds: Dataset, robot: Robot | None = None, two_effects: bool = True,
             config: DiagnosisConfig | None = None) -> dict[str, Any]:
    """The CONTRACTS section 6 JSON object for ``ds`` (the stages of the module docstring).

    Runs with BLAS on one thread (its matrices are a few joints wide) and MuJoCo's warnings
    swallowed (a diverging replay of a wrong hypothesis is an expected outcome, scored as
    such); ``cpu_seconds`` is one core's.

    Args:
        ds: the run.
        robot: its nominal model (default ``load_robot(ds.robot, **ds.robot_params)``).
        two_effects: also look for a second effect.
        config: the settings (default :class:`DiagnosisConfig`).

    Raises:
        ValueError: for an unknown robot, a joint mismatch or too short a run.

    """
    with threadpool_limits(limits=1, user_api="blas"), quiet_mujoco():
        t0 = time.process_time()
        robot = robot if robot is not None else nominal_robot(ds)
        if isinstance(robot, OmniDualArmRobot):  # a mobile base: its own pipeline
            return diagnose_wheels(ds, robot, config)
        run = prepare_run(ds, robot, config)
        where = locate(run)
        screened = screen(run)
        fits, log = fit_candidates(run, screened)
        scored = score_candidates(run, fits, screened)
        choice = select(run, scored)
        if two_effects:
            choice = add_second_effect(run, choice)
        return report(run, choice, where, log, t0)
