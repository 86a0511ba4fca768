"""What the leaderboard measures in each episode, beside return and success.

- ``final_error``: the env's own error at the last step, m: ``dist`` (Reach, Crane, Omni:
  end effector or box to the goal) or ``mean_track_error`` (Track: mean over the episode).
- ``energy``: the actuators' absolute mechanical work, J: the sum over steps of
  ``sum_i |tau_i v_i| dt`` with MuJoCo's ``actuator_force`` and ``actuator_velocity``
  after each step (every actuator, wheels included).
- ``violation``: the fraction of steps at which some limited joint is past its range
  (MuJoCo's joint limits are soft, so a hard push or a saturated controller shows here).
- ``unstable``: whether the episode ended on a diverged simulation (``sim_unstable``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from simgap.baselines.evaluate import ERROR_KEYS


class EpisodeMeter:
    """The :class:`~simgap.baselines.evaluate.Meter` of the leaderboard (module doc)."""

    def __init__(self, env: gym.Env) -> None:
        base = env.unwrapped
        self.model, self.data, self.dt = base.model, base.data, float(base.dt)
        limited = np.flatnonzero(self.model.jnt_limited.astype(bool)
                                 & (self.model.jnt_type >= 2))  # slide and hinge joints
        self._adr = self.model.jnt_qposadr[limited]
        self._lo, self._hi = self.model.jnt_range[limited].T
        self.reset()

    def reset(self) -> None:
        """Zero the episode's sums."""
        self._energy, self._over, self._steps = 0.0, 0, 0
        self._error, self._unstable = float("nan"), False

    def step(self, info: dict[str, Any]) -> None:
        """Add the step's work and limit check; keep its error."""
        d = self.data
        self._energy += float(np.abs(d.actuator_force * d.actuator_velocity).sum()) * self.dt
        q = d.qpos[self._adr]
        self._over += bool(np.any((q < self._lo) | (q > self._hi)))
        self._steps += 1
        key = next((k for k in ERROR_KEYS if k in info), None)
        if key is not None:
            self._error = float(info[key])
        self._unstable = self._unstable or bool(info.get("sim_unstable", False))

    def summary(self) -> dict[str, float]:
        """``final_error``, ``energy``, ``violation``, ``unstable``."""
        return {"final_error": self._error, "energy": self._energy,
                "violation": self._over / max(self._steps, 1),
                "unstable": float(self._unstable)}
