"""``simgap bench``: run (or resume) the leaderboard and write its tables and plots."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from simgap.baselines.bench.spec import METHODS, BenchSpec, smoke_spec


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``simgap`` parser."""
    p = subparsers.add_parser("bench", help="the leaderboard: methods x envs x seeds x plants",
                              description=cmd_bench.__doc__)
    p.add_argument("--smoke", action="store_true",
                   help="every env at toy sizes (under 3 minutes on 2 cores)")
    p.add_argument("--spec", type=Path, default=None,
                   help="a JSON file of BenchSpec fields (others take their defaults)")
    p.add_argument("--envs", nargs="+", default=None, help="env ids (default: all four)")
    p.add_argument("--methods", nargs="+", default=None, choices=METHODS)
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="RL training seeds")
    p.add_argument("--plants", nargs="+", default=None,
                   help="plant names: nominal, an effect, wind=<m/s>, push=<scale>")
    p.add_argument("--episodes", type=int, default=None, help="evaluation episodes per cell")
    p.add_argument("--steps", type=json.loads, default=None,
                   help='RL budgets as JSON, e.g. \'{"ppo": 200000}\' (merged over the spec)')
    p.add_argument("--out", type=Path, default=Path("results"),
                   help="leaderboard.csv/.md and leaderboard/ (cells, plots) go here")
    p.add_argument("--work", type=Path, default=Path("runs/bench"),
                   help="the RL runs (checkpoints, models)")
    p.add_argument("--backend", default="serial", choices=("serial", "process", "ray"),
                   help="where the jobs run (simgap.backends)")
    p.add_argument("--workers", type=int, default=2, help="processes of --backend process")
    p.add_argument("--address", default=None,
                   help="Ray cluster address for --backend ray (default: a local cluster)")
    p.add_argument("--video", type=Path, default=None,
                   help="also write one rendered episode per method and env here")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write the tables and plots from the cells on disk "
                        "(a cell not yet run is left out)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_bench)


def spec_from_args(args: argparse.Namespace) -> BenchSpec:
    """The run's :class:`BenchSpec`: smoke or full defaults, a spec file, then the flags."""
    spec = smoke_spec() if args.smoke else BenchSpec()
    fields = spec.to_json()
    if args.spec is not None:
        if not args.spec.is_file():
            raise ValueError(f"--spec {args.spec} does not exist")
        try:
            fields.update(json.loads(args.spec.read_text()))
        except json.JSONDecodeError as err:
            raise ValueError(f"--spec {args.spec} is not JSON: {err}") from None
    for name in ("envs", "methods", "seeds", "plants", "episodes"):
        if getattr(args, name) is not None:
            fields[name] = getattr(args, name)
    if args.envs is not None:  # overrides of envs left out no longer apply
        fields["per_env"] = {e: o for e, o in fields.get("per_env", {}).items() if e in args.envs}
    if args.steps is not None:
        if not isinstance(args.steps, dict):
            raise ValueError(f"--steps must be a JSON object, got {args.steps!r}")
        fields["steps"] = {**fields["steps"], **args.steps}
    return BenchSpec.from_json(fields)


def cmd_bench(args: argparse.Namespace) -> int:
    """Run every cell not yet done, then write leaderboard.csv, leaderboard.md and plots."""
    import simgap  # noqa: F401  (registers the envs)
    from simgap.baselines.bench.report import write_report
    from simgap.baselines.bench.runner import run_bench
    from simgap.files import write_json

    spec = spec_from_args(args)
    command = "simgap " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else \
        "simgap bench" + (" --smoke" if args.smoke else "")
    note = ""
    if args.report_only:  # the board's command is the run that fills it; say what is shown
        command = command.replace(" --report-only", "")
        note = ("Tables of the cells on disk (`--report-only`): a cell not yet run is left "
                "out, and the command runs it.")
    write_json(args.out / "leaderboard" / "spec.json", {"command": command, **spec.to_json()})
    if not args.report_only:
        counts = run_bench(spec, args.out, args.work, args.backend, args.address,
                           progress=not args.no_progress, workers=args.workers)
        print("cells: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    paths = write_report(spec, args.out, command, note)
    for p in paths.values():
        print(f"wrote {p}")
    if args.video is not None:
        from simgap.baselines.bench.video import write_videos

        for p in write_videos(spec, args.work, args.video):
            print(f"wrote {p}")
    return 0
