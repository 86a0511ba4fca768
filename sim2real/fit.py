"""Residual-domain fits: each candidate's parameters from the inverse-dynamics residual.

Every effect here adds a known signature to the residual ``e = u - ID(q, qd, a)``, linear
in its parameters (friction, payload mass and centre, torque offset, steady wind) or
linear after a Gauss-Newton step (encoder offset) or a line search (dead time). Each is
fitted on the training rows jointly with the nominal model's inertial tolerance
(:func:`simgap.sim2real.nuisance.linear_fit`), which also gives its 95 % intervals and the
tolerance test: whether the parameters stand out against what a few percent of mass
error and the noise would fit. Motor-side effects (backlash, joint elasticity) have no
closed-form signature: :mod:`simgap.sim2real.motor_side` fits them by simulation.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize
import scipy.stats

from simgap.models.effects import (
    ActuatorDelay,
    JointFriction,
    Payload,
    SensorBias,
    TorqueOffset,
    Wind,
)
from simgap.sim2real.candidates import Candidate, Fit
from simgap.sim2real.dynamics import lowpass
from simgap.sim2real.nuisance import LinearFit, linear_fit
from simgap.sim2real.rollout import Hypothesis, shifted_inputs
from simgap.sim2real.signals import Signals, ee_sensitivity, kinematic_residual


def _flag(sig: Signals, fit: Fit, names: tuple[str, ...], cond: float) -> None:
    """Identifiable: a regressor that is not (near) collinear, an interval near the value."""
    cfg = sig.cfg
    for k in names:
        v = fit.parameters[k]
        lo, hi = fit.intervals[k]
        half = 0.5 * (hi - lo)
        ok = bool(cond < cfg.max_cond and np.isfinite(half) and v != 0
                  and half <= cfg.max_rel_halfwidth * abs(v))
        fit.identifiable[k] = ok
        if not ok and v != 0:
            fit.notes.append(f"{fit.key}: {k} is not identifiable from this run (its 95 % "
                             f"interval {lo:.3g} .. {hi:.3g} reaches further than "
                             f"{cfg.max_rel_halfwidth:.0%} from it)")


def _test(fit: Fit, lin: LinearFit) -> None:
    """The tolerance test's numbers, and the nuisance fitted with the candidate."""
    fit.test = {"chi2": lin.chi2, "dof": lin.dof, "p": lin.p, "cond": lin.cond}
    fit.nuisance = lin.nuisance_hat


def _column(sig: Signals, j: int, values: np.ndarray) -> np.ndarray:
    """A generalised force ``values`` (T-1,) on joint ``j`` as a signature (T-1, n)."""
    out = np.zeros_like(sig.ef)
    out[:, j] = values
    return sig.signature(out)


def friction_rows(sig: Signals, j: int) -> np.ndarray:
    """Training rows of joint ``j`` clear of near-zero speed (``cfg.friction_*``)."""
    cfg = sig.cfg
    qd, tr = sig.qdf[:-1, j], sig.train
    raw = sig.dataset.qd[:, j]
    noise = float(np.std(raw - lowpass(raw, sig.dt, 0.2 / sig.dt)))
    slow = np.abs(qd) < max(cfg.friction_slow * float(np.std(qd[tr])),
                            cfg.friction_noise * noise)
    k = int(round(cfg.friction_pad_s / sig.dt))
    near = np.convolve(slow.astype(float), np.ones(2 * k + 1), "same") > 0.5
    for rows in (tr & ~near, tr & ~slow, tr):
        if rows.sum() >= 20:
            return rows
    return tr


def fit_friction(sig: Signals, target: np.ndarray, joint: str) -> Fit:
    """Coulomb and viscous friction on ``joint``: ``e_j = c sign(qd_j) + v qd_j``, ``c, v >= 0``.

    Fitted after a further low-pass (``cfg.friction_cutoff_hz``) on the training rows clear
    of near-zero speed, where the dry force has saturated (:func:`friction_rows`).
    """
    j = sig.nominal.robot.joint_names.index(joint)
    qd = sig.qdf[:-1, j]
    # implicitfast integrates joint damping implicitly: the damper acts on qd_{k+1}
    x = np.stack([_column(sig, j, np.sign(qd)), _column(sig, j, sig.qdf[1:, j])], axis=2)
    lin = linear_fit(sig, x, target, friction_rows(sig, j), nonneg=np.array([True, True]),
                     cutoff=min(sig.cfg.friction_cutoff_hz, sig.cutoff))
    params = {"coulomb": float(lin.theta[0]), "viscous": float(lin.theta[1])}
    eff = JointFriction(location=joint, **params)
    fit = Fit(Candidate("joint_friction", joint), params, {}, 2, lin.yhat,
              Hypothesis((eff,), label=f"joint_friction:{joint}"), eff)
    fit.intervals = {k: (max(lo, 0.0), hi) for k, (lo, hi) in zip(params, lin.intervals,
                                                                  strict=True)}
    _flag(sig, fit, ("coulomb", "viscous"), lin.cond)
    _test(fit, lin)
    return fit


def fit_friction_all(sig: Signals, target: np.ndarray) -> Fit:
    """Coulomb and viscous friction on every controlled joint, each its own pair.

    Parameters ``coulomb_<joint>`` and ``viscous_<joint>``; ``2 n`` fitted parameters. The
    test adds the joints' chi-square statistics (their rows do not overlap).
    """
    names = sig.nominal.robot.joint_names
    fits = [fit_friction(sig, target, j) for j in names]
    yhat = np.sum([f.yhat for f in fits], axis=0)
    params, ident, intervals = {}, {}, {}
    for name, f in zip(names, fits, strict=True):
        for key in ("coulomb", "viscous"):
            params[f"{key}_{name}"] = f.parameters[key]
            ident[f"{key}_{name}"] = f.identifiable[key]
            intervals[f"{key}_{name}"] = f.intervals[key]
    effects = tuple(f.effect for f in fits)
    out = Fit(Candidate("joint_friction", "all"), params, ident, 2 * len(names), yhat,
              Hypothesis(effects, label="joint_friction:all"), effects[0],
              ["friction on every joint: parameters coulomb_<joint>, viscous_<joint>"])
    out.intervals = intervals
    out.notes += [n for f in fits for n in f.notes]
    chi2 = sum(f.test["chi2"] for f in fits)
    dof = sum(f.test["dof"] for f in fits)
    out.test = {"chi2": chi2, "dof": dof, "p": float(scipy.stats.chi2.sf(chi2, dof)) if dof
                else 1.0, "cond": max(f.test["cond"] for f in fits)}
    return out


def fit_payload(sig: Signals, target: np.ndarray, cand: Candidate) -> Fit:
    """A compact mass on ``cand.location``: mass ``m >= 0`` and centre ``c`` in the body's frame.

    Linear in ``(m, m c)`` (the first four inertial parameters of the body's frame). The
    centre is kept when it stands out (a chi-square test of ``m c`` at ``cfg.alpha``),
    else the mass is refitted at the body's origin (one parameter).
    """
    nm = sig.nominal
    i = nm.frames.index(cand.location)
    if "regressor" not in sig.cache:
        sig.cache["regressor"] = nm.regressor(sig.q, sig.qd, sig.a)
    y = sig.cache["regressor"][:, :, 10 * i:10 * i + 4]
    x = np.stack([sig.signature(y[:, :, k]) for k in range(4)], axis=2)
    full = linear_fit(sig, x, target, sig.train, nonneg=np.array([True, False, False, False]))
    mass = float(full.theta[0])
    com = full.theta[1:] / mass if mass > 0 else np.zeros(3)
    # is the centre needed? (its first moment, tested given the mass)
    point = linear_fit(sig, x[:, :, :1], target, sig.train, nonneg=np.array([True]))
    h_cov = np.diag(full.se[1:] ** 2)
    h_chi2 = float(full.theta[1:] @ np.linalg.pinv(h_cov) @ full.theta[1:]) if mass > 0 else 0.0
    keep_com = bool(mass > 0 and scipy.stats.chi2.sf(h_chi2, 3) < sig.cfg.alpha
                    and float(np.linalg.norm(com)) < 2.0 * max(sig.ee_lever, 0.1))
    lin = full if keep_com else point
    mass = float(lin.theta[0])
    com = com if keep_com else np.zeros(3)
    params = {"mass": mass}
    if keep_com:
        params.update(com_x=float(com[0]), com_y=float(com[1]), com_z=float(com[2]))
    eff = Payload(location=cand.location, mass=mass, com_x=float(com[0]), com_y=float(com[1]),
                  com_z=float(com[2]))
    fit = Fit(cand, params, {}, 4 if keep_com else 1, lin.yhat,
              Hypothesis((eff,), label=f"payload:{cand.location}"), eff)
    lo, hi = lin.intervals[0]
    fit.intervals["mass"] = (max(lo, 0.0), hi)
    if keep_com:
        for k, name in enumerate(("com_x", "com_y", "com_z")):
            s = full.se[1 + k] / max(mass, 1e-12)
            fit.intervals[name] = (params[name] - 1.96 * s, params[name] + 1.96 * s)
            fit.identifiable[name] = True
        fit.notes.append(f"payload:{cand.location}: its centre of mass sits "
                         f"{np.linalg.norm(com):.3g} m from the body's origin")
    _flag(sig, fit, ("mass",), lin.cond)
    _test(fit, lin)
    return fit


def _bias_from_ee(sig: Signals, joint: int, rows: np.ndarray) -> tuple[float, float]:
    """Encoder offset of ``joint`` from the measured ``ee`` (Gauss-Newton) and its std error."""
    b, delta, se = 0.0, 1e-4, np.inf
    for _ in range(4):
        vec = np.zeros(sig.n)
        vec[joint] = b
        r = kinematic_residual(sig, vec, rows).ravel()
        vec[joint] = b + delta
        jac = (r - kinematic_residual(sig, vec, rows).ravel()) / delta
        jj = max(float(jac @ jac), 1e-300)
        step = float(jac @ r / jj)
        b += step
        # the kinematic residual is white noise of ee_noise (m) per axis and row
        se = max(sig.ee_noise, 1e-9) / np.sqrt(jj) * np.sqrt(sig.cfg.ee_row_step)
        if abs(step) < 1e-9:
            break
    return b, float(se)


def fit_bias(sig: Signals, target: np.ndarray, joint: str) -> Fit:
    """Encoder offset on ``joint``: the true position is ``q - b``.

    With a measured ``ee`` on which ``joint`` acts (above ``cfg.ee_min_gain``), ``b``
    comes from the kinematic residual (Gauss-Newton on ``ee - FK(q - b)``, training rows),
    which no inertial error moves; otherwise from the inverse-dynamics residual (two
    Gauss-Newton steps on the signature ``ID(q - b) - ID(q)``, jointly with the nuisance).
    """
    cfg = sig.cfg
    nm = sig.nominal
    j = nm.robot.joint_names.index(joint)
    tr = sig.train
    tau0 = nm.inverse_dynamics(sig.q, sig.qd, sig.a)

    def sig_at(b: float) -> np.ndarray:
        q = sig.q.copy()
        q[:, j] -= b
        return sig.signature(nm.inverse_dynamics(q, sig.qd, sig.a) - tau0)

    delta = 1e-3
    d1 = sig_at(delta) / delta
    strength = float(np.sqrt(np.mean((d1[tr] / sig.scale) ** 2)))
    rows = np.flatnonzero(tr)[::cfg.ee_row_step]
    ee_gain = float(ee_sensitivity(sig, rows[::10])[j]) if sig.has_ee else 0.0
    from_ee = ee_gain > cfg.ee_min_gain
    lin = None
    if from_ee:
        b, se = _bias_from_ee(sig, j, rows)
        yhat = sig_at(b) if b else np.zeros_like(target)
    else:
        lin = linear_fit(sig, d1[:, :, None], target, tr)
        b = float(lin.theta[0])
        if strength > 1e-4 and b:  # a second Gauss-Newton step at the estimate
            d2 = (sig_at(b + delta) - sig_at(b)) / delta
            lin2 = linear_fit(sig, d2[:, :, None], target - sig_at(b) + b * d2, tr)
            b, lin = float(lin2.theta[0]), lin2
        yhat = sig_at(b) if b else np.zeros_like(target)
        se = float(lin.se[0])
    ident = strength > 1e-4 or from_ee
    lo, hi = nm.robot.chain.actuated[j].range
    limit = (cfg.max_bias_fraction_ee if from_ee else cfg.max_bias_fraction) * (hi - lo)
    implausible = abs(b) > limit
    if not ident or implausible:
        b, yhat = 0.0, np.zeros_like(target)
    bias = np.zeros(sig.n)
    bias[j] = b
    eff = SensorBias(location=joint, bias=b)
    fit = Fit(Candidate("sensor_bias", joint), {"bias": b}, {}, 1, yhat,
              Hypothesis(bias=bias, label=f"sensor_bias:{joint}"), eff, from_ee=from_ee)
    fit.intervals["bias"] = (b - 1.96 * se, b + 1.96 * se)
    _flag(sig, fit, ("bias",), lin.cond if lin is not None else 1.0)
    if not ident:
        fit.identifiable["bias"] = False
        what = "q, qd, u" + (" or ee (it does not move the end effector)" if sig.has_ee
                             else " (and the run has no 'ee' column)")
        fit.notes.append(f"the dynamics do not depend on {joint}'s position: its bias is not "
                         f"identifiable from {what}")
    if implausible:
        fit.notes.append(f"the fitted bias exceeds {limit:.3g} ({joint}'s range share): "
                         "rejected as implausible")
    if from_ee:
        fit.notes.append(f"{joint}'s bias fitted on the measured end-effector position")
        fit.test = {"chi2": (b / se) ** 2 if se > 0 else 0.0, "dof": 1, "cond": 1.0,
                    "p": float(_chi2_sf((b / se) ** 2 if se > 0 else 0.0, 1))}
    else:
        _test(fit, lin)
    return fit


def _chi2_sf(x: float, dof: int) -> float:
    return float(scipy.stats.chi2.sf(x, dof))


def _delay_signature(sig: Signals, cols: list[int], tau: float) -> np.ndarray:
    """The residual a dead time ``tau`` (s, fractional samples) on ``cols`` leaves, low-passed."""
    u = sig.dataset.u
    shift = np.zeros(sig.n)
    shift[cols] = tau / sig.dt
    late = shifted_inputs(u, shift)
    full = np.zeros_like(sig.ef)
    full[:, cols] = (u - late)[:-1, cols]
    return sig.signature(full)


def fit_delay(sig: Signals, target: np.ndarray, location: str) -> Fit:
    """Dead time on one joint (or ``all``): ``e_j = u_j(t) - u_j(t - tau)``.

    The best whole-sample delay of a grid up to ``cfg.max_delay_s``, refined to a fraction
    of a sample (bounded line search between its neighbours; the commands interpolated
    linearly). Its interval is the profile's: the delays whose training residual stays
    within the chi-square(1) 95 % quantile of the best.
    """
    names = sig.nominal.robot.joint_names
    cols = list(range(sig.n)) if location == "all" else [names.index(location)]
    tr = sig.train
    w = 1.0 / sig.scale
    c = min(1.0, 2 * sig.cutoff * sig.dt)

    def sse(tau: float) -> float:
        y = _delay_signature(sig, cols, tau)
        return float(np.sum(((target[tr] - y[tr]) * w) ** 2))

    ks = np.arange(0, int(round(sig.max_delay / sig.dt)) + 1)
    grid = np.array([sse(k * sig.dt) for k in ks])
    k = int(np.argmin(grid))
    lo, hi = max(0, k - 1) * sig.dt, min(ks[-1], k + 1) * sig.dt
    if hi > lo:
        res = scipy.optimize.minimize_scalar(sse, bounds=(lo, hi), method="bounded",
                                             options={"xatol": 0.01 * sig.dt})
        tau, best = (float(res.x), float(res.fun)) if res.fun < grid[k] else (k * sig.dt, grid[k])
    else:
        tau, best = k * sig.dt, float(grid[k])
    yhat = _delay_signature(sig, cols, tau)
    # profile interval: sse(tau') - sse(tau) <= 3.84 s2 / c, s2 the residual variance per row
    s2 = best / max(tr.sum() * len(cols), 1)
    bound = best + 3.84 * s2 / c
    inside = ks[grid <= bound] * sig.dt
    lo_i = float(min(inside.min(), tau) - sig.dt) if inside.size else 0.0
    hi_i = float(max(inside.max(), tau) + sig.dt) if inside.size else sig.max_delay
    shift = np.zeros(sig.n)
    shift[cols] = tau / sig.dt
    eff = ActuatorDelay(location=location, delay=tau)
    fit = Fit(Candidate("actuator_delay", location), {"delay": tau}, {}, 1, yhat,
              Hypothesis(shift=shift, label=f"actuator_delay:{location}"), eff)
    fit.intervals["delay"] = (max(lo_i, 0.0), hi_i)
    fit.identifiable["delay"] = tau > 0
    # linearised design for the tolerance test: the signature's change per second of delay
    eps = 0.25 * sig.dt
    d1 = (_delay_signature(sig, cols, tau + eps) - _delay_signature(sig, cols, max(tau - eps, 0)))
    d1 /= (tau + eps - max(tau - eps, 0))
    # against the nuisance, its command-timing column within its physical range (a sample):
    # a dead time is that column beyond it, whatever the weight of its prior
    lin = linear_fit(sig, d1[:, :, None], target - yhat + tau * d1, tr, nonneg=np.array([True]),
                     bounded=True)
    _test(fit, lin)
    if tau == 0:  # no dead time at all: nothing to test
        fit.test.update(chi2=0.0, p=1.0)
    return fit


def fit_offset(sig: Signals, target: np.ndarray, joint: str) -> Fit:
    """A constant torque (force) on ``joint``, beside its motor: ``e_j = -offset``."""
    j = sig.nominal.robot.joint_names.index(joint)
    x = _column(sig, j, -np.ones(sig.ef.shape[0]))[:, :, None]
    lin = linear_fit(sig, x, target, sig.train)
    offset = float(lin.theta[0])
    add = np.zeros_like(sig.dataset.u)
    add[:, j] = offset
    eff = TorqueOffset(location=joint, offset=offset)
    fit = Fit(Candidate("torque_offset", joint), {"offset": offset}, {}, 1, lin.yhat,
              Hypothesis(u_add=add, label=f"torque_offset:{joint}"), eff)
    fit.intervals["offset"] = lin.intervals[0]
    _flag(sig, fit, ("offset",), lin.cond)
    _test(fit, lin)
    return fit


def fit_wind(sig: Signals, target: np.ndarray) -> Fit:
    """A steady horizontal world force on the links, spread by their exposed area.

    ``e = -E(q) F`` with ``E`` the joint forces of a unit force along world x and y
    (:meth:`~simgap.sim2real.dynamics.NominalModel.exposure`); parameters ``force`` (the
    magnitude, N), ``heading`` (rad) and the components ``force_x``, ``force_y``. Gusts
    are not modelled: they stay in the residual.
    """
    nm = sig.nominal
    full = nm.exposure(sig.dataset.q)
    x = np.stack([sig.signature(-full[:-1, :, k]) for k in range(2)], axis=2)
    lin = linear_fit(sig, x, target, sig.train)
    fx, fy = (float(v) for v in lin.theta)
    add = full @ lin.theta
    force = float(np.hypot(fx, fy))
    eff = Wind(location="world", speed=0.0)
    params = {"force": force, "heading": float(np.arctan2(fy, fx)), "force_x": fx,
              "force_y": fy}
    fit = Fit(Candidate("wind", "world"), params, {}, 2, lin.yhat,
              Hypothesis(u_add=add, label="wind:world"), eff)
    (xlo, xhi), (ylo, yhi) = lin.intervals
    fit.intervals = {"force_x": (xlo, xhi), "force_y": (ylo, yhi)}
    sf = float(np.hypot(lin.se[0], lin.se[1]) / np.sqrt(2))
    fit.intervals["force"] = (max(force - 1.96 * sf, 0.0), force + 1.96 * sf)
    fit.intervals["heading"] = (params["heading"] - 1.96 * sf / max(force, 1e-12),
                                params["heading"] + 1.96 * sf / max(force, 1e-12))
    _flag(sig, fit, ("force",), lin.cond)
    fit.identifiable.update(heading=fit.identifiable["force"], force_x=True, force_y=True)
    _test(fit, lin)
    fit.notes.append("wind: a steady horizontal force on the links, spread by exposed area "
                     "(gusts stay in the residual)")
    return fit


def rattle_index(sig: Signals) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: ``(M_jj |a_j|_hf / limit, |a_j|_hf / median_k |a_k|_hf)``.

    ``|a|_hf`` is the RMS of the acceleration above the cutoff, on every row but the
    delay margin and the last few (a run may start inside its play).
    """
    mm = sig.nominal.model.mass_matrix(sig.qf[sig.qf.shape[0] // 2])
    inertia = np.diag(np.asarray(mm))
    hf = sig.a - sig.lp(sig.a)
    rows = np.zeros(hf.shape[0], bool)
    rows[int(np.ceil(sig.max_delay / sig.dt)) + 1:-5] = True
    acc = np.sqrt(np.mean(hf[rows] ** 2, axis=0))
    return acc * inertia / sig.scale, acc / max(float(np.median(acc)), 1e-12)


def rattling(sig: Signals) -> str | None:
    """The joint that rattles most, if any (``cfg.rattle_rel``, ``cfg.rattle_torque``)."""
    torque, rel = rattle_index(sig)
    ok = (rel > sig.cfg.rattle_rel) & (torque > sig.cfg.rattle_torque)
    if not ok.any():
        return None
    return sig.nominal.robot.joint_names[int(np.argmax(np.where(ok, rel, 0.0)))]
