"""``simgap/RandomizedPlant-v0``: any simgap env whose plant is redrawn within ranges.

Domain randomisation over identified effects: every ``resample_every`` episodes the
wrapped env is rebuilt with effects drawn from their :class:`~simgap.models.effects.ranges.
EffectRange` (each ranged parameter uniform in its interval), so a policy trained on it
has seen the range a diagnosis could not narrow further. The draws come from the
generator seeded by ``reset(seed=...)``, so a seeded run is reproducible.

    env = gym.make("simgap/RandomizedPlant-v0", env_id="simgap/Arm6Reach-v0",
                   ranges=[{"spec": "payload:ee:mass=3.0", "ranges": {"mass": [2.8, 3.3]}}])

Arguments: ``env_id`` (a simgap id), ``ranges`` (``EffectRange`` objects or their JSON),
``resample_every`` (episodes per draw, default 10; a rebuild compiles the model),
``max_episode_steps`` (default the wrapped id's) and any keyword argument of the wrapped
env (``wind``, ``contact``, ``config`` ...). Spaces and ``dt`` are the wrapped env's;
``env.unwrapped.plant`` is the current inner env (its model, data and robot).

## Version History
- v0: initial version (simgap 0.1.0).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from simgap.models.effects.ranges import EffectRange


class RandomizedPlantEnv(gym.Env):
    """See the module docstring."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}

    def __init__(self, env_id: str, ranges: Sequence[EffectRange | dict[str, Any]] = (),
                 resample_every: int = 10, **env_kwargs: Any) -> None:
        if not (isinstance(resample_every, int) and resample_every >= 1):
            raise ValueError(f"resample_every must be an int >= 1, got {resample_every!r}")
        if "effects" in env_kwargs:
            raise ValueError("pass the effects as ranges (EffectRange), not effects=")
        self.env_id = env_id
        self.ranges = tuple(r if isinstance(r, EffectRange) else EffectRange.from_json(r)
                            for r in ranges)
        self.resample_every = resample_every
        self.env_kwargs = dict(env_kwargs)
        self.render_mode = env_kwargs.get("render_mode")
        self._episodes, self._steps = 0, 0
        self._draw_rng = np.random.default_rng(0)
        self.effects: tuple[Any, ...] = ()
        self._inner = self._build()
        self.observation_space = self._inner.observation_space
        self.action_space = self._inner.action_space
        self.metadata = {**self.metadata, **self._inner.metadata}
        limit = env_kwargs.get("max_episode_steps", gym.spec(env_id).max_episode_steps)
        self.max_episode_steps = int(limit) if limit else None

    def _build(self, effects: tuple[Any, ...] = ()) -> gym.Env:
        kwargs = {k: v for k, v in self.env_kwargs.items() if k != "max_episode_steps"}
        return gym.make(self.env_id, effects=effects, **kwargs).unwrapped

    @property
    def plant(self) -> gym.Env:
        """The current inner env (its model, data, robot, dt; unwrapped)."""
        return self._inner

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Redraw the plant every ``resample_every`` episodes, then reset it."""
        super().reset(seed=seed)
        self._steps = 0
        if seed is not None:
            self._draw_rng = self.np_random  # the draws follow the seed
            self._episodes = 0
        if self._episodes % self.resample_every == 0:
            self.effects = tuple(r.sample(self._draw_rng) for r in self.ranges)
            self._inner.close()
            self._inner = self._build(self.effects)
            inner_seed = int(self._draw_rng.integers(2**31)) if seed is None else seed
            self._episodes += 1
            return self._inner.reset(seed=inner_seed, options=options)
        self._episodes += 1
        return self._inner.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the current plant; truncate at the wrapped env's time limit."""
        obs, reward, terminated, truncated, info = self._inner.step(action)
        self._steps += 1
        if self.max_episode_steps is not None and self._steps >= self.max_episode_steps:
            truncated = True
        return obs, reward, terminated, truncated, info

    def render(self) -> Any:
        """The current plant's frame."""
        return self._inner.render()

    def close(self) -> None:
        """Close the current plant."""
        self._inner.close()
