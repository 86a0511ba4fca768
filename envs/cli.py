"""``simgap envs``: list the registered environments with a one-line summary each."""

from __future__ import annotations

import argparse
import importlib

from simgap.envs.registration import ENV_SPECS


def summary(entry_point: str) -> str:
    """First line of the docstring of the env class behind ``entry_point`` (``module:Class``)."""
    module, _, name = entry_point.partition(":")
    cls = getattr(importlib.import_module(module), name)
    doc = (cls.__doc__ or "").strip()
    return doc.splitlines()[0] if doc else ""


def run(args: argparse.Namespace) -> int:
    """Print ``id  (max_episode_steps steps)  summary`` per env."""
    width = max(len(spec.id) for spec in ENV_SPECS)
    for spec in ENV_SPECS:
        print(f"{spec.id:<{width}}  {spec.max_episode_steps:>4} steps  {summary(spec.entry_point)}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``envs`` subcommand."""
    parser = subparsers.add_parser("envs", help="list the environments",
                                   description=__doc__.splitlines()[0])
    parser.set_defaults(func=run)
