"""``simgap demo``: MPC against a random policy on Arm6Reach, written to ``results/demo/``.

A short run (about a minute on 2 cores) that exercises the whole stack: the seed 001 arm
generated from its parameters, the Gymnasium env, the CasADi NMPC on the analytic model,
and the shared evaluation loop that the RL baselines use too.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

from simgap.files import write_csv, write_text

ENV_ID = "simgap/Arm6Reach-v0"


def run_demo(out: Path, episodes: int = 5, seed: int = 0) -> list[dict[str, Any]]:
    """Run MPC and a random policy for ``episodes`` episodes each; write CSV, JSON and PNG."""
    import simgap  # noqa: F401  (registers the envs)
    from simgap.baselines.evaluate import run_episodes
    from simgap.baselines.policy import RandomPolicy
    from simgap.mpc.policy import MPCPolicy

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    traces: dict[str, list[list[float]]] = {}
    for name, make in (("random", RandomPolicy.from_env), ("mpc", MPCPolicy.from_env)):
        start = time.perf_counter()
        result = run_episodes(ENV_ID, make, episodes, seed=seed, trace_keys=("dist",))
        wall = time.perf_counter() - start
        traces[name] = [r.pop("trace")["dist"] for r in result]
        for r in result:
            rows.append({"policy": name, "wall_s_all_episodes": round(wall, 2), **r})
    write_csv(out / "episodes.csv", rows)
    meta = {"command": f"simgap demo --episodes {episodes} --seed {seed}", "env": ENV_ID,
            "python": platform.python_version(), "versions": _versions()}
    write_text(out / "meta.json", json.dumps(meta, indent=2))
    _plot(out / "demo.png", traces, rows)
    return rows


def _versions() -> dict[str, str]:
    import casadi
    import gymnasium
    import mujoco

    import simgap

    return {"simgap": simgap.__version__, "mujoco": mujoco.__version__,
            "gymnasium": gymnasium.__version__, "casadi": casadi.__version__}


def _plot(path: Path, traces: dict[str, list[list[float]]], rows: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    colors = {"random": "tab:gray", "mpc": "tab:blue"}
    for name, runs in traces.items():
        for k, dist in enumerate(runs):
            ax.plot([0.02 * (i + 1) for i in range(len(dist))], dist, color=colors[name],
                    alpha=0.8, label=name if k == 0 else None)
    ax.axhline(0.05, color="tab:green", ls="--", lw=1, label="success tolerance")
    ax.set_xlabel("time, s")
    ax.set_ylabel("gripper distance to target, m")
    ax.set_yscale("log")
    wins = {n: sum(r["success"] for r in rows if r["policy"] == n) for n in traces}
    n_ep = len(next(iter(traces.values())))
    ax.set_title(f"{ENV_ID}: success MPC {wins['mpc']}/{n_ep}, random {wins['random']}/{n_ep}")
    ax.legend()
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``demo`` subcommand."""
    p = sub.add_parser("demo", help="short MPC vs random run on Arm6Reach -> results/demo/")
    p.add_argument("--out", type=Path, default=Path("results/demo"))
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    rows = run_demo(args.out, args.episodes, args.seed)
    for name in ("random", "mpc"):
        mine = [r for r in rows if r["policy"] == name]
        succ = sum(r["success"] for r in mine)
        dist = sum(r.get("dist", float("nan")) for r in mine) / len(mine)
        print(f"{name:>6}: success {succ}/{len(mine)}, mean final distance {dist:.3f} m")
    print(f"wrote {args.out}/episodes.csv, meta.json, demo.png")
    return 0
