"""Transmissions seen through the end effector: a run with an ``ee`` column.

A motor-side spring leaves its link behind the encoder by the deflection
``d_j = (u_j - J_r a_j) / k_j`` (the torque the rotor does not take, over the stiffness); a
gear play under load by half its width, on the side the load presses. The encoder reads the
motor, so to the joint data the link's lag is invisible, but the measured ``ee`` is where the
*links* put it: the kinematic residual ``r = ee - FK(q)`` is ``-sum_j dFK/dq_j d_j`` to first
order, and no inertial error (a mass, a payload, a friction) moves it. All joints'
deflections are therefore one linear regression on the training rows
(:func:`fit_deflections`):

``r_t = -sum_j dFK/dq_j(t) (c_j u_j + e_j a_j + s_j sign(u_j) + d_j)``

with the compliance ``c_j = 1 / k_j``, ``e_j = -J_r / k_j``, the half play ``s_j`` and an
encoder offset ``d_j`` (a sensor bias), their standard errors cluster-robust over the test
pieces (:func:`~.scoring.pieces`: a misfit is correlated in time, the pieces are the
independent observations, as in every other test of the diagnosis). A joint whose
compliance (or half play) is positive at ``cfg.alpha`` over the number of such tests gets a
candidate (:func:`ee_fits`): a spring (or a play) replayed with each window's link started
where the candidate's own parameters put it (the deflection above at the window's first
row), its stiffness and damping refined over a small grid about the regression's values on
the training rows (their replay and their kinematic residual). Like a link-side encoder's
fit (:mod:`.link_side`), the start uses nothing after the window's first row, so it is
judged against the nominal model; and it is supported only when the link lag it implies
removes the validation rows' kinematic residual too (a replay alone cannot tell a link's
lag from added inertia).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats

from simgap.models.effects import Backlash, JointElasticity
from simgap.models.effects.base import Effect
from simgap.sim2real.candidates import Candidate, Fit
from simgap.sim2real.link_side import link_started
from simgap.sim2real.motor_side import _fit_starts, _link_inertia
from simgap.sim2real.rollout import Hypothesis, metric_errors
from simgap.sim2real.scoring import ResidualTest, kinematic_test, pieces
from simgap.sim2real.signals import Signals, forward_kinematics, kinematic_rows

TERMS = ("compliance", "rotor_lag", "half_play", "offset")


@dataclass
class Deflections:
    """The joint regression of the kinematic residual on every joint's deflection model."""

    joints: list[str]
    theta: np.ndarray  # (len(joints), 4): compliance, -rotor/k, half play, offset
    se: np.ndarray  # the same shape, cluster-robust standard errors
    sign_scale: np.ndarray  # per joint: the torque (N m or N) at which sign(u) is smoothed

    def t(self, joint: str, term: str) -> float:
        """The t statistic of one term of one joint."""
        i, k = self.joints.index(joint), TERMS.index(term)
        return float(self.theta[i, k] / self.se[i, k]) if 0 < self.se[i, k] < np.inf else 0.0

    def value(self, joint: str, term: str) -> float:
        """One fitted term."""
        return float(self.theta[self.joints.index(joint), TERMS.index(term)])

    def stiffness(self, joint: str) -> tuple[float, tuple[float, float]]:
        """``1 / compliance`` and its 95 % interval (the compliance's, inverted)."""
        c = self.value(joint, "compliance")
        s = float(self.se[self.joints.index(joint), 0])
        lo, hi = c - 1.96 * s, c + 1.96 * s
        return (1.0 / c if c > 0 else 0.0,
                (1.0 / hi if hi > 0 else 0.0, 1.0 / lo if lo > 0 else np.inf))

    def rotor(self, joint: str) -> float:
        """``J_r = -e / c`` (kg m^2 or kg; 0 where the compliance is not positive)."""
        c = self.value(joint, "compliance")
        return -self.value(joint, "rotor_lag") / c if c > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: per joint, each term's value and t."""
        return {j: {term: {"value": float(self.theta[i, k]),
                           "t": self.t(j, term)} for k, term in enumerate(TERMS)}
                for i, j in enumerate(self.joints)}


def _lever_columns(sig: Signals, delta: float = 1e-5) -> np.ndarray:
    """``dFK/dq_j`` at every row's measured ``q``: (T, 3, n), m per rad or m."""
    rows = sig.u.shape[0]
    q = sig.dataset.q[:rows]
    f0 = sig.ee_fk[:rows]
    cols = []
    for j in range(sig.n):
        qj = q.copy()
        qj[:, j] += delta
        cols.append((forward_kinematics(sig.nominal, qj) - f0) / delta)
    return np.stack(cols, axis=2)


def _sign(u: np.ndarray, scale: float) -> np.ndarray:
    return np.tanh(u / scale)


def _identified(x: np.ndarray, rank: np.ndarray, limit: float = 1e10) -> np.ndarray:
    """Columns of ``x`` the data separate (a numerical rank).

    While a column's variance inflation factor exceeds ``limit``, the one of those with
    the highest ``rank`` (the most specific term: a play before a spring before an offset)
    is dropped: a joint whose torque never changes sign has a play term equal to its
    offset term, and the data then show an offset.
    """
    norm = np.linalg.norm(x, axis=0)
    keep = np.flatnonzero(norm > 0)
    x = x / np.where(norm > 0, norm, 1.0)  # unit columns: the inverse stays accurate
    while keep.size:
        g = x[:, keep].T @ x[:, keep]
        try:
            vif = np.diag(np.linalg.inv(g)) * np.diag(g)
        except np.linalg.LinAlgError:
            vif = np.full(keep.size, np.inf)
        bad = ~np.isfinite(vif) | (vif > limit) | (vif <= 0)
        if not bad.any():
            break
        order = np.lexsort((np.where(bad, vif, -np.inf), np.where(bad, rank[keep], -1)))
        keep = np.delete(keep, order[-1])
    return keep


def fit_deflections(sig: Signals) -> Deflections | None:
    """Every ee-moving joint's deflection terms, jointly (see module); ``None`` without ee."""
    if not sig.has_ee:
        return None
    cfg = sig.cfg
    lever = _lever_columns(sig)
    rms = np.sqrt(np.mean(np.sum(lever**2, axis=1), axis=0))
    joints = [j for j in range(sig.n) if rms[j] > cfg.ee_min_gain]
    if not joints:
        return None
    rows = sig.u.shape[0]
    resid = sig.ee[:rows] - sig.ee_fk[:rows]
    u, a = sig.lp(sig.u), sig.lp(sig.a)
    scales = np.array([cfg.ee_sign_width * max(float(np.std(u[sig.train, j])), 1e-12)
                       for j in joints])
    cols = []
    for j, sc in zip(joints, scales, strict=True):
        for x in (u[:, j], a[:, j], _sign(u[:, j], sc), np.ones(rows)):
            cols.append(-lever[:, :, j] * x[:, None])
    design = np.stack(cols, axis=2)  # (T, 3, p)
    tr = np.flatnonzero(sig.train)
    x = design[tr].reshape(-1, design.shape[2])
    y = resid[tr].reshape(-1)
    # the most specific term is dropped first where two are one (see _identified)
    rank = np.tile([2, 1, 3, 0], len(joints))
    keep = _identified(x, rank)
    xk = x[:, keep]
    bread = np.linalg.inv(xk.T @ xk)
    theta_k = bread @ (xk.T @ y)
    err = (y - xk @ theta_k).reshape(-1, 3)
    where = np.full(rows, -1)
    where[tr] = np.arange(tr.size)
    meat = np.zeros_like(bread)
    for piece in pieces(sig, sig.train):
        i = where[piece]
        i = i[i >= 0]
        score = np.einsum("tip,ti->p", design[tr[i]][:, :, keep], err[i])
        meat += np.outer(score, score)
    theta = np.zeros(x.shape[1])
    se = np.full(x.shape[1], np.inf)
    theta[keep] = theta_k
    se[keep] = np.sqrt(np.maximum(np.diag(bread @ meat @ bread), 0.0))
    names = sig.nominal.robot.joint_names
    k = len(TERMS)
    return Deflections([names[j] for j in joints], theta.reshape(-1, k), se.reshape(-1, k),
                       scales)


def suspects(sig: Signals, found: Deflections, exclude: set[str]) -> list[tuple[str, str]]:
    """``(effect, joint)`` pairs the regression supports, most significant first.

    A joint is a suspect when its compliance or its half play is positive at ``cfg.alpha``
    over the number of such tests (two per joint, one-sided); it is a play when the half
    play is (the nested test: a play under load is a sign switch *plus* its contact's
    compliance), else a spring. At most ``cfg.ee_transmissions``, by their larger ``t``.
    """
    cfg = sig.cfg
    tested = [j for j in found.joints if j not in exclude]
    z = scipy.stats.norm.isf(cfg.alpha / max(2 * len(tested), 1))
    hits = []
    for j in tested:
        t_c, t_s = found.t(j, "compliance"), found.t(j, "half_play")
        if max(t_c, t_s) > z:
            hits.append((max(t_c, t_s), "backlash" if t_s > z else "joint_elasticity", j))
    hits.sort(reverse=True)
    return [(e, j) for _, e, j in hits[:cfg.ee_transmissions]]


def link_lag(sig: Signals, effect: str, joint: str, p: dict[str, float], found: Deflections,
             ) -> np.ndarray:
    """Per row, how far the link lags its encoder under parameters ``p`` (see module).

    A spring's lag is its own torque over stiffness; a play's is its half width on the
    loaded side plus the load over its contact's compliance, as the regression found it.
    """
    j = sig.nominal.robot.joint_names.index(joint)
    u, a = sig.lp(sig.u[:, j]), sig.lp(sig.a[:, j])
    if effect == "joint_elasticity":
        return (u - p["rotor"] * a) / p["stiffness"]
    i = found.joints.index(joint)
    return (0.5 * p["width"] * _sign(u, float(found.sign_scale[i]))
            + found.value(joint, "compliance") * u + found.value(joint, "rotor_lag") * a)


def _candidate(sig: Signals, effect: str, joint: str, p: dict[str, float],
               found: Deflections) -> tuple[Effect, Hypothesis]:
    """The effect at parameters ``p`` and its hypothesis, links started from the deflection."""
    if effect == "joint_elasticity":
        eff: Effect = JointElasticity(location=joint, stiffness=p["stiffness"],
                                      damping=p["damping"], rotor=p["rotor"])
    else:
        eff = Backlash(location=joint, width=p["width"], rotor=p["rotor"])
    lag = link_lag(sig, effect, joint, p, found)
    j = sig.nominal.robot.joint_names.index(joint)
    rows = sig.qf.shape[0]
    full = np.r_[lag, lag[-1:]][:rows]
    qpos, qvel = link_started(sig, eff, joint, sig.qf[:, j] - full,
                              sig.qdf[:, j] - np.gradient(full, sig.dt))
    return eff, Hypothesis((eff,), label=f"{effect}:{joint}", hidden=(qpos, qvel))


def ee_fit(sig: Signals, effect: str, joint: str, found: Deflections) -> Fit:
    """The spring or play at ``joint`` the regression points to, refined on the training rows.

    A spring's stiffness is searched over ``cfg.ee_stiffness_factors`` times the regression's
    and its damping over ``cfg.elastic_zetas_ee`` damping ratios of the motor mode against
    the link (the rotor from the regression, held where the motor mode stays below
    ``cfg.motor_mode_nyquist`` of the encoder's Nyquist frequency); a play's width over
    ``cfg.width_grid``. Both data streams see these parameters: the joints (the training
    windows' replay, the diagnosis' metric) and ``ee`` (the kinematic residual the lag
    leaves on the training rows). The fit is the grid point with the smallest product of
    the two mean squared errors (the sum of their log likelihoods, one weight each: where
    the replay is flat, ``ee`` decides, and the other way round). A parameter is flagged
    when its grid neighbours come within ``cfg.width_profile`` of that product.
    """
    cfg = sig.cfg
    i = found.joints.index(joint)
    nyquist = cfg.motor_mode_nyquist * np.pi / sig.dt
    inertia = _link_inertia(sig, joint)
    starts = _fit_starts(sig, sig.horizon)
    factors = np.asarray(cfg.ee_stiffness_factors)
    grid: list[dict[str, float]] = []
    if effect == "joint_elasticity":
        k0, (klo, khi) = found.stiffness(joint)
        for f in factors:
            k = k0 * f
            rotor = max(found.rotor(joint), k / nyquist**2, 1e-6)
            reduced = inertia * rotor / (inertia + rotor)
            for zeta in cfg.elastic_zetas_ee:
                grid.append({"stiffness": k, "damping": 2 * zeta * np.sqrt(k * reduced),
                             "rotor": rotor})
        names = ("stiffness", "damping", "rotor")
    else:
        # the regression's half play is biased low (the sign switches with the link's
        # torque, not the command's): the width grid of the simulation fits instead
        factors = np.asarray(cfg.width_grid)
        grid = [{"width": w, "rotor": cfg.rotor_fraction * inertia} for w in factors]
        names = ("width", "rotor")
    rows = np.concatenate([r for r in pieces(sig, sig.train) if r[-1] < sig.ee_res.shape[0]])
    mse = []
    for p in grid:
        try:
            _, hyp = _candidate(sig, effect, joint, p, found)
            replay = float(np.mean(metric_errors(sig, hyp, starts, sig.horizon) ** 2))
        except ValueError:  # a spring too stiff for the step
            mse.append(np.inf)
            continue
        left = kinematic_rows(sig, None, _shift(sig, effect, joint, p, found))
        mse.append(replay * float(np.mean(left[rows] ** 2)))
    best = int(np.argmin(mse))
    p = grid[best]
    eff, hyp = _candidate(sig, effect, joint, p, found)
    ident = {k: True for k in names}
    table = np.asarray(mse).reshape(len(factors), -1)
    a, b = np.unravel_index(best, table.shape)

    def flat(axis: int) -> bool:  # a grid neighbour along ``axis`` replays about as well
        idx = [(a + d, b) if axis == 0 else (a, b + d) for d in (-1, 1)]
        near = [table[i] for i in idx if 0 <= i[0] < table.shape[0] and 0 <= i[1] < table.shape[1]]
        return bool(near) and min(near) < cfg.width_profile * table[a, b]

    ident[names[0]] = not flat(0)
    if effect == "joint_elasticity":
        ident["damping"] = not flat(1)
    ident["rotor"] = (effect == "joint_elasticity"
                      and found.rotor(joint) > p["stiffness"] / nyquist**2)
    fit = Fit(Candidate(effect, joint), dict(p), ident, len(names), None, hyp, eff,
              mode="ee_deflection")
    if effect == "joint_elasticity":
        _, (klo, khi) = found.stiffness(joint)
        fit.intervals["stiffness"] = (klo * p["stiffness"] / k0, khi * p["stiffness"] / k0)
    else:
        s = float(found.se[i, 2])
        fit.intervals["width"] = (max(p["width"] - 3.92 * s, 0.0), p["width"] + 3.92 * s)
    t = found.t(joint, "compliance" if effect == "joint_elasticity" else "half_play")
    how = "by half its play on the loaded side" if effect == "backlash" else \
        "by the torque over the stiffness"
    fit.notes.append(f"{effect}:{joint} seen through the end effector: its link lags the "
                     f"encoder {how} (t = {t:.1f} in the kinematic residual's regression)")
    return fit


def ee_shift(sig: Signals, fit: Fit, found: Deflections) -> np.ndarray:
    """What ``fit``'s link lag moves the end effector by from ``FK(q)``: (T + 1, 3), m."""
    return _shift(sig, fit.candidate.effect, fit.candidate.location, fit.parameters, found)


def _shift(sig: Signals, effect: str, joint: str, p: dict[str, float], found: Deflections,
           ) -> np.ndarray:
    """:func:`ee_shift` of the effect at parameters ``p``."""
    lag = link_lag(sig, effect, joint, p, found)
    q = sig.dataset.q.copy()
    j = sig.nominal.robot.joint_names.index(joint)
    q[:lag.size, j] -= lag
    q[lag.size:, j] -= lag[-1]
    return forward_kinematics(sig.nominal, q) - sig.ee_fk


def ee_fits(sig: Signals, exclude: set[str]) -> tuple[list[tuple[Fit, ResidualTest]],
                                                      Deflections | None]:
    """The candidates the end effector supports (none without ``ee``), and the regression.

    Each with its held-out kinematic test (:func:`~.scoring.kinematic_test` on the
    validation rows: does the link lag it implies remove the kinematic residual?).
    """
    found = fit_deflections(sig)
    if found is None:
        return [], None
    out = []
    for effect, joint in suspects(sig, found, exclude):
        fit = ee_fit(sig, effect, joint, found)
        fit.ee_shift = ee_shift(sig, fit, found)
        after = kinematic_rows(sig, None, fit.ee_shift)
        out.append((fit, kinematic_test(sig, sig.ee_res, after, sig.val)))
    return out, found
