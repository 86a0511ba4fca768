"""``simgap sim2real bench``: the motor-side fit speed benchmark writes its rows and ratios."""

import csv

import pytest

from simgap.sim2real import bench


def test_bench_writes_both_ways_per_spring(tmp_path):
    """One repetition on short runs: a row per spring and way, and a ratio line per spring."""
    summary = bench.run_bench(tmp_path, reps=1, seconds=4.0)
    rows = list(csv.DictReader(open(tmp_path / "sim2real_fit.csv")))
    assert sorted((r["joint"], r["warm_start"]) for r in rows) == sorted(
        (j, w) for j, *_ in bench.SPRINGS for w in ("False", "True"))
    assert all(float(r["cpu_s"]) > 0 and float(r["gap"]) > 0 for r in rows)
    assert summary.count("ratio") == len(bench.SPRINGS)
    assert "simgap sim2real bench" in (tmp_path / "sim2real_fit.md").read_text()


def test_bench_rejects_no_repetitions(tmp_path):
    with pytest.raises(ValueError, match="reps must be >= 1"):
        bench.run_bench(tmp_path, reps=0)


def test_replay_bench_times_both_ways_and_they_agree(tmp_path):
    line = bench.run_replay_bench(tmp_path, reps=1, seconds=4.0)
    rows = list(csv.DictReader(open(tmp_path / "sim2real_replay.csv")))
    assert sorted(r["way"] for r in rows) == ["batched", "python"]
    assert all(float(r["cpu_s"]) > 0 for r in rows)
    diff = float(line.rsplit("difference ", 1)[1].split()[0])
    assert diff <= 1e-12
    assert "simgap sim2real bench" in (tmp_path / "sim2real_replay.md").read_text()
