"""The crane's flexible boom: found on a rigid nominal, localised, gap per PCD count; check resume."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import simgap
from simgap.models.effects import Plant
from simgap.models.effects.link_elasticity import LinkElasticity
from simgap.sim2real import check
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.recorder import record, settle_springs

NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}


@pytest.fixture(scope="module")
def crane() -> simgap.models.Robot:
    return simgap.load_robot("crane", pcd=0)


def test_settle_springs_puts_the_boom_at_rest(crane) -> None:
    """After settling, the boom hinges' springs balance gravity (static equilibrium)."""
    plant = Plant(crane, (LinkElasticity(),))
    plant.set_state(np.array([0.0, 0.5, 13.0]), np.zeros(3))
    free = np.setdiff1d(np.arange(plant.model.nv), plant.qvel_idx)
    d = plant.data

    def imbalance() -> float:
        return float(np.abs(d.qfrc_passive[free] - d.qfrc_bias[free]).max())

    before = imbalance()
    settle_springs(plant)
    mujoco.mj_forward(plant.model, d)
    assert before > 1.0 and imbalance() < 1e-6 * before


def test_flexible_boom_is_found_on_link3_with_gap_per_pcd_count(crane) -> None:
    """A hidden flexible boom is named link_elasticity at link3; the gap falls from 0 to 1 PCD."""
    ds = record(crane, (LinkElasticity(stiffness=1.0e6),), seconds=10.0, rate=500, seed=4,
                **NOISE)
    out = diagnose(ds, two_effects=False)
    assert (out["effect"], out["location"]) == ("link_elasticity", "link3")
    rows = out["link_elasticity_pcds"]
    assert [r["k"] for r in rows] == [0, 1, 2]
    assert rows[1]["tip_gap_m"] < 0.2 * rows[0]["tip_gap_m"]
    assert rows[1]["gap_after"] < 0.5 * rows[0]["gap_after"]
    k_true, _, s_true = LinkElasticity(stiffness=1.0e6).equivalent_hinge(crane.params)
    from simgap.sim2real.elastic import equivalent_stiffness

    assert equivalent_stiffness(out["parameters"], s_true) == pytest.approx(k_true, rel=0.15)


def _fake_case(calls: list[int]):
    def run(case: int, seed: int, seconds: float) -> dict:
        calls.append(case)
        return {"case": case, "seed": seed, "seconds": seconds, "robot": "arm6",
                "truth": "none", "true_effect": "none", "true_location": "-", "n_effects": 0,
                "found_effect": "none", "found_location": "-", "found_all": "none:-",
                "effect_ok": True, "location_ok": None, "both_ok": None,
                "param_rel_error": None, "param_ok": None, "parameters": "{}",
                "gap_before": 1e-4, "gap_after": 1e-4, "shrink": 0.0, "cpu_s": 1.0,
                "pcd_tip_gaps": "[]"}
    return run


def test_check_resumes_skipping_cases_already_written(tmp_path: Path, monkeypatch) -> None:
    """A rerun of ``simgap sim2real check`` runs only the cases missing from check.csv."""
    calls: list[int] = []
    monkeypatch.setattr(check, "run_case", _fake_case(calls))
    check.run_check(3, 5, tmp_path, seconds=20.0)
    assert calls == [0, 1, 2]
    check.run_check(5, 5, tmp_path, seconds=20.0)
    assert calls == [0, 1, 2, 3, 4]
    rows = check.read_rows(tmp_path / "check.csv", seed=5, seconds=20.0)
    assert [r["case"] for r in rows] == [0, 1, 2, 3, 4] and rows[0]["effect_ok"] is True
    check.run_check(2, 6, tmp_path, seconds=20.0)  # another seed: nothing reused
    assert calls[-2:] == [0, 1]
    assert "2 cases" in (tmp_path / "check.md").read_text()
