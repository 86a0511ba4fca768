"""Learning curves of RL runs from their TensorBoard events: success and return vs steps.

``python -m simgap.baselines.curves RUN_DIR... --out results/rl/curves`` reads each run's
``config.json`` (algo, env, steps per rsl-rl iteration) and its events, and writes
``curves.csv`` (``run, algo, env, steps, wall_s, success, return``) and ``curves.png``
(training success and episode return against env steps, one line per run). SB3 runs log
``charts/success_rate`` and ``charts/episodic_return`` (``baselines/sb3.py``); rsl-rl runs
``Episode/success_rate`` and ``Train/mean_reward`` per learning iteration.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from simgap.files import write_csv

#: (success tag, return tag) per training library.
TAGS = {"sb3": ("charts/success_rate", "charts/episodic_return"),
        "rslrl": ("Episode/success_rate", "Train/mean_reward")}


def run_curve(run: Path) -> list[dict[str, Any]]:
    """Rows ``steps, wall_s, success, return`` of one run (its events, in step order)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    config = json.loads((run / "config.json").read_text())
    lib = "rslrl" if config["algo"] == "rslrl_ppo" else "sb3"
    per_step = 1
    if lib == "rslrl":  # rsl-rl logs per learning iteration
        per_step = int(config["config"]["runner"]["num_steps_per_env"]) * int(config["n_envs"])
    files = sorted(run.rglob("events.out.tfevents.*"))
    if not files:
        raise ValueError(f"{run} holds no TensorBoard events")
    values: dict[int, dict[str, float]] = {}
    t0 = None
    for f in files:
        ea = EventAccumulator(str(f), size_guidance={"scalars": 0})
        ea.Reload()
        for key, tag in zip(("success", "return"), TAGS[lib], strict=True):
            if tag not in ea.Tags()["scalars"]:
                continue
            for ev in ea.Scalars(tag):
                t0 = ev.wall_time if t0 is None else min(t0, ev.wall_time)
                row = values.setdefault(ev.step * per_step, {"wall": ev.wall_time})
                row[key] = float(ev.value)
    return [{"run": run.name, "algo": config["algo"], "env": config["env_id"], "steps": s,
             "wall_s": v["wall"] - (t0 or 0.0), "success": v.get("success", float("nan")),
             "return": v.get("return", float("nan"))} for s, v in sorted(values.items())]


def plot(rows: list[dict[str, Any]], path: Path) -> Path:
    """``path``: success and return against env steps, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for name in dict.fromkeys(r["run"] for r in rows):
        mine = [r for r in rows if r["run"] == name]
        label = f"{mine[0]['algo']} {mine[0]['env'].split('/')[-1]} ({name})"
        for ax, key in zip(axes, ("success", "return"), strict=True):
            pts = [(r["steps"], r[key]) for r in mine if r[key] == r[key]]
            if pts:
                ax.plot(*zip(*pts, strict=True), label=label, lw=1)
    axes[0].set_ylabel("training success rate")
    axes[1].set_ylabel("episode return")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Write ``curves.csv`` and ``curves.png`` for the runs given."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="run directories (with config.json)")
    p.add_argument("--out", type=Path, default=Path("results/rl/curves"))
    args = p.parse_args(argv)
    rows = [r for run in args.runs for r in run_curve(run)]
    print(f"wrote {write_csv(args.out / 'curves.csv', rows)}")
    print(f"wrote {plot(rows, args.out / 'curves.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
