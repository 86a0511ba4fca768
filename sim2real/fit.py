"""Fit each candidate's parameters on the training rows of a run.

Fast fits regress the low-passed inverse-dynamics residual (:mod:`simgap.sim2real.signals`)
on the candidate's signature, which is linear (friction, payload), linear after one
Gauss-Newton step (sensor bias) or a grid over whole samples (actuator delay), with
``scipy.optimize.lsq_linear``; backlash has no closed-form signature and is fitted by
``scipy.optimize.least_squares`` on multi-step predictions of the plant with backlash.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from simgap.models.effects import ActuatorDelay, Backlash, JointFriction, Payload, SensorBias
from simgap.models.effects.base import Effect
from simgap.sim2real.candidates import Candidate
from simgap.sim2real.rollout import Hypothesis, rollout_errors, window_starts
from simgap.sim2real.signals import MAX_DELAY, Signals

#: A parameter is flagged non-identifiable when its signature explains less than this
#: fraction of the residual's norm scale, or its regressors are this close to collinear.
MIN_SIGNAL = 1e-6
MAX_COND = 1e6
#: Backlash widths tried before the local fit, rad or m; the rotor guess, kg m^2 or kg.
BACKLASH_GRID = (0.002, 0.005, 0.01, 0.02, 0.04)
ROTOR_GUESS = 0.01
#: Speeds (fractions of the joint's speed std) over which dry friction is tried to saturate.
FRICTION_SMOOTHING = np.array([0.0, 0.005, 0.01, 0.02, 0.05])
#: A sensor bias beyond this fraction of the joint's range is rejected as implausible.
MAX_BIAS_FRACTION = 0.05
#: Windows of the training rows used by the backlash fit (0.1 s each).
BACKLASH_WINDOWS = 40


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

    """

    candidate: Candidate
    parameters: dict[str, float]
    identifiable: dict[str, bool]
    n_params: int
    yhat: np.ndarray | None
    hypothesis: Hypothesis
    effect: Effect
    notes: list[str] = field(default_factory=list)


def _lsq(x: np.ndarray, y: np.ndarray, w: np.ndarray, nonneg: bool) -> tuple[np.ndarray, float]:
    """Weighted least squares ``y ~ x theta`` (x: (m, p)), optional ``theta >= 0``; cond."""
    xs, ys = x * w[:, None], y * w
    lb = 0.0 if nonneg else -np.inf
    res = scipy.optimize.lsq_linear(xs, ys, bounds=(lb, np.inf), method="bvls")
    sv = np.linalg.svd(xs, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    return res.x, cond


def fit_friction(sig: Signals, target: np.ndarray, joint: str) -> Fit:
    """Coulomb and viscous friction on ``joint``: ``e_j = c sign(qd_j) + v qd_j``."""
    j = sig.nominal.robot.joint_names.index(joint)
    qd = sig.qdf[:-1, j]
    # implicitfast integrates joint damping implicitly: the damper acts on qd_{k+1}.
    qd_next = sig.qdf[1:, j]
    tr = sig.train
    best = None
    # MuJoCo's (and a real joint's) dry friction saturates over a small speed: try a few.
    for v0 in FRICTION_SMOOTHING * max(float(np.std(qd[tr])), 1e-9):
        dry = np.sign(qd) if v0 == 0 else np.clip(qd / v0, -1.0, 1.0)
        xv = np.stack([sig.lp(dry), sig.lp(qd_next)], axis=1)
        th, cd = _lsq(xv[tr], target[tr, j], np.ones(tr.sum()), nonneg=True)
        sse = float(np.sum((target[tr, j] - xv[tr] @ th) ** 2))
        if best is None or sse < best[0]:
            best = (sse, xv, th, cd)
    _, x, theta, cond = best
    yhat = np.zeros_like(target)
    yhat[:, j] = x @ theta
    ident = cond < MAX_COND and np.std(qd[tr]) > 1e-6
    eff = JointFriction(location=joint, coulomb=float(theta[0]), viscous=float(theta[1]))
    return Fit(Candidate("joint_friction", joint), {"coulomb": float(theta[0]),
               "viscous": float(theta[1])}, {"coulomb": ident, "viscous": ident}, 2, yhat,
               Hypothesis((eff,), label=f"joint_friction:{joint}"), eff)


def fit_payload(sig: Signals, target: np.ndarray, cand: Candidate) -> Fit:
    """Point mass at ``cand.location``: ``e = m Y_b(q, qd, a)``, ``m >= 0``."""
    nm = sig.nominal
    y = sig.lp(nm.payload_regressor(cand.location, sig.q, sig.qd, sig.a))
    tr = sig.train
    w = 1.0 / sig.scale
    x = (y[tr] * w).ravel()[:, None]
    m, cond = _lsq(x, (target[tr] * w).ravel(), np.ones(x.shape[0]), nonneg=True)
    mass = float(m[0])
    eff = Payload(location=cand.location, mass=mass)
    ident = bool(np.linalg.norm(x) > MIN_SIGNAL)
    return Fit(cand, {"mass": mass}, {"mass": ident}, 1, mass * y,
               Hypothesis((eff,), label=f"payload:{cand.location}"), eff)


def fit_bias(sig: Signals, target: np.ndarray, joint: str) -> Fit:
    """Encoder offset on ``joint``: the true position is ``q - b``; two Gauss-Newton steps."""
    nm = sig.nominal
    j = nm.robot.joint_names.index(joint)
    tr = sig.train
    w = 1.0 / sig.scale
    tau0 = nm.inverse_dynamics(sig.q, sig.qd, sig.a)

    def sig_at(b: float) -> np.ndarray:
        q = sig.q.copy()
        q[:, j] -= b
        return sig.lp(nm.inverse_dynamics(q, sig.qd, sig.a) - tau0)

    delta = 1e-3
    d1 = sig_at(delta) / delta
    x = (d1[tr] * w).ravel()[:, None]
    strength = float(np.linalg.norm(x)) / np.sqrt(x.shape[0])
    ident = strength > 1e-4
    b, _ = _lsq(x, (target[tr] * w).ravel(), np.ones(x.shape[0]), nonneg=False)
    b = float(b[0])
    yhat = sig_at(b) if b else np.zeros_like(target)
    if ident and b:
        step, _ = _lsq(x, ((target - yhat)[tr] * w).ravel(), np.ones(x.shape[0]), nonneg=False)
        b += float(step[0])
        yhat = sig_at(b)
    lo, hi = nm.robot.chain.actuated[j].range
    implausible = abs(b) > MAX_BIAS_FRACTION * (hi - lo)
    if implausible:
        b, yhat = 0.0, np.zeros_like(target)
    bias = np.zeros(sig.n)
    bias[j] = b
    eff = SensorBias(location=joint, bias=b)
    fit = Fit(Candidate("sensor_bias", joint), {"bias": b}, {"bias": ident}, 1, yhat,
              Hypothesis(bias=bias, label=f"sensor_bias:{joint}"), eff)
    if implausible:
        fit.notes.append(f"the fitted bias exceeds {MAX_BIAS_FRACTION:.0%} of {joint}'s range: "
                         "rejected as implausible")
    if not ident:
        fit.notes.append(f"the dynamics do not depend on {joint}'s position: its bias is not "
                         "identifiable from q, qd, u")
    return fit


def fit_delay(sig: Signals, target: np.ndarray, location: str) -> Fit:
    """Whole-sample dead time on one joint (or ``all``): ``e_j = u_j(t) - u_j(t - k dt)``."""
    names = sig.nominal.robot.joint_names
    cols = list(range(sig.n)) if location == "all" else [names.index(location)]
    u = sig.dataset.u
    tr = sig.train
    w = 1.0 / sig.scale[cols]
    best = (np.inf, 0, np.zeros_like(target[:, cols]))
    for k in range(1, int(round(MAX_DELAY / sig.dt)) + 1):
        shifted = np.zeros_like(u[:, cols])
        shifted[k:] = u[:-k, cols]
        y = sig.lp((u[:, cols] - shifted)[:-1])
        sse = float(np.sum(((target[tr][:, cols] - y[tr]) * w) ** 2))
        if sse < best[0]:
            best = (sse, k, y)
    _, k, y = best
    yhat = np.zeros_like(target)
    yhat[:, cols] = y
    shift = np.zeros(sig.n, int)
    shift[cols] = k
    delay = k * sig.dt
    eff = ActuatorDelay(location=location, delay=delay)
    return Fit(Candidate("actuator_delay", location), {"delay": delay}, {"delay": True}, 1,
               yhat, Hypothesis(shift=shift, label=f"actuator_delay:{location}"), eff)


def fit_backlash(sig: Signals, joint: str, base: Hypothesis | None = None) -> Fit:
    """Gear play on ``joint``: width and rotor inertia by multi-step least squares."""
    horizon = int(round(0.1 / sig.dt))
    starts = window_starts(sig, sig.train, horizon)
    if len(starts) > BACKLASH_WINDOWS:
        starts = starts[np.linspace(0, len(starts) - 1, BACKLASH_WINDOWS).astype(int)]
    base = base or Hypothesis()

    def hyp(width: float, rotor: float) -> Hypothesis:
        eff = Backlash(location=joint, width=width, rotor=rotor)
        return base.combine(Hypothesis((eff,), label=f"backlash:{joint}"))

    def resid(x: np.ndarray) -> np.ndarray:
        return rollout_errors(sig, hyp(float(np.exp(x[0])), float(np.exp(x[1]))), starts,
                              horizon).ravel()

    grid = [(np.sum(resid(np.log([wd, ROTOR_GUESS])) ** 2), wd) for wd in BACKLASH_GRID]
    w0 = min(grid)[1]
    sol = scipy.optimize.least_squares(resid, np.log([w0, ROTOR_GUESS]), method="trf",
                                       diff_step=0.05, max_nfev=20, x_scale=1.0)
    width, rotor = (float(v) for v in np.exp(sol.x))
    jac = sol.jac
    sv = np.linalg.svd(jac, compute_uv=False) if jac.size else np.zeros(2)
    ident_r = bool(sv[-1] > 1e-3 * sv[0]) if sv[0] > 0 else False
    eff = Backlash(location=joint, width=width, rotor=rotor)
    fit = Fit(Candidate("backlash", joint), {"width": width, "rotor": rotor},
              {"width": bool(sv[0] > 0), "rotor": ident_r}, 2, None,
              Hypothesis((eff,), label=f"backlash:{joint}"), eff)
    return fit


def fit_candidate(sig: Signals, cand: Candidate, target: np.ndarray | None = None) -> Fit:
    """Fit one candidate to ``target`` (default: the run's low-passed residual)."""
    target = sig.ef if target is None else target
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
RATTLE_REL = 4.0
RATTLE_TORQUE = 0.1


def rattle_index(sig: Signals) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: ``(M_jj |a_j|_hf / limit, |a_j|_hf / median_k |a_k|_hf)``.

    ``|a|_hf`` is the RMS of the acceleration above the cutoff.
    """
    mm = sig.nominal.model.mass_matrix(sig.qf[sig.qf.shape[0] // 2])
    inertia = np.diag(np.asarray(mm))
    hf = sig.a - sig.lp(sig.a)
    rows = sig.train | sig.test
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
    """Gear play from a rattling joint: width = spread of its encoder's high-passed position."""
    j = sig.nominal.robot.joint_names.index(joint)
    q = sig.dataset.q[:, j]
    hp = q - sig.lp(q)
    lo, hi = np.quantile(hp, [0.002, 0.998])
    width = float(hi - lo)
    eff = Backlash(location=joint, width=width, rotor=ROTOR_GUESS)
    fit = Fit(Candidate("backlash", joint), {"width": width}, {"width": True, "rotor": False},
              1, None, Hypothesis((eff,), label=f"backlash:{joint}"), eff)
    fit.notes.append(f"{joint} rattles (its encoder moves faster than the nominal load allows): "
                     "the motor side oscillates in the play; width from the spread of its "
                     "high-passed position, rotor inertia not identifiable from q, qd, u")
    return fit
