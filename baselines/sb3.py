"""Stable-Baselines3 PPO and SAC baselines: train, checkpoint, resume, and load as a Policy.

Read it top to bottom: the config files (hyper-parameters, kept apart from the envs in
``baselines/configs/``), the checkpoint files, then :func:`train`, one linear function over a
:class:`~simgap.baselines.runs.TrainArgs`, and :class:`SB3Policy`, which turns a saved model
into a :class:`~simgap.baselines.policy.Policy`.

A run directory ``OUT`` holds::

    OUT/config.json                         algo, hyper-parameters, env id/kwargs/config, seed,
                                            versions
    OUT/checkpoints/model_<N>_steps.zip     periodic checkpoints (N = env steps done)
    OUT/checkpoints/vecnormalize_<N>_steps.pkl  the matching observation/reward normalisation
    OUT/checkpoints/replay_buffer.pkl       latest replay buffer (SAC, if ``save_replay_buffer``)
    OUT/model.zip, OUT/vecnormalize.pkl     the final model
    OUT/tb/<ALGO>_1/events.out.tfevents.*   TensorBoard: SB3's rollout/ train/ time/, charts/

Every file is written to a temporary name and renamed, so an interrupted run never leaves a
half-written checkpoint behind, and a second ``train`` into ``OUT`` refuses unless ``resume``.

This module imports torch and stable-baselines3; import it only on the RL code paths.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import random
import re
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from simgap.baselines import runs
from simgap.baselines.runs import TrainArgs as TrainArgs
from simgap.baselines.runs import env_slug as env_slug

#: The SB3 algorithms by CLI name (``rslrl_ppo`` lives in :mod:`simgap.baselines.rslrl`).
ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}

#: Names allowed for ``policy_kwargs.activation_fn`` in a config file.
ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    "tanh": torch.nn.Tanh,
    "relu": torch.nn.ReLU,
    "elu": torch.nn.ELU,
    "gelu": torch.nn.GELU,
}

#: Top-level keys of a config file.
CONFIG_KEYS = frozenset(
    {"_doc", "policy", "n_envs", "checkpoint_freq", "save_replay_buffer", "normalize",
     "hyperparams", "policy_kwargs"}
)

CHECKPOINT_RE = re.compile(r"^model_(\d+)_steps\.zip$")


# ---------------------------------------------------------------- config files


def load_config(env_id: str, algo: str, path: Path | None = None) -> dict[str, Any]:
    """The merged config of ``algo`` on ``env_id`` (see :func:`runs.load_config`)."""
    return runs.load_config(env_id, algo, path, CONFIG_KEYS)


def _policy_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    """``config['policy_kwargs']`` with the activation name turned into a torch class."""
    kwargs = dict(config.get("policy_kwargs") or {})
    if "activation_fn" in kwargs:
        name = kwargs["activation_fn"]
        if name not in ACTIVATIONS:
            raise ValueError(f"activation_fn {name!r} unknown; choose from {sorted(ACTIVATIONS)}")
        kwargs["activation_fn"] = ACTIVATIONS[name]
    return kwargs


# ---------------------------------------------------------------- files


def _save_model(model: BaseAlgorithm, path: Path) -> None:
    """``model.save`` to a temporary ``.zip`` then rename to ``path``."""
    tmp = path.with_name(f".{path.stem}.tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


def _save_pickle(save: Any, path: Path) -> None:
    """Call ``save(tmp_path)`` then rename ``tmp_path`` to ``path``."""
    tmp = path.with_name(f".{path.name}.tmp")
    save(str(tmp))
    os.replace(tmp, path)


def save_checkpoint(model: BaseAlgorithm, folder: Path, replay_buffer: bool) -> Path:
    """Save ``model_<N>_steps.zip`` (+ VecNormalize, + replay buffer) under ``folder``.

    Args:
        model: the algorithm, ``N = model.num_timesteps``.
        folder: the checkpoint folder (created if missing).
        replay_buffer: also save the replay buffer (off-policy algorithms), latest only.

    Returns:
        The model checkpoint's path.

    """
    folder.mkdir(parents=True, exist_ok=True)
    n = model.num_timesteps
    vecnorm = model.get_vec_normalize_env()
    if vecnorm is not None:  # statistics first: a model file without them is never "latest"
        _save_pickle(vecnorm.save, folder / f"vecnormalize_{n}_steps.pkl")
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        _save_pickle(model.save_replay_buffer, folder / "replay_buffer.pkl")
    path = folder / f"model_{n}_steps.zip"
    _save_model(model, path)
    return path


class AtomicCheckpointCallback(CheckpointCallback):
    """SB3's ``CheckpointCallback``, saving through :func:`save_checkpoint` (temp file + rename)."""

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            save_checkpoint(self.model, Path(self.save_path), self.save_replay_buffer)
        return True


class EpisodeStatsCallback(BaseCallback):
    """Log finished episodes under CleanRL's tag names, averaged over each log interval.

    ``charts/episodic_return``, ``charts/episodic_length`` (from SB3's ``Monitor``) and
    ``charts/success_rate`` (from ``info["is_success"]``, where the env reports it), next to
    SB3's own ``rollout/``, ``train/`` and ``time/`` tags.
    """

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            episode = info.get("episode")
            if episode is None:
                continue
            self.logger.record_mean("charts/episodic_return", float(episode["r"]))
            self.logger.record_mean("charts/episodic_length", float(episode["l"]))
            if "is_success" in info:
                self.logger.record_mean("charts/success_rate", float(info["is_success"]))
        return True


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint with the most steps in ``run_dir/checkpoints``, or ``None``."""
    folder = Path(run_dir) / "checkpoints"
    if not folder.is_dir():
        return None
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := CHECKPOINT_RE.match(p.name))]
    return max(found)[1] if found else None


def vecnormalize_path(checkpoint: Path) -> Path:
    """The normalisation statistics saved with a model file (they may not exist)."""
    m = CHECKPOINT_RE.match(checkpoint.name)
    if m:
        return checkpoint.with_name(f"vecnormalize_{m.group(1)}_steps.pkl")
    return checkpoint.with_name("vecnormalize.pkl")


# ---------------------------------------------------------------- training


def _make_envs(args: TrainArgs, config: dict[str, Any], n_envs: int, seed: int,
               vecnorm_file: Path | None) -> VecEnv:
    """``n_envs`` Monitor-wrapped envs in a DummyVecEnv, normalised as the config says."""
    venv = make_vec_env(args.env_id, n_envs=n_envs, seed=seed, env_kwargs=args.env_kwargs,
                        vec_env_cls=DummyVecEnv)
    if vecnorm_file is not None and vecnorm_file.is_file():
        return VecNormalize.load(str(vecnorm_file), venv)
    norm = config.get("normalize")
    if norm:
        gamma = config["hyperparams"].get("gamma", 0.99)
        return VecNormalize(venv, gamma=gamma, **norm)
    return venv


def train(args: TrainArgs) -> Path:
    """Train ``args.algo`` on ``args.env_id``; returns the final model's path.

    Args:
        args: the run description.

    Returns:
        ``args.out / "model.zip"``.

    """
    # --- what to run: algo, run directory, config (saved config.json wins on resume)
    if args.algo not in ALGOS:
        raise ValueError(f"unknown algo {args.algo!r}; choose from {sorted(ALGOS)} or rslrl_ppo")
    out = Path(args.out)
    config_file = out / "config.json"
    checkpoint = latest_checkpoint(out)
    saved = runs.open_run(args, checkpoint, "model.zip")
    if saved is not None:
        config, done = saved["config"], int(CHECKPOINT_RE.match(checkpoint.name).group(1))
        args = dataclasses.replace(args, env_kwargs=saved["env_kwargs"],
                                   n_envs=args.n_envs or saved["n_envs"])
    else:
        saved, config, done = {}, load_config(args.env_id, args.algo, args.config), 0
    if done >= args.steps:
        print(f"{out}: already trained {done} >= {args.steps} steps")
        return out / "model.zip"
    n_envs = args.n_envs or int(config["n_envs"])
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    out.mkdir(parents=True, exist_ok=True)

    # --- seeding: a resumed run offsets the seed by the steps done, so its episodes are new
    seed = args.seed + done
    set_random_seed(seed)
    random.seed(seed)
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)

    # --- envs and model (fresh or loaded with its step count)
    stats = vecnormalize_path(checkpoint) if args.resume else None
    venv = _make_envs(args, config, n_envs, seed, stats)
    algo_cls = ALGOS[args.algo]
    if args.resume:
        model = algo_cls.load(checkpoint, env=venv, device=args.device,
                              tensorboard_log=str(out / "tb"), verbose=args.verbose)
        buffer = checkpoint.parent / "replay_buffer.pkl"
        if hasattr(model, "load_replay_buffer") and buffer.is_file():
            model.load_replay_buffer(buffer)
    else:
        try:
            model = algo_cls(config.get("policy", "MlpPolicy"), venv, seed=seed, device=args.device,
                             tensorboard_log=str(out / "tb"), verbose=args.verbose,
                             policy_kwargs=_policy_kwargs(config), **config["hyperparams"])
        except (TypeError, AssertionError) as err:
            raise ValueError(f"bad hyper-parameters for {args.algo}: {err}") from None

    # --- config.json next to the checkpoints (rewritten on resume with the new target)
    runs.write_record(config_file, runs.run_record(args, n_envs, config, saved, done))

    # --- learn, checkpointing every checkpoint_freq env steps and when interrupted; a resumed
    # run keeps its step count and TensorBoard folder (reset_num_timesteps=False)
    remaining = args.steps - model.num_timesteps
    save_freq = max(int(config["checkpoint_freq"]) // n_envs, 1)
    checkpoints = AtomicCheckpointCallback(save_freq, str(out / "checkpoints"), name_prefix="model",
                                           save_replay_buffer=bool(config["save_replay_buffer"]))
    callback = [checkpoints, EpisodeStatsCallback()]
    try:
        model.learn(total_timesteps=remaining, callback=callback,
                    reset_num_timesteps=not args.resume, tb_log_name=args.algo.upper(),
                    progress_bar=args.progress_bar)
    except KeyboardInterrupt:
        path = save_checkpoint(model, out / "checkpoints", bool(config["save_replay_buffer"]))
        print(f"interrupted: saved {path}; continue with --resume", file=sys.stderr)
        raise
    finally:
        venv.close()

    # --- final model
    save_checkpoint(model, out / "checkpoints", bool(config["save_replay_buffer"]))
    _save_model(model, out / "model.zip")
    if model.get_vec_normalize_env() is not None:
        _save_pickle(model.get_vec_normalize_env().save, out / "vecnormalize.pkl")
    return out / "model.zip"


# ---------------------------------------------------------------- evaluation


def _find_model(path: Path) -> Path:
    """The model file for ``path``: a ``.zip``, or a run directory (final model, else latest)."""
    path = Path(path)
    if path.is_dir():
        if (path / "model.zip").is_file():
            return path / "model.zip"
        latest = latest_checkpoint(path)
        if latest is None:
            raise ValueError(f"{path} holds no model.zip and no checkpoints/model_<N>_steps.zip")
        return latest
    if not path.is_file():
        raise ValueError(f"policy {path} is neither 'random' nor an existing checkpoint or run dir")
    return path


def _run_config(model_file: Path) -> dict[str, Any] | None:
    """The config.json of the run that ``model_file`` belongs to, if it can be found."""
    for folder in (model_file.parent, model_file.parent.parent):
        if (folder / "config.json").is_file():
            return runs.read_json(folder / "config.json")
    return None


class SB3Policy:
    """A saved SB3 model as a :class:`~simgap.baselines.policy.Policy`: deterministic actions.

    Observations are normalised with the statistics saved next to the model (frozen), so the
    policy sees what it saw in training.
    """

    def __init__(self, model: BaseAlgorithm, vecnorm: VecNormalize | None = None) -> None:
        self.model = model
        self.vecnorm = vecnorm

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> SB3Policy:
        """Load a checkpoint ``.zip`` or a run directory.

        Args:
            path: ``OUT/model.zip``, ``OUT/checkpoints/model_<N>_steps.zip`` or ``OUT``.
            device: torch device.

        """
        model_file = _find_model(Path(path))
        run = _run_config(model_file)
        names = [run["algo"]] if run and run.get("algo") in ALGOS else list(ALGOS)
        model = None
        for name in names:
            try:
                model = ALGOS[name].load(model_file, device=device)
                break
            except (ValueError, KeyError, TypeError, RuntimeError):
                continue
        if model is None:
            raise ValueError(f"{model_file} is not a stable-baselines3 {'/'.join(names)} model")
        vecnorm = None
        stats = vecnormalize_path(model_file)
        if stats.is_file():
            with open(stats, "rb") as f:  # VecNormalize.load would need a venv
                vecnorm = pickle.load(f)
            vecnorm.training = False
        return cls(model, vecnorm)

    def check(self, env: gym.Env) -> SB3Policy:
        """Check the model fits ``env``'s spaces; returns ``self``."""
        want, got = self.model.observation_space.shape, env.observation_space.shape
        if want != got:
            raise ValueError(f"policy expects observations of shape {want}, env gives {got}")
        if self.model.action_space.shape != env.action_space.shape:
            raise ValueError(
                f"policy acts with shape {self.model.action_space.shape}, "
                f"env expects {env.action_space.shape}"
            )
        return self

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is deterministic and memoryless."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for ``obs`` (normalised as in training), in [-1, 1]."""
        x = np.asarray(obs)
        if self.vecnorm is not None:
            x = self.vecnorm.normalize_obs(x)
        action, _ = self.model.predict(x, deterministic=True)
        return np.asarray(action)

    def stats(self) -> dict[str, Any]:
        """No statistics for a learned policy."""
        return {}
