"""The data types every stage of the diagnosis passes on: a :class:`Candidate` and its :class:`Fit`.

A candidate is a section 5 effect at one location (joint, body, ``all`` or ``world``); the
registry (:mod:`simgap.sim2real.registry`) says which candidates a run has. A fit holds
the candidate's fitted parameters with their 95 % intervals, its signature in the
inverse-dynamics residual (residual-domain effects), its linearised design (for the
tolerance test, :mod:`simgap.sim2real.nuisance`) and the plant that replays it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from simgap.models.effects.base import Effect
from simgap.sim2real.rollout import Hypothesis


@dataclass(frozen=True)
class Candidate:
    """An effect at a location; ``aliases`` are locations it cannot be told apart from."""

    effect: str
    location: str
    aliases: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """``effect:location``."""
        return f"{self.effect}:{self.location}"


@dataclass
class Fit:
    """A fitted candidate.

    Attributes:
        candidate: what was fitted.
        parameters: SI values, section 5 names (plus details such as a payload's centre).
        identifiable: per parameter, whether the run determines it.
        n_params: number of fitted parameters.
        yhat: the fitted signature in the residual (T-1, n), low-passed, or ``None``
            (a simulation-domain fit: motor-side effects, the flexible boom).
        hypothesis: the plant to replay it.
        effect: the effect object (location and parameters).
        notes: what the fit found worth saying.
        mode: a motor-side fit's link-side start mode.
        ee_shift: what the effect moves the end effector by from the rigid ``FK(q)`` of
            the measured ``q`` (T, 3), m, where it models that, else ``None``.
        intervals: per parameter, its 95 % interval ``(low, high)``.
        test: the tolerance test of a residual-domain fit (:mod:`.nuisance`): ``chi2``,
            ``dof``, ``p`` and whether the parameters stand out against what the nominal
            model's inertial tolerance and the noise could fit (``p``); a boom fit's
            ``tip_gap`` (m).
        from_ee: the fit was made on the measured end-effector position (a sensor bias).
        nuisance: the inertial-tolerance signature fitted jointly with it (T-1, n), or
            ``None`` (then refitted on what it leaves when needed).
        past_free: a motor-side fit started in a mode that sees the run's past (an
            observer): the same parameters with each window's link side started from its
            loaded equilibrium instead (``preroll``), which is compared with the plain
            nominal replay rather than with a disturbance observer.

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
    intervals: dict[str, tuple[float, float]] = field(default_factory=dict)
    test: dict[str, Any] = field(default_factory=dict)
    from_ee: bool = False
    nuisance: np.ndarray | None = None
    past_free: Hypothesis | None = None

    @property
    def key(self) -> str:
        """``effect:location``."""
        return self.candidate.key
