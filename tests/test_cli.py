"""The simgap command line: every subcommand is reachable, the demo writes its results."""

import csv

import pytest

from simgap.cli import build_parser, main


def test_every_documented_subcommand_is_registered():
    """envs, demo, mpc, train, evaluate, perf, reproduce, record, diagnose, sim2real exist."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    expected = {"envs", "demo", "mpc", "train", "evaluate", "perf", "reproduce", "models",
                "record", "diagnose", "sim2real"}
    assert expected <= set(sub.choices)


def test_envs_lists_every_registered_id(capsys):
    """simgap envs prints each simgap id with its summary line."""
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    for env_id in ("simgap/Arm6Reach-v0", "simgap/Arm6Track-v0", "simgap/CraneAssembly-v0"):
        assert env_id in out


def test_bad_input_exits_2_with_one_message(capsys):
    """A ValueError inside a command becomes exit status 2 and one 'error:' line."""
    assert main(["demo", "--episodes", "0", "--out", "unused"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "episodes" in err[0]


def test_demo_writes_csv_png_and_meta(tmp_path):
    """simgap demo (1 episode each) writes episodes.csv with both policies, demo.png and meta.json."""
    pytest.importorskip("casadi")
    assert main(["demo", "--episodes", "1", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "episodes.csv")))
    assert sorted(r["policy"] for r in rows) == ["mpc", "random"]
    mpc = next(r for r in rows if r["policy"] == "mpc")
    assert float(mpc["dist"]) < float(next(r for r in rows if r["policy"] == "random")["dist"])
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    assert (tmp_path / "meta.json").exists()
