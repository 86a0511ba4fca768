"""The benchmarks' result tables: one CSV writer and reader, atomic and resumable."""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from simgap.backends import BACKENDS, imap_unordered
from simgap.files import write_csv


def typed(value: str) -> Any:
    """A CSV cell back as None, bool, int, float or str."""
    if value == "":
        return None
    if value in ("True", "False"):
        return value == "True"
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` as CSV atomically (columns: every key seen, in first-seen order)."""
    write_csv(path, rows)


def read_rows(path: Path, **match: Any) -> list[dict[str, Any]]:
    """Rows of an earlier CSV whose columns equal ``match`` (none if the file is absent)."""
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        rows = [{k: typed(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    return [r for r in rows if all(r.get(k) == v for k, v in match.items())]


def frac(rows: Iterable[dict[str, Any]], key: str, digits: int = 1) -> str:
    """``"93.5 % of 40"``: the share of rows whose ``key`` is true, among those that have it."""
    vals = [bool(r[key]) for r in rows if r.get(key) is not None]
    return f"{100 * np.mean(vals):.{digits}f} % of {len(vals)}" if vals else "n/a"


def share(rows: Iterable[dict[str, Any]], key: str) -> float | None:
    """The share of rows whose ``key`` is true, among those that have it (None if none)."""
    vals = [bool(r[key]) for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def run_cases(rows: list[dict[str, Any]], cases: int, case_fn: Callable[[int], dict[str, Any]],
              write: Callable[[list[dict[str, Any]]], str], workers: int = 1,
              desc: str = "cases", backend: str | None = None,
              address: str | None = None) -> str:
    """Run the cases ``0 .. cases - 1`` that ``rows`` lacks, resumably, with a progress bar.

    ``case_fn(index)`` gives a case's row (a picklable callable off the ``serial``
    backend: the cases then run in ``workers`` processes, or as Ray tasks, in any order,
    with the same rows); after each, ``rows`` is sorted by ``case`` and ``write(rows)``
    saves them and returns the summary, which this returns (also when nothing was left to
    run). ``backend``: :data:`simgap.backends.BACKENDS` (default ``process`` when
    ``workers > 1``, else ``serial``). A case that raises is reported and left out, so the
    next run retries it; the others go on.
    """
    have = {r["case"] for r in rows}
    todo = [k for k in range(cases) if k not in have]
    backend = backend or ("process" if workers > 1 else "serial")
    summary = ""
    results = imap_unordered(case_fn, todo, backend, workers, address)
    for case, row, error in tqdm(results, total=len(todo), desc=desc, leave=False):
        if error is not None:
            tqdm.write(f"{desc}: case {case} failed ({error}); rerun to retry it",
                       file=sys.stderr)
            continue
        rows.append(row)
        rows.sort(key=lambda r: r["case"])
        summary = write(rows)
    if rows and not summary:
        summary = write(rows)
    return summary


def add_case_arguments(p: argparse.ArgumentParser, folder: str, cases: int, test_seed: int,
                       dev_seeds: str) -> None:
    """The options every case benchmark takes; ``--out`` defaults to ``folder/seed<SEED>``."""
    p.add_argument("--cases", type=int, default=cases)
    p.add_argument("--seed", type=int, default=test_seed,
                   help=f"benchmark seed (development: {dev_seeds}; the fresh test seed: "
                        f"{test_seed})")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default {folder}/seed<SEED>)")
    p.add_argument("--workers", type=int, default=1, help="cases run in parallel processes")
    p.add_argument("--backend", default=None, choices=BACKENDS,
                   help="where the cases run (default: process with --workers > 1, else serial)")
    p.add_argument("--address", default=None, help="Ray cluster address for --backend ray")


def case_folder(args: argparse.Namespace, folder: str) -> Path:
    """``args.out``, or ``folder/seed<SEED>``."""
    return Path(args.out) if args.out is not None else Path(folder) / f"seed{args.seed}"
