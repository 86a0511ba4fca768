"""The ``simgap`` command line. Each subcommand lives beside the code it runs.

Subcommand modules expose ``register(subparsers)`` which adds a parser whose
``func(args) -> int`` runs it; they are imported lazily so ``simgap envs`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: (module, doc) of every subcommand provider, in ``--help`` order.
COMMAND_MODULES = (
    "simgap.envs.cli",
    "simgap.mpc.cli",
    "simgap.baselines.cli",
    "simgap.baselines.bench.cli",
    "simgap.models.cli",
    "simgap.envs.bench",
    "simgap.demo",
    "simgap.sim2real.cli",
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(prog="simgap", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for mod in COMMAND_MODULES:
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name == mod:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``simgap`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as err:
        print(f"simgap {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
