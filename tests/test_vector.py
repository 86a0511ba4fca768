import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import simgap  # noqa: F401  (registers the envs)
from simgap.envs.vector import Arm6ReachVectorEnv, Arm6TrackVectorEnv

REACH, TRACK = "simgap/Arm6Reach-v0", "simgap/Arm6Track-v0"


def _pair(env_id, n, **kwargs):
    batched = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kwargs)
    return batched, sync


def _assert_same_step(out_b, out_s, t):
    obs_b, rew_b, term_b, trunc_b, info_b = out_b
    obs_s, rew_s, term_s, trunc_s, info_s = out_s
    np.testing.assert_allclose(obs_b, obs_s, rtol=0, atol=1e-9, err_msg=f"obs at step {t}")
    np.testing.assert_allclose(rew_b, rew_s, rtol=0, atol=1e-9, err_msg=f"reward at step {t}")
    np.testing.assert_array_equal(term_b, term_s)
    np.testing.assert_array_equal(trunc_b, trunc_s, err_msg=f"truncated at step {t}")
    assert set(info_b) == set(info_s), f"info keys at step {t}: {set(info_b) ^ set(info_s)}"
    for key, v in info_s.items():
        assert np.asarray(info_b[key]).dtype == v.dtype, key
        np.testing.assert_allclose(info_b[key], v, rtol=0, atol=1e-9, err_msg=f"{key} step {t}")


def _run_equivalence(env_id, n, steps, seed=3, **kwargs):
    batched, sync = _pair(env_id, n, **kwargs)
    try:
        obs_b, info_b = batched.reset(seed=seed)
        obs_s, info_s = sync.reset(seed=seed)
        np.testing.assert_allclose(obs_b, obs_s, rtol=0, atol=1e-9)
        assert set(info_b) == set(info_s)
        rng = np.random.default_rng(seed)
        n_done = 0
        for t in range(steps):
            a = rng.uniform(-1.2, 1.2, (n, 6)).astype(np.float32)  # some clipped entries
            out_b, out_s = batched.step(a), sync.step(a)
            _assert_same_step(out_b, out_s, t)
            n_done += int(out_s[3].sum())
        return n_done
    finally:
        batched.close()
        sync.close()


def test_make_vec_returns_the_batched_env():
    """make_vec uses the vector entry point and exposes Gymnasium 1.x's vector attributes."""
    env = gym.make_vec(REACH, num_envs=4)
    assert isinstance(env, Arm6ReachVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.single_action_space == gym.spaces.Box(-1, 1, (6,), np.float32)
    assert env.single_observation_space.shape == (21,)
    assert env.observation_space.shape == (4, 21) and env.action_space.shape == (4, 6)
    assert env.max_episode_steps == 200
    track = gym.make_vec(TRACK, num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(track, Arm6TrackVectorEnv) and track.max_episode_steps == 250
    env.close()
    track.close()


def test_reach_batched_equals_single_envs_through_autoreset():
    """Batched Reach gives SyncVectorEnv's obs/rewards/infos to 1e-9, across an autoreset."""
    n_done = _run_equivalence(REACH, 3, 205, config={"episode_steps": 200})
    assert n_done == 3  # every env hit the 200-step limit once and was reset


def test_track_batched_equals_single_envs_with_effects():
    """Batched Track with friction and sensor bias matches single envs, past the time limit."""
    n_done = _run_equivalence(TRACK, 3, 70, effects=("joint_friction", "sensor_bias"),
                              max_episode_steps=30)
    assert n_done == 6


def test_reach_batched_equals_single_envs_with_backlash_and_payload():
    """Model-editing effects (backlash splits joints, payload) run batched and still match."""
    _run_equivalence(REACH, 2, 40, effects=("backlash", "payload"))


def test_results_do_not_depend_on_thread_count():
    """One thread and two threads give bit-identical observations."""
    a = Arm6ReachVectorEnv(num_envs=5, nthread=1)
    b = Arm6ReachVectorEnv(num_envs=5, nthread=2)
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(20):
        act = rng.uniform(-1, 1, (5, 6))
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)


def test_same_seed_same_trajectory_and_seed_list():
    """reset(seed=s) is reproducible and equals reset(seed=[s, s+1, ...])."""
    env = Arm6ReachVectorEnv(num_envs=3)
    o1, _ = env.reset(seed=7)
    r1 = env.step(np.full((3, 6), 0.3))[1]
    o2, _ = env.reset(seed=[7, 8, 9])
    r2 = env.step(np.full((3, 6), 0.3))[1]
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert not np.allclose(o1[0], o1[1])  # envs draw different targets


def test_reset_mask_resets_only_those_envs():
    """options['reset_mask'] resets the masked envs and leaves the others' state alone."""
    env = Arm6ReachVectorEnv(num_envs=3)
    env.reset(seed=0)
    obs, *_ = env.step(np.ones((3, 6)))
    mask = np.array([False, True, False])
    new, info = env.reset(seed=[None, 100, None], options={"reset_mask": mask})
    np.testing.assert_array_equal(new[[0, 2]], obs[[0, 2]])
    single = gym.make(REACH)
    ref, _ = single.reset(seed=100)
    np.testing.assert_allclose(new[1], ref, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(info["_dist"], mask)


def test_diverged_env_truncates_with_last_finite_obs_like_single_env():
    """A diverging env truncates with sim_unstable and its last finite obs, as the single env."""
    batched, sync = _pair(REACH, 2)
    batched.reset(seed=1)
    sync.reset(seed=1)
    a = np.zeros((2, 6), np.float32)
    _assert_same_step(batched.step(a), sync.step(a), 0)
    batched.unwrapped.batch.bind("qvel")[1] = 1e30
    sync.envs[1].unwrapped.data.qvel[:] = 1e30
    out_b, out_s = batched.step(a), sync.step(a)
    _assert_same_step(out_b, out_s, 1)
    assert out_b[3].tolist() == [False, True]
    assert out_b[4]["sim_unstable"].tolist() == [False, True]
    assert np.isfinite(out_b[0]).all()
    _assert_same_step(batched.step(a), sync.step(a), 2)  # env 1 autoresets


def test_bad_actions_raise_value_error():
    """Wrong action shape or NaN entries raise ValueError naming the problem."""
    env = Arm6ReachVectorEnv(num_envs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(6))
    bad = np.zeros((2, 6))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)


@pytest.mark.parametrize("kwargs", [{"wind": 5.0}, {"contact": True},
                                    {"effects": ("actuator_delay",)}])
def test_per_substep_effects_point_to_sync(kwargs):
    """Effects with per-substep hooks raise a ValueError that names the sync mode."""
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gym.make_vec(REACH, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_sync_and_async_vector_envs_of_the_single_env(mode):
    """SyncVectorEnv and AsyncVectorEnv of the single env reset and step with 2 envs."""
    env = gym.make_vec(TRACK, num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (2, 27)
        obs, reward, term, trunc, info = env.step(np.zeros((2, 6), np.float32))
        assert obs.shape == (2, 27) and reward.shape == (2,) and np.isfinite(obs).all()
        assert info["track_error"].shape == (2,)
        assert not np.allclose(obs[0], obs[1])
    finally:
        env.close()


def test_perf_benchmarks_return_complete_rows():
    """The perf helpers measure our env against Pusher-v5 and batched against sync (smoke)."""
    from simgap.envs.bench import bench_step_overhead, bench_vector

    step = bench_step_overhead([REACH], reps=1, steps=5, progress=False)
    assert [r["env_id"] for r in step] == [REACH, "Pusher-v5"]
    assert all(r["step_us"] > 0 and r["physics_us"] > 0 for r in step)
    assert step[1]["overhead_vs_reference"] == 1.0
    vec = bench_vector([REACH], num_envs=2, reps=1, steps=2, progress=False)
    assert [r["mode"] for r in vec] == ["batched", "batched_1thread", "sync"]
    assert vec[1]["nthread"] == 1 and all(r["steps_per_s"] > 0 for r in vec)


def test_physics_fraction_rolls_out_the_envs_own_trajectory():
    """The bare rollout replays the batched env's own physics: from its reset states under
    its torques, MuJoCo's rollout ends where the env's steps end."""
    import mujoco
    from mujoco import rollout

    from simgap.envs.bench import bench_physics

    (row,) = bench_physics([REACH], num_envs=2, reps=1, steps=3, progress=False)
    assert row["env_steps_per_s"] > 0 and row["rollout_steps_per_s"] > 0
    assert row["fraction"] == pytest.approx(row["env_steps_per_s"] / row["rollout_steps_per_s"])
    venv = gym.make_vec(REACH, num_envs=2, vectorization_mode="vector_entry_point")
    env = venv.unwrapped
    venv.reset(seed=0)
    m, spec = env.model, mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.zeros((2, mujoco.mj_stateSize(m, spec)))
    for i in range(2):
        mujoco.mj_getState(m, env.batch.get_data(i), start[i], spec)
    a = np.full((2, 6), 0.3)
    for _ in range(3):
        venv.step(a)
    control = np.repeat((a * env._effort)[:, None], 3 * env.frame_skip, axis=1)
    state, _ = rollout.rollout(m, [mujoco.MjData(m)], start, control)
    qpos = state[:, -1, 1:1 + m.nq]  # FULLPHYSICS: time, then qpos
    np.testing.assert_array_equal(qpos, env._qpos)
    venv.close()


def test_soak_run_checks_memory_nans_and_truncation(tmp_path):
    """``simgap perf --soak`` at a toy size: its rows and checks (the real run is 1e6 steps)."""
    from simgap.cli import main
    from simgap.envs.soak import soak_batched, soak_single

    row = soak_single("simgap/Arm6Reach-v0", "joint_friction", 300, progress=False)
    assert row["nonfinite"] == 0 and row["unstable"] == row["unstable_truncated"]
    assert row["episodes"] >= 1 and row["rss_warm_mb"] > 0
    vec = soak_batched("simgap/Arm6Reach-v0", "joint_friction", 400, num_envs=4, progress=False)
    assert vec["steps"] == 400 and vec["nonfinite"] == 0
    # actuator_delay acts between substeps: the batched carry cannot run it
    assert soak_batched("simgap/OmniDualArmCarry-v0", "actuator_delay", 10) is None
    assert main(["perf", "--soak", "--soak-steps", "60", "--num-envs", "2", "--env",
                 "simgap/Arm6Track-v0", "--out", str(tmp_path)]) in (0, 1)
    assert (tmp_path / "soak.csv").is_file() and (tmp_path / "soak.json").is_file()
