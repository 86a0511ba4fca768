"""RL baselines: train/resume/evaluate through the CLI with tiny networks and a few hundred steps."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import simgap  # noqa: F401  (registers the envs)
from simgap.cli import main

pytest.importorskip("stable_baselines3")
sb3 = pytest.importorskip("simgap.baselines.sb3")


def _env_id() -> str:
    """The simgap reach env once it is registered, Pendulum-v1 until then."""
    return "simgap/Arm6Reach-v0" if "simgap/Arm6Reach-v0" in gym.registry else "Pendulum-v1"


ENV_ID = _env_id()

TINY = {
    "ppo": {"n_envs": 2, "checkpoint_freq": 128,
            "hyperparams": {"n_steps": 64, "batch_size": 64, "n_epochs": 2},
            "policy_kwargs": {"net_arch": [16, 16]}},
    "sac": {"n_envs": 1, "checkpoint_freq": 128,
            "hyperparams": {"learning_starts": 64, "batch_size": 32, "buffer_size": 1000},
            "policy_kwargs": {"net_arch": [16, 16]}},
    "rslrl_ppo": {"n_envs": 2, "runner": {"num_steps_per_env": 32, "save_interval": 1,
                                          "actor": {"hidden_dims": [16]},
                                          "critic": {"hidden_dims": [16]}}},
}


def _train(tmp: Path, algo: str, steps: int, out: Path, *extra: str) -> int:
    cfg = tmp / f"tiny_{algo}.json"
    cfg.write_text(json.dumps(TINY[algo]))
    return main(["train", "--env", ENV_ID, "--algo", algo, "--steps", str(steps), "--seed", "3",
                 "--out", str(out), "--config", str(cfg), "--no-progress", *extra])


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("ppo")
    short = json.dumps({"max_episode_steps": 50})  # episodes end within the 256 steps
    assert _train(tmp, "ppo", 256, tmp / "run", "--env-kwargs", short) == 0
    return tmp / "run"


def test_train_ppo_writes_checkpoint_config_and_tensorboard(ppo_run: Path) -> None:
    """PPO training leaves checkpoints with normalisation, config.json and a TensorBoard event file."""
    assert (ppo_run / "checkpoints" / "model_256_steps.zip").is_file()
    assert (ppo_run / "checkpoints" / "vecnormalize_256_steps.pkl").is_file()
    assert (ppo_run / "model.zip").is_file() and (ppo_run / "vecnormalize.pkl").is_file()
    (events,) = (ppo_run / "tb").glob("PPO_*/events.out.tfevents.*")
    tags = EventAccumulator(str(events)).Reload().Tags()["scalars"]
    assert "train/value_loss" in tags and "charts/episodic_return" in tags
    record = json.loads((ppo_run / "config.json").read_text())
    assert record["algo"] == "ppo" and record["env_id"] == ENV_ID and record["seed"] == 3
    assert record["env_kwargs"] == {"max_episode_steps": 50}
    assert record["config"]["hyperparams"]["n_steps"] == 64
    assert "stable_baselines3" in record["versions"]
    assert not list(ppo_run.rglob(".*tmp*")), "temporary files left behind"


def test_train_sac_writes_checkpoint_config_and_tensorboard(tmp_path: Path) -> None:
    """SAC training leaves a checkpoint, the replay buffer, config.json and a TensorBoard file."""
    out = tmp_path / "run"
    assert _train(tmp_path, "sac", 256, out) == 0
    assert (out / "checkpoints" / "model_256_steps.zip").is_file()
    assert (out / "checkpoints" / "replay_buffer.pkl").is_file()
    assert json.loads((out / "config.json").read_text())["algo"] == "sac"
    assert list((out / "tb").glob("SAC_*/events.out.tfevents.*"))


def test_resume_continues_step_count(tmp_path: Path) -> None:
    """--resume loads the latest checkpoint and trains on to the new total, keeping old files."""
    out = tmp_path / "run"
    assert _train(tmp_path, "ppo", 128, out) == 0
    first = (out / "checkpoints" / "model_128_steps.zip").read_bytes()
    assert _train(tmp_path, "ppo", 384, out, "--resume") == 0
    assert (out / "checkpoints" / "model_128_steps.zip").read_bytes() == first
    assert sb3.latest_checkpoint(out).name == "model_384_steps.zip"
    model = sb3.PPO.load(out / "model.zip", device="cpu")
    assert model.num_timesteps == 384
    assert len(list((out / "tb").glob("PPO_*"))) == 1, "resume should log into the same run"
    record = json.loads((out / "config.json").read_text())
    assert record["steps"] == 384 and [h["from_steps"] for h in record["history"]] == [0, 128]


def test_resume_refuses_a_changed_config(tmp_path: Path, capsys) -> None:
    """--resume with a config file that changes the run's hyper-parameters exits 2."""
    out = tmp_path / "run"
    assert _train(tmp_path, "ppo", 128, out) == 0
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"hyperparams": {"n_epochs": 7}}))
    rc = main(["train", "--env", ENV_ID, "--algo", "ppo", "--steps", "256", "--out", str(out),
               "--config", str(other), "--resume", "--no-progress"])
    assert rc == 2 and "changes the run's config" in capsys.readouterr().err
    assert sb3.latest_checkpoint(out).name == "model_128_steps.zip"


def test_train_refuses_existing_run_without_resume(ppo_run: Path, capsys) -> None:
    """Training into a run directory that holds a run exits 2 and leaves it untouched."""
    before = (ppo_run / "config.json").read_text()
    assert _train(ppo_run.parent, "ppo", 256, ppo_run) == 2
    assert "--resume" in capsys.readouterr().err
    assert (ppo_run / "config.json").read_text() == before


def test_evaluate_saved_checkpoint_writes_csv(ppo_run: Path, tmp_path: Path, capsys) -> None:
    """Evaluating a checkpoint prints the success rate and writes one CSV row per episode."""
    ckpt = ppo_run / "checkpoints" / "model_256_steps.zip"
    rc = main(["evaluate", "--env", ENV_ID, "--policy", str(ckpt), "--episodes", "2",
               "--seed", "5", "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    assert "success_rate" in capsys.readouterr().out
    (path,) = tmp_path.glob("eval_*.csv")
    rows = list(csv.DictReader(path.open()))
    assert [r["seed"] for r in rows] == ["5", "6"]
    assert all(float(r["steps"]) > 0 for r in rows)


def test_sb3_policy_uses_saved_normalisation(ppo_run: Path) -> None:
    """SB3Policy normalises observations with the saved statistics and acts deterministically."""
    policy = sb3.SB3Policy.load(ppo_run)
    assert policy.vecnorm is not None and not policy.vecnorm.training
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=0)
    policy.check(env).reset(seed=0)
    action = policy.act(obs)
    expected, _ = policy.model.predict(policy.vecnorm.normalize_obs(obs), deterministic=True)
    np.testing.assert_array_equal(action, expected)
    np.testing.assert_array_equal(policy.act(obs), action)
    assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1.0)
    env.close()


def test_bad_algo_exits_2_with_message(tmp_path: Path, capsys) -> None:
    """An unknown --algo exits with status 2 and names the valid choices."""
    with pytest.raises(SystemExit) as exc:
        main(["train", "--env", ENV_ID, "--algo", "dqn", "--steps", "10", "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'dqn'" in err and "ppo" in err and "sac" in err


def test_train_api_rejects_unknown_algo(tmp_path: Path) -> None:
    """The Python API raises a ValueError naming the valid algorithms."""
    with pytest.raises(ValueError, match="unknown algo 'dqn'"):
        sb3.train(sb3.TrainArgs(env_id=ENV_ID, algo="dqn", steps=10, out=tmp_path))


def test_load_config_merges_user_file_and_rejects_unknown_keys(tmp_path: Path) -> None:
    """A user config overrides single hyper-parameters; an unknown key is a ValueError."""
    user = tmp_path / "c.json"
    user.write_text(json.dumps({"hyperparams": {"n_epochs": 3}}))
    config = sb3.load_config("simgap/Arm6Reach-v0", "ppo", user)
    assert config["hyperparams"]["n_epochs"] == 3
    assert config["hyperparams"]["n_steps"] == 1024  # from arm6reach_ppo.json
    assert config["sources"][1] == "arm6reach_ppo.json"
    user.write_text(json.dumps({"hyperparam": {}}))
    with pytest.raises(ValueError, match="unknown config keys"):
        sb3.load_config("Pendulum-v1", "ppo", user)


def test_env_slug_names_config_files() -> None:
    """Env ids map to the config-file stems in baselines/configs/."""
    assert sb3.env_slug("simgap/Arm6Reach-v0") == "arm6reach"
    assert sb3.env_slug("simgap:simgap/Arm6Track-v0") == "arm6track"
    assert sb3.env_slug("Pendulum-v1") == "pendulum"


def test_core_cli_imports_without_torch() -> None:
    """The CLI and the evaluation loop import without pulling in torch."""
    code = ("import sys, simgap.cli, simgap.baselines.cli, simgap.baselines.evaluate;"
            "simgap.cli.build_parser(); assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_rl_extra_gives_install_hint(monkeypatch, tmp_path: Path, capsys) -> None:
    """Without stable-baselines3, train exits 2 and tells the user to install simgap[rl]."""
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    monkeypatch.delitem(sys.modules, "simgap.baselines.sb3")
    rc = main(["train", "--env", ENV_ID, "--algo", "ppo", "--steps", "10", "--out",
               str(tmp_path / "r"), "--no-progress"])
    assert rc == 2
    assert 'pip install "simgap[rl]"' in capsys.readouterr().err


def test_rslrl_ppo_trains_resumes_and_evaluates(tmp_path: Path, capsys) -> None:
    """rsl-rl PPO through the Gymnasium adapter: 2 iterations, resume to 4, evaluate the result."""
    pytest.importorskip("rsl_rl")
    out = tmp_path / "run"
    assert _train(tmp_path, "rslrl_ppo", 128, out) == 0  # 128 / (32 * 2) = 2 iterations
    assert sorted(p.name for p in out.glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    first = (out / "model_1.pt").read_bytes()
    assert _train(tmp_path, "rslrl_ppo", 256, out, "--resume") == 0
    assert sorted(p.name for p in out.glob("model_*.pt"))[-1] == "model_3.pt"
    assert (out / "model_1.pt").read_bytes() == first
    assert list(out.glob("events.out.tfevents.*"))
    assert json.loads((out / "config.json").read_text())["algo"] == "rslrl_ppo"
    capsys.readouterr()
    assert main(["evaluate", "--policy", str(out), "--episodes", "1", "--no-progress"]) == 0
    assert ENV_ID in capsys.readouterr().out


def test_gym_vec_env_reports_time_outs_and_resets_itself() -> None:
    """The rsl-rl adapter flags truncations in extras['time_outs'] and keeps stepping."""
    rslrl = pytest.importorskip("simgap.baselines.rslrl")
    import torch

    venv = rslrl.GymVecEnv("Pendulum-v1", 2, seed=0, env_kwargs={"max_episode_steps": 3})
    obs = venv.get_observations()
    assert obs["policy"].shape == (2, 3)
    for k in range(4):
        obs, rew, dones, extras = venv.step(torch.zeros(2, 1))
        assert bool(dones.all()) == (k == 2)
        assert torch.equal(extras["time_outs"], dones.bool())
    assert torch.isfinite(obs["policy"]).all() and rew.shape == (2,)
    venv.close()


def test_gym_vec_env_batched_equals_sync() -> None:
    """rsl-rl over the batched env sees what it sees over SyncVectorEnv, resets included."""
    rslrl = pytest.importorskip("simgap.baselines.rslrl")
    import torch

    kw = {"max_episode_steps": 3}
    fast = rslrl.GymVecEnv(ENV_ID, 4, seed=5, env_kwargs=kw)
    slow = rslrl.GymVecEnv(ENV_ID, 4, seed=5, env_kwargs=kw, batched=False)
    assert fast.batched and not slow.batched
    torch.manual_seed(0)
    np.testing.assert_allclose(fast.get_observations()["policy"], slow.get_observations()["policy"])
    for k in range(7):
        a = torch.rand(4, 6) * 2 - 1
        o1, r1, d1, e1 = fast.step(a)
        o2, r2, d2, e2 = slow.step(a)
        np.testing.assert_allclose(o1["policy"], o2["policy"], atol=1e-6)  # float32 obs
        np.testing.assert_allclose(r1, r2, atol=1e-6)
        assert torch.equal(d1, d2) and torch.equal(e1["time_outs"], e2["time_outs"])
        assert bool(d1.all()) == (k % 3 == 2)
        if d1.any():
            assert torch.equal(e1["log"]["Episode/success_rate"], e2["log"]["Episode/success_rate"])
    with pytest.raises(ValueError, match="no batched"):
        rslrl.GymVecEnv("Pendulum-v1", 2, seed=0, env_kwargs={}, batched=True)
    fast.close()
    slow.close()


def test_train_speed_benchmark_writes_its_ratio(tmp_path: Path) -> None:
    """The rsl-rl vs SB3 throughput script (tiny budget): rows per algo and the ratio."""
    pytest.importorskip("rsl_rl")
    from simgap.baselines import train_speed

    assert train_speed.main(["--steps", "100", "--reps", "1", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "train_speed.csv")))
    assert {r["algo"] for r in rows} == {"ppo", "rslrl_ppo"}
    assert all(int(r["steps"]) % 4096 == 0 and float(r["steps_per_s"]) > 0 for r in rows)
    result = json.loads((tmp_path / "train_speed.json").read_text())["results"]
    assert result[ENV_ID]["ratio_rslrl_vs_sb3"] > 0
