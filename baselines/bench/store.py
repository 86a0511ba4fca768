"""The leaderboard's results on disk: one JSON file per cell, written atomically.

``OUT/cells/<env>/<method>/seed<k>/<plant>-<key>.json`` holds the cell's record:
``status`` (``ok``, ``error``: crashed, retried on the next run; ``unsupported``: the method
cannot run there, not retried), its per-episode rows and the job's settings. A finished
cell is never recomputed; files of other settings (another budget) stay and are ignored.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from simgap.baselines.bench.spec import Job
from simgap.baselines.runs import atomic_write_text

#: Statuses that count as done (not retried by a resumed run).
FINAL = ("ok", "unsupported")


def safe_name(plant: str) -> str:
    """``plant`` as a file-name part."""
    return re.sub(r"[^0-9A-Za-z.=_-]+", "_", plant)


class Store:
    """The cell records under ``root``."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def path(self, job: Job, plant: str) -> Path:
        """The record file of cell (``job``, ``plant``)."""
        return self.root / "cells" / job.slug / f"{safe_name(plant)}-{job.key(plant)}.json"

    def read(self, job: Job, plant: str) -> dict[str, Any] | None:
        """The cell's record, or ``None`` (a missing or unreadable file)."""
        p = self.path(job, plant)
        try:
            return json.loads(p.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def done(self, job: Job, plant: str) -> bool:
        """Whether the cell has a final record."""
        rec = self.read(job, plant)
        return rec is not None and rec.get("status") in FINAL

    def write(self, job: Job, plant: str, record: dict[str, Any]) -> None:
        """Write the cell's record (temp file, then rename)."""
        atomic_write_text(self.path(job, plant), json.dumps(record, indent=1, default=float) + "\n")
