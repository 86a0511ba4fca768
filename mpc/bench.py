"""Solve-time benchmark: the same OCPs solved by the baseline and by the fast configuration.

States come from closed-loop runs of the fast MPC on ``simgap/Arm6Reach-v0`` (every
``stride``-th solve of ``episodes`` episodes, so transients and holding phases both
appear). At each recorded state both solvers get the same problem (same ``x0``, target
and primal warm start, the shifted previous closed-loop plan); the fast solver also gets
the shifted multipliers, as it would in closed loop. The baseline's NLP is the same
problem built as originally formulated, one SX function per interval with casadi's
default derivative strategy (``full_jacobian=False, nested_step=False``). Reported:
median and p95 wall time of the solver call (ms), iterations, failures and the ratio
baseline / fast.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import casadi as ca
import gymnasium as gym
import numpy as np

from simgap.files import write_csv, write_json
from simgap.mpc.ocp import OCPConfig, ReachOCP
from simgap.mpc.policy import MPCPolicy
from simgap.mpc.solvers import OCPSolver


def collect_states(env_id: str, policy: MPCPolicy, episodes: int, seed: int,
                   stride: int) -> list[dict[str, np.ndarray | None]]:
    """Run ``policy`` in closed loop; every ``stride``-th solve, record its inputs."""
    records: list[dict[str, np.ndarray | None]] = []
    env = gym.make(env_id)
    solves = 0
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            policy.reset(seed=seed + k)
            done = False
            while not done:
                if policy._k % policy.hold == 0:
                    if solves % stride == 0:
                        w0, lam_x0, lam_g0 = policy.warm_start()
                        records.append({
                            "x0": np.concatenate((obs[policy.obs_slices["q"]],
                                                  obs[policy.obs_slices["qd"]])),
                            "ref": policy._refs(obs),
                            "w0": w0, "lam_x0": lam_x0, "lam_g0": lam_g0,
                        })
                    solves += 1
                obs, _, terminated, truncated, _ = env.step(policy.act(obs))
                done = terminated or truncated
    finally:
        env.close()
    return records


def _summary(name: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    t = np.array([r["time_ms"] for r in rows])
    return {
        "solver": name, "n": len(rows),
        "median_ms": float(np.median(t)), "p95_ms": float(np.percentile(t, 95)),
        "mean_iters": float(np.mean([r["iterations"] for r in rows])),
        "failures": int(sum(r["failed"] for r in rows)),
        "unconverged": int(sum(not r["success"] for r in rows)),
    }


def run_benchmark(
    env_id: str = "simgap/Arm6Reach-v0",
    episodes: int = 2,
    seed: int = 0,
    stride: int = 5,
    horizon: int = 20,
    fast: str = "sqp",
    baseline: str = "ipopt",
    out: str | Path | None = "results/perf",
    command: str | None = None,
) -> dict[str, Any]:
    """Benchmark ``baseline`` against ``fast`` on closed-loop states; write CSV + JSON to ``out``.

    Args:
        env_id: the env that produces the states.
        episodes: closed-loop episodes (seeds ``seed, seed+1, ...``).
        seed: first episode seed.
        stride: record every ``stride``-th solve.
        horizon: OCP horizon ``N``.
        fast: the fast preset (``"sqp"``).
        baseline: the baseline preset (``"ipopt"``: exact Hessian, no compiled code).
        out: output folder (``mpc_solve.csv``, ``mpc_solve_samples.csv``,
            ``mpc_solve.json``); ``None`` writes nothing.
        command: the command line recorded in the JSON.

    Returns:
        The JSON summary (per-solver median/p95 ms, iterations, failures, ratios).

    """
    if episodes < 1 or stride < 1:
        raise ValueError("episodes and stride must be >= 1")
    env = gym.make(env_id)
    config = OCPConfig(horizon=horizon, interval=2 * env.unwrapped.dt)
    policy = MPCPolicy.from_env(env, fast, config)
    env.close()
    records = collect_states(env_id, policy, episodes, seed, stride)
    # The baseline gets the same NLP expanded in SX with casadi's default derivative
    # strategy, as a user with default options would build it.
    base_ocp = ReachOCP(policy.robot, replace(config, full_jacobian=False, nested_step=False))
    solvers = {fast: policy.solver, baseline: OCPSolver(base_ocp, baseline)}
    samples: list[dict[str, Any]] = []
    for i, rec in enumerate(records):
        for name, solver in solvers.items():
            duals = name == fast
            res = solver.solve(rec["x0"], rec["ref"], rec["w0"],
                               rec["lam_x0"] if duals else None, rec["lam_g0"] if duals else None)
            samples.append({"state": i, "solver": name, "time_ms": res.time_s * 1e3,
                            "iterations": res.iterations, "success": res.success,
                            "failed": res.failed, "status": res.status, "cost": res.cost})
    summary = [_summary(n, [r for r in samples if r["solver"] == n]) for n in solvers]
    by = {s["solver"]: s for s in summary}
    result = {
        "command": command or " ".join(sys.argv),
        "env": env_id, "episodes": episodes, "seed": seed, "stride": stride,
        "horizon": horizon, "interval_s": config.interval, "model": config.model,
        "states": len(records), "solvers": summary,
        "ratio_median": by[baseline]["median_ms"] / by[fast]["median_ms"],
        "ratio_p95": by[baseline]["p95_ms"] / by[fast]["p95_ms"],
        "versions": {"python": platform.python_version(), "casadi": ca.__version__,
                     "numpy": np.__version__},
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "loadavg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None},
    }
    if out is not None:
        out = Path(out)
        write_csv(out / "mpc_solve.csv",
                  [{**s, "ratio_median_vs_fast": s["median_ms"] / by[fast]["median_ms"]}
                   for s in summary])
        write_csv(out / "mpc_solve_samples.csv", samples)
        write_json(out / "mpc_solve.json", result)
    return result


def print_result(result: dict[str, Any]) -> None:
    """Print the benchmark summary as a small table."""
    print(f"{result['env']}: {result['states']} closed-loop states, N={result['horizon']}, "
          f"interval {result['interval_s']} s, model {result['model']}")
    print(f"{'solver':>8} {'median ms':>10} {'p95 ms':>9} {'iters':>6} {'fail':>5} {'unconv':>7}")
    for s in result["solvers"]:
        print(f"{s['solver']:>8} {s['median_ms']:10.2f} {s['p95_ms']:9.2f} {s['mean_iters']:6.2f} "
              f"{s['failures']:5d} {s['unconverged']:7d}")
    print(f"ratio baseline/fast: median {result['ratio_median']:.1f}x, "
          f"p95 {result['ratio_p95']:.1f}x")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the MPC solve-time benchmark (for ``simgap perf``)."""
    parser.add_argument("--env", default="simgap/Arm6Reach-v0")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stride", type=int, default=5, help="record every k-th solve")
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--fast", default="sqp")
    parser.add_argument("--baseline", default="ipopt")
    parser.add_argument("--out", default="results/perf")


def main(args: argparse.Namespace) -> int:
    """Run the benchmark from parsed ``args`` and print it."""
    result = run_benchmark(args.env, args.episodes, args.seed, args.stride, args.horizon,
                           args.fast, args.baseline, args.out)
    print_result(result)
    return 0
