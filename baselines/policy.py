"""The one controller interface: MPC, RL and scripted policies all implement :class:`Policy`."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np


@runtime_checkable
class Policy(Protocol):
    """A controller that maps an observation to an action in ``[-1, 1]``."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for observation ``obs``."""


class RandomPolicy:
    """Uniform random actions from the env's action space (seeded)."""

    def __init__(self, action_space: gym.spaces.Box) -> None:
        self.action_space = action_space

    @classmethod
    def from_env(cls, env: gym.Env) -> RandomPolicy:
        """A random policy for ``env``."""
        return cls(env.action_space)

    def reset(self, seed: int | None = None) -> None:
        """Reseed the action space."""
        self.action_space.seed(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """A random action."""
        return self.action_space.sample()

    def stats(self) -> dict[str, Any]:
        """No statistics for a random policy."""
        return {}
