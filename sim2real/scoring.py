"""How candidates are compared: one score and the held-out block tests.

* :func:`score`: the one scoring formula. A candidate's validation replay gap over the
  null's, times ``1 + penalty k`` for ``k`` fitted parameters (lower is better).
* :func:`replay_test`: does a model replay the validation windows better than a reference
  model? Per piece of the validation blocks (``cfg.test_piece_s``), the log ratio of the
  squared errors; one-sided Student's t over the pieces (the pieces, not the samples, are
  the independent observations).
* :func:`residual_test`: the same for the inverse-dynamics residual on given joints, with
  the share of the residual's energy above the noise floor that is removed.

Every p-value is one-sided; the caller divides ``cfg.alpha`` by the number of candidates
it tests (Bonferroni).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.stats

from simgap.sim2real.signals import Signals, residual_noise_floor


def score(gap_ratio: float, n_params: int, penalty: float) -> float:
    """The diagnosis's score of a candidate: validation gap ratio times ``1 + penalty k``."""
    return float(gap_ratio * (1.0 + penalty * n_params))


def pieces(sig: Signals, mask: np.ndarray) -> list[np.ndarray]:
    """Row indices of the contiguous runs of ``mask`` cut into ``cfg.test_piece_s`` pieces."""
    rows = np.flatnonzero(mask)
    if rows.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(rows) > 1) + 1
    size = max(int(round(sig.cfg.test_piece_s / sig.dt)), 2)
    out = []
    for block in np.split(rows, cuts):
        k = max(1, int(round(block.size / size)))
        out += [p for p in np.array_split(block, k) if p.size > 1]
    return out


def t_test(d: np.ndarray) -> tuple[float, float]:
    """One-sided Student's t of ``mean(d) > 0`` over the pieces, and its p-value."""
    d = np.asarray(d, float)
    if d.size < 2:
        return 0.0, 1.0
    sd = float(np.std(d, ddof=1))
    if sd == 0:
        t = np.inf if d.mean() > 0 else 0.0
    else:
        t = float(d.mean() / (sd / np.sqrt(d.size)))
    return t, float(scipy.stats.t.sf(t, d.size - 1)) if np.isfinite(t) else 0.0


@dataclass
class ReplayTest:
    """A model's validation replay against a reference's."""

    gap: float
    reference_gap: float
    t: float
    p: float

    @property
    def gain(self) -> float:
        """Share of the reference's gap the model removes (``1 - gap / reference``)."""
        return 1.0 - self.gap / self.reference_gap if self.reference_gap > 0 else 0.0


def window_pieces(sig: Signals, starts: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The piece index of each window start (``-1`` where it lies in no piece)."""
    out = np.full(len(starts), -1)
    for k, rows in enumerate(pieces(sig, mask)):
        out[(starts >= rows[0]) & (starts <= rows[-1])] = k
    return out


def replay_test(sig: Signals, err: np.ndarray, ref: np.ndarray, starts: np.ndarray,
                mask: np.ndarray) -> ReplayTest:
    """Compare replay errors ``err`` with ``ref`` (both (W, h, m)) on windows ``starts``.

    The statistic is the log of each piece's squared-error ratio (reference over model):
    scale-free, so a piece where both models are far off (a burst no model follows) counts
    as much as one where both are near, and ``t`` is Student's over the pieces.
    """
    gap = float(np.sqrt(np.mean(err**2)))
    ref_gap = float(np.sqrt(np.mean(ref**2)))
    which = window_pieces(sig, starts, mask)
    e_model = np.sum(err**2, axis=(1, 2))
    e_ref = np.sum(ref**2, axis=(1, 2))
    d = np.array([np.log(max(e_ref[which == k].sum(), 1e-300)
                         / max(e_model[which == k].sum(), 1e-300))
                  for k in range(which.max() + 1) if np.any(which == k)])
    t, p = t_test(d)
    return ReplayTest(gap, ref_gap, t, p)


@dataclass
class ResidualTest:
    """A residual reduction on validation rows: share of the excess over noise, t, p."""

    drop: float
    t: float
    p: float
    excess: float


def residual_test(sig: Signals, before: np.ndarray, after: np.ndarray, cols: list[int],
                  mask: np.ndarray) -> ResidualTest:
    """How much of ``before``'s validation energy above the noise floor ``after`` removes.

    ``drop`` is the removed weighted energy over ``before``'s energy minus the noise
    floor's (:func:`~simgap.sim2real.signals.residual_noise_floor`) on ``cols``;
    ``excess`` is ``before``'s energy over the floor's.
    """
    if not cols:
        return ResidualTest(0.0, 0.0, 1.0, 0.0)
    w2 = 1.0 / sig.scale[cols] ** 2
    ps = pieces(sig, mask)
    d = np.array([np.sum((before[r][:, cols] ** 2 - after[r][:, cols] ** 2) * w2) for r in ps])
    rows = np.concatenate(ps) if ps else np.zeros(0, int)
    total = float(np.sum(before[rows][:, cols] ** 2 * w2))
    floor = float(np.sum(residual_noise_floor(sig)[cols] * w2)) * rows.size
    excess = total / max(floor, 1e-300)
    above = total - floor
    drop = float(d.sum() / above) if above > 0 else 0.0
    t, p = t_test(d)
    return ResidualTest(drop, t, p, excess)


def kinematic_test(sig: Signals, before: np.ndarray, after: np.ndarray,
                   mask: np.ndarray) -> ResidualTest:
    """:func:`residual_test` for the kinematic residual ``ee - FK(q)`` ((T, 3), m)."""
    ps = [r for r in pieces(sig, mask) if r[-1] < before.shape[0]]
    d = np.array([np.sum(before[r] ** 2 - after[r] ** 2) for r in ps])
    rows = np.concatenate(ps) if ps else np.zeros(0, int)
    total = float(np.sum(before[rows] ** 2))
    floor = 3.0 * max(sig.ee_noise, 1e-9) ** 2 * rows.size
    above = total - floor
    t, p = t_test(d)
    return ResidualTest(float(d.sum() / above) if above > 0 else 0.0, t, p,
                        total / max(floor, 1e-300))
