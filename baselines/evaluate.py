"""The one evaluation loop that MPC and RL policies are both measured with."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from simgap.baselines.policy import Policy


def run_episodes(
    env_id: str,
    make_policy: Callable[[gym.Env], Policy],
    episodes: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
    trace_keys: Sequence[str] = (),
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

    Returns:
        One dict per episode: ``episode, seed, return, steps, success``, the last step's
        scalar ``info`` entries, and whatever ``policy.stats()`` reports.

    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = gym.make(env_id, **(env_kwargs or {}))
    policy = make_policy(env)
    rows = []
    try:
        for k in tqdm(range(episodes), desc=env_id, disable=not progress, leave=False):
            obs, info = env.reset(seed=seed + k)
            policy.reset(seed=seed + k)
            total, steps, done = 0.0, 0, False
            trace: dict[str, list[float]] = {key: [] for key in trace_keys}
            while not done:
                obs, reward, terminated, truncated, info = env.step(policy.act(obs))
                total += float(reward)
                steps += 1
                done = terminated or truncated
                for key in trace_keys:
                    trace[key].append(float(info[key]))
            row: dict[str, Any] = {"episode": k, "seed": seed + k, "return": total, "steps": steps}
            row.update({key: float(v) for key, v in info.items() if np.isscalar(v)})
            row["success"] = bool(info.get("is_success", False))
            stats = getattr(policy, "stats", None)
            if callable(stats):
                row.update(stats())
            if trace_keys:
                row["trace"] = trace
            rows.append(row)
    finally:
        env.close()
    return rows
