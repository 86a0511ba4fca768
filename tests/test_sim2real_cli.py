"""``simgap diagnose`` end to end and the ``where`` breakdown."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import simgap
from simgap.cli import main
from simgap.sim2real.dataset import save
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.recorder import record

#: Closed loop with encoder noise, as the independent test data.
NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}
SECONDS = 8.0


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


def test_where_puts_the_gap_on_the_planted_joint(arm6) -> None:
    """The per-joint breakdown gives the friction joint the largest share; the result is JSON."""
    ds = record(arm6, ("joint_friction:q4:coulomb=8,viscous=4",), seconds=SECONDS, seed=2,
                **NOISE)
    out = diagnose(ds, two_effects=False)
    json.dumps(out)  # plain Python types only (numpy bools once broke --json)
    where = out["where"]
    assert where["largest_share"] == "q4"
    q4 = where["joints"]["q4"]
    assert q4["share"] > 0.5 and set(q4) >= {"speed", "acceleration", "gravity_load",
                                                "frequency_band", "reversal"}


def test_cli_diagnose_writes_json_and_report(tmp_path: Path, arm6) -> None:
    """``simgap diagnose --json --report`` writes the section 6 keys and the report files."""
    ds = record(arm6, ("payload:ee:mass=3",), seconds=SECONDS, seed=1, **NOISE)
    path = save(ds, tmp_path / "run.npz")
    before = path.read_bytes()
    js, rep = tmp_path / "out.json", tmp_path / "rep"
    assert main(["diagnose", str(path), "--json", str(js), "--report", str(rep)]) == 0
    out = json.loads(js.read_text())
    assert {"robot", "nominal", "effect", "location", "parameters", "intervals", "gap_before",
            "gap_after", "shrink", "gap_metric", "ranking", "where"} <= set(out)
    assert out["effect"] == "payload" and (rep / "report.md").exists()
    lo, hi = out["intervals"]["mass"]
    assert lo <= out["parameters"]["mass"] <= hi and lo < 3.0 < hi
    assert (rep / "residual_per_joint.png").stat().st_size > 0
    assert path.read_bytes() == before  # input untouched


def test_cli_diagnose_rejects_short_runs_and_unknown_robots(tmp_path: Path, arm6) -> None:
    """Too short a run or an unknown robot exits 2 with one message."""
    ds = record(arm6, (), seconds=1.0, seed=0)
    save(ds, tmp_path / "short.npz")
    assert main(["diagnose", str(tmp_path / "short.npz")]) == 2
    z = dict(np.load(tmp_path / "short.npz"))
    z["robot"] = np.array("r2d2")
    np.savez(tmp_path / "r2d2.npz", **z)
    assert main(["diagnose", str(tmp_path / "r2d2.npz")]) == 2


def test_real_command_rejects_folders_for_all_robots(capsys, tmp_path) -> None:
    """``sim2real real all --out DIR`` is refused with one message (the folders name one robot)."""
    assert main(["sim2real", "real", "all", "--out", str(tmp_path)]) == 2
    assert "give a robot, not 'all'" in capsys.readouterr().out
    assert not any(tmp_path.iterdir())


def test_real_command_missing_data_is_one_clear_error(capsys, tmp_path) -> None:
    """A data folder that does not exist gives exit status 2 and names the robot."""
    code = main(["sim2real", "real", "tx40", "--data", str(tmp_path / "nope"),
                 "--out", str(tmp_path / "out")])
    assert code == 2
    assert "tx40" in capsys.readouterr().out
    assert not (tmp_path / "out").exists()


def test_crane_file_names_its_nominal_model(tmp_path: Path, capsys) -> None:
    """``simgap record --robot crane`` writes ``robot_params`` (the rigid model, pcd=0), which
    the diagnosis then compares against and names in its JSON; without it, one clear error."""
    out = tmp_path / "crane.npz"
    assert main(["record", "--robot", "crane", "--seconds", "3.5", "--rate", "250",
                 "--noise-q", "1e-5", "--out", str(out)]) == 0
    ds = simgap.sim2real.load(out)
    assert ds.robot_params == {"pcd": 0}
    js = tmp_path / "crane.json"
    assert main(["diagnose", str(out), "--json", str(js)]) == 0
    assert json.loads(js.read_text())["nominal"] == {"pcd": 0}
    z = dict(np.load(out))
    z["meta"] = np.array("{}")
    np.savez(tmp_path / "bare.npz", **z)
    capsys.readouterr()
    assert main(["diagnose", str(tmp_path / "bare.npz")]) == 2
    assert "robot_params" in capsys.readouterr().err


def test_benchmarks_are_one_command_group() -> None:
    """``simgap sim2real`` lists check, independent, real, downstream and bench."""
    from simgap.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    group = sub.choices["sim2real"]
    names = next(a for a in group._actions if a.dest == "benchmark").choices
    assert set(names) == {"check", "independent", "real", "downstream", "bench"}
    assert {"record", "diagnose"} <= set(sub.choices)


def test_cli_records_an_omni_run_with_its_base_and_rejects_a_base_noise_on_an_arm(
        tmp_path: Path) -> None:
    """``simgap record --robot omni_dual_arm`` writes the measured base pose (``base``)."""
    from simgap.sim2real.dataset import load

    out = tmp_path / "omni.npz"
    assert main(["record", "--robot", "omni_dual_arm", "--effect", "wheel_slip:wheel2:slip=0.5",
                 "--seconds", "1", "--noise-base", "1e-4", "--out", str(out)]) == 0
    ds = load(out)
    assert ds.base is not None and ds.base.shape == (500, 3)
    assert ds.meta["effects"] == ["wheel_slip:wheel2:slip=0.5"] and ds.meta["noise_base"] == 1e-4
    with pytest.raises(ValueError, match="no measured base"):
        record(simgap.load_robot("arm6"), (), seconds=1.0, noise_base=1e-4)
