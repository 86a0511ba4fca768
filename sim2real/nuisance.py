"""The nominal model is never exact: its inertial tolerance as a nuisance, and the tolerance test.

A real robot's masses and inertias are known to a few percent
(``DiagnosisConfig.inertial_tolerance``). That error alone leaves an inverse-dynamics
residual: ``Y(q, qd, qdd) d`` with ``Y`` the inertial-parameter regressor
(:meth:`~simgap.sim2real.dynamics.NominalModel.regressor`) and ``d`` the error, here each
body's mass scaled (centre of mass kept) and its rotational inertia scaled, every scale
``~ N(0, tolerance^2)``. The columns of :func:`nuisance_design` are those two directions per
body, per joint a shift of the instant its state enters the inverse dynamics (the
data's sampling convention: where in a sample its velocity holds, a backward difference or
a sensor's filter lag; known to ``cfg.timing_tolerance_samples``), and a shift of the instant
the commands act (one for all joints: a zero-order hold against accelerations from
differences that straddle two samples; known to ``cfg.command_timing_samples``; a dead
time's test keeps it within its physical range, :func:`nuisance_bounds`). The null model of
every test is the nominal one plus them.

:func:`linear_fit` fits a candidate's linear(ised) signature jointly with the nuisance
(maximum a posteriori: the nuisance shrunk towards its prior, the candidate free within its
bounds; bounded-variable least squares) and tests
it: under the null hypothesis (no effect, only the tolerance and whatever else the residual
carries) the fitted parameters have covariance ``V0 = G R S0 R^T G^T + V`` (``G`` the fit's
linear map, ``R`` the nuisance design, ``S0`` its prior, ``V`` the estimate's spread from a
block jackknife over the training blocks, at least the white-noise one); Hotelling's
``T^2 = theta^T V0^-1 theta`` is referred to its F distribution, with Satterthwaite's
degrees of freedom (only the jackknife part is estimated; the prior part is known). Each
joint's rows are weighed by that joint's own residual level, so one joint's large effect
does not steer the shared nuisance. A payload the size of a body's mass error, or a
torque offset the size of a gravity-load error, does not stand out; a friction, which no
inertial error resembles, is judged against the residual's own spread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.stats

from simgap.sim2real.dynamics import lowpass
from simgap.sim2real.signals import Signals, residual_noise_floor


def nuisance_design(sig: Signals) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Low-passed residual signature (T-1, n, K) of each body's mass and inertia scale.

    Returns:
        ``(design, prior standard deviations (K,), labels)``.

    """
    if "nuisance" in sig.cache:
        return sig.cache["nuisance"]
    nm = sig.nominal
    y = nm.regressor(sig.q, sig.qd, sig.a)
    cols, labels = [], []
    for i, f in enumerate(nm.robot.chain.frames):
        if f.mass <= 0:
            continue
        c = np.asarray(f.com, float)
        shift = f.mass * (c @ c * np.eye(3) - np.outer(c, c))
        d_mass = np.r_[f.mass, f.mass * c, shift[0, 0], shift[1, 1], shift[2, 2],
                       shift[0, 1], shift[0, 2], shift[1, 2]]
        ic = f.inertia_matrix
        d_inertia = np.r_[np.zeros(4), ic[0, 0], ic[1, 1], ic[2, 2], ic[0, 1], ic[0, 2], ic[1, 2]]
        block = y[:, :, 10 * i:10 * i + 10]
        for d, what in ((d_mass, "mass"), (d_inertia, "inertia")):
            if np.any(d):
                cols.append(block @ d)
                labels.append(f"{f.name}.{what}")
    prior = [sig.cfg.inertial_tolerance] * len(cols)
    # the sampling convention: at which instant of a sample the recorded velocity holds
    # (a backward difference, a filter's lag, a semi-implicit integrator) is known to a
    # sample or so: the inverse dynamics evaluated a time shift later, per second of shift
    eps = 1e-3
    tau0 = nm.inverse_dynamics(sig.q, sig.qd, sig.a)
    for j, name in enumerate(nm.robot.joint_names):
        q, qd = sig.q.copy(), sig.qd.copy()
        q[:, j] += eps * sig.qd[:, j]
        qd[:, j] += eps * sig.a[:, j]
        cols.append((nm.inverse_dynamics(q, qd, sig.a) - tau0) / eps)
        labels.append(f"{name}.timing")
        prior.append(sig.cfg.timing_tolerance_samples * sig.dt)
    # ... and at which instant of a sample the recorded commands act (a zero-order hold
    # holds them over the sample; accelerations from second differences of ``q`` straddle
    # two samples, half a sample early): one clock for every joint, so one column, the
    # residual that commands acting a time shift later leave, per second of shift (a
    # fraction of a sample's delay interpolates towards the previous command, as an
    # actuator delay's signature does; commands before the run are zero)
    u = sig.dataset.u
    cols.append(np.diff(u, axis=0, prepend=np.zeros((1, u.shape[1])))[:-1] / sig.dt)
    labels.append("command_timing")
    prior.append(sig.cfg.command_timing_samples * sig.dt)
    design = np.stack([sig.signature(col) for col in cols], axis=2)
    prior = np.asarray(prior)
    sig.cache["nuisance"] = (design, prior, labels)
    return sig.cache["nuisance"]


def nuisance_bounds(sig: Signals) -> np.ndarray:
    """Half-width of each nuisance column's physical range (K,), ``inf`` where it has none.

    Only the instant the commands act has one: a zero-order hold, a logger's stamp at
    either end of the sample and accelerations from second differences of ``q`` each shift
    it by less than a sample (``cfg.command_timing_bound_samples``). Masses, inertias and a
    velocity filter's lag have a spread but no hard edge. Only a dead time's test bounds
    the column: in a noisy closed loop it also takes the encoder noise the controller feeds
    back into the commands (in the accelerations and in ``du/dt`` alike: 0.6-7.8 samples on
    clean crane development runs, 0.5 on one of them without noise:
    ``results/sim2real/command_timing_probe.py``), which the null model must keep absorbing.
    """
    labels = nuisance_design(sig)[2]
    bound = np.full(len(labels), np.inf)
    bound[labels.index("command_timing")] = sig.cfg.command_timing_bound_samples * sig.dt
    return bound


@dataclass
class LinearFit:
    """A linear fit with the nuisance: parameters, their spreads and the tolerance test."""

    theta: np.ndarray
    se: np.ndarray
    yhat: np.ndarray
    nuisance_hat: np.ndarray
    chi2: float
    dof: int
    p: float
    cond: float
    #: the fitted nuisance coefficients (K,), in the units of :func:`nuisance_design`'s prior
    nuisance_theta: np.ndarray | None = None

    @property
    def intervals(self) -> list[tuple[float, float]]:
        """95 % intervals of :attr:`theta`."""
        return [(float(t - 1.96 * s), float(t + 1.96 * s)) for t, s in zip(self.theta, self.se,
                                                                            strict=True)]


def independent_share(dt: float, cutoff: float) -> float:
    """Share of rows of a signal low-passed at ``cutoff`` Hz that count as independent."""
    return float(min(1.0, 2.0 * cutoff * dt))


def _blocks(sig: Signals, rows: np.ndarray) -> np.ndarray:
    """The split block (of ``sig.block`` s) each of ``rows``' rows lies in (an id per row)."""
    idx = np.flatnonzero(rows)
    return idx // max(int(round(sig.block / sig.dt)), 1)


def _solve(m: np.ndarray, rhs: np.ndarray, free: np.ndarray,
           held: np.ndarray | None = None) -> np.ndarray:
    """Minimise ``x^T m x / 2 - rhs^T x`` over the ``free`` entries, the others at ``held``."""
    out = np.zeros(m.shape[0]) if held is None else held.copy()
    idx = np.flatnonzero(free)
    if idx.size:
        fix = np.flatnonzero(~free)
        r = rhs[idx] - m[np.ix_(idx, fix)] @ out[fix] if fix.size else rhs[idx]
        out[idx] = np.linalg.lstsq(m[np.ix_(idx, idx)], r, rcond=None)[0]
    return out


def _bounded_solve(m: np.ndarray, rhs: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_solve` within ``lo <= x <= hi``: bounded-variable least squares on a root of ``m``.

    Returns ``(x, free)``: the solution and which entries lie inside their bounds (the
    others held where ``x`` has them, for refits on the same active set).
    """
    x = _solve(m, rhs, np.ones(m.shape[0], bool))
    if np.all((x >= lo) & (x <= hi)):
        return x, np.ones(m.shape[0], bool)
    w, v = np.linalg.eigh(m)
    keep = w > 1e-12 * max(float(w.max()), 1e-300)
    root = np.sqrt(w[keep])[:, None] * v[:, keep].T  # root^T root = m on its range
    target = (v[:, keep].T @ rhs) / np.sqrt(w[keep])
    x = scipy.optimize.lsq_linear(root, target, bounds=(lo, hi), method="bvls").x
    tol = 1e-9 * np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    free = (x > lo + tol) & (x < hi - tol)
    return x, free


def linear_fit(sig: Signals, x: np.ndarray, target: np.ndarray, rows: np.ndarray,
               nonneg: np.ndarray | None = None, cutoff: float | None = None,
               cols: list[int] | None = None, with_nuisance: bool = True,
               bounded: bool = False) -> LinearFit:
    """Fit ``target ~ x theta + R d`` on ``rows`` (MAP in ``d``) and test ``theta`` (see module).

    The spread of the estimate is a block jackknife over the training blocks (each left out
    in turn): it holds whatever the residual carries besides white noise (other effects,
    sampling artefacts, slow drifts), which a white-noise standard error would not. The
    test is Hotelling's ``T^2`` against the null covariance (nuisance prior plus that
    spread), referred to its F distribution with the number of blocks.

    Args:
        sig: the run.
        x: the candidate's signature per unit parameter, low-passed as ``sig.ef``
            (T-1, n, p).
        target: the residual to explain (T-1, n).
        rows: boolean row mask (the training rows).
        nonneg: per parameter, whether it is constrained to ``>= 0``.
        cutoff: a further low-pass (Hz) of target, signature and nuisance before the fit.
        cols: joints whose residual enters (default all).
        with_nuisance: fit the nuisance too (``False``: plain least squares).
        bounded: keep the nuisance within its physical ranges (:func:`nuisance_bounds`):
            for a candidate that is such a column beyond its range (a dead time).

    """
    n_rows, n, p = x.shape
    cols = list(range(n)) if cols is None else list(cols)
    nonneg = np.zeros(p, bool) if nonneg is None else np.asarray(nonneg, bool)
    r_design, prior, _ = nuisance_design(sig)
    k = r_design.shape[2] if with_nuisance else 0
    full = np.concatenate([x, r_design], axis=2) if k else x
    y = target
    if cutoff is not None and cutoff < sig.cutoff:
        full = lowpass(full.reshape(n_rows, -1), sig.dt, cutoff).reshape(full.shape)
        y = lowpass(target, sig.dt, cutoff)
    # each joint weighed by its own residual level (the target's, or the noise floor where
    # that is lower): a large effect on one joint is noise to the others' fit, and must not
    # drag the shared nuisance (masses act on every joint) into fitting it
    level = np.maximum(np.mean(y[rows][:, cols] ** 2, axis=0),
                       residual_noise_floor(sig)[cols])
    # (a joint without residual, as in noise-free data, is weighed as the others' scale)
    scaled = level / sig.scale[cols] ** 2
    level = np.maximum(scaled, 1e-6 * float(np.max(scaled))) * sig.scale[cols] ** 2
    w = 1.0 / np.sqrt(np.maximum(level, 1e-300))
    a = full[rows][:, cols, :] * w[None, :, None]  # (m, joints, p + k)
    bv = y[rows][:, cols] * w
    ids = _blocks(sig, rows)
    groups = np.unique(ids)
    gram = np.stack([np.einsum("rjp,rjq->pq", a[ids == g], a[ids == g]) for g in groups])
    rhs = np.stack([np.einsum("rjp,rj->p", a[ids == g], bv[ids == g]) for g in groups])
    ata, atb = gram.sum(axis=0), rhs.sum(axis=0)
    c = independent_share(sig.dt, cutoff or sig.cutoff)
    free = np.ones(p + k, bool)
    # plain least squares first: the residual variance (per row) sets the prior's weight
    # (unbounded: without the prior, a parameter collinear with the nuisance, such as a
    # payload on a body whose own mass is a nuisance column, can come out on either side)
    sol = _solve(ata, atb, free)
    af, bf = a.reshape(-1, p + k), bv.ravel()
    dof_res = max(af.shape[0] * c - free.sum(), 1.0)
    s2 = float(np.sum((bf - af @ sol) ** 2)) * c / dof_res  # per independent row
    pen = np.zeros(p + k)
    if k:
        pen[p:] = s2 / c / prior**2
    m = ata + np.diag(pen)
    # the bounds: a non-negative parameter at >= 0; if asked, a nuisance with a physical
    # range (the instant the commands act) within it, however little residual is left to
    # weigh its prior by (a dead time, whose small-delay limit that column is, lowers it)
    bound = nuisance_bounds(sig)[:k] if bounded else np.full(k, np.inf)
    lo = np.r_[np.where(nonneg, 0.0, -np.inf), -bound]
    hi = np.r_[np.full(p, np.inf), bound]
    sol, free = _bounded_solve(m, atb, lo, hi)
    th = np.flatnonzero(free[:p])
    se = np.zeros(p)
    chi2, dof, pval = 0.0, int(th.size), 1.0
    nb = len(groups)
    if th.size:
        # block jackknife: the fit with each training block left out (same active set)
        jack = np.stack([_solve(m - gram[i], atb - rhs[i], free, sol)[th]
                         for i in range(nb)])
        cov = (nb - 1) / nb * (jack - jack.mean(axis=0)).T @ (jack - jack.mean(axis=0))
        idx = np.flatnonzero(free)
        minv = np.linalg.pinv(m[np.ix_(idx, idx)])
        pos = {j: i for i, j in enumerate(idx)}
        ti = [pos[j] for j in th]
        # the white-noise spread: a floor under the jackknife's (few blocks can agree by luck)
        white = (minv @ ata[np.ix_(idx, idx)] @ minv)[np.ix_(ti, ti)] * s2 / c
        spread = cov if nb >= 4 else white
        scale = np.sqrt(np.maximum(np.diag(white), np.diag(spread)))
        spread = spread + np.diag(np.maximum(np.diag(white) - np.diag(spread), 0.0))
        se[th] = scale
        v0 = spread
        if k:  # G R: the fit's response to each nuisance column, times the prior
            gr = (minv @ ata[np.ix_(idx, np.arange(p, p + k))])[ti]
            v0 = v0 + gr @ np.diag(prior**2) @ gr.T
        theta_f = sol[th]
        chi2 = float(theta_f @ np.linalg.pinv(v0) @ theta_f)
        # Hotelling's T^2: only the jackknife part of V0 is estimated (nb - 1 degrees of
        # freedom); the prior part is known. Satterthwaite's effective degrees of freedom
        est = spread if nb >= 4 else np.zeros_like(spread)
        nu = (np.trace(v0) ** 2 / max(np.trace(est @ est) / max(nb - 1, 1), 1e-300)
              if np.any(est) else np.inf)
        if np.isfinite(nu) and nu > dof + 1:
            f = chi2 * (nu - dof + 1) / (dof * nu)
            pval = float(scipy.stats.f.sf(f, dof, nu - dof + 1))
        else:
            pval = float(scipy.stats.chi2.sf(chi2, dof))
    sv = np.linalg.svd(af[:, :p], compute_uv=False) if p else np.zeros(1)
    cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else float("inf")
    yhat = x @ sol[:p]
    nuis = r_design @ sol[p:] if k else np.zeros_like(target)
    return LinearFit(sol[:p].copy(), se, yhat, nuis, chi2, dof, pval, cond,
                     sol[p:].copy() if k else None)


def null_fit(sig: Signals, target: np.ndarray | None = None) -> np.ndarray:
    """The nuisance alone fitted to ``target`` (default the run's residual) on the training rows.

    Returns its signature (T-1, n): what the nominal model's inertial tolerance explains.
    """
    key = "null" if target is None else None
    if key and key in sig.cache:
        return sig.cache[key]
    r_design, _, _ = nuisance_design(sig)
    target = sig.ef if target is None else target
    fit = linear_fit(sig, r_design[:, :, :0], target, sig.train)
    if key:
        sig.cache[key] = fit.nuisance_hat
    return fit.nuisance_hat
