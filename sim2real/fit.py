"""Fit each candidate's parameters on the training rows of a run.

Fast fits regress the low-passed inverse-dynamics residual (:mod:`simgap.sim2real.signals`)
on the candidate's signature, which is linear (friction, payload), linear after one
Gauss-Newton step (sensor bias) or a grid over whole samples (actuator delay), with
``scipy.optimize.lsq_linear``; backlash has no closed-form signature and is fitted by
``scipy.optimize.least_squares`` on multi-step predictions of the plant with backlash, its
link side started from an observer (:mod:`simgap.sim2real.motor_side`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from simgap.models.effects import ActuatorDelay, JointFriction, Payload, SensorBias
from simgap.models.effects.base import Effect
from simgap.sim2real.candidates import Candidate
from simgap.sim2real.dynamics import lowpass
from simgap.sim2real.rollout import Hypothesis
from simgap.sim2real.signals import MAX_DELAY, Signals, ee_sensitivity, kinematic_residual

#: A parameter is flagged non-identifiable when its signature explains less than this
#: fraction of the residual's norm scale, or its regressors are this close to collinear.
MIN_SIGNAL = 1e-6
MAX_COND = 1e6
#: Friction fit settings. Near zero speed the dry force is unknown (MuJoCo's soft friction
#: constraint, or a real joint's stick and Stribeck zone, saturates over a small speed that
#: depends on the joint's inertia and load): rows whose speed is under ``slow`` times the
#: joint's speed std (or ``noise`` times its encoder's velocity noise) are left out, with
#: ``pad`` s either side. Residual and regressors are low-passed further at ``cutoff`` Hz
#: (the residual's acceleration noise grows with frequency, the friction signal sits low). A
#: coefficient whose standard error exceeds ``max_rel_se`` of its value is flagged.
FRICTION_SMOOTHING = {"slow": 0.2, "noise": 3.0, "pad": 0.08, "cutoff": 3.0, "max_rel_se": 0.15}
#: A sensor bias beyond this fraction of the joint's range is rejected as implausible
#: (``MAX_BIAS_FRACTION_EE`` when it is measured kinematically on ``ee``).
MAX_BIAS_FRACTION = 0.05
MAX_BIAS_FRACTION_EE = 0.25
#: Every ``EE_ROW_STEP``-th training row enters the bias fit on ``ee``; a joint moves the
#: end effector (its bias is fitted on ``ee``) above ``EE_MIN_GAIN`` m per rad (or m).
EE_ROW_STEP = 4
EE_MIN_GAIN = 1e-3


@dataclass
class Fit:
    """A fitted candidate.

    Attributes:
        candidate: what was fitted.
        parameters: SI values, section 5 names.
        identifiable: per parameter, whether the run determines it.
        n_params: number of fitted parameters.
        yhat: the fitted signature in the residual (T-1, n), low-passed, or ``None``
            (backlash: not a residual-domain model).
        hypothesis: the plant to replay it.
        effect: the effect object (location and parameters), for the report.
        mode: a motor-side fit's link-side start mode (:data:`motor_side.MODES`).
        ee_shift: what the effect moves the end effector by from the rigid ``FK(q)`` of
            the measured ``q`` (T, 3), m, where it models that (a flexible link's
            deflection, :mod:`elastic`), else ``None``.

    """

    candidate: Candidate
    parameters: dict[str, float]
    identifiable: dict[str, bool]
    n_params: int
    yhat: np.ndarray | None
    hypothesis: Hypothesis
    effect: Effect
    notes: list[str] = field(default_factory=list)
    mode: str | None = None
    ee_shift: np.ndarray | None = None


def _lsq(x: np.ndarray, y: np.ndarray, w: np.ndarray, nonneg: bool) -> tuple[np.ndarray, float]:
    """Weighted least squares ``y ~ x theta`` (x: (m, p)), optional ``theta >= 0``; cond."""
    xs, ys = x * w[:, None], y * w
    lb = 0.0 if nonneg else -np.inf
    res = scipy.optimize.lsq_linear(xs, ys, bounds=(lb, np.inf), method="bvls")
    sv = np.linalg.svd(xs, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    return res.x, cond


def _friction_rows(sig: Signals, j: int) -> np.ndarray:
    """Training rows of joint ``j`` clear of near-zero speed (see :data:`FRICTION_SMOOTHING`)."""
    cfg = FRICTION_SMOOTHING
    qd, tr = sig.qdf[:-1, j], sig.train
    raw = sig.dataset.qd[:, j]
    noise = float(np.std(raw - lowpass(raw, sig.dt, 0.2 / sig.dt)))
    slow = np.abs(qd) < max(cfg["slow"] * float(np.std(qd[tr])), cfg["noise"] * noise)
    k = int(round(cfg["pad"] / sig.dt))
    near = np.convolve(slow.astype(float), np.ones(2 * k + 1), "same") > 0.5
    for rows in (tr & ~near, tr & ~slow, tr):
        if rows.sum() >= 20:
            return rows
    return tr


def _relative_se(x: np.ndarray, r: np.ndarray, theta: np.ndarray, dt: float,
                 cutoff: float) -> np.ndarray:
    """Standard error of ``theta`` over ``|theta|`` for band-limited residuals ``r``.

    Rows low-passed at ``cutoff`` Hz carry ``2 cutoff`` independent samples per second.
    """
    m, p = x.shape
    n_eff = m * dt * 2.0 * cutoff
    if n_eff <= p + 1:
        return np.full(p, np.inf)
    gram = x.T @ x
    if np.linalg.matrix_rank(gram) < p:
        return np.full(p, np.inf)
    sigma2 = float(np.mean(r**2)) * n_eff / (n_eff - p)
    cov = sigma2 * np.linalg.inv(gram) * (m / n_eff)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore"):
        return np.where(np.abs(theta) > 0, se / np.abs(theta), np.inf)


def fit_friction(sig: Signals, target: np.ndarray, joint: str) -> Fit:
    """Coulomb and viscous friction on ``joint``: ``e_j = c sign(qd_j) + v qd_j``.

    Fitted (``c, v >= 0``) after a further low-pass, on the training rows clear of
    near-zero speed (where the dry force has not saturated); a coefficient is flagged
    non-identifiable when its standard error exceeds ``max_rel_se`` of it (the run does
    not excite it above the noise). See :data:`FRICTION_SMOOTHING`.
    """
    cfg = FRICTION_SMOOTHING
    j = sig.nominal.robot.joint_names.index(joint)
    qd = sig.qdf[:-1, j]
    # implicitfast integrates joint damping implicitly: the damper acts on qd_{k+1}.
    qd_next = sig.qdf[1:, j]
    fc = min(float(cfg["cutoff"]), sig.cutoff)
    rows = _friction_rows(sig, j)
    if sig.free_dirs is None:  # the force acts on joint j's row alone: x (T-1, 2)
        x = np.stack([sig.lp(np.sign(qd)), sig.lp(qd_next)], axis=1)
        x2 = lowpass(x, sig.dt, fc)[rows]
        y2 = lowpass(target[:, j], sig.dt, fc)[rows]
    else:  # a free link angle spreads it over the joints: x (T-1, n, 2), every row
        x = np.zeros((2, *target.shape))
        x[0, :, j], x[1, :, j] = np.sign(qd), qd_next
        x = np.stack([sig.signature(xi) for xi in x], axis=-1)
        w = 1.0 / sig.scale
        x2 = (lowpass(x, sig.dt, fc)[rows] * w[None, :, None]).reshape(-1, 2)
        y2 = (lowpass(target, sig.dt, fc)[rows] * w).ravel()
    theta, cond = _lsq(x2, y2, np.ones(y2.size), nonneg=True)
    rel = _relative_se(x2, y2 - x2 @ theta, theta, sig.dt, fc)
    moving = float(np.std(qd[sig.train])) > 1e-6 and cond < MAX_COND
    ident = {key: bool(moving and rel[i] <= cfg["max_rel_se"])
             for i, key in enumerate(("coulomb", "viscous"))}
    force = x @ theta
    yhat = force if force.ndim == 2 else np.zeros_like(target)
    if force.ndim == 1:  # joint j's row alone
        yhat[:, j] = force
    params = {"coulomb": float(theta[0]), "viscous": float(theta[1])}
    eff = JointFriction(location=joint, **params)
    fit = Fit(Candidate("joint_friction", joint), params, ident, 2, yhat,
              Hypothesis((eff,), label=f"joint_friction:{joint}"), eff)
    for i, key in enumerate(("coulomb", "viscous")):
        if not ident[key]:
            se = f"{rel[i]:.0%}" if rel[i] < 10 else "over 1000%"
            fit.notes.append(f"{key} friction on {joint} is not identifiable from this run: its "
                             f"standard error is {se} of the estimate (the run does not "
                             "excite it above the noise)")
    return fit


def fit_payload(sig: Signals, target: np.ndarray, cand: Candidate) -> Fit:
    """Point mass at ``cand.location``: ``e = m Y_b(q, qd, a)``, ``m >= 0``."""
    nm = sig.nominal
    y = sig.signature(nm.payload_regressor(cand.location, sig.q, sig.qd, sig.a))
    tr = sig.train
    w = 1.0 / sig.scale
    x = (y[tr] * w).ravel()[:, None]
    m, cond = _lsq(x, (target[tr] * w).ravel(), np.ones(x.shape[0]), nonneg=True)
    mass = float(m[0])
    eff = Payload(location=cand.location, mass=mass)
    ident = bool(np.linalg.norm(x) > MIN_SIGNAL)
    return Fit(cand, {"mass": mass}, {"mass": ident}, 1, mass * y,
               Hypothesis((eff,), label=f"payload:{cand.location}"), eff)


def _bias_from_ee(sig: Signals, joint: int, rows: np.ndarray) -> float:
    """Encoder offset of ``joint`` from the measured ``ee``: Gauss-Newton on FK(q - b)."""
    b = 0.0
    delta = 1e-4
    for _ in range(4):
        vec = np.zeros(sig.n)
        vec[joint] = b
        r = kinematic_residual(sig, vec, rows).ravel()
        vec[joint] = b + delta
        jac = (r - kinematic_residual(sig, vec, rows).ravel()) / delta
        step = float(jac @ r / max(float(jac @ jac), 1e-300))
        b += step
        if abs(step) < 1e-9:
            break
    return b


def fit_bias(sig: Signals, target: np.ndarray, joint: str) -> Fit:
    """Encoder offset on ``joint``: the true position is ``q - b``.

    With a measured ``ee`` on which ``joint`` acts, ``b`` comes from the kinematic residual
    (Gauss-Newton on ``ee - FK(q - b)``, training rows), which no other rigid-body effect
    moves; otherwise from the inverse-dynamics residual (two Gauss-Newton steps).
    """
    nm = sig.nominal
    j = nm.robot.joint_names.index(joint)
    tr = sig.train
    w = 1.0 / sig.scale
    tau0 = nm.inverse_dynamics(sig.q, sig.qd, sig.a)

    def sig_at(b: float) -> np.ndarray:
        q = sig.q.copy()
        q[:, j] -= b
        return sig.signature(nm.inverse_dynamics(q, sig.qd, sig.a) - tau0)

    delta = 1e-3
    d1 = sig_at(delta) / delta
    x = (d1[tr] * w).ravel()[:, None]
    strength = float(np.linalg.norm(x)) / np.sqrt(x.shape[0])
    ident_dyn = strength > 1e-4
    rows = np.flatnonzero(tr)[::EE_ROW_STEP]
    ee_gain = float(ee_sensitivity(sig, rows[::10])[j]) if sig.has_ee else 0.0
    from_ee = ee_gain > EE_MIN_GAIN
    if from_ee:
        b = _bias_from_ee(sig, j, rows)
        yhat = sig_at(b) if b else np.zeros_like(target)
    else:
        b, _ = _lsq(x, (target[tr] * w).ravel(), np.ones(x.shape[0]), nonneg=False)
        b = float(b[0])
        yhat = sig_at(b) if b else np.zeros_like(target)
        if ident_dyn and b:
            step, _ = _lsq(x, ((target - yhat)[tr] * w).ravel(), np.ones(x.shape[0]),
                           nonneg=False)
            b += float(step[0])
            yhat = sig_at(b)
    ident = ident_dyn or from_ee
    if not ident:
        b, yhat = 0.0, np.zeros_like(target)
    lo, hi = nm.robot.chain.actuated[j].range
    implausible = abs(b) > (MAX_BIAS_FRACTION_EE if from_ee else MAX_BIAS_FRACTION) * (hi - lo)
    if implausible:
        b, yhat = 0.0, np.zeros_like(target)
    bias = np.zeros(sig.n)
    bias[j] = b
    eff = SensorBias(location=joint, bias=b)
    fit = Fit(Candidate("sensor_bias", joint), {"bias": b}, {"bias": ident}, 1, yhat,
              Hypothesis(bias=bias, label=f"sensor_bias:{joint}"), eff)
    if implausible:
        lim = MAX_BIAS_FRACTION_EE if from_ee else MAX_BIAS_FRACTION
        fit.notes.append(f"the fitted bias exceeds {lim:.0%} of {joint}'s range: "
                         "rejected as implausible")
    if from_ee:
        fit.notes.append(f"{joint}'s bias fitted on the measured end-effector position")
    if not ident:
        what = "q, qd, u" + (" or ee (it does not move the end effector)" if sig.has_ee
                             else " (and the run has no 'ee' column)")
        fit.notes.append(f"the dynamics do not depend on {joint}'s position: its bias is not "
                         f"identifiable from {what}")
    return fit


def fit_delay(sig: Signals, target: np.ndarray, location: str) -> Fit:
    """Whole-sample dead time on one joint (or ``all``): ``e_j = u_j(t) - u_j(t - k dt)``."""
    names = sig.nominal.robot.joint_names
    cols = list(range(sig.n)) if location == "all" else [names.index(location)]
    u = sig.dataset.u
    tr = sig.train
    w = 1.0 / sig.scale[cols]
    best = (np.inf, 0, np.zeros_like(target[:, cols]))
    free = sig.free_dirs is not None  # a free link angle spreads a signature over joints
    if free:
        cols_out, w = list(range(sig.n)), 1.0 / sig.scale
        best = (np.inf, 0, np.zeros_like(target))
    else:
        cols_out = cols
    for k in range(1, int(round(MAX_DELAY / sig.dt)) + 1):
        shifted = np.zeros_like(u[:, cols])
        shifted[k:] = u[:-k, cols]
        if free:
            full = np.zeros_like(target)
            full[:, cols] = (u[:, cols] - shifted)[:-1]
            y = sig.signature(full)
        else:
            y = sig.lp((u[:, cols] - shifted)[:-1])
        sse = float(np.sum(((target[tr][:, cols_out] - y[tr]) * w) ** 2))
        if sse < best[0]:
            best = (sse, k, y)
    _, k, y = best
    yhat = np.zeros_like(target)
    yhat[:, cols_out] = y
    shift = np.zeros(sig.n, int)
    shift[cols] = k
    delay = k * sig.dt
    eff = ActuatorDelay(location=location, delay=delay)
    return Fit(Candidate("actuator_delay", location), {"delay": delay}, {"delay": True}, 1,
               yhat, Hypothesis(shift=shift, label=f"actuator_delay:{location}"), eff)


def fit_backlash(sig: Signals, joint: str, base: Hypothesis | None = None) -> Fit:
    """Gear play on ``joint``, on top of ``base``: :func:`.motor_side.fit_backlash`."""
    from simgap.sim2real import motor_side  # it imports Fit from here

    return motor_side.fit_backlash(sig, joint, base)


def fit_friction_all(sig: Signals, target: np.ndarray) -> Fit:
    """Coulomb and viscous friction on every controlled joint, each its own pair.

    Parameters ``coulomb_<joint>`` and ``viscous_<joint>`` (N m, N m s/rad; N, N s/m);
    ``2 n`` fitted parameters (the complexity penalty counts them all). Each joint's pair is
    fitted alone; where a free link angle spreads the signatures over the joints
    (:func:`.signals.free_link`), their overlap is not refitted jointly.
    """
    names = sig.nominal.robot.joint_names
    fits = [fit_friction(sig, target, j) for j in names]
    yhat = np.sum([f.yhat for f in fits], axis=0)
    params, ident = {}, {}
    for name, f in zip(names, fits, strict=True):
        for key in ("coulomb", "viscous"):
            params[f"{key}_{name}"] = f.parameters[key]
            ident[f"{key}_{name}"] = f.identifiable[key]
    effects = tuple(f.effect for f in fits)
    return Fit(Candidate("joint_friction", "all"), params, ident, 2 * len(names), yhat,
               Hypothesis(effects, label="joint_friction:all"), effects[0],
               ["friction on every joint: parameters coulomb_<joint>, viscous_<joint>"])


def fit_candidate(sig: Signals, cand: Candidate, target: np.ndarray | None = None) -> Fit:
    """Fit one candidate to ``target`` (default: the run's low-passed residual)."""
    target = sig.ef if target is None else target
    if cand.effect == "joint_friction" and cand.location == "all":
        return fit_friction_all(sig, target)
    if cand.effect == "joint_friction":
        return fit_friction(sig, target, cand.location)
    if cand.effect == "payload":
        return fit_payload(sig, target, cand)
    if cand.effect == "sensor_bias":
        return fit_bias(sig, target, cand.location)
    if cand.effect == "actuator_delay":
        return fit_delay(sig, target, cand.location)
    if cand.effect == "backlash":
        return fit_backlash(sig, cand.location)
    raise ValueError(f"no fit for effect {cand.effect!r}")


#: A joint "rattles" (its encoder side moves faster than any torque within the limit can
#: move the nominal link: it is decoupled from its load, as a motor in its gear play) when
#: its high-frequency acceleration is ``RATTLE_REL`` times the median joint's (encoder
#: noise is alike on every joint) and its torque equivalent ``RATTLE_TORQUE`` of its limit.
RATTLE_REL = 5.0
RATTLE_TORQUE = 0.1


def rattle_index(sig: Signals) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: ``(M_jj |a_j|_hf / limit, |a_j|_hf / median_k |a_k|_hf)``.

    ``|a|_hf`` is the RMS of the acceleration above the cutoff.
    """
    mm = sig.nominal.model.mass_matrix(sig.qf[sig.qf.shape[0] // 2])
    inertia = np.diag(np.asarray(mm))
    hf = sig.a - sig.lp(sig.a)
    # Every row but the delay margin and the last few: a run that starts at rest with the
    # link in the middle of its play crosses it first thing, within the filter-edge rows that
    # the fits leave out (the low-pass' ringing there is alike on every joint, so it raises
    # no joint above the median).
    rows = np.zeros(hf.shape[0], bool)
    rows[int(np.ceil(MAX_DELAY / sig.dt)) + 1:-5] = True
    acc = np.sqrt(np.mean(hf[rows] ** 2, axis=0))
    return acc * inertia / sig.scale, acc / max(float(np.median(acc)), 1e-12)


def rattling(sig: Signals) -> str | None:
    """The joint that rattles most, if any joint rattles (see :data:`RATTLE_REL`)."""
    torque, rel = rattle_index(sig)
    ok = (rel > RATTLE_REL) & (torque > RATTLE_TORQUE)
    if not ok.any():
        return None
    return sig.nominal.robot.joint_names[int(np.argmax(np.where(ok, rel, 0.0)))]


def fit_backlash_rattle(sig: Signals, joint: str) -> Fit:
    """Gear play on a rattling joint: :func:`fit_backlash`, with a note on the rattle."""
    fit = fit_backlash(sig, joint)
    fit.notes.append(f"{joint} rattles (its encoder moves faster than the nominal load allows): "
                     "the motor side oscillates in the play, which no replay follows sample "
                     "by sample; the width is then poorly determined")
    return fit
