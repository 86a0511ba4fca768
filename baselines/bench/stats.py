"""Aggregate statistics of the leaderboard: interquartile mean and bootstrap intervals.

Scores are grouped by training seed (one group per trained policy, each holding the
scores of its evaluation episodes). The interval is a two-level (hierarchical) percentile
bootstrap: resample the seeds with replacement, then the episodes within each drawn seed,
and recompute the statistic. It so counts both sources of spread, the training seed's and
the evaluation episode's; with one seed (a deterministic MPC) it is the episode bootstrap.
As in rliable (Agarwal et al., 2021), the interquartile mean is the mean of the middle
50 % of the pooled scores (robust to a few outlying runs, less noisy than the median).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

#: Bootstrap resamples of :func:`bootstrap_ci`.
N_BOOT = 2000


def iqm(x: np.ndarray) -> float:
    """Interquartile mean of ``x``: the mean of the middle 50 % of the scores.

    Each sorted score is weighted by the fraction of its quantile cell inside [25 %, 75 %],
    so it is defined for any number of scores (``scipy.stats.trim_mean(x, 0.25)`` when
    ``len(x)`` is a multiple of 4).
    """
    x = np.sort(np.asarray(x, dtype=float).ravel())
    n = x.size
    if n == 0:
        raise ValueError("iqm of no scores")
    lo, hi = 0.25 * n, 0.75 * n
    edges = np.arange(n + 1)
    weight = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)
    return float(weight @ x / weight.sum())


def _check_groups(groups: Sequence[Sequence[float]]) -> list[np.ndarray]:
    out = [np.asarray(g, dtype=float).ravel() for g in groups]
    if not out or any(g.size == 0 for g in out):
        raise ValueError("need at least one group, each with at least one score")
    if any(not np.isfinite(g).all() for g in out):
        raise ValueError("scores must be finite")
    return out


def bootstrap_ci(groups: Sequence[Sequence[float]], stat: Callable[[np.ndarray], float],
                 alpha: float = 0.05, n_boot: int = N_BOOT, seed: int = 0
                 ) -> tuple[float, float, float]:
    """``stat`` of the pooled scores and its ``1 - alpha`` hierarchical bootstrap interval.

    Args:
        groups: the scores of each training seed (episode scores of one policy each).
        stat: a statistic of a 1-D array (``np.mean``, :func:`iqm` ...).
        alpha: 1 - the interval's coverage (0.05: a 95 % interval).
        n_boot: resamples.
        seed: the resampling generator's seed (the interval is reproducible).

    Returns:
        ``(point, low, high)``.

    Raises:
        ValueError: for no groups, an empty group, non-finite scores or a bad ``alpha``.

    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    g = _check_groups(groups)
    point = float(stat(np.concatenate(g)))
    rng = np.random.default_rng(seed)
    values = np.empty(n_boot)
    for b in range(n_boot):
        drawn = rng.integers(len(g), size=len(g))
        values[b] = stat(np.concatenate([g[i][rng.integers(g[i].size, size=g[i].size)]
                                         for i in drawn]))
    low, high = np.quantile(values, [alpha / 2, 1 - alpha / 2])
    return point, float(low), float(high)
