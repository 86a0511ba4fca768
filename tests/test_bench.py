"""simgap bench: statistics, plants, the spec, resumable cells, the report, the backends."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats as sps

import simgap  # noqa: F401
from simgap.baselines.bench import plants as plants_mod
from simgap.baselines.bench.report import COLUMNS, write_report
from simgap.baselines.bench.runner import run_bench
from simgap.baselines.bench.spec import BenchSpec, Job
from simgap.baselines.bench.stats import bootstrap_ci, iqm
from simgap.baselines.bench.store import Store
from simgap.cli import main

REACH = "simgap/Arm6Reach-v0"


# ---- statistics --------------------------------------------------------------------------
@pytest.mark.parametrize("n", [4, 8, 20, 40])
def test_iqm_equals_scipy_trimmed_mean(n):
    x = np.random.default_rng(n).normal(size=n)
    assert iqm(x) == pytest.approx(sps.trim_mean(x, 0.25), rel=1e-12)


def test_iqm_ignores_outliers_and_is_defined_for_any_size():
    assert iqm([0.0, 1.0, 1.0, 1e9]) == pytest.approx(1.0)
    assert iqm([3.0]) == 3.0
    assert iqm([1.0, 2.0, 3.0]) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="no scores"):
        iqm([])


def test_bootstrap_interval_covers_the_true_mean_at_its_level():
    """Over 200 draws of 5 seeds x 10 episodes, the 95 % interval holds the mean ~95 %."""
    rng = np.random.default_rng(0)
    hits = 0
    for k in range(200):
        seed_means = rng.normal(0.0, 1.0, size=5)
        groups = [rng.normal(m, 1.0, size=10) for m in seed_means]
        _, lo, hi = bootstrap_ci(groups, np.mean, n_boot=400, seed=k)
        hits += lo <= 0.0 <= hi
    assert 0.80 <= hits / 200 <= 0.99


def test_bootstrap_widens_with_seed_spread_and_rejects_bad_input():
    tight = [np.full(10, 0.5), np.full(10, 0.5)]
    spread = [np.zeros(10), np.ones(10)]
    p, lo, hi = bootstrap_ci(tight, np.mean)
    assert (p, lo, hi) == (0.5, 0.5, 0.5)
    p, lo, hi = bootstrap_ci(spread, np.mean)
    assert p == 0.5 and lo == 0.0 and hi == 1.0  # both seeds drawn twice is possible
    with pytest.raises(ValueError, match="at least one"):
        bootstrap_ci([[]], np.mean)
    with pytest.raises(ValueError, match="finite"):
        bootstrap_ci([[np.nan]], np.mean)
    with pytest.raises(ValueError, match="alpha"):
        bootstrap_ci([[1.0]], np.mean, alpha=1.5)


# ---- plants ------------------------------------------------------------------------------
def test_plants_map_to_env_arguments():
    assert plants_mod.plant_kwargs(REACH, "nominal") == {}
    assert plants_mod.plant_kwargs(REACH, "wind=0") == {}
    assert plants_mod.plant_kwargs(REACH, "wind=7.5") == {"wind": 7.5}
    push = plants_mod.plant_kwargs(REACH, "push=2")["contact"]
    assert push.force == 2 * plants_mod.default_pushes(REACH).force
    assert plants_mod.plant_kwargs(REACH, "payload:ee:mass=3") == {"effects": ("payload:ee:mass=3",)}
    assert plants_mod.robustness_axis("push=4") == ("push", 4.0)
    assert plants_mod.robustness_axis("payload:ee:mass=3") is None


def test_plants_a_robot_cannot_have_are_skipped_and_bad_names_raise():
    assert not plants_mod.applies(REACH, "wheel_slip")
    assert not plants_mod.applies(REACH, "link_elasticity")
    assert plants_mod.applies("simgap/OmniDualArmCarry-v0", "wheel_slip")
    with pytest.raises(ValueError, match="unknown effect"):
        plants_mod.applies(REACH, "no_such_effect")
    with pytest.raises(ValueError, match=">= 0"):
        plants_mod.plant_kwargs(REACH, "wind=-1")


def test_crane_default_push_is_scaled_to_the_machine():
    assert plants_mod.default_pushes("simgap/CraneAssembly-v0").force >= 20 * \
        plants_mod.default_pushes(REACH).force


# ---- spec --------------------------------------------------------------------------------
def test_spec_validates_and_round_trips():
    spec = BenchSpec(envs=(REACH,), methods=("mpc", "ppo"), seeds=(0, 1), plants=("nominal",))
    assert BenchSpec.from_json(spec.to_json()) == spec
    jobs = spec.jobs()
    assert [(j.method, j.seed) for j in jobs] == [("mpc", 0), ("ppo", 0), ("ppo", 1)]
    with pytest.raises(ValueError, match="unknown method"):
        BenchSpec(methods=("dqn",))
    with pytest.raises(ValueError, match="no training budget"):
        BenchSpec(methods=("sac",), steps={"ppo": 10})
    with pytest.raises(ValueError, match="episodes"):
        BenchSpec(episodes=0)
    with pytest.raises(ValueError, match="unknown bench spec field"):
        BenchSpec.from_json({"envz": []})


def test_cell_key_changes_with_what_the_result_depends_on():
    a = Job(REACH, "ppo", 0, BenchSpec(steps={"ppo": 100, "sac": 1, "rslrl_ppo": 1}))
    b = Job(REACH, "ppo", 0, BenchSpec(steps={"ppo": 200, "sac": 1, "rslrl_ppo": 1}))
    c = Job(REACH, "mpc", 0, BenchSpec(steps={"ppo": 200, "sac": 1, "rslrl_ppo": 1}))
    d = Job(REACH, "mpc", 0, BenchSpec(steps={"ppo": 100, "sac": 1, "rslrl_ppo": 1}))
    assert a.key("nominal") != b.key("nominal")  # another budget is another cell
    assert c.key("nominal") == d.key("nominal")  # the MPC has no budget
    assert a.key("nominal") != a.key("push=2")


def test_a_per_env_budget_overrides_the_global_one_for_that_env_only():
    track = "simgap/Arm6Track-v0"
    spec = BenchSpec(envs=(REACH, track), methods=("ppo", "rl_identified"), seeds=(0,),
                     steps={"ppo": 100, "sac": 1, "rslrl_ppo": 7},
                     per_env={REACH: {"steps": {"ppo": 300, "rslrl_ppo": 9}}})
    assert BenchSpec.from_json(spec.to_json()) == spec
    budgets = {(j.env, j.method): j.steps for j in spec.jobs()}
    assert budgets == {(REACH, "ppo"): 300, (REACH, "rl_identified"): 9,
                       (track, "ppo"): 100, (track, "rl_identified"): 7}
    base = BenchSpec(envs=(REACH, track), methods=("ppo",), seeds=(0,),
                     steps={"ppo": 100, "sac": 1, "rslrl_ppo": 7})
    # the override is a new cell on its env, the same cell elsewhere
    assert Job(REACH, "ppo", 0, spec).key("nominal") != Job(REACH, "ppo", 0, base).key("nominal")
    assert Job(track, "ppo", 0, spec).key("nominal") == Job(track, "ppo", 0, base).key("nominal")
    from simgap.baselines.bench.report import markdown

    assert "ppo 100; Arm6Reach-v0: ppo 300." in markdown(spec, [], "simgap bench (test)")
    with pytest.raises(ValueError, match="steps"):
        BenchSpec(envs=(REACH,), per_env={REACH: {"steps": {"ppo": 0}}})
    with pytest.raises(ValueError, match="may set"):
        BenchSpec(envs=(REACH,), per_env={REACH: {"budget": 3}})


# ---- running: resume, crashes, report ----------------------------------------------------
def _tiny(**kw) -> BenchSpec:
    base = {"envs": (REACH,), "methods": ("random",), "seeds": (0,),
            "plants": ("nominal", "push=2", "wheel_slip"), "episodes": 2, "max_episode_steps": 5}
    return BenchSpec(**{**base, **kw})


def test_run_is_resumable_and_a_crashed_cell_is_recorded_and_retried(tmp_path, monkeypatch):
    from simgap.baselines.bench import methods

    real = methods.policy_maker
    calls: list[str] = []

    def flaky(job, plant, root, trained):
        calls.append(plant)
        if plant == "push=2":
            raise RuntimeError("boom")
        return real(job, plant, root, trained)

    monkeypatch.setattr(methods, "policy_maker", flaky)
    spec = _tiny()
    counts = run_bench(spec, tmp_path, tmp_path / "work", progress=False)
    assert counts == {"skipped": 0, "ok": 1, "error": 1, "unsupported": 0}  # wheel_slip n/a
    store = Store(tmp_path / "leaderboard")
    job = spec.jobs()[0]
    bad = store.read(job, "push=2")
    assert bad["status"] == "error" and "boom" in bad["error"]
    first = store.path(job, "nominal").read_text()

    monkeypatch.setattr(methods, "policy_maker", real)
    calls.clear()
    counts = run_bench(spec, tmp_path, tmp_path / "work", progress=False)
    assert counts["skipped"] == 1 and counts["ok"] == 1  # only the crashed cell again
    assert store.path(job, "nominal").read_text() == first  # never recomputed
    assert store.read(job, "push=2")["status"] == "ok"

    paths = write_report(spec, tmp_path, "simgap bench (test)")
    header = paths["csv"].read_text().splitlines()[0].split(",")
    assert header == list(COLUMNS)
    rows = paths["csv"].read_text().splitlines()[1:]
    assert len(rows) == 2 and all(r.startswith(f"{REACH},random,0,") for r in rows)
    md = paths["md"].read_text()
    assert "## simgap/Arm6Reach-v0" in md and "| random | 1 |" in md
    assert paths["success"].is_file() and paths["robustness"].is_file()


def test_report_only_runs_nothing_and_tables_the_cells_on_disk(tmp_path):
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(_tiny(plants=("nominal", "push=2")).to_json()))
    args = ["bench", "--spec", str(spec_file), "--out", str(tmp_path), "--work",
            str(tmp_path / "work"), "--no-progress"]
    assert main([*args, "--report-only"]) == 0
    assert not (tmp_path / "leaderboard" / "cells").exists()  # nothing ran
    assert len((tmp_path / "leaderboard.csv").read_text().splitlines()) == 1  # header only
    run_bench(_tiny(plants=("nominal",)), tmp_path, tmp_path / "work", progress=False)
    assert main([*args, "--report-only"]) == 0
    rows = (tmp_path / "leaderboard.csv").read_text().splitlines()[1:]
    assert len(rows) == 1 and rows[0].startswith(f"{REACH},random,0,nominal,")  # push=2 left out
    md = (tmp_path / "leaderboard.md").read_text()
    assert "--report-only" not in md.splitlines()[2] and "a cell not yet run is left out" in md


def test_cells_share_evaluation_episodes_across_methods(tmp_path):
    """Every method sees the same episode seeds: the random and MPC cells' starts match."""
    spec = _tiny(methods=("random", "mpc"), plants=("nominal",))
    run_bench(spec, tmp_path, tmp_path / "work", progress=False)
    store = Store(tmp_path / "leaderboard")
    seeds = [[e["seed"] for e in store.read(j, "nominal")["episodes"]] for j in spec.jobs()]
    assert seeds[0] == seeds[1] == [spec.eval_seed, spec.eval_seed + 1]
    rec = store.read(spec.jobs()[1], "nominal")
    for key in ("return", "success", "final_error", "energy", "violation", "act_ms"):
        assert key in rec["summary"]
    assert rec["summary"]["energy"] > 0


def test_ray_backend_gives_the_serial_results(tmp_path):
    pytest.importorskip("ray")
    spec = _tiny(plants=("nominal", "push=2"))
    run_bench(spec, tmp_path / "serial", tmp_path / "w1", progress=False)
    run_bench(spec, tmp_path / "ray", tmp_path / "w2", backend="ray", progress=False)
    job = spec.jobs()[0]
    for plant in spec.plants:
        a = Store(tmp_path / "serial" / "leaderboard").read(job, plant)
        b = Store(tmp_path / "ray" / "leaderboard").read(job, plant)
        assert [e["return"] for e in a["episodes"]] == [e["return"] for e in b["episodes"]]


def test_bench_cli_rejects_bad_input(tmp_path, capsys):
    assert main(["bench", "--methods", "mpc", "--steps", "[1]", "--out", str(tmp_path)]) == 2
    assert "--steps must be a JSON object" in capsys.readouterr().err
    bad = tmp_path / "spec.json"
    bad.write_text(json.dumps({"episodes": 0}))
    assert main(["bench", "--spec", str(bad), "--out", str(tmp_path)]) == 2
    assert "episodes must be >= 1" in capsys.readouterr().err
    assert main(["bench", "--backend", "serial", "--spec", str(tmp_path / "none.json")]) == 2


def test_bench_smoke_runs_every_env_and_writes_the_leaderboard(tmp_path):
    """The CI smoke run: every env, MPC, PPO, rsl-rl PPO and random, toy sizes."""
    out = tmp_path / "results"
    assert main(["bench", "--smoke", "--out", str(out), "--work", str(tmp_path / "runs"),
                 "--no-progress"]) == 0
    rows = (out / "leaderboard.csv").read_text().splitlines()
    envs = {r.split(",")[0] for r in rows[1:]}
    assert len(envs) == 4
    assert all(",ok," in r for r in rows[1:]), [r for r in rows[1:] if ",ok," not in r]
    assert (out / "leaderboard" / "success.png").is_file()


def test_video_writes_one_rendered_episode_per_method_and_env(tmp_path):
    from simgap.baselines.bench.video import write_videos

    spec = _tiny(methods=("random", "ppo"), plants=("nominal",))
    paths = write_videos(spec, tmp_path / "work", tmp_path / "video", max_steps=4)
    assert [p.name for p in paths] == ["Arm6Reach-v0_random.mp4"]  # ppo: no trained run
    assert paths[0].stat().st_size > 1000


def test_rl_identified_trains_on_what_the_diagnosis_names(tmp_path):
    """The diagnosis of a 5 kg payload plant becomes the training plant, within its interval."""
    spec = _tiny(methods=("rl_identified",), plants=("payload:ee:mass=5",), record_seconds=10.0,
                 steps={"rslrl_ppo": 600, "ppo": 1, "sac": 1}, episodes=1)
    assert run_bench(spec, tmp_path, tmp_path / "work", progress=False)["ok"] == 1
    rec = Store(tmp_path / "leaderboard").read(spec.jobs()[0], "payload:ee:mass=5")
    assert rec["identified"].startswith("payload:ee:mass=")
    lo, hi = (float(x) for x in rec["identified"].split("mass in [")[1].rstrip("]").split(","))
    assert lo < 5.0 < hi
    assert list((tmp_path / "work").rglob("identified-payload_ee_mass=5/model.pt"))


def test_a_plant_no_env_can_have_is_named(tmp_path):
    with pytest.warns(UserWarning, match="'joint_friction:q9' fits none of the envs"):
        counts = run_bench(_tiny(plants=("nominal", "joint_friction:q9")), tmp_path,
                           tmp_path / "w", progress=False)
    assert counts["ok"] == 1
