"""The soak run: many env steps with every disturbance on, watching memory and NaNs.

``simgap perf --soak`` steps every env for ``--soak-steps`` env steps (default 1e6),
single and batched, resetting whenever an episode ends (as training does), with random
actions and the disturbances on: single envs with ``wind=True``, ``contact=True`` and one
model effect; the batched envs with the model effect (wind and pushes act on every
physics substep, which one batched call cannot run: the batched env refuses them). It
checks, per run:

- memory: the resident set size (``/proc/self/statm``) sampled through the run; after the
  first 10 % of the steps (warm-up) it must stay within 5 % of its value then;
- no NaN or inf in any observation or reward returned;
- every diverging episode truncated: an episode that ends with ``sim_unstable`` is
  truncated (never continued), and an observation is finite after every step.

``--soak-seconds`` caps each run's wall time where the machine cannot make the steps (the
rows then say how many it made). Results: ``<out>/soak.csv`` (one row per env and mode)
and ``soak.json``.
"""

from __future__ import annotations

import os
import time
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

#: Envs of the soak run and the model effect each carries.
SOAK_ENVS = {
    "simgap/Arm6Reach-v0": "joint_friction",
    "simgap/Arm6Track-v0": "payload",
    "simgap/CraneAssembly-v0": "link_elasticity",
    "simgap/OmniDualArmCarry-v0": "actuator_delay",
}
#: Fraction of the run that counts as warm-up for the memory check.
WARMUP = 0.1
#: Allowed RSS growth after the warm-up.
RSS_TOLERANCE = 0.05


def rss_bytes() -> int:
    """Resident set size of this process, bytes (Linux ``/proc``; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return 0


def _check(rss: list[int], nonfinite: int, unstable: int, unstable_truncated: int
           ) -> dict[str, Any]:
    base = rss[max(int(WARMUP * len(rss)), 0)]
    growth = (max(rss[int(WARMUP * len(rss)):]) - base) / base if base else float("nan")
    return {"rss_warm_mb": base / 2**20, "rss_max_mb": max(rss) / 2**20,
            "rss_growth": growth, "nonfinite": nonfinite, "unstable": unstable,
            "unstable_truncated": unstable_truncated,
            "passed": bool(growth <= RSS_TOLERANCE and nonfinite == 0
                           and unstable == unstable_truncated)}


def soak_single(env_id: str, effect: str, steps: int, seed: int = 0,
                progress: bool = True, max_seconds: float | None = None) -> dict[str, Any]:
    """Soak one single env (module doc); returns its row."""
    env = gym.make(env_id, wind=True, contact=True, effects=(effect,))
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    rss, nonfinite, unstable, unstable_trunc, episodes = [], 0, 0, 0, 0
    every = max(steps // 200, 1)
    t0 = time.perf_counter()
    for k in tqdm(range(steps), desc=f"soak {env_id}", disable=not progress, leave=False,
                  mininterval=2.0):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        nonfinite += int(not (np.isfinite(obs).all() and np.isfinite(reward)))
        if info.get("sim_unstable", False):
            unstable += 1
            unstable_trunc += int(truncated)
        if terminated or truncated:
            episodes += 1
            obs, _ = env.reset()
        if k % every == 0:
            rss.append(rss_bytes())
            if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
                break
    done = k + 1
    wall = time.perf_counter() - t0
    env.close()
    return {"env": env_id, "mode": "single", "plant": f"wind+pushes+{effect}", "steps": done,
            "episodes": episodes, "steps_per_s": done / wall, **_check(rss, nonfinite,
                                                                         unstable, unstable_trunc)}


def soak_batched(env_id: str, effect: str, steps: int, num_envs: int = 64, seed: int = 0,
                 progress: bool = True, max_seconds: float | None = None
                 ) -> dict[str, Any] | None:
    """Soak the batched env of ``env_id`` (``steps`` env steps in all).

    ``None`` if it has none, or none that runs ``effect``.
    """
    if gym.spec(env_id).vector_entry_point is None:
        return None
    try:
        venv = gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point",
                            effects=(effect,))
    except ValueError:  # an effect the batch cannot run (it names vectorization_mode="sync")
        return None
    venv.action_space.seed(seed)
    venv.reset(seed=seed)
    rss, nonfinite, unstable, unstable_trunc, episodes = [], 0, 0, 0, 0
    iters = max(steps // num_envs, 1)
    every = max(iters // 200, 1)
    t0 = time.perf_counter()
    for k in tqdm(range(iters), desc=f"soak {env_id} x{num_envs}", disable=not progress,
                  leave=False, mininterval=2.0):
        obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
        nonfinite += int((~(np.isfinite(obs).all(axis=1) & np.isfinite(reward))).sum())
        bad = np.asarray(info.get("sim_unstable", np.zeros(num_envs, bool)), bool)
        unstable += int(bad.sum())
        unstable_trunc += int((bad & truncated).sum())
        episodes += int((terminated | truncated).sum())
        if k % every == 0:
            rss.append(rss_bytes())
            if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
                break
    done = (k + 1) * num_envs
    wall = time.perf_counter() - t0
    venv.close()
    return {"env": env_id, "mode": f"batched x{num_envs}", "plant": effect,
            "steps": done, "episodes": episodes, "steps_per_s": done / wall,
            **_check(rss, nonfinite, unstable, unstable_trunc)}


def soak(steps: int, env_ids: list[str] | None = None, num_envs: int = 64,
         progress: bool = True, max_seconds: float | None = None) -> list[dict[str, Any]]:
    """Soak every env of ``env_ids`` (default :data:`SOAK_ENVS`), single then batched.

    ``max_seconds`` caps each run's wall time (its row says how many steps it made).
    """
    if steps < 1:
        raise ValueError(f"soak steps must be >= 1, got {steps}")
    rows = []
    for env_id in env_ids or list(SOAK_ENVS):
        effect = SOAK_ENVS.get(env_id, "actuator_delay")
        rows.append(soak_single(env_id, effect, steps, progress=progress,
                                max_seconds=max_seconds))
        row = soak_batched(env_id, effect, steps, num_envs, progress=progress,
                           max_seconds=max_seconds)
        if row is not None:
            rows.append(row)
    return rows
