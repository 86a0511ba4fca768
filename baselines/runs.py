"""Run directories of the RL baselines: config files, config.json records, atomic writes.

Torch-free, shared by :mod:`simgap.baselines.sb3` and :mod:`simgap.baselines.rslrl`.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import re
import shlex
from dataclasses import dataclass, field
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import gymnasium as gym

from simgap.files import write_text


@dataclass
class TrainArgs:
    """Everything a training run needs; the CLI (``simgap train``) fills it in."""

    env_id: str
    """Gymnasium id of the task, e.g. ``simgap/Arm6Reach-v0``."""
    algo: str = "ppo"
    """``ppo`` or ``sac`` (stable-baselines3), ``rslrl_ppo`` (rsl-rl-lib)."""
    steps: int = 100_000
    """Total env steps of the run (a resumed run continues up to this total). PPO rounds up
    to whole rollouts of ``n_steps * n_envs``."""
    seed: int = 0
    """Seed of torch, numpy and the envs (env k gets ``seed + k``)."""
    out: Path = Path("runs/run")
    """Run directory: config.json, checkpoints, TensorBoard logs, the final model."""
    config: Path | None = None
    """A JSON file merged over the default and per-env configs (``baselines/configs/``)."""
    resume: bool = False
    """Continue from the latest checkpoint in ``out`` (its config.json wins over ``config``)."""
    n_envs: int | None = None
    """Number of parallel envs (in one process); ``None`` takes the config's ``n_envs``."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for ``gym.make`` (``wind``, ``effects`` ...)."""
    device: str = "cpu"
    """Torch device; small MLP policies run fastest on the CPU."""
    torch_threads: int | None = 1
    """Torch intra-op threads on the CPU; one is fastest for small MLPs (several threads
    spin against each other and the envs); ``None`` keeps torch's default."""
    progress_bar: bool = True
    """Show a tqdm/rich progress bar."""
    verbose: int = 0
    """SB3 verbosity (1 prints the log tables)."""


#: Packages whose versions a run records.
VERSIONED = ("simgap", "stable_baselines3", "rsl-rl-lib", "torch", "gymnasium", "mujoco", "numpy")


def env_slug(env_id: str) -> str:
    """The config-file stem of an env id: ``simgap/Arm6Reach-v0`` -> ``arm6reach``."""
    name = env_id.split(":")[-1].split("/")[-1]
    name = re.sub(r"-v\d+$", "", name)
    return re.sub(r"[^0-9a-z]", "", name.lower())


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``over``, recursively for nested dicts (neither is modified)."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from ``path``; a missing file or bad JSON is a ``ValueError``."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"config file {path} does not exist") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"config file {path} is not valid JSON: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config file {path} must hold a JSON object")
    return data


def load_config(env_id: str, algo: str, path: Path | None, allowed: frozenset[str]
                ) -> dict[str, Any]:
    """The hyper-parameters of ``algo`` on ``env_id``.

    ``configs/default_<algo>.json``, then ``configs/<slug>_<algo>.json`` if it exists, then
    ``path``, each merged over the previous one (nested dicts key by key).

    Args:
        env_id: Gymnasium id.
        algo: ``ppo``, ``sac`` or ``rslrl_ppo``.
        path: optional user config file.
        allowed: the top-level keys the algorithm understands.

    Returns:
        The merged config, with ``sources`` listing the files used.

    """
    folder = resources.files("simgap.baselines").joinpath("configs")
    sources = [f"default_{algo}.json"]
    config = json.loads(folder.joinpath(sources[0]).read_text())
    env_file = folder.joinpath(f"{env_slug(env_id)}_{algo}.json")
    if env_file.is_file():
        config = merge(config, json.loads(env_file.read_text()))
        sources.append(env_file.name)
    if path is not None:
        config = merge(config, read_json(path))
        sources.append(str(path))
    unknown = set(config) - allowed
    if unknown:
        raise ValueError(f"unknown config keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    config["sources"] = sources
    return config


def versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on."""
    out = {"python": platform.python_version()}
    for pkg in VERSIONED:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def env_config(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """The env's own config (``env.unwrapped.config``) as JSON-able data, or ``None``."""
    env = gym.make(env_id, **env_kwargs)
    try:
        config = getattr(env.unwrapped, "config", None)
        if dataclasses.is_dataclass(config) and not isinstance(config, type):
            return json.loads(json.dumps(dataclasses.asdict(config), default=repr))
        return None
    finally:
        env.close()


def check_resume(out: Path, checkpoint: Path | None, args: TrainArgs) -> dict[str, Any]:
    """The saved ``config.json`` of the run in ``out``, checked against ``args``.

    Raises:
        ValueError: no checkpoint or config.json, another algo or env, or ``args`` tries to
            change the config or env kwargs of the run.

    """
    config_file = out / "config.json"
    if checkpoint is None or not config_file.is_file():
        raise ValueError(f"--resume: no checkpoint and config.json in {out}")
    saved = read_json(config_file)
    if (saved["algo"], saved["env_id"]) != (args.algo, args.env_id):
        raise ValueError(f"--resume: {out} holds {saved['algo']} on {saved['env_id']}, "
                         f"not {args.algo} on {args.env_id}")
    config = saved["config"]
    if args.config is not None and merge(config, read_json(args.config)) != config:
        raise ValueError(f"--resume: {args.config} changes the run's config; resume without it")
    if args.env_kwargs and args.env_kwargs != saved["env_kwargs"]:
        raise ValueError(f"--resume: the run was trained with env kwargs {saved['env_kwargs']}")
    return saved


def open_run(args: TrainArgs, checkpoint: Path | None, model_name: str) -> dict[str, Any] | None:
    """Check ``args.steps`` and the run folder: the saved record on ``--resume``, else ``None``.

    Raises:
        ValueError: ``steps < 1``, a bad resume (see :func:`check_resume`), or a folder that
            already holds a run (checkpoint, ``config.json``, ``model_name``) without ``--resume``.

    """
    if args.steps < 1:
        raise ValueError(f"steps must be >= 1, got {args.steps}")
    out = Path(args.out)
    if args.resume:
        return check_resume(out, checkpoint, args)
    if checkpoint is not None or (out / "config.json").exists() or (out / model_name).exists():
        raise ValueError(f"{out} already holds a run; pass --resume or choose another --out")
    return None


def command_line(args: TrainArgs) -> str:
    """The ``simgap train`` command that runs ``args``."""
    parts = ["simgap", "train", "--env", args.env_id, "--algo", args.algo, "--steps",
             str(args.steps), "--seed", str(args.seed), "--out", str(args.out)]
    if args.config is not None:
        parts += ["--config", str(args.config)]
    if args.n_envs is not None:
        parts += ["--n-envs", str(args.n_envs)]
    if args.env_kwargs:
        parts += ["--env-kwargs", json.dumps(args.env_kwargs)]
    if args.device != "cpu":
        parts += ["--device", args.device]
    if args.resume:
        parts.append("--resume")
    return shlex.join(parts)


def run_record(args: TrainArgs, n_envs: int, config: dict[str, Any],
               saved: dict[str, Any] | None = None, done: int = 0) -> dict[str, Any]:
    """The ``config.json`` of a run: what reproduces it.

    A resumed run (``saved`` = its previous record) keeps the earlier commands in
    ``history`` with the step count each one started from.
    """
    saved = saved or {}
    history = saved.get("history", [])
    command = command_line(args)
    algo, env_id, env_kwargs, seed = args.algo, args.env_id, args.env_kwargs, args.seed
    steps, device = args.steps, args.device
    return {
        "algo": algo, "env_id": env_id, "env_kwargs": env_kwargs,
        "env_config": env_config(env_id, env_kwargs), "seed": seed, "steps": steps,
        "n_envs": n_envs, "device": device, "config": config, "versions": versions(),
        "command": command, "history": [*history, {"command": command, "from_steps": done}],
    }


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    write_text(path, text)


def write_record(path: Path, record: dict[str, Any]) -> None:
    """Write a run record as indented JSON (atomically)."""
    atomic_write_text(path, json.dumps(record, indent=2, default=repr) + "\n")
