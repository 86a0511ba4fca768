"""A generic (learned) residual model: the yardstick of what the vocabulary should explain.

No section 5 word describes every real rig. This model says how much of the residual has
structure at all, in terms no vocabulary word uses: per joint, a ridge regression of what
the nominal model (with its inertial tolerance) leaves on

* ``position-periodic``: ``sin/cos(k q_j)`` of the joint's own angle, ``k = 1 ..``
  ``cfg.generic_harmonics`` (a cogging or ripple torque; a slide's position per 0.1 m);
* ``position``: the first three harmonics of every joint's position (a position-dependent
  spring or counterbalance, a gravity-like load);
* ``velocity``: ``tanh`` of the joint's own scaled speed at four scales, of its sum and
  difference with every other joint's (a differential drive's motor speeds) at two, and
  of random combinations of all the joints' speeds (friction-like forces, coupled or not);
* ``time-periodic``: the ``cfg.generic_lines`` strongest spectral lines of the joint's
  training residual (a periodic disturbance);

fitted on the training rows by ridge regression, its strength (a share of the design's
mean square, one of ``cfg.generic_ridge``) chosen by cross-validation over the training
blocks. No acceleration enters it: inertial effects are the vocabulary's
and the nuisance's. It is replayed like any candidate, its force evaluated along the
measured run (:class:`~simgap.sim2real.rollout.Hypothesis` ``u_add``). When it explains far
more of the validation data than the best vocabulary model, the answer is ``unexplained``
(:mod:`simgap.sim2real.diagnose`); its groups say what kind of structure is left.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from simgap.sim2real.nuisance import null_fit
from simgap.sim2real.rollout import Hypothesis
from simgap.sim2real.signals import Signals

GROUPS = ("position-periodic", "position", "velocity", "time-periodic")


@dataclass
class GenericFit:
    """The generic model fitted to a run."""

    yhat: np.ndarray
    hypothesis: Hypothesis
    n_params: int
    by_group: dict[str, np.ndarray]
    lines: dict[int, list[float]] = field(default_factory=dict)
    top_harmonic: dict[int, int] = field(default_factory=dict)


def _lines(sig: Signals, y: np.ndarray, count: int) -> list[float]:
    """The ``count`` frequencies (Hz) whose sinusoid explains most of ``y`` on training rows."""
    rows = np.flatnonzero(sig.train)
    t = rows * sig.dt
    freqs = np.geomspace(0.2, min(20.0, 0.4 * sig.cutoff * 2), 500)
    yy = y[rows] - y[rows].mean()
    out: list[float] = []
    for _ in range(count):
        ph = 2 * np.pi * np.outer(t, freqs)
        s, c = np.sin(ph), np.cos(ph)
        power = (s.T @ yy) ** 2 / np.maximum(np.sum(s * s, 0), 1e-12) + \
            (c.T @ yy) ** 2 / np.maximum(np.sum(c * c, 0), 1e-12)
        f = float(freqs[int(np.argmax(power))])
        out.append(f)
        basis = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
        yy = yy - basis @ np.linalg.lstsq(basis, yy, rcond=None)[0]
    return out


def _folds(sig: Signals, k: int = 3) -> np.ndarray:
    """Fold index (0 .. k-1) of each training row, by whole training blocks."""
    rows = np.flatnonzero(sig.train)
    block = np.cumsum(np.r_[0, np.diff(rows) > 1])
    return block % k


def _ridge(x: np.ndarray, y: np.ndarray, folds: np.ndarray, strengths: tuple[float, ...],
           ) -> np.ndarray:
    """Ridge coefficients, the strength chosen by cross-validation over training folds.

    The strength is a share of the design's mean square.
    """
    gram, rhs = x.T @ x, x.T @ y
    parts = [(x[folds == k], y[folds == k]) for k in np.unique(folds)]
    part_gram = [(xk.T @ xk, xk.T @ yk) for xk, yk in parts]
    scale = float(np.trace(gram)) / max(x.shape[1], 1) or 1.0
    eye = np.eye(x.shape[1])
    best, best_err = strengths[0], np.inf
    for lam in strengths:
        err = 0.0
        for (xk, yk), (gk, bk) in zip(parts, part_gram, strict=True):
            beta = np.linalg.solve(gram - gk + lam * scale * eye, rhs - bk)
            err += float(np.sum((yk - xk @ beta) ** 2))
        if err < best_err:
            best, best_err = lam, err
    return np.linalg.solve(gram + best * scale * eye, rhs)


def _features(sig: Signals, j: int, q: np.ndarray, qd: np.ndarray, t: np.ndarray,
              lines: list[float], proj: np.ndarray, spread: np.ndarray, slide: bool,
              acc: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The raw (unfiltered) features of joint ``j`` per group, rows of ``q``."""
    cfg = sig.cfg
    k = np.arange(1, cfg.generic_harmonics + 1)
    qj = q[:, j] * (2 * np.pi / 0.1 if slide else 1.0)
    own = np.concatenate([np.sin(np.outer(qj, k)), np.cos(np.outer(qj, k))], axis=1)
    low = np.arange(1, 4)
    scaled = q * np.where(sig.cache["slides"], 2 * np.pi / 1.0, 1.0)
    pos = np.concatenate([np.sin(scaled[:, :, None] * low).reshape(len(q), -1),
                          np.cos(scaled[:, :, None] * low).reshape(len(q), -1)], axis=1)
    v = qd / spread
    # the joint's own speed, sharp to smooth; its sum and difference with every other
    # joint's (a differential drive's motor speeds); random combinations of all of them
    others = [k for k in range(v.shape[1]) if k != j]
    pairs = np.concatenate([v[:, [j]] + v[:, others], v[:, [j]] - v[:, others]], axis=1)
    vel = np.concatenate([np.tanh(v[:, [j]] / np.array([0.02, 0.1, 0.3, 1.0])), v[:, [j]],
                          np.tanh(pairs / 0.05), np.tanh(pairs / 0.3), np.tanh(v @ proj)],
                         axis=1)
    tim = (np.concatenate([np.sin(2 * np.pi * np.outer(t, lines)),
                           np.cos(2 * np.pi * np.outer(t, lines))], axis=1)
           if lines else np.zeros((len(q), 0)))
    out = {"position-periodic": own, "position": pos, "velocity": vel, "time-periodic": tim}
    if acc is not None:  # every joint's acceleration, linearly (inertial mismatches)
        out["acceleration"] = acc
    return out


def fit_generic(sig: Signals, target: np.ndarray | None = None,
                acceleration: bool = False) -> GenericFit:
    """Fit the generic model to ``target`` (T-1, n).

    Default target: what the nominal model and its inertial tolerance leave of the residual.
    ``acceleration``: add every joint's acceleration as features (then the model stands for
    *any* static function of the measured state, the yardstick of a dynamic residual that
    only a hidden state, such as a transmission's link side, can explain).
    """
    cfg = sig.cfg
    n = sig.n
    target = sig.ef - null_fit(sig) if target is None else target
    rng = np.random.default_rng(0)
    proj = rng.normal(size=(n, cfg.generic_velocity_features)) / np.sqrt(n)
    spread = np.maximum(np.std(sig.qdf, axis=0), 1e-6)
    robot = sig.nominal.robot
    sig.cache.setdefault("slides", np.array(
        [robot.chain.joint_kind(nm) == "slide" for nm in robot.joint_names]))
    slides = sig.cache["slides"]
    t_all = np.arange(sig.dataset.n_samples) * sig.dt
    tr = sig.train
    folds = _folds(sig)
    acc_all = None
    if acceleration:
        acc = sig.lp(sig.a) / np.maximum(np.std(sig.lp(sig.a), axis=0), 1e-9)
        acc_all = np.vstack([acc, acc[-1:]])
    yhat = np.zeros_like(sig.ef)
    add = np.zeros_like(sig.dataset.u)
    by_group = {g: np.zeros_like(sig.ef) for g in (*GROUPS, "acceleration")}
    lines: dict[int, list[float]] = {}
    top: dict[int, int] = {}
    count = 0
    for j in range(n):
        lines[j] = _lines(sig, target[:, j], cfg.generic_lines)
        raw = _features(sig, j, sig.qf, sig.qdf, t_all, lines[j], proj, spread, bool(slides[j]),
                        acc_all)
        names = list(raw)
        cols = np.concatenate([raw[g] for g in names], axis=1)
        x = sig.lp(cols[:-1])
        mean = x[tr].mean(axis=0)
        xs, ys = x[tr] - mean, target[tr, j]
        beta = _ridge(xs, ys - ys.mean(), folds, cfg.generic_ridge)
        icpt = float(ys.mean() - mean @ beta)
        yhat[:, j] = x @ beta + icpt
        add[:, j] = -(cols @ beta + icpt)  # e = u - ID: a force the plant adds is -e
        start = 0
        for g in names:
            width = raw[g].shape[1]
            by_group[g][:, j] = x[:, start:start + width] @ beta[start:start + width]
            if g == "position-periodic" and width:
                b = beta[start:start + width]
                h = cfg.generic_harmonics
                top[j] = int(np.argmax(b[:h] ** 2 + b[h:] ** 2)) + 1
            start += width
        count += cols.shape[1] + 1
    hyp = Hypothesis(u_add=add, label="generic")
    return GenericFit(yhat, hyp, count, by_group, lines, top)
