"""``simgap train`` and ``simgap evaluate``: the RL baselines and the common evaluation loop.

Torch and stable-baselines3 are imported only when a command needs them, so ``simgap --help``
and ``simgap evaluate --policy random`` work without the ``rl`` extra.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from simgap import files

#: Algorithms of ``simgap train``.
ALGO_CHOICES = ("ppo", "sac", "rslrl_ppo")



def rl_module(name: str = "sb3") -> ModuleType:
    """Import ``simgap.baselines.<name>``, or say which extra to install.

    Raises:
        ValueError: torch / stable-baselines3 / rsl-rl-lib are missing.

    """
    try:
        return __import__(f"simgap.baselines.{name}", fromlist=[name])
    except ImportError as err:
        missing = err.name or "a dependency"
        if missing.startswith("simgap"):
            raise
        raise ValueError(
            f"the RL baselines need {missing}, which is not installed: pip install \"simgap[rl]\""
        ) from None


def _json_dict(text: str) -> dict[str, Any]:
    """Parse ``--env-kwargs``."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"not valid JSON: {err}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("must be a JSON object, e.g. '{\"wind\": 2.0}'")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train`` and ``evaluate`` to the ``simgap`` parser."""
    p = subparsers.add_parser("train", help="train an RL baseline (SB3 PPO/SAC, rsl-rl PPO)",
                              description=cmd_train.__doc__)
    p.add_argument("--env", required=True, help="env id, e.g. simgap/Arm6Reach-v0")
    p.add_argument("--algo", required=True, choices=ALGO_CHOICES, help="RL algorithm")
    p.add_argument("--steps", type=int, required=True, help="total env steps")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--out", type=Path, required=True, help="run directory")
    p.add_argument("--config", type=Path, default=None,
                   help="JSON merged over baselines/configs/<env>_<algo>.json")
    p.add_argument("--resume", action="store_true",
                   help="continue from the latest checkpoint in --out")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: config)")
    p.add_argument("--env-kwargs", type=_json_dict, default={},
                   help="JSON object of gym.make keyword arguments")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch CPU threads (default 1: fastest for small MLPs; 0: torch default)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")
    p.set_defaults(func=cmd_train)

    p = subparsers.add_parser("evaluate", help="evaluate a policy (random or an RL checkpoint)",
                              description=cmd_evaluate.__doc__)
    p.add_argument("--env", default=None,
                   help="env id (default: the env the checkpoint was trained on)")
    p.add_argument("--policy", required=True,
                   help="'random', an SB3 .zip or rsl-rl .pt checkpoint, or a run directory")
    p.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--out", type=Path, default=None, help="folder for the per-episode CSV")
    p.add_argument("--env-kwargs", type=_json_dict, default={},
                   help="JSON object of gym.make keyword arguments")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)


def cmd_train(args: argparse.Namespace) -> int:
    """Train an RL baseline; checkpoints, config.json and TensorBoard logs go to --out."""
    from simgap.baselines.runs import TrainArgs

    train_args = TrainArgs(
        env_id=args.env, algo=args.algo, steps=args.steps, seed=args.seed, out=args.out,
        config=args.config, resume=args.resume, n_envs=args.n_envs, env_kwargs=args.env_kwargs,
        device=args.device, torch_threads=args.torch_threads or None,
        progress_bar=not args.no_progress, verbose=args.verbose,
    )
    module = rl_module("rslrl" if args.algo == "rslrl_ppo" else "sb3")
    path = module.train(train_args)
    print(f"model: {path}")
    return 0


def _env_of_run(policy: str) -> str | None:
    """The env id recorded in the config.json of the run ``policy`` belongs to."""
    path = Path(policy)
    for folder in (path, path.parent, path.parent.parent):
        cfg = folder / "config.json"
        if cfg.is_file():
            try:
                return json.loads(cfg.read_text()).get("env_id")
            except json.JSONDecodeError:
                return None
    return None


def load_policy(path: str) -> Any:
    """An RL checkpoint (file or run directory) as a Policy: rsl-rl ``.pt`` or SB3 ``.zip``."""
    p = Path(path)
    run = p / "config.json" if p.is_dir() else p.parent / "config.json"
    is_rslrl = p.suffix == ".pt" or (
        run.is_file() and json.loads(run.read_text()).get("algo") == "rslrl_ppo"
    )
    if is_rslrl:
        return rl_module("rslrl").RslRlPolicy.load(p)
    return rl_module("sb3").SB3Policy.load(p)


def summarize(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Success rate, mean/std return and mean final error (m) over episodes."""
    returns = np.array([r["return"] for r in rows])
    out = {
        "episodes": float(len(rows)),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
    }
    from simgap.baselines.evaluate import ERROR_KEYS

    for key in ERROR_KEYS:
        if all(key in r for r in rows):
            out[f"{key}_mean"] = float(np.mean([r[key] for r in rows]))
            break
    return out


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """Write one row per episode (columns: the union of keys), via a temp file and rename."""
    files.write_csv(path, rows)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Run a policy for --episodes episodes; print success rate, return and final error."""
    from simgap.baselines.evaluate import run_episodes
    from simgap.baselines.policy import RandomPolicy

    env_id = args.env or (None if args.policy == "random" else _env_of_run(args.policy))
    if env_id is None:
        raise ValueError("--env is required (no config.json of a run found next to --policy)")
    if args.policy == "random":
        make_policy = RandomPolicy.from_env
        tag = "random"
    else:
        policy = load_policy(args.policy)  # says which extra to install if torch is missing
        import torch

        torch.set_num_threads(1)  # small MLPs, one observation at a time: fastest on one thread
        make_policy = policy.check
        tag = Path(args.policy).stem if Path(args.policy).is_file() else Path(args.policy).name
    rows = run_episodes(env_id, make_policy, args.episodes, seed=args.seed,
                        env_kwargs=args.env_kwargs, progress=not args.no_progress)
    summary = summarize(rows)
    print(f"{env_id}  policy={args.policy}  episodes={len(rows)}  seed={args.seed}")
    for key, value in summary.items():
        print(f"  {key:>22s}: {value:.4g}")
    if args.out is not None:
        slug = re.sub(r"[^0-9A-Za-z]+", "_", env_id).strip("_")
        path = Path(args.out) / f"eval_{slug}_{tag}_seed{args.seed}.csv"
        write_csv(rows, path)
        print(f"  csv: {path}")
    return 0
