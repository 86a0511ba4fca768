"""The one evaluation loop that MPC and RL policies are both measured with."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from simgap.baselines.policy import Policy

#: Last-step ``info`` keys that measure an episode's final error, m, in order of preference:
#: ``dist`` (Reach, Crane, Omni: end effector or box to the goal), then Track's errors.
ERROR_KEYS = ("dist", "mean_track_error", "track_error")


class Meter(Protocol):
    """Per-episode measurements beside the return: built once per env, read each step."""

    def reset(self) -> None:
        """Start an episode (called after ``env.reset``)."""

    def step(self, info: dict[str, Any]) -> None:
        """Account for the step just taken (``env.unwrapped`` holds its state)."""

    def summary(self) -> dict[str, float]:
        """The episode's measurements (merged into its row)."""


def run_episodes(
    env_id: str,
    make_policy: Callable[[gym.Env], Policy],
    episodes: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
    trace_keys: Sequence[str] = (),
    meter: Callable[[gym.Env], Meter] | None = None,
) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes of ``env_id`` with seeds ``seed, seed+1, ...``.

    Args:
        env_id: a registered id, e.g. ``"simgap/Arm6Reach-v0"``.
        make_policy: builds the policy from the env (``MPCPolicy.from_env``, ...).
        episodes: number of episodes.
        seed: seed of the first episode.
        env_kwargs: keyword arguments for ``gym.make`` (``wind``, ``effects`` ...).
        progress: show a progress bar.
        trace_keys: ``info`` keys to record at every step, returned under ``"trace"``.
        meter: builds a :class:`Meter` from the env; its summary joins each row.

    Returns:
        One dict per episode: ``episode, seed, return, steps, success``, ``act_ms`` (the
        policy's mean wall time per ``act``, ms), the last step's scalar ``info`` entries,
        whatever ``policy.stats()`` reports and the meter's summary.

    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = gym.make(env_id, **(env_kwargs or {}))
    policy = make_policy(env)
    gauge = meter(env) if meter is not None else None
    rows = []
    try:
        for k in tqdm(range(episodes), desc=env_id, disable=not progress, leave=False):
            obs, info = env.reset(seed=seed + k)
            policy.reset(seed=seed + k)
            total, steps, done, act_s = 0.0, 0, False, 0.0
            trace: dict[str, list[float]] = {key: [] for key in trace_keys}
            if gauge is not None:
                gauge.reset()
            while not done:
                t0 = time.perf_counter()
                action = policy.act(obs)
                act_s += time.perf_counter() - t0
                obs, reward, terminated, truncated, info = env.step(action)
                if gauge is not None:
                    gauge.step(info)
                total += float(reward)
                steps += 1
                done = terminated or truncated
                for key in trace_keys:
                    trace[key].append(float(info[key]))
            row: dict[str, Any] = {"episode": k, "seed": seed + k, "return": total, "steps": steps,
                                   "act_ms": 1e3 * act_s / steps}
            row.update({key: float(v) for key, v in info.items() if np.isscalar(v)})
            row["success"] = bool(info.get("is_success", False))
            stats = getattr(policy, "stats", None)
            if callable(stats):
                row.update(stats())
            if gauge is not None:
                row.update(gauge.summary())
            if trace_keys:
                row["trace"] = trace
            rows.append(row)
    finally:
        env.close()
    return rows
