"""The results writers go through ``simgap.files``: atomic, and what they write reads back."""

from __future__ import annotations

import csv
import json

from simgap import files
from simgap.mpc import crane_compare


def test_atomic_writes_leave_no_temporary_files_and_replace_the_target(tmp_path):
    target = tmp_path / "sub" / "rows.csv"
    files.write_csv(target, [{"a": 1, "b": 2.5}, {"a": 3, "c": "x"}])
    files.write_csv(target, [{"a": 4}])  # replaces, never appends
    assert list(csv.DictReader(target.open())) == [{"a": "4"}]
    files.write_json(tmp_path / "sub" / "r.json", {"x": 1})
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["r.json", "rows.csv"]


def test_crane_compare_writes_its_rows_and_table(tmp_path, monkeypatch):
    def fake(name, pcd, config, wind, episodes, seed, solver="sqp"):
        return {c: 0 for c in crane_compare.COLUMNS} | {
            "mpc": name, "pcd": pcd, "wind": wind, "episodes": episodes, "success_rate": 1.0}

    monkeypatch.setattr(crane_compare, "evaluate_variant", fake)
    rows = crane_compare.compare(tmp_path, episodes=1, wind=(False,), variants=["k0", "k1"],
                                 command="test")
    back = list(csv.DictReader((tmp_path / "mpc_compare.csv").open()))
    assert [r["mpc"] for r in back] == ["k0", "k1"] == [r["mpc"] for r in rows]
    assert list(back[0]) == list(crane_compare.COLUMNS)
    assert "Command: `test`" in (tmp_path / "mpc_compare.md").read_text()


def test_rollers_benchmark_writes_its_json(tmp_path):
    from simgap.models.omni_dual_arm import bench_rollers

    out = tmp_path / "rollers.json"
    ratio = bench_rollers.main(["--out", str(out), "--steps", "20"])
    assert json.loads(out.read_text())["cost_ratio"] == ratio > 0
