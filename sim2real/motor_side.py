"""Motor-side effects fitted by simulation: ``backlash`` and ``joint_elasticity``.

Both split a controlled joint into a motor side, which the encoder reads, and a link side,
which nothing measures. An open-loop replay started with the link where the nominal model
puts it (on the motor: play centred, spring relaxed) is wrong from its first step, so each
window's link side starts from an estimate:

* ``observer``: the hypothesis plant run through the whole recording on the recorded
  commands, its controlled (motor) joints pulled a fraction ``cfg.observer_gain`` of the way
  onto the measured ``q, qd`` every sample; the link side follows through the coupling.
  Good where the link is light or floats in the play (wrist joints).
* ``preroll``: at each window start, the link is tried at each loaded equilibrium
  (backlash: pressed against either end of the play; elasticity: the spring deflected so
  that motor and link accelerate alike), each candidate is replayed open loop over the
  ``cfg.preroll_s`` s before the window, and the one that best follows the measured encoders
  gives the link's offset from the motor. Good where the coupling carries a heavy load,
  whose small contact penetration (or deflection) the noisy encoder cannot pin.
* ``hybrid``: the same choice with the observer's estimate as one more candidate.

The parameters (log scale) minimise a Cauchy-robust cost (a burst of rattle that no model
replays weighs little) of the open-loop position errors of ``cfg.fit_windows`` training
windows of ``cfg.horizon_s`` (the first ``cfg.settle_s`` skipped):
the best point of a grid and a bounded line search on the first parameter (width,
stiffness) from it, in each mode, then ``scipy.optimize.least_squares`` on all in the mode
kept: the one whose training windows' mean squared error (the diagnosis' gap) is least after
its line searches, leaving out the ``cfg.trim`` of the windows that even the best mode
predicts worst (an observer-started replay of a wrist's play can have a minimum in the width
far sharper than the grid). Backlash starts from the rotor guess ``cfg.rotor_guess``; on a
heavy joint whose play that leaves poorly replayed (``cfg.heavy_retry``) it is solved again
from a grid over that and ``cfg.rotor_fraction`` of the joint's inertia, with a line search
on the rotor too, and the better replay of the fit windows is kept.
A spring's rotor is held where its motor mode stays below ``cfg.motor_mode_nyquist`` of the
encoder's Nyquist frequency. Off the grid a spring's observer is warm-started
(``cfg.observer_lead_s``); every replayed point is remembered, none is replayed twice, and a
whole-run observer is shared by the modes and line searches that reach the same point. The
heavy-rotor retry line-searches only in the light solve's mode and the one its grid favours.
Cost: the observer is a per-sample Python loop around ``mj_step`` (it pulls the state onto
every measurement); the pre-rolls and the fit windows' replays run batched in MuJoCo's C loop
(:func:`~simgap.sim2real.rollout.batched_rollout`).
Each parameter gets a 95 % interval from the linearised error (windows counted as the
independent observations); it is flagged non-identifiable when that interval reaches
further than ``cfg.max_rel_halfwidth`` from it; a play's width also when halving or doubling
it leaves the fit windows' error within ``cfg.width_profile`` times the fit's (the
linearised error sees only the curvature at the fit, not a flat valley). Every setting is a
:class:`~simgap.sim2real.config.DiagnosisConfig` field, read from ``sig.cfg``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.optimize

from simgap.models.effects import Backlash, Plant
from simgap.models.effects.base import Effect
from simgap.models.effects.joint_elasticity import JointElasticity
from simgap.sim2real.candidates import Candidate, Fit
from simgap.sim2real.rollout import (
    Hypothesis,
    batched_rollout,
    cached_plant,
    gap,
    quiet_mujoco,
    rollout_errors,
    shifted_inputs,
    split_state,
    substeps,
    window_starts,
)
from simgap.sim2real.signals import Signals

MODES = ("observer", "preroll", "hybrid")


@dataclass(frozen=True)
class _Sides:
    """Addresses of one split joint in the plant's ``qpos`` / ``qvel``."""

    mq: int
    mv: int
    lq: int
    lv: int


def _sides(plant: Plant, joint: str) -> _Sides:
    m = plant.model
    j = plant.robot.joint_names.index(joint)
    link = m.joint(f"{joint}_link").id
    return _Sides(int(plant.qpos_idx[j]), int(plant.qvel_idx[j]), int(m.jnt_qposadr[link]),
                  int(m.jnt_dofadr[link]))


def _inputs(sig: Signals, base: Hypothesis | None) -> tuple[np.ndarray, np.ndarray]:
    """The commands as ``base``'s delays shift them, and ``base``'s encoder offsets."""
    u = shifted_inputs(sig.dataset.u, None if base is None else base.shift,
                       None if base is None else base.u_add)
    bias = np.zeros(sig.n) if base is None or base.bias is None else base.bias
    return u, bias


def observe(plant: Plant, sig: Signals, gain: float | None = None,
            base: Hypothesis | None = None,
            warm: tuple[tuple[np.ndarray, np.ndarray], np.ndarray] | None = None,
            ) -> tuple[np.ndarray, np.ndarray]:
    """Observer state ``(qpos (T, nq), qvel (T, nv))`` of ``plant`` along the run.

    Every sample the controlled joints are moved ``gain`` (default ``cfg.observer_gain``)
    of the way onto the measured
    ``q, qd`` (minus ``base``'s encoder offsets), then the plant steps on the recorded ``u``
    (shifted by ``base``'s delays); a diverged state restarts at the measurements with the
    link sides on their motors.

    ``warm``: ``(reference, rows)``, the observer of a neighbouring hypothesis (same state
    layout) and the rows whose state is wanted. The observer then runs only over the
    ``cfg.observer_lead_s`` s (plus ``cfg.preroll_s``) before each row, started from the
    reference's state there; every other row is the reference's.
    """
    ds, cfg = sig.dataset, sig.cfg
    gain = cfg.observer_gain if gain is None else gain
    u, bias = _inputs(sig, base)
    q_meas = ds.q - bias
    m, d = plant.model, plant.data
    qi, vi = plant.qpos_idx, plant.qvel_idx
    n_sub = substeps(m, sig.dt)
    qpos, qvel = np.zeros((ds.n_samples, m.nq)), np.zeros((ds.n_samples, m.nv))
    # The pull onto the measurements as two in-place updates of the whole state, on views held
    # across the loop (it runs once per sample): pos <- keep * pos + pull[i], keep = 1 - gain
    # and pull = gain * measured on the controlled joints, keep = 1 and pull = 0 (an exact
    # no-op) elsewhere.
    pull_q, pull_v = np.zeros_like(qpos), np.zeros_like(qvel)
    pull_q[:, qi], pull_v[:, vi] = gain * q_meas, gain * ds.qd
    keep_q, keep_v = np.ones(m.nq), np.ones(m.nv)
    keep_q[qi], keep_v[vi] = 1.0 - gain, 1.0 - gain
    pos, vel, ctrl = d.qpos, d.qvel, d.ctrl
    if warm is None:
        segments = [(0, ds.n_samples - 1)]
    else:
        (ref_q, ref_v), rows = warm
        qpos[:], qvel[:] = ref_q, ref_v
        segments = _segments(rows, int(round((cfg.observer_lead_s + cfg.preroll_s) / sig.dt)))
    for a, b in segments:
        mujoco.mj_resetData(m, d)
        if warm is None:
            plant.set_state(q_meas[a], ds.qd[a])
        else:
            pos[:], vel[:] = ref_q[a], ref_v[a]
        for i in range(a, b + 1):
            pos *= keep_q
            pos += pull_q[i]
            vel *= keep_v
            vel += pull_v[i]
            qpos[i], qvel[i] = pos, vel
            ctrl[:] = u[i]
            mujoco.mj_step(m, d, nstep=n_sub)
            # |qvel| < 1e4 holds when the squared norm is under 1e8 (one reduction, NaN fails
            # it); MuJoCo's own checks leave no NaN in qpos from a finite qvel
            if not vel.dot(vel) < 1e8 and not (np.isfinite(pos).all()
                                               and np.abs(vel).max() < 1e4):
                mujoco.mj_resetData(m, d)
                plant.set_state(q_meas[i], ds.qd[i])
    return qpos, qvel


def _segments(rows: np.ndarray, lead: int) -> list[tuple[int, int]]:
    """Row spans ``(first, last)`` covering ``lead`` rows before each of ``rows``, merged."""
    spans: list[tuple[int, int]] = []
    for r in np.sort(np.asarray(rows, int)):
        a = max(0, int(r) - lead)
        if spans and a <= spans[-1][1] + 1:
            spans[-1] = (spans[-1][0], int(r))
        else:
            spans.append((a, int(r)))
    return spans


def _equilibrium(plant: Plant, s: _Sides, lo: float, hi: float, iters: int = 30) -> None:
    """Put the link where motor and link accelerate alike (offset in ``[lo, hi]``).

    The offset is ``q_motor - q_link``; bisection, as the relative acceleration falls when the
    offset grows.
    """
    m, d = plant.model, plant.data
    d.qvel[s.lv] = d.qvel[s.mv]
    motor = float(d.qpos[s.mq])

    def rel_acc(offset: float) -> float:
        d.qpos[s.lq] = motor - offset
        mujoco.mj_forward(m, d)
        return float(d.qacc[s.mv] - d.qacc[s.lv])

    if rel_acc(lo) <= 0.0:
        rel_acc(lo)
        return
    if rel_acc(hi) >= 0.0:
        return
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if rel_acc(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    rel_acc(0.5 * (lo + hi))


def link_states(sig: Signals, plant: Plant, joint: str, starts: np.ndarray, mode: str,
                loaded: Sequence[tuple[float, float]],
                observed: tuple[np.ndarray, np.ndarray] | None = None,
                base: Hypothesis | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Hidden state ``(qpos, qvel)`` for :class:`Hypothesis`.

    ``observer``: the observer's, every row. ``preroll``: at ``starts`` the pre-rolled
    choice among the loaded equilibria, elsewhere the link on its motor. ``hybrid``: the
    observer's, and at ``starts`` the pre-rolled choice among it and the loaded equilibria.

    Args:
        sig: the run.
        plant: the hypothesis plant (one split joint, ``joint``).
        joint: the split joint.
        starts: window start rows that get the pre-rolled estimate.
        mode: one of :data:`MODES`.
        loaded: offset intervals ``(lo, hi)`` (``q_motor - q_link``, rad or m) of the loaded
            equilibria tried.
        observed: :func:`observe`'s result for ``plant``, if already computed (observer
            and hybrid modes).
        base: effects already in ``plant`` besides the split joint's; their delays and
            encoder offsets apply to the commands and readings here too.

    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if mode == "observer" or mode == "hybrid":
        observed = observe(plant, sig, base=base) if observed is None else observed
        if mode == "observer":
            return observed
    s = _sides(plant, joint)
    j = plant.robot.joint_names.index(joint)
    m, d = plant.model, plant.data
    qi = plant.qpos_idx
    n_sub = substeps(m, sig.dt)
    pre = max(1, int(round(sig.cfg.preroll_s / sig.dt)))
    u, bias = _inputs(sig, base)
    qf = sig.qf - bias
    out_q, out_v = np.zeros((sig.qf.shape[0], m.nq)), np.zeros((sig.qf.shape[0], m.nv))
    out_q[:, qi], out_v[:, plant.qvel_idx] = qf, sig.qdf
    out_q[:, s.lq], out_v[:, s.lv] = qf[:, j], sig.qdf[:, j]  # elsewhere: on the motor
    if mode == "hybrid":
        out_q, out_v = observed[0].copy(), observed[1].copy()
    # Every window's candidates start at their pre-roll row (the loaded ones at their
    # equilibrium), then all are rolled out together in MuJoCo's C loop, grouped by length.
    starts = np.asarray(starts, int)
    cands: list[tuple[float, float] | None] = ([None] if mode == "hybrid" else []) + list(loaded)
    first = np.maximum(0, starts - pre)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.zeros((len(starts), len(cands), mujoco.mj_stateSize(m, spec)))
    for w, s0 in enumerate(first):
        for c, cand in enumerate(cands):
            mujoco.mj_resetData(m, d)
            plant.set_state(qf[s0], sig.qdf[s0])
            d.ctrl[:] = u[s0]
            if cand is None:  # hybrid: the observer's link state
                d.qpos[s.lq], d.qvel[s.lv] = observed[0][s0, s.lq], observed[1][s0, s.lv]
            else:
                _equilibrium(plant, s, *cand)
            mujoco.mj_getState(m, d, x0[w, c], spec)
    err = np.zeros((len(starts), len(cands)))
    end_q, end_v = (a.copy() for a in split_state(m, x0))
    lengths = starts - first
    with quiet_mujoco():
        for n_pre in np.unique(lengths[lengths > 0]):
            ws = np.flatnonzero(lengths == n_pre)
            rows = first[ws, None] + np.arange(n_pre)[None, :]
            ctrl = np.repeat(u[rows], len(cands), axis=0)  # (window, candidate) major
            qpos, qvel = batched_rollout(plant, x0[ws].reshape(len(ws) * len(cands), -1),
                                         ctrl, n_sub)
            qpos = qpos.reshape(len(ws), len(cands), n_pre, m.nq)
            qvel = qvel.reshape(len(ws), len(cands), n_pre, m.nv)
            err[ws] = np.sum((qpos[..., qi] - qf[rows + 1][:, None]) ** 2, axis=(2, 3))
            end_q[ws], end_v[ws] = qpos[:, :, -1], qvel[:, :, -1]
    err[~np.isfinite(err)] = np.inf
    for w, st in enumerate(starts):
        c = int(np.argmin(err[w]))
        if not np.isfinite(err[w, c]):
            continue
        if cands[c] is None:
            out_q[st, s.lq], out_v[st, s.lv] = observed[0][st, s.lq], observed[1][st, s.lv]
        else:  # the pre-rolled offset from the motor, applied to the measured motor
            out_q[st, s.lq] = qf[st, j] - (end_q[w, c, s.mq] - end_q[w, c, s.lq])
            out_v[st, s.lv] = sig.qdf[st, j] - (end_v[w, c, s.mv] - end_v[w, c, s.lv])
    return out_q, out_v


def _fit_starts(sig: Signals, horizon: int) -> np.ndarray:
    cfg = sig.cfg
    starts = window_starts(sig, sig.train, horizon)
    starts = starts[starts * sig.dt >= cfg.settle_s]
    if len(starts) > cfg.fit_windows:
        starts = starts[np.linspace(0, len(starts) - 1, cfg.fit_windows).astype(int)]
    return starts


def _all_starts(sig: Signals, horizon: int) -> np.ndarray:
    """Every training, validation and test window start (the rows the diagnosis replays from)."""
    return np.union1d(np.union1d(window_starts(sig, sig.train, horizon),
                                 window_starts(sig, sig.val, horizon)),
                      window_starts(sig, sig.test, horizon))


class _Problem:
    """One motor-side candidate: parameters (log) -> hypothesis -> replay errors."""

    def __init__(self, sig: Signals, joint: str, build: Callable[[np.ndarray], Effect],
                 loaded: Callable[[Effect], list[tuple[float, float]]],
                 base: Hypothesis | None = None, warm_start: bool = False,
                 pinned: Callable[[Effect], dict[str, str]] | None = None) -> None:
        self.sig, self.joint, self.build, self.loaded = sig, joint, build, loaded
        #: parameters of a fitted effect that its build holds at a bound, and why
        self.pinned = pinned or (lambda eff: {})
        #: off-grid observers warm-started (see ``cfg.observer_lead_s``)
        self.warm_start = warm_start
        #: a first effect this one is fitted on top of (its effects go into the plant first)
        self.base = Hypothesis() if base is None else base
        self.horizon = sig.horizon
        self.starts = _fit_starts(sig, self.horizon)
        self.size = len(self.starts) * self.horizon * sig.n
        self._last: tuple[tuple[float, ...], Plant, tuple[np.ndarray, np.ndarray] | None] | None
        self._last = None
        nominal = rollout_errors(sig, self.base, self.starts, self.horizon)
        #: Cauchy loss scale, rad or m: the nominal model's median error on the fit windows.
        self.scale = max(float(np.median(np.abs(nominal))), sig.cfg.scale_floor)
        #: the nominal (or base) model's mean squared error on the fit windows
        self.nominal_mse = float(np.mean(nominal ** 2))
        self._grid_memo: dict[tuple[tuple[float, ...], str], np.ndarray] = {}
        self._memo: dict[tuple[tuple[float, ...], str], np.ndarray] = {}  # off-grid ones
        #: whole-run observers (log parameters -> states), the warm starts off the grid
        self._references: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}
        #: log parameters of a known effect (set by :func:`true_problem`), else ``None``.
        self.true_x: np.ndarray | None = None

    def hypothesis(self, x: np.ndarray, mode: str, starts: np.ndarray,
                   exact: bool = True) -> Hypothesis:
        """The hypothesis at log parameters ``x``, link sides started in ``mode``.

        ``exact=False`` (only for the fit windows): the observer is warm-started from the
        nearest whole-run one (see ``cfg.observer_lead_s``).
        """
        eff = self.build(np.exp(x))
        key = tuple(np.round(x, 12))
        base = self.base
        warm = (self.warm_start and not exact and bool(self._references)
                and np.array_equal(starts, self.starts))
        if self._last is None or self._last[0] != (key, warm):  # every mode tried at one x
            plant = cached_plant(self.sig.nominal.robot, (*base.effects, eff), self.sig.dt)
            self._last = ((key, warm), plant, None)
        _, plant, observed = self._last
        if observed is None and mode != "preroll":
            if warm:  # from the nearest whole-run observer (log-parameter distance)
                near = min(self._references,
                           key=lambda r: float(np.sum((np.asarray(r) - x) ** 2)))
                observed = observe(plant, self.sig, base=base,
                                   warm=(self._references[near], self.starts))
            elif key in self._references:  # replayed in another mode's line search
                observed = self._references[key]
            else:
                observed = observe(plant, self.sig, base=base)
                self._references[key] = observed
            self._last = ((key, warm), plant, observed)
        hidden = link_states(self.sig, plant, self.joint, starts, mode, self.loaded(eff),
                             observed, base)
        hyp = Hypothesis((eff,), label=f"{eff.name}:{self.joint}", hidden=hidden)
        if not base.effects and base.shift is None and base.bias is None:
            return hyp
        # base first: the replay compiles base's effects then this one, as ``plant`` did
        return base.combine(hyp)

    def true_hypothesis(self, mode: str) -> Hypothesis:
        """The replay of :attr:`true_x` in ``mode``, for every window of the run."""
        if self.true_x is None:
            raise ValueError("no true parameters: build the problem with true_problem()")
        return self.hypothesis(self.true_x, mode, _all_starts(self.sig, self.horizon))

    def grid_residual(self, x: np.ndarray, mode: str) -> np.ndarray:
        """:meth:`residual`, remembered per grid point and mode.

        A second solve on a grid that holds the first's points (the heavy-rotor retry of
        :func:`fit_backlash`) replays only the new ones.
        """
        key = (tuple(np.round(x, 12)), mode)
        if key not in self._grid_memo:
            self._grid_memo[key] = self.residual(x, mode, exact=True)
        return self._grid_memo[key]

    def residual(self, x: np.ndarray, mode: str, exact: bool = False) -> np.ndarray:
        """Open-loop errors of the fit windows at ``x`` in ``mode``, flattened.

        Off the grid the observer may be warm-started (``exact=False``, see
        ``cfg.observer_lead_s``). A point already replayed is not replayed again (a line
        search's best point, the refinement's start).
        """
        key = (tuple(np.round(x, 12)), mode)
        known = self._grid_memo.get(key)
        if known is None and not exact:
            known = self._memo.get(key)
        if known is not None:
            return known.copy()
        try:
            hyp = self.hypothesis(x, mode, self.starts, exact)
        except ValueError:  # parameters the effect rejects (a spring too stiff to step)
            r = np.full(self.size, self.sig.cfg.diverged)
        else:
            r = rollout_errors(self.sig, hyp, self.starts, self.horizon).ravel()
        if not exact:
            self._memo[key] = r
        return r.copy()


def _robust_cost(r: np.ndarray, scale: float) -> float:
    """Cauchy cost ``sum scale^2 log(1 + (r / scale)^2)``.

    A window that no candidate can predict (the motor rattling in its play) weighs little more
    than a well predicted one.
    """
    return float(np.sum(scale**2 * np.log1p((r / scale) ** 2)))


def _pick_mode(per_mode: dict[str, tuple[float, np.ndarray, np.ndarray]], trim: float) -> str:
    """The mode the diagnosis' plain RMS gap favours, on the windows some mode predicts.

    (A burst of rattle that none follows is left out: the ``trim`` share of the windows.)
    """
    best_any = np.min([per_mode[md][1] for md in MODES], axis=0)
    keep = best_any <= np.quantile(best_any, 1.0 - trim)
    return min(MODES, key=lambda md: float(np.mean(per_mode[md][1][keep])))


def _solve(problem: _Problem, grid: Sequence[np.ndarray], lower: np.ndarray,
           upper: np.ndarray, second: int | None = None, prior_mode: str | None = None,
           ) -> tuple[np.ndarray, str, dict[str, object]]:
    """Best grid point and mode, refined by ``least_squares``; returns x, mode, diagnostics.

    ``second``: a parameter the grid spans too, line-searched (over the grid's span of it)
    after the first. The line searches run in every mode, or, given ``prior_mode`` (the
    mode an earlier solve of the same problem kept), only in it and in the one the grid
    favours.
    """
    scale, cfg = problem.scale, problem.sig.cfg
    # per mode: the grid point of least robust cost, and its plain sum of squares there
    per_window = problem.horizon * problem.sig.n
    per_mode: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
    for x in grid:
        for mode in MODES:
            r = problem.grid_residual(x, mode)
            cost = _robust_cost(r, scale)
            if mode not in per_mode or cost < per_mode[mode][0]:
                per_mode[mode] = (cost, np.mean(r.reshape(-1, per_window) ** 2, axis=1),
                                  np.asarray(x, float))
    # The first parameter (width, stiffness) is refined between its grid neighbours in every
    # mode, derivative-free (the cost is not smooth enough in it for finite differences from
    # a grid point; an observer-started replay can have a minimum sharper than the grid).
    firsts = np.unique(np.round([g[0] for g in grid], 9))
    step = float(np.min(np.diff(firsts))) if firsts.size > 1 else 0.5
    # (parameter, its bounds from the mode's start point): the first between its grid
    # neighbours, the second over the grid's span of it, padded
    searches: list[tuple[int, Callable[[np.ndarray], tuple[float, float]]]] = [
        (0, lambda x0: (x0[0] - step, x0[0] + step))]
    if second is not None:
        values = [float(g[second]) for g in grid]
        pad = 0.25 * (max(values) - min(values)) + 0.25
        searches.append((second, lambda x0: (min(values) - pad, max(values) + pad)))
    searched = MODES if prior_mode is None else tuple(
        md for md in MODES if md in (prior_mode, _pick_mode(per_mode, cfg.trim)))
    for md in searched:
        for k, bounds in searches:
            cost0, _, xg = per_mode[md]
            x0 = np.clip(xg, lower + 1e-9, upper - 1e-9)

            def along(v: float, x0: np.ndarray = x0, md: str = md, k: int = k) -> float:
                x = x0.copy()
                x[k] = v
                return _robust_cost(problem.residual(x, md), scale)

            lo, hi = bounds(x0)
            line = scipy.optimize.minimize_scalar(
                along, bounds=(max(lo, lower[k]), min(hi, upper[k])),
                method="bounded", options={"xatol": cfg.line_xatol, "maxiter": cfg.line_iter})
            if line.fun < cost0:
                x1 = x0.copy()
                x1[k] = float(line.x)
                r = problem.residual(x1, md)
                per_mode[md] = (float(line.fun), np.mean(r.reshape(-1, per_window) ** 2, axis=1),
                                x1)
    # The mode is the one the diagnosis' plain RMS gap favours; the parameters are the
    # robust cost's.
    mode = _pick_mode(per_mode, cfg.trim)
    best = (per_mode[mode][0], per_mode[mode][2], mode)
    x0 = np.clip(best[1], lower + 1e-9, upper - 1e-9)
    if problem.warm_start and mode != "preroll":  # whole-run: the refinement's warm start
        problem.grid_residual(x0, mode)
    sol = scipy.optimize.least_squares(problem.residual, x0, args=(mode,), method="trf",
                                       bounds=(lower, upper), diff_step=0.03, x_scale=1.0,
                                       max_nfev=cfg.max_nfev, loss="cauchy", f_scale=scale)
    refined = _robust_cost(sol.fun, scale) < best[0]
    x = sol.x if refined else x0
    mse = float(np.mean(sol.fun ** 2)) if refined else float(np.mean(per_mode[mode][1]))
    dof = max(sol.fun.size - x.size, 1)
    s2 = 2.0 * float(sol.cost) / dof  # robust cost: sol.jac is its Gauss-Newton Jacobian
    jtj = sol.jac.T @ sol.jac
    # The errors of one window are strongly correlated (one start-state error drives them
    # all): count windows, not samples, as independent observations.
    per_window = problem.horizon * problem.sig.n
    try:
        cov = s2 * per_window * np.linalg.pinv(jtj)
        se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        se = np.full(x.size, np.inf)
    return x, mode, {"se_log": se, "nfev": int(sol.nfev), "grid_cost": best[0],
                     "cost": float(2 * sol.cost), "mse": mse}


def _width_profile(problem: _Problem, x: np.ndarray, mode: str) -> float:
    """Least ratio of the fit windows' mean squared error with the width halved or doubled."""
    mse = float(np.mean(problem.residual(x, mode) ** 2))
    ratios = []
    for factor in (0.5, 2.0):
        x1 = np.array(x, float)
        x1[0] += np.log(factor)
        ratios.append(float(np.mean(problem.residual(x1, mode) ** 2)) / max(mse, 1e-300))
    return min(ratios)


def _finish(problem: _Problem, cand: Candidate, names: Sequence[str], x: np.ndarray,
            mode: str, info: dict[str, object]) -> Fit:
    cfg = problem.sig.cfg
    se = np.asarray(info["se_log"], float)
    # 95 % intervals in log space: about +-1.96 se relative
    ident = {k: bool(np.isfinite(e) and 1.96 * e <= cfg.max_rel_halfwidth)
             for k, e in zip(names, se, strict=True)}
    starts = _all_starts(problem.sig, problem.horizon)
    hyp = problem.hypothesis(x, mode, starts)
    past_free = problem.hypothesis(x, "preroll", starts) if mode != "preroll" else None
    profile = _width_profile(problem, x, mode) if cand.effect == "backlash" else None
    # the effect's own values: its build may hold one at a bound (a spring's rotor)
    values = {k: float(getattr(hyp.effects[-1], k)) for k in names}
    pinned = problem.pinned(hyp.effects[-1])
    ident.update({k: False for k in pinned})
    fit = Fit(cand, values, ident, len(names), None, hyp, hyp.effects[-1], mode=mode,
              past_free=past_free)
    fit.intervals = {k: (values[k] * float(np.exp(-1.96 * e)), values[k] * float(np.exp(1.96 * e)))
                     if np.isfinite(e) and e < 10.0 else (0.0, float("inf"))
                     for k, e in zip(names, se, strict=True)}
    fit.notes.append(
        f"{cand.effect} on {cand.location}: the encoder reads the motor side; the link side "
        f"starts each replay window from a {mode} estimate (see sim2real/motor_side.py)"
    )
    for k, why in pinned.items():
        fit.notes.append(f"{cand.effect}:{cand.location}: {k} is not identifiable: {why}")
    for k in names:
        if not ident[k] and k not in pinned:
            fit.notes.append(f"{cand.effect}:{cand.location}: {k} is not identifiable from this "
                             "run (its 95 % interval reaches further than "
                             f"{cfg.max_rel_halfwidth:.0%} from it)")
    if profile is not None and profile < cfg.width_profile and ident["width"]:
        ident["width"] = False
        fit.notes.append(f"{cand.effect}:{cand.location}: width is not identifiable from this "
                         f"run: a play half or twice as wide replays the fit windows with "
                         f"{profile:.2f} times the mean squared error")
    return fit


def _check_joint(sig: Signals, joint: str) -> None:
    if joint not in sig.nominal.robot.joint_names:
        raise ValueError(f"unknown joint {joint!r}; choose one of "
                         f"{list(sig.nominal.robot.joint_names)}")


def _backlash_problem(sig: Signals, joint: str, base: Hypothesis | None = None) -> _Problem:
    _check_joint(sig, joint)
    cfg = sig.cfg

    def build(p: np.ndarray) -> Effect:
        return Backlash(location=joint, width=float(p[0]), rotor=float(p[1]))

    def loaded(eff: Effect) -> list[tuple[float, float]]:
        half = 0.5 * eff.width
        return [(half, half + cfg.max_penetration), (-half - cfg.max_penetration, -half)]

    return _Problem(sig, joint, build, loaded, base)


def fit_backlash(sig: Signals, joint: str, base: Hypothesis | None = None) -> Fit:
    """Gear play on ``joint``: ``width`` and ``rotor`` from open-loop replays (see module).

    With ``base`` (a first effect's hypothesis), the play is fitted on top of it and the
    fit's hypothesis replays both.
    """
    cfg = sig.cfg
    problem = _backlash_problem(sig, joint, base)
    inertia = _link_inertia(sig, joint)
    lower = np.log([cfg.width_grid[0] / 2, 1e-4])
    upper = np.log([cfg.width_grid[-1] * 2, max(10.0, inertia)])
    x, mode, info = _solve(problem, [np.log([w, cfg.rotor_guess]) for w in cfg.width_grid],
                           lower, upper)
    heavy = cfg.rotor_fraction * inertia
    if (heavy > cfg.rotor_spread * cfg.rotor_guess
            and info["mse"] > cfg.heavy_retry * problem.nominal_mse):
        # the light rotor replays the fit windows poorly: start again from a heavy one, with a
        # line search on the rotor (in the light solve's mode and the heavy grid's), and keep
        # whichever replays them better
        grid = [np.log([w, r]) for r in (cfg.rotor_guess, heavy) for w in cfg.width_grid]
        x2, mode2, info2 = _solve(problem, grid, lower, upper, second=1, prior_mode=mode)
        if info2["mse"] < info["mse"]:
            x, mode, info = x2, mode2, info2
    return _finish(problem, Candidate("backlash", joint), ("width", "rotor"), x, mode, info)


def _link_inertia(sig: Signals, joint: str) -> float:
    j = sig.nominal.robot.joint_names.index(joint)
    mm = np.asarray(sig.nominal.model.mass_matrix(sig.qf[sig.qf.shape[0] // 2]))
    return float(mm[j, j])


def _elastic_problem(sig: Signals, joint: str, base: Hypothesis | None = None,
                     warm_start: bool = True) -> _Problem:
    _check_joint(sig, joint)
    cfg = sig.cfg
    effort = float(sig.scale[sig.nominal.robot.joint_names.index(joint)])

    # the motor's mode against the held link, sqrt(stiffness / rotor), at most this (rad/s)
    omega = 2.0 * np.pi * cfg.motor_mode_nyquist * 0.5 / sig.dt

    def build(p: np.ndarray) -> Effect:
        rotor = max(float(p[2]), float(p[0]) / omega**2)
        return JointElasticity(location=joint, stiffness=float(p[0]), damping=float(p[1]),
                               rotor=rotor)

    def loaded(eff: Effect) -> list[tuple[float, float]]:
        span = cfg.max_penetration + 2.0 * effort / eff.stiffness
        return [(-span, span)]

    def pinned(eff: Effect) -> dict[str, str]:
        mode = np.sqrt(eff.stiffness / eff.rotor)
        if mode < (1.0 - 1e-3) * omega:
            return {}
        return {"stiffness": f"the motor mode sits at its bound ({mode / (2 * np.pi):.0f} Hz, "
                f"{cfg.motor_mode_nyquist:.0%} of the encoder's Nyquist frequency): the run bounds "
                "the stiffness from below only, a transmission this stiff is rigid to the "
                "encoder (the rotor then acts as armature)"}

    return _Problem(sig, joint, build, loaded, base, warm_start=warm_start, pinned=pinned)


def true_problem(sig: Signals, eff: Backlash | JointElasticity,
                 base: Hypothesis | None = None) -> _Problem:
    """The fit problem of ``eff``'s kind and joint, ``true_x`` set to its own parameters.

    For a benchmark's yardstick (:mod:`simgap.sim2real.truth_replay`): the true effect
    (on top of ``base``'s), replayed with the link-side estimates the fit would use. Also
    any known effect's replay: a spring fitted on top of another effect, without it.
    """
    if isinstance(eff, Backlash):
        problem = _backlash_problem(sig, eff.location, base)
        values = [eff.width, eff.rotor]
    elif isinstance(eff, JointElasticity):
        problem = _elastic_problem(sig, eff.location, base)
        values = [eff.stiffness, eff.damping, eff.rotor]
    else:
        raise ValueError(f"not a motor-side effect: {eff.name!r}")
    problem.true_x = np.log(np.asarray(values, float))
    return problem


def fit_joint_elasticity(sig: Signals, joint: str, base: Hypothesis | None = None,
                         warm_start: bool = True, prior_mode: str | None = None) -> Fit:
    """Transmission compliance on ``joint``: ``stiffness``, ``damping``, ``rotor`` (see module).

    With ``base`` (a first effect's hypothesis), the spring is fitted on top of it and the
    fit's hypothesis replays both. ``warm_start=False`` runs every evaluation's observer
    over the whole run (the reference of ``simgap sim2real bench``). ``prior_mode`` (an
    earlier fit's mode on the same joint): the line searches run only in it and in the
    one the grid favours (see :func:`_solve`).
    """
    cfg = sig.cfg
    problem = _elastic_problem(sig, joint, base, warm_start)
    inertia = _link_inertia(sig, joint)
    grid = []
    for f in cfg.elastic_freqs:
        for rotor in np.asarray(cfg.elastic_rotor_fractions) * inertia:
            k = inertia * (2 * np.pi * f) ** 2
            for zeta in cfg.elastic_zetas:
                b = 2 * zeta * np.sqrt(k * inertia * rotor / (inertia + rotor))
                grid.append(np.log([k, b, rotor]))
    k_lo = inertia * (2 * np.pi * cfg.elastic_freqs[0] / 2) ** 2
    k_hi = inertia * (2 * np.pi * cfg.elastic_freqs[-1] * 2) ** 2
    lower = np.log([k_lo, 1e-6 * np.sqrt(k_lo * inertia), 1e-3 * inertia])
    upper = np.log([k_hi, 10 * np.sqrt(k_hi * inertia), 10 * inertia])
    x, mode, info = _solve(problem, grid, lower, upper, prior_mode=prior_mode)
    names = ("stiffness", "damping", "rotor")
    return _finish(problem, Candidate("joint_elasticity", joint), names, x, mode, info)


def replay_gap(sig: Signals, fit: Fit, held_out: bool = True) -> float:
    """RMS open-loop error (rad or m) of ``fit`` on the test (or training) windows."""
    horizon = sig.horizon
    starts = window_starts(sig, sig.test if held_out else sig.train, horizon)
    return gap(rollout_errors(sig, fit.hypothesis, starts, horizon))
