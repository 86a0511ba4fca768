"""The installed package lists every subpackage (a wheel would miss an unlisted one)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {"simgap." + ".".join(p.parent.relative_to(ROOT).parts) if p.parent != ROOT
             else "simgap" for p in ROOT.rglob("__init__.py")
             if not {"tests", ".venv", "runs", "results", "build"} & set(p.relative_to(ROOT).parts)
             and not any(part.startswith(".") for part in p.relative_to(ROOT).parts)}
    assert found == listed, {"unlisted": sorted(found - listed), "stale": sorted(listed - found)}
