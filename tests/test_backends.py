"""simgap.backends: the same results in this process, local processes and on Ray."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from simgap.backends import imap_unordered
from simgap.sim2real.tables import run_cases


def _importable_here(monkeypatch) -> None:
    """Ray's local workers inherit PYTHONPATH: let them import this test module."""
    here = str(Path(__file__).parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [here,
                                                                   os.environ.get("PYTHONPATH")])))


def _square(x: int) -> int:
    if x == 3:
        raise RuntimeError("three")
    return x * x


def _row(k: int) -> dict:
    if k == 2:
        raise RuntimeError("case two")
    return {"case": k, "value": 10 * k}


@pytest.mark.parametrize("backend, workers", [("serial", 1), ("process", 2), ("ray", 1)])
def test_every_backend_gives_the_results_and_reports_failures(backend, workers, monkeypatch):
    if backend == "ray":
        pytest.importorskip("ray")
        _importable_here(monkeypatch)
    got = {item: (res, err) for item, res, err in
           imap_unordered(_square, range(5), backend, workers)}
    assert {k: v[0] for k, v in got.items() if v[1] is None} == {0: 0, 1: 1, 2: 4, 4: 16}
    assert got[3] == (None, "RuntimeError: three")


def test_bad_backend_and_workers_raise():
    with pytest.raises(ValueError, match="backend must be one of"):
        list(imap_unordered(_square, [1], "slurm"))
    with pytest.raises(ValueError, match="workers"):
        list(imap_unordered(_square, [1], "process", 0))


def test_case_benchmarks_run_on_ray_and_retry_a_failed_case(capsys, monkeypatch):
    """``simgap sim2real check|independent`` go through run_cases: a crashed case is left out."""
    pytest.importorskip("ray")
    _importable_here(monkeypatch)
    written: list[list[int]] = []

    def write(rows):
        written.append([r["case"] for r in rows])
        return f"{len(rows)} rows"

    rows: list[dict] = []
    assert run_cases(rows, 4, _row, write, backend="ray") == "3 rows"
    assert [r["case"] for r in rows] == [0, 1, 3]
    assert "case 2 failed" in capsys.readouterr().err
    assert run_cases(rows, 4, lambda k: {"case": k, "value": 20}, write) == "4 rows"
    assert [r["case"] for r in rows] == [0, 1, 2, 3]
