"""``simgap mpc``: run the NMPC baseline on an env with the common evaluation loop."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from simgap.mpc.solvers import SOLVERS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``mpc`` to the ``simgap`` parser."""
    p = subparsers.add_parser("mpc", help="run the NMPC baseline", description=cmd_mpc.__doc__)
    p.add_argument("--env", default="simgap/Arm6Reach-v0", help="env id")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--solver", default=None, choices=SOLVERS,
                   help="default: sqp_hpipm on OmniDualArmCarry, sqp elsewhere")
    p.add_argument("--horizon", type=int, default=None,
                   help="shooting intervals N (default 15 on OmniDualArmCarry, 20 elsewhere)")
    p.add_argument("--interval", type=float, default=None,
                   help="OCP interval, s (default: 2 env steps)")
    p.add_argument("--model", default="rnea", choices=("rnea", "lagrange"))
    p.add_argument("--integrator", default="rk4", choices=("rk4", "collocation"))
    p.add_argument("--pcd", type=int, default=1,
                   help="CraneAssembly only: PCDs of the MPC's model (0 rigid, 1 the seed's)")
    p.add_argument("--wind", action="store_true", help="the env's default wind (wind=True)")
    p.add_argument("--contact", action="store_true", help="the env's default pushes")
    p.add_argument("--effects", nargs="+", default=(),
                   help="plant effects (names or SPEC strings), e.g. wheel_slip")
    p.add_argument("--out", default=None, help="folder for the per-episode CSV")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_mpc)


def cmd_mpc(args: argparse.Namespace) -> int:
    """Run the MPC for ``--episodes`` episodes; print success rate, final error, solve times."""
    import gymnasium as gym

    import simgap  # noqa: F401  (registers the envs)
    from simgap.baselines.evaluate import ERROR_KEYS, run_episodes
    from simgap.mpc.factory import MPCSettings, make_mpc, resolved

    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    settings = MPCSettings(solver=args.solver, horizon=args.horizon, interval=args.interval,
                           model=args.model, integrator=args.integrator, pcd=args.pcd)
    probe = gym.make(args.env)
    settings = resolved(probe, settings)
    probe.close()
    args.solver, args.horizon = settings.solver, settings.horizon
    made: list[Any] = []

    def make(env: Any) -> Any:
        made.append(make_mpc(env, settings))
        return made[-1]

    env_kwargs: dict[str, Any] = {"wind": True} if args.wind else {}
    if args.contact:
        env_kwargs["contact"] = True
    if args.effects:
        env_kwargs["effects"] = tuple(args.effects)
    rows = run_episodes(args.env, make, args.episodes, args.seed, env_kwargs=env_kwargs,
                        progress=not args.no_progress)
    times = np.asarray(made[0].times_s) * 1e3
    err_key = next((k for k in ERROR_KEYS if k in rows[0]), None)
    success = np.mean([r["success"] for r in rows])
    ocp = made[0].ocp.config
    print(f"{args.env}  solver={args.solver}  N={ocp.horizon}  interval={ocp.interval} s  "
          f"episodes={args.episodes}  seed={args.seed}  wind={args.wind}  "
          f"contact={args.contact}  effects={list(args.effects)}")
    print(f"success rate: {success:.1%}")
    if err_key:
        errs = np.array([r[err_key] for r in rows])
        print(f"final {err_key}: mean {errs.mean():.4f} m, max {errs.max():.4f} m")
    print(f"solve time: median {np.median(times):.2f} ms, p95 {np.percentile(times, 95):.2f} ms "
          f"over {times.size} solves; failures {made[0].failures_total}")
    if args.out:
        from simgap.files import write_csv, write_json

        out = Path(args.out)
        plant = "".join(f"_{t}" for t in ["pushes"] * args.contact + ["wind"] * args.wind
                        + [e.split(":")[0] for e in args.effects])  # "" for the nominal
        stem = (f"mpc_{args.env.split('/')[-1]}{plant}_{args.solver}_N{args.horizon}"
                f"_s{args.seed}")
        keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in rows[0], k))
        write_csv(out / f"{stem}.csv", rows, keys)
        meta = {"command": "simgap " + " ".join(sys.argv[1:]), "env": args.env,
                "solver": args.solver, "config": ocp.__dict__, "seed": args.seed,
                "env_kwargs": {k: list(v) if isinstance(v, tuple) else v
                               for k, v in env_kwargs.items()},
                "episodes": args.episodes, "success_rate": float(success),
                "solve_ms_median": float(np.median(times)),
                "solve_ms_p95": float(np.percentile(times, 95))}
        write_json(out / f"{stem}.json", meta)
        print(f"wrote {out / (stem + '.csv')}")
    return 0
