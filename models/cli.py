"""``simgap reproduce`` (a seed paper's numerical experiment) and ``simgap models`` (MJCF files)."""

from __future__ import annotations

import argparse
from importlib.resources import files
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``reproduce`` and ``models`` subcommands."""
    rep = sub.add_parser("reproduce", help="replay a seed paper's numerical experiment")
    rep.add_argument("seed", choices=["seed001", "crane-pcd"],
                     help="seed001: the arm paper's experiment; crane-pcd: seed 000's "
                          "add-a-PCD-until-accurate identification against the flexible boom")
    rep.add_argument("--out", type=Path, default=None,
                     help="output folder (default results/seed001 or results/crane)")
    rep.add_argument("--t-end", type=float, default=10.0, help="seed001: simulated time, s")
    rep.set_defaults(func=_reproduce)
    mod = sub.add_parser("models", help="print or regenerate the packaged MJCF of a robot")
    mod.add_argument("robot", help="a load_robot name")
    mod.add_argument("--write", action="store_true", help="rewrite the packaged <robot>.xml")
    mod.set_defaults(func=_models)


def _reproduce(args: argparse.Namespace) -> int:
    if args.seed == "crane-pcd":
        from simgap.models.crane.identify import pcd_convergence

        out = args.out or Path("results/crane")
        for row in pcd_convergence(out):
            print(f"k={row['k']}: validation tip RMS {row['val_tip_rms_m']:.3g} m")
        print(f"wrote {out}/pcd_convergence.csv, pcd_convergence.png")
        return 0
    from simgap.models.arm6.reproduce import reproduce

    out = args.out or Path("results/seed001")
    summary = reproduce(out, t_end=args.t_end)
    for reading, row in summary.items():
        print(f"{reading}: " + ", ".join(f"{k}={v:.3g}" for k, v in row.items()))
    print(f"wrote {out}/summary.json, summary.md, fig6.png, trajectory_*.csv")
    return 0


def _models(args: argparse.Namespace) -> int:
    from simgap.files import write_text
    from simgap.models import load_robot

    robot = load_robot(args.robot)
    text = robot.mjcf()
    if not args.write:
        print(text)
        return 0
    target = Path(str(files(f"simgap.models.{robot.name}").joinpath(f"{robot.name}.xml")))
    write_text(target, text)
    print(f"wrote {target}")
    return 0
