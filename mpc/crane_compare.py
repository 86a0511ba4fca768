"""Rigid (k = 0) against elastic (k = 1) crane MPC on CraneAssembly-v0, with and without wind.

``python -m simgap.mpc.crane_compare --out results/crane --episodes 5`` writes
``mpc_compare.csv`` (one row per setting) and ``mpc_compare.md`` (the table and the command).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from simgap.baselines.evaluate import run_episodes
from simgap.files import write_csv, write_text
from simgap.mpc.crane import CraneOCPConfig
from simgap.mpc.crane_policy import CraneMPCPolicy

ENV_ID = "simgap/CraneAssembly-v0"
#: Window at the end of an episode over which the residual sway is measured, s.
SWAY_WINDOW_S = 2.0
#: The compared MPCs: name -> (pcd, OCP settings; None = ``from_env``'s default for pcd).
VARIANTS: dict[str, tuple[int, CraneOCPConfig | None]] = {
    "k0": (0, None),
    "k1": (1, None),
    "k0_k1_weights": (0, CraneOCPConfig()),
}
COLUMNS = ("mpc", "pcd", "wind", "episodes", "success_rate", "final_dist_mean_m",
           "final_dist_max_m", "residual_sway_rms_mps", "sway_rms_mps", "sway_peak_mps",
           "solve_ms_median", "solve_ms_p95", "solve_failures", "solve_unconverged_frac",
           "wall_s")


def evaluate_variant(name: str, pcd: int, config: CraneOCPConfig | None, wind: bool,
                     episodes: int, seed: int, solver: str = "sqp") -> dict[str, Any]:
    """Run one MPC for ``episodes`` episodes and summarise them (one CSV row)."""
    made: list[CraneMPCPolicy] = []

    def make(env: gym.Env) -> CraneMPCPolicy:
        made.append(CraneMPCPolicy.from_env(env, pcd=pcd, solver=solver, config=config))
        return made[-1]

    t0 = time.perf_counter()
    rows = run_episodes(ENV_ID, make, episodes, seed, env_kwargs={"wind": True if wind else None},
                        progress=False, trace_keys=("sway",))
    wall = time.perf_counter() - t0
    dt = made[0].dt
    window = round(SWAY_WINDOW_S / dt)
    sway = [np.asarray(r["trace"]["sway"]) for r in rows]
    times = np.asarray(made[0].times_s) * 1e3
    dist = np.array([r["dist"] for r in rows])
    solves = sum(r["solves"] for r in rows)
    return {
        "mpc": name, "pcd": pcd, "wind": "gusty 10 m/s" if wind else "off",
        "episodes": episodes,
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "final_dist_mean_m": float(dist.mean()), "final_dist_max_m": float(dist.max()),
        "residual_sway_rms_mps": float(np.mean([np.sqrt(np.mean(s[-window:] ** 2)) for s in sway])),
        "sway_rms_mps": float(np.mean([np.sqrt(np.mean(s**2)) for s in sway])),
        "sway_peak_mps": float(max(s.max() for s in sway)),
        "solve_ms_median": float(np.median(times)),
        "solve_ms_p95": float(np.percentile(times, 95)),
        "solve_failures": int(sum(r["solve_failures"] for r in rows)),
        "solve_unconverged_frac": float(sum(r["solve_unconverged"] for r in rows) / solves),
        "wall_s": wall,
    }


def compare(out_dir: str | Path, episodes: int = 5, seed: int = 0,
            wind: Sequence[bool] = (False, True), variants: Sequence[str] | None = None,
            solver: str = "sqp", command: str | None = None) -> list[dict[str, Any]]:
    """Run the k = 0 and k = 1 MPCs and write ``mpc_compare.csv`` and ``.md`` to ``out_dir``.

    Args:
        out_dir: output folder (created).
        episodes: episodes per setting (seeds ``seed .. seed + episodes - 1``).
        seed: first seed.
        wind: the wind settings to run (False: off, True: the env's gusty default).
        variants: names from :data:`VARIANTS` (default all).
        solver: solver preset of :mod:`simgap.mpc.solvers`.
        command: the command line to record (default: this process's).

    Returns:
        The rows written.

    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    variants = list(VARIANTS) if variants is None else list(variants)
    unknown = set(variants) - set(VARIANTS)
    if unknown:
        raise ValueError(f"unknown MPC variants {sorted(unknown)}; choose from {list(VARIANTS)}")
    rows = []
    for w in wind:
        for name in variants:
            pcd, config = VARIANTS[name]
            rows.append(evaluate_variant(name, pcd, config, bool(w), episodes, seed, solver))
    out = Path(out_dir)
    write_csv(out / "mpc_compare.csv", rows, COLUMNS)
    command = command or "python -m simgap.mpc.crane_compare " + " ".join(sys.argv[1:])
    write_text(out / "mpc_compare.md", _markdown(rows, command, solver, seed))
    return rows


def _markdown(rows: list[dict[str, Any]], command: str, solver: str, seed: int) -> str:
    head = ("| MPC | wind | success | final tip error mean / max (m) | residual sway RMS "
            "(m/s) | sway RMS / peak (m/s) | solve median / p95 (ms) | failures | "
            "unconverged |\n|---|---|---|---|---|---|---|---|---|\n")
    body = "".join(
        f"| {r['mpc']} | {r['wind']} | {r['success_rate']:.0%} | {r['final_dist_mean_m']:.4f} / "
        f"{r['final_dist_max_m']:.4f} | {r['residual_sway_rms_mps']:.2e} | "
        f"{r['sway_rms_mps']:.3f} / {r['sway_peak_mps']:.3f} | {r['solve_ms_median']:.1f} / "
        f"{r['solve_ms_p95']:.1f} | {r['solve_failures']} | {r['solve_unconverged_frac']:.0%} |\n"
        for r in rows)
    return (
        "# Crane MPC: rigid (k = 0) vs elastic (k = 1) model on CraneAssembly-v0\n\n"
        f"Command: `{command}`\n\n"
        f"Solver `{solver}` (Gauss-Newton SQP, at most 3 iterations per solve, compiled C), "
        f"episodes seeded from {seed}, nominal pcd=1 plant. `k0`: rigid MPC with the "
        "tip sensor's low-passed deflection as output offset (`RIGID_CONFIG`, input-rate "
        "weight 100); `k1`: the k = 1 model with the elastic joints estimated from the tip "
        "sensor, a sway cost on their tip speed and a disturbance observer; "
        "`k0_k1_weights`: the rigid MPC with k1's weights (input-rate weight 1).\n\n"
        "Final tip error: `info['dist']` at the last step (the wall stops the element "
        "about 0.02 m short of the target). Residual sway: RMS of `info['sway']` (tip "
        f"deflection speed) over the last {SWAY_WINDOW_S:g} s, mean over episodes. Solve "
        "times are wall time of the solver call on the machine that ran the command "
        "(shared CPU: p95 is noisy).\n\n" + head + body)


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: ``--out``, ``--episodes``, ``--seed``, ``--solver``."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="results/crane")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver", default="sqp")
    args = parser.parse_args(argv)
    rows = compare(args.out, args.episodes, args.seed, solver=args.solver)
    for r in rows:
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
