"""The leaderboard's tables and plots, from the cell records of a run.

- ``leaderboard.csv``: one row per env x method x seed x plant (``env, method, seed,
  plant, return, success`` and the other means of :data:`COLUMNS`);
- ``leaderboard.md``: per env, the nominal plant's table (success with its 95 %
  hierarchical bootstrap interval, IQM return and final error with theirs, energy, limit
  violations, compute per step, training time), then success on every plant;
- ``leaderboard/success.png``: success on the nominal plant, bars with 95 % intervals;
- ``leaderboard/robustness.png``: success against wind speed and push force.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from simgap.baselines.bench.plants import applies, robustness_axis
from simgap.baselines.bench.spec import BenchSpec
from simgap.baselines.bench.stats import bootstrap_ci, iqm
from simgap.baselines.bench.store import Store
from simgap.files import write_csv, write_text

#: Columns of ``leaderboard.csv``.
COLUMNS = ("env", "method", "seed", "plant", "status", "return", "success", "final_error",
           "energy", "violation", "unstable", "act_ms", "train_s", "episodes", "identified",
           "error")


def collect(spec: BenchSpec, store: Store) -> list[dict[str, Any]]:
    """The records of ``spec``'s cells that exist (any status)."""
    out = []
    for job in spec.jobs():
        for plant in spec.plants_of(job.env):
            if applies(job.env, plant) and (rec := store.read(job, plant)) is not None:
                out.append(rec)
    return out


def csv_rows(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One ``leaderboard.csv`` row per record."""
    rows = []
    for rec in records:
        row = {k: rec.get(k, "") for k in ("env", "method", "seed", "plant", "status",
                                           "train_s", "identified", "error")}
        row.update(rec.get("summary", {}))
        row["episodes"] = len(rec.get("episodes", ()))
        rows.append(row)
    return rows


def _groups(records: Sequence[dict[str, Any]], key: str) -> list[list[float]]:
    """Per-seed episode scores of ``key`` (the bootstrap's groups)."""
    return [[float(e[key]) for e in rec["episodes"]] for rec in records
            if rec.get("status") == "ok" and rec.get("episodes")
            and all(np.isfinite(float(e.get(key, np.nan))) for e in rec["episodes"])]


def _ci(groups: list[list[float]], stat: Any, digits: int = 2, pct: bool = False) -> str:
    if not groups:
        return "-"
    p, lo, hi = bootstrap_ci(groups, stat)
    if pct:
        return f"{100 * p:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"
    return f"{p:.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]"


def _by(records: Sequence[dict[str, Any]], *keys: str) -> dict[tuple, list[dict[str, Any]]]:
    out: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for rec in records:
        out[tuple(rec[k] for k in keys)].append(rec)
    return out


def summary_table(spec: BenchSpec, records: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown lines: per env and method, nominal success [95 % CI] / mean over plants."""
    by_cell = _by(records, "env", "method", "plant")
    lines = ["| env | " + " | ".join(spec.methods) + " |",
             "|---|" + "---|" * len(spec.methods)]
    for env in spec.envs:
        cells = []
        for method in spec.methods:
            nominal = _groups(by_cell.get((env, method, "nominal"), []), "success")
            every = [r["summary"]["success"] for p in spec.plants_of(env) if applies(env, p)
                     for r in by_cell.get((env, method, p), []) if r.get("status") == "ok"]
            text = _ci(nominal, np.mean, pct=True) if nominal else "-"
            cells.append(f"{text} / {100 * np.mean(every):.0f} %" if every else text)
        lines.append(f"| {env.split('/')[-1]} | " + " | ".join(cells) + " |")
    return lines


def markdown(spec: BenchSpec, records: Sequence[dict[str, Any]], command: str,
             note: str = "") -> str:
    """``leaderboard.md`` (``note``: a line under the command)."""
    lines = ["# simgap leaderboard", "", f"Command: `{command}`", "", *([note, ""] if note else []),
             f"Training seeds {list(spec.seeds)} (RL; MPC and random run once"
             + "".join(f"; {e.split('/')[-1]}: {list(spec.seeds_of(e))}"
                       for e in spec.per_env if "seeds" in spec.per_env[e]) + "), "
             f"{spec.episodes} evaluation episodes per cell with seeds {spec.eval_seed}.."
             f"{spec.eval_seed + spec.episodes - 1} shared by every method (starts, goals, "
             f"pushes, gusts). RL budgets (env steps): "
             + ", ".join(f"{m} {spec.steps[m]:,}" for m in spec.methods if m in spec.steps)
             + "".join(f"; {e.split('/')[-1]}: " + ", ".join(
                 f"{m} {v:,}" for m, v in spec.steps_of(e).items()
                 if m in spec.methods and v != spec.steps.get(m))
                 for e in spec.per_env if "steps" in spec.per_env[e])
             + (f". Episodes cut to {spec.max_episode_steps} steps." if spec.max_episode_steps
                else "."),
             "", "Intervals are 95 % hierarchical bootstrap intervals over training seeds and "
             "episodes; IQM is the interquartile mean (`baselines/bench/stats.py`).", "",
             "## Summary", "", "Success on the nominal plant [95 % CI] / mean success over "
             "every plant the robot can have:", "", *summary_table(spec, records), ""]
    by_cell = _by(records, "env", "method", "plant")
    for env in spec.envs:
        lines += [f"## {env}", "", "Nominal plant:", "",
                  "| method | seeds | success | return (IQM) | final error, m (IQM) | "
                  "energy, J (IQM) | limit violations | compute, ms/step | training, s |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for method in spec.methods:
            recs = by_cell.get((env, method, "nominal"), [])
            ok = [r for r in recs if r.get("status") == "ok"]
            if not ok:
                status = recs[0].get("status", "missing") if recs else "missing"
                why = recs[0].get("error", "") if recs else ""
                lines.append(f"| {method} | 0 | {status}: {why} |  |  |  |  |  |  |")
                continue
            train = [r["train_s"] for r in ok if "train_s" in r]
            lines.append(
                f"| {method} | {len(ok)} | {_ci(_groups(ok, 'success'), np.mean, pct=True)} "
                f"| {_ci(_groups(ok, 'return'), iqm, 3)} "
                f"| {_ci(_groups(ok, 'final_error'), iqm, 2)} "
                f"| {_ci(_groups(ok, 'energy'), iqm, 2)} "
                f"| {100 * np.mean([r['summary']['violation'] for r in ok]):.1f} % of steps "
                f"| {np.mean([r['summary']['act_ms'] for r in ok]):.3g} "
                f"| {f'{np.mean(train):.0f}' if train else '-'} |")
        plants = [p for p in spec.plants_of(env) if applies(env, p)]
        lines += ["", "Success on every plant (mean over seeds and episodes):", "",
                  "| method | " + " | ".join(plants) + " |",
                  "|---|" + "---|" * len(plants)]
        for method in spec.methods:
            cells = []
            for plant in plants:
                recs = [r for r in by_cell.get((env, method, plant), [])
                        if r.get("status") == "ok"]
                other = by_cell.get((env, method, plant), [])
                cells.append(f"{100 * np.mean([r['summary']['success'] for r in recs]):.0f} %"
                             if recs else (other[0]["status"] if other else "-"))
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def plot(spec: BenchSpec, records: Sequence[dict[str, Any]], folder: Path) -> list[Path]:
    """``success.png`` and ``robustness.png`` in ``folder``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    by_cell = _by(records, "env", "method", "plant")
    colors = {m: f"C{i}" for i, m in enumerate(spec.methods)}
    written = []
    fig, ax = plt.subplots(figsize=(2.2 + 2.4 * len(spec.envs), 3.6))
    width = 0.8 / len(spec.methods)
    for i, env in enumerate(spec.envs):
        for j, method in enumerate(spec.methods):
            groups = _groups(by_cell.get((env, method, "nominal"), []), "success")
            if not groups:
                continue
            p, lo, hi = bootstrap_ci(groups, np.mean)
            x = i + (j - (len(spec.methods) - 1) / 2) * width
            ax.bar(x, 100 * p, width, color=colors[method], label=method if i == 0 else None,
                   yerr=[[100 * (p - lo)], [100 * (hi - p)]], capsize=2)
    ax.set_xticks(range(len(spec.envs)), [e.split("/")[-1] for e in spec.envs], fontsize=8)
    ax.set_ylabel("success, % (95 % CI)")
    ax.set_ylim(0, 105)
    ax.set_title("Nominal plant")
    ax.legend(fontsize=7, ncol=min(len(spec.methods), 6), loc="upper center",
              bbox_to_anchor=(0.5, -0.12))
    fig.tight_layout()
    written.append(folder / "success.png")
    fig.savefig(written[-1], dpi=120)
    plt.close(fig)

    axes_of = {"wind": "mean wind speed, m/s", "push": "push force / env default"}
    levels: dict[str, dict[str, float]] = defaultdict(dict)
    for plant in [*dict.fromkeys(p for e in spec.envs for p in spec.plants_of(e)), "nominal"]:
        ax_level = robustness_axis(plant)
        if ax_level is not None:
            levels[ax_level[0]][plant] = ax_level[1]
    if not levels:
        return written
    names = sorted(levels)
    fig, axes = plt.subplots(len(names), len(spec.envs), squeeze=False,
                             figsize=(3.0 * len(spec.envs), 2.6 * len(names)))
    for r, axis in enumerate(names):
        pts = {**levels[axis], "nominal": 0.0}
        for c, env in enumerate(spec.envs):
            ax = axes[r][c]
            for method in spec.methods:
                xs, ys, los, his = [], [], [], []
                for plant, level in sorted(pts.items(), key=lambda kv: kv[1]):
                    groups = _groups(by_cell.get((env, method, plant), []), "success")
                    if groups:
                        p, lo, hi = bootstrap_ci(groups, np.mean)
                        xs.append(level)
                        ys.append(100 * p)
                        los.append(100 * lo)
                        his.append(100 * hi)
                if xs:
                    ax.plot(xs, ys, "o-", color=colors[method], label=method, ms=3)
                    ax.fill_between(xs, los, his, color=colors[method], alpha=0.15)
            ax.set_ylim(-5, 105)
            ax.set_xlabel(axes_of[axis], fontsize=8)
            if c == 0:
                ax.set_ylabel("success, %")
            if r == 0:
                ax.set_title(env.split("/")[-1], fontsize=9)
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    written.append(folder / "robustness.png")
    fig.savefig(written[-1], dpi=120)
    plt.close(fig)
    return written


def write_report(spec: BenchSpec, out: Path, command: str, note: str = "") -> dict[str, Path]:
    """Write ``leaderboard.csv``, ``leaderboard.md`` and the plots under ``out``."""
    out = Path(out)
    records = collect(spec, Store(out / "leaderboard"))
    paths = {"csv": write_csv(out / "leaderboard.csv", csv_rows(records), COLUMNS),
             "md": write_text(out / "leaderboard.md", markdown(spec, records, command, note))}
    for p in plot(spec, records, out / "leaderboard"):
        paths[p.stem] = p
    return paths
