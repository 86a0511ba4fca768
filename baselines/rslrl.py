"""rsl-rl-lib PPO on any Gymnasium env: a VecEnv adapter, training with resume, and a Policy.

rsl-rl (ETH Zurich / NVIDIA, used by Isaac Lab) expects its own vectorised env contract
(``rsl_rl.env.VecEnv``): observations as a ``TensorDict`` of groups, one ``dones`` tensor, the
time-outs in ``extras["time_outs"]`` (for bootstrapping), and an env that resets itself inside
``step``. :class:`GymVecEnv` provides that over simgap's batched vector env
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``: all envs stepped in C by one
``mujoco.batch`` call), the envs that finished a step reset at once with a ``reset_mask``;
where an env has no batched form or its effects act per substep, over Gymnasium's
``SyncVectorEnv`` in same-step autoreset mode. The observation goes into the group
``"policy"``, used by actor and critic.

A run directory ``OUT`` holds ``config.json`` (as for SB3), ``model_<I>.pt`` (rsl-rl checkpoints,
after learning iteration ``I``; ``(I + 1) * num_steps_per_env * n_envs`` env steps done), the
TensorBoard events (rsl-rl's tags ``Loss/``, ``Train/``, ``Policy/``, ``Perf/``, ``Episode/``),
``train.log`` (rsl-rl's console tables) and ``model.pt`` (the final model).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import random
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from simgap.baselines import runs
from simgap.baselines.runs import TrainArgs

ALGO = "rslrl_ppo"
CONFIG_KEYS = frozenset({"_doc", "n_envs", "runner"})
CHECKPOINT_RE = re.compile(r"^model_(\d+)\.pt$")


class GymVecEnv(VecEnv):
    """``num_envs`` copies of a Gymnasium env behind rsl-rl's ``VecEnv`` interface.

    ``batched``: whether the envs are simgap's batched vector env (else ``SyncVectorEnv``);
    ``batched=None`` takes it where the env has one and accepts the ``env_kwargs``.
    Actions are clipped to the action space (rsl-rl samples an unbounded Gaussian).
    ``extras["time_outs"]`` marks truncations that are not terminations, and
    ``extras["log"]["Episode/success_rate"]`` the success of the episodes that just ended
    (from ``info["is_success"]``, when the env reports it).
    """

    def __init__(self, env_id: str, num_envs: int, seed: int, env_kwargs: dict[str, Any],
                 device: str = "cpu", batched: bool | None = None) -> None:
        def make() -> gym.Env:
            return gym.make(env_id, **env_kwargs)

        self.envs: gym.vector.VectorEnv | None = None
        if batched is not False and gym.spec(env_id).vector_entry_point is not None:
            try:
                self.envs = gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point",
                                         **env_kwargs)
            except ValueError:  # effects that act per substep: only the sync env runs them
                if batched:
                    raise
        elif batched:
            raise ValueError(f"{env_id} has no batched vector env")
        self.batched = self.envs is not None
        if self.envs is None:
            self.envs = gym.vector.SyncVectorEnv(
                [make] * num_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        space = self.envs.single_action_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"rslrl_ppo needs a flat Box action space, {env_id} has {space}")
        self.low, self.high = space.low, space.high
        self.num_envs = num_envs
        self.num_actions = space.shape[0]
        limit = env_kwargs.get("max_episode_steps", gym.spec(env_id).max_episode_steps)
        self.max_episode_length = int(limit or 1000)
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=device)
        self.device = device
        self.cfg = {"env_id": env_id, "env_kwargs": env_kwargs}
        obs, _ = self.envs.reset(seed=seed)
        self._obs = self._wrap(obs)

    def _wrap(self, obs: np.ndarray) -> TensorDict:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        return TensorDict({"policy": x}, batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        """The current observations (after the last reset or step)."""
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step all envs; finished ones are reset and return their first observation."""
        a = np.clip(actions.detach().cpu().numpy(), self.low, self.high)
        obs, reward, terminated, truncated, info = self.envs.step(a)
        done = terminated | truncated
        final = info.get("final_info", {})
        if self.batched:  # next-step autoreset: the done envs' info is this step's own
            final = info
            if done.any():  # reset them now, so that obs is their next episode's first
                fresh, _ = self.envs.reset(options={"reset_mask": done})
                obs = np.where(done[:, None], fresh, obs)
        self.episode_length_buf += 1
        self.episode_length_buf[torch.as_tensor(done, device=self.device)] = 0
        extras: dict[str, Any] = {
            "time_outs": torch.as_tensor(truncated & ~terminated, device=self.device),
            "log": {},
        }
        if done.any() and "is_success" in final:
            mask = final.get("_is_success", done) & done
            if mask.any():
                success = np.asarray(final["is_success"])[mask].astype(np.float32)
                extras["log"]["Episode/success_rate"] = torch.as_tensor(success)
        self._obs = self._wrap(obs)
        rew = torch.as_tensor(np.asarray(reward, dtype=np.float32), device=self.device)
        return self._obs, rew, torch.as_tensor(done, device=self.device).long(), extras

    def close(self) -> None:
        """Close the Gymnasium envs."""
        self.envs.close()


class _AtomicRunner(OnPolicyRunner):
    """``OnPolicyRunner`` whose checkpoints are written to a temporary file and renamed."""

    def save(self, path: str, infos: dict | None = None) -> None:
        tmp = f"{path}.tmp"
        super().save(tmp, infos)
        os.replace(tmp, path)


def load_config(env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The merged rsl-rl config for ``env_id`` (see :func:`simgap.baselines.runs.load_config`)."""
    return runs.load_config(env_id, ALGO, path, CONFIG_KEYS)


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The ``model_<I>.pt`` with the largest iteration in ``run_dir``, or ``None``."""
    if not Path(run_dir).is_dir():
        return None
    found = [(int(m.group(1)), p) for p in Path(run_dir).iterdir()
             if (m := CHECKPOINT_RE.match(p.name))]
    return max(found)[1] if found else None


def _runner(config: dict[str, Any], venv: GymVecEnv, log_dir: Path | None,
            device: str) -> _AtomicRunner:
    """An rsl-rl runner over ``venv``; it prints its model summary to stdout."""
    cfg = json.loads(json.dumps(config["runner"]))  # rsl-rl writes into its cfg
    return _AtomicRunner(venv, cfg, log_dir=None if log_dir is None else str(log_dir),
                         device=device)


def train(args: TrainArgs) -> Path:
    """Train rsl-rl PPO on ``args.env_id``; returns the final model's path (``OUT/model.pt``).

    Args:
        args: the run description (``args.algo`` must be ``rslrl_ppo``).

    Returns:
        ``args.out / "model.pt"``.

    """
    # --- run directory and config (saved config.json wins on resume)
    out = Path(args.out)
    config_file = out / "config.json"
    checkpoint = latest_checkpoint(out)
    saved = runs.open_run(args, checkpoint, "model.pt")
    if saved is not None:
        config, env_kwargs, n_envs = saved["config"], saved["env_kwargs"], saved["n_envs"]
        if args.n_envs not in (None, n_envs):
            raise ValueError(f"--resume: rsl-rl runs keep their n_envs ({n_envs})")
    else:
        saved, config, env_kwargs = {}, load_config(args.env_id, args.config), args.env_kwargs
        n_envs = args.n_envs or int(config["n_envs"])
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    out.mkdir(parents=True, exist_ok=True)
    per_iteration = int(config["runner"]["num_steps_per_env"]) * n_envs
    done_it = int(CHECKPOINT_RE.match(checkpoint.name).group(1)) + 1 if args.resume else 0
    iterations = math.ceil((args.steps - done_it * per_iteration) / per_iteration)
    if iterations <= 0:
        print(f"{out}: already trained {done_it * per_iteration} >= {args.steps} steps")
        return out / "model.pt"

    # --- seeding (a resumed run offsets it by the iterations done) and the runner
    seed = args.seed + done_it
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    venv = GymVecEnv(args.env_id, n_envs, seed, env_kwargs, args.device)
    with open(out / "train.log", "a") as log, contextlib.closing(venv):
        with contextlib.redirect_stdout(log):  # rsl-rl prints its models and a table per iteration
            runner = _runner(config, venv, out, args.device)
            if args.resume:
                runner.load(str(checkpoint), map_location=args.device)
                runner.current_learning_iteration = done_it  # rsl-rl would redo the last one

        record = runs.run_record(dataclasses.replace(args, env_kwargs=env_kwargs), n_envs,
                                 config, saved, done_it * per_iteration)
        runs.write_record(config_file, record)

        # --- learn whole iterations up to args.steps; rsl-rl saves every save_interval
        with contextlib.redirect_stdout(log):
            runner.learn(num_learning_iterations=iterations)
        runner.save(str(out / "model.pt"))
    return out / "model.pt"


class RslRlPolicy:
    """A saved rsl-rl actor as a :class:`~simgap.baselines.policy.Policy` (deterministic mean).

    The observation normaliser is part of the actor's state, so nothing else is loaded.
    """

    def __init__(self, actor: torch.nn.Module, low: np.ndarray, high: np.ndarray,
                 obs_shape: tuple[int, ...]) -> None:
        self.actor = actor
        self.low, self.high = low, high
        self.obs_shape = obs_shape

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> RslRlPolicy:
        """Load ``OUT/model.pt``, ``OUT/model_<I>.pt`` or a run directory ``OUT``."""
        path = Path(path)
        model_file = path if path.is_file() else path / "model.pt"
        if not model_file.is_file() and path.is_dir():
            model_file = latest_checkpoint(path) or model_file
        if not model_file.is_file():
            raise ValueError(f"{path} holds no rsl-rl model (model.pt or model_<I>.pt)")
        config_file = model_file.parent / "config.json"
        if not config_file.is_file():
            raise ValueError(f"{config_file} is missing: it names the env and the networks")
        run = runs.read_json(config_file)
        venv = GymVecEnv(run["env_id"], 1, 0, run["env_kwargs"], device)
        with contextlib.closing(venv), open(os.devnull, "w") as null:
            with contextlib.redirect_stdout(null):
                runner = _runner(run["config"], venv, None, device)
                runner.load(str(model_file), load_cfg={"actor": True}, map_location=device)
            actor = runner.get_inference_policy(device)
            obs_shape = tuple(venv.envs.single_observation_space.shape)
            return cls(actor, venv.low, venv.high, obs_shape)

    def check(self, env: gym.Env) -> RslRlPolicy:
        """Check the model fits ``env``'s observation and action shapes; returns ``self``."""
        if env.observation_space.shape != self.obs_shape:
            raise ValueError(f"policy expects observations of shape {self.obs_shape}, "
                             f"env gives {env.observation_space.shape}")
        if env.action_space.shape != self.low.shape:
            raise ValueError(f"policy acts with shape {self.low.shape}, "
                             f"env expects {env.action_space.shape}")
        return self

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the MLP actor is memoryless."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The mean action for ``obs``, clipped to the action space."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)[None])
        with torch.inference_mode():
            a = self.actor(TensorDict({"policy": x}, batch_size=[1]))
        return np.clip(a[0].cpu().numpy(), self.low, self.high)

    def stats(self) -> dict[str, Any]:
        """No statistics for a learned policy."""
        return {}
