"""The sim-to-real commands: ``record``, ``diagnose`` and ``sim2real {check,independent,...}``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

#: Robots with real recordings (``sim2real/real/``).
REAL_ROBOTS = ("panda", "kr300", "tx40")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``record``, ``diagnose`` and the ``sim2real`` group of benchmarks."""
    p = subparsers.add_parser("record", help="record a plant run (nominal robot + effects)")
    p.add_argument("--robot", required=True,
                   help="a load_robot name (arm6, crane, omni_dual_arm)")
    p.add_argument("--params", default=None,
                   help="JSON object of load_robot parameters of the nominal model (default: "
                        "the robot's defaults; the crane's rigid model {\"pcd\": 0})")
    p.add_argument("--effect", action="append", default=[],
                   help="effect SPEC name[:location][:k=v,...]; repeat for several; 'none': none")
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--seconds", type=float, default=20.0, help="duration, s")
    p.add_argument("--rate", type=float, default=None,
                   help="sample rate, Hz (default: the nominal model's physics rate)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise-q", type=float, default=0.0, help="encoder noise std, rad or m")
    p.add_argument("--noise-qd", type=float, default=0.0, help="velocity noise std, rad/s or m/s")
    p.add_argument("--noise-base", type=float, default=0.0,
                   help="base-pose noise std of a mobile robot (omni_dual_arm), m and rad")
    p.set_defaults(func=_record)

    d = subparsers.add_parser("diagnose", help="diagnose the sim-to-real gap of a recorded run")
    d.add_argument("file", help="a CONTRACTS section 4 .npz")
    d.add_argument("--json", default=None, help="write the result JSON here")
    d.add_argument("--report", default=None, help="write a Markdown/HTML report with plots here")
    d.set_defaults(func=_diagnose)

    s = subparsers.add_parser("sim2real", help="the diagnosis' benchmarks")
    group = s.add_subparsers(dest="benchmark", required=True)

    c = group.add_parser("check", help="blinded benchmark on runs of simgap's own recorder")
    from simgap.sim2real.check import add_arguments as check_arguments

    check_arguments(c)

    i = group.add_parser("independent",
                         help="the main benchmark: runs made without simgap's effects or recorder")
    from simgap.sim2real.independent.benchmark import add_arguments as independent_arguments

    independent_arguments(i)

    r = group.add_parser("real", help="diagnose the real-robot recordings (Panda, KR300, TX40)")
    r.add_argument("robot", choices=REAL_ROBOTS + ("all",))
    r.add_argument("--data", type=Path, default=None,
                   help="the robot's source folder (default: ../shared/realdata/<folder>)")
    r.add_argument("--out", type=Path, default=None,
                   help="results folder (default: results/sim2real/real/<robot>)")
    r.set_defaults(func=_real)

    from simgap.sim2real import bench, downstream

    w = group.add_parser("downstream",
                         help="MPC on a plant with the nominal vs the identified model")
    downstream.add_arguments(w)
    w.set_defaults(func=downstream.run)
    b = group.add_parser("bench", help="speed of the diagnosis' replays and motor-side fits")
    bench.add_arguments(b)


def _real(args: argparse.Namespace) -> int:
    from simgap.sim2real.real.panda_run import DEFAULT_OUT, run_panda
    from simgap.sim2real.real.run import run_robot

    robots = REAL_ROBOTS if args.robot == "all" else (args.robot,)
    if len(robots) > 1 and (args.data or args.out):
        print("error: --data and --out name one robot's folders; give a robot, not 'all'")
        return 2
    for name in robots:
        try:
            if name == "panda":
                kw = {"data": args.data} if args.data else {}
                runs = {"run": run_panda(args.out or DEFAULT_OUT, **kw)}
            else:
                runs = run_robot(name, args.data, args.out)["runs"]
        except (ValueError, FileNotFoundError) as err:
            print(f"error: {name}: {err}")
            return 2
        for run, d in runs.items():
            print(f"{name} {run}: {d['effect']}:{d['location']} gap {d['gap_before']:.3g} -> "
                  f"{d['gap_after']:.3g} (shrink {d['shrink']:.1%})")
    return 0


def _record(args: argparse.Namespace) -> int:
    from simgap.models import load_robot
    from simgap.sim2real.dataset import save
    from simgap.sim2real.recorder import record

    if args.params is None:
        params = {"pcd": 0} if args.robot == "crane" else {}
    else:
        try:
            params = json.loads(args.params)
        except json.JSONDecodeError as err:
            raise ValueError(f"--params is not valid JSON ({err})") from None
        if not isinstance(params, dict):
            raise ValueError("--params must be a JSON object of load_robot parameters")
    robot = load_robot(args.robot, **params)
    effects = tuple(e for e in args.effect if e != "none")
    ds = record(robot, effects, seconds=args.seconds, rate=args.rate, seed=args.seed,
                noise_q=args.noise_q, noise_qd=args.noise_qd, noise_base=args.noise_base)
    path = save(ds, args.out)
    print(f"wrote {path} ({ds.n_samples} samples at {1 / ds.dt:g} Hz, "
          f"effects {ds.meta['effects']}, nominal {ds.meta['robot_params']})")
    return 0


def _diagnose(args: argparse.Namespace) -> int:
    from simgap.sim2real.dataset import load, write_text_atomic
    from simgap.sim2real.diagnose import diagnose

    ds = load(args.file)
    out = diagnose(ds)
    text = json.dumps(out, indent=2, sort_keys=False)
    if args.json:
        write_text_atomic(args.json, text + "\n")
    if args.report:
        from simgap.sim2real.report import write_report

        write_report(ds, out, Path(args.report))
    print(f"{out['effect']} at {out['location']} {out['parameters']}: held-out gap "
          f"{out['gap_before']:.3g} -> {out['gap_after']:.3g} (shrink {out['shrink']:.0%})")
    return 0
