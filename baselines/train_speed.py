"""Training throughput: rsl-rl PPO over the batched env against SB3 PPO, in one run.

``python -m simgap.baselines.train_speed --out results/perf`` trains both with their
default configs (``baselines/configs/``: SB3 PPO on 4 envs in a ``DummyVecEnv``, rsl-rl
PPO on 128 envs of the batched vector env) for ``--steps`` env steps each, alternating
``--reps`` times so both see the same machine load, and reports env steps per second of
the whole training loop (env stepping, inference, updates) and their ratio (median over
the repetitions). It writes ``train_speed.csv`` and ``train_speed.json``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from simgap.files import write_csv, write_json


def per_update(env_id: str, algo: str) -> int:
    """Env steps per policy update of ``algo``'s default config (runs round up to these)."""
    from simgap.baselines.cli import rl_module

    if algo == "rslrl_ppo":
        cfg = rl_module("rslrl").load_config(env_id)
        return int(cfg["runner"]["num_steps_per_env"]) * int(cfg["n_envs"])
    cfg = rl_module("sb3").load_config(env_id, algo)
    return int(cfg["hyperparams"]["n_steps"]) * int(cfg["n_envs"])


def _train_once(env_id: str, algo: str, steps: int, seed: int) -> float:
    """Wall time (s) of one training run of ``steps`` env steps."""
    from simgap.baselines.cli import rl_module
    from simgap.baselines.runs import TrainArgs

    module = rl_module("rslrl" if algo == "rslrl_ppo" else "sb3")
    with tempfile.TemporaryDirectory() as tmp:
        args = TrainArgs(env_id=env_id, algo=algo, steps=steps, seed=seed,
                         out=Path(tmp) / "run", progress_bar=False)
        t0 = time.perf_counter()
        module.train(args)
        return time.perf_counter() - t0


def measure(env_id: str, steps: int, reps: int) -> list[dict[str, float | str]]:
    """Rows ``env, algo, rep, steps, seconds, steps_per_s`` (the two algos interleaved)."""
    rows: list[dict[str, float | str]] = []
    for rep in range(reps):
        for algo in ("ppo", "rslrl_ppo"):
            unit = per_update(env_id, algo)
            done = -(-steps // unit) * unit  # what the run really trains: whole updates
            s = _train_once(env_id, algo, done, seed=rep)
            rows.append({"env": env_id, "algo": algo, "rep": rep, "steps": done,
                         "seconds": s, "steps_per_s": done / s})
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the measurement and write its files."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", action="append", default=None,
                   help="env id (repeatable; default simgap/Arm6Reach-v0)")
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--out", type=Path, default=Path("results/perf"))
    args = p.parse_args(argv)
    if args.steps < 1 or args.reps < 1:
        raise SystemExit("--steps and --reps must be >= 1")
    rows: list[dict[str, float | str]] = []
    summary = {}
    for env_id in args.env or ["simgap/Arm6Reach-v0"]:
        got = measure(env_id, args.steps, args.reps)
        rows += got
        med = {a: float(np.median([r["steps_per_s"] for r in got if r["algo"] == a]))
               for a in ("ppo", "rslrl_ppo")}
        summary[env_id] = {"sb3_ppo_steps_per_s": med["ppo"],
                           "rslrl_ppo_steps_per_s": med["rslrl_ppo"],
                           "ratio_rslrl_vs_sb3": med["rslrl_ppo"] / med["ppo"]}
        print(f"{env_id}: SB3 PPO {med['ppo']:.0f} steps/s, rsl-rl PPO "
              f"{med['rslrl_ppo']:.0f} steps/s, ratio {med['rslrl_ppo'] / med['ppo']:.2f}")
    command = "python -m simgap.baselines.train_speed " + " ".join(sys.argv[1:])
    write_csv(args.out / "train_speed.csv", rows)
    write_json(args.out / "train_speed.json", {"command": command.strip(), "steps": args.steps,
                                               "reps": args.reps, "results": summary})
    return 0


if __name__ == "__main__":
    sys.exit(main())
