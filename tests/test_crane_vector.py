import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from test_crane_env import PDGravity

import simgap  # noqa: F401  (registers the envs)
from simgap.envs.vector import CraneAssemblyVectorEnv

CRANE = "simgap/CraneAssembly-v0"


def _pair(n, **kwargs):
    batched = gym.make_vec(CRANE, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(CRANE, num_envs=n, vectorization_mode="sync", **kwargs)
    return batched, sync


def _assert_identical(out_b, out_s, t):
    """Bit-identical step outputs, info keys, masks and dtypes."""
    names = ("obs", "reward", "terminated", "truncated")
    for name, u, v in zip(names, out_b[:4], out_s[:4], strict=True):
        assert np.array_equal(u, v), f"{name} at step {t}: max diff {np.abs(u - v).max()}"
    info_b, info_s = out_b[4], out_s[4]
    assert set(info_b) == set(info_s), f"info keys at step {t}: {set(info_b) ^ set(info_s)}"
    for key, v in info_s.items():
        b = np.asarray(info_b[key])
        assert b.dtype == v.dtype and np.array_equal(b, v), f"info {key!r} at step {t}"


def _run_identical(n, steps, seed=3, **kwargs):
    batched, sync = _pair(n, **kwargs)
    try:
        obs_b, info_b = batched.reset(seed=seed)
        obs_s, info_s = sync.reset(seed=seed)
        _assert_identical((obs_b, 0, 0, 0, info_b), (obs_s, 0, 0, 0, info_s), -1)
        rng = np.random.default_rng(seed)
        n_done = 0
        for t in range(steps):
            a = rng.uniform(-1.2, 1.2, (n, 3))  # some entries clipped
            out_b, out_s = batched.step(a), sync.step(a)
            _assert_identical(out_b, out_s, t)
            n_done += int(out_s[3].sum())
        return n_done
    finally:
        batched.close()
        sync.close()


def test_make_vec_returns_the_batched_crane_env():
    """make_vec's default for the crane is the batched env, with the single env's spaces."""
    env = gym.make_vec(CRANE, num_envs=4)
    assert isinstance(env, CraneAssemblyVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.single_action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    assert env.observation_space.shape == (4, 18) and env.action_space.shape == (4, 3)
    assert env.max_episode_steps == 750 and env.dt == pytest.approx(0.02)
    blind = CraneAssemblyVectorEnv(num_envs=2, config={"tip_sensor": False})
    assert blind.single_observation_space.shape == (12,)
    env.close()
    blind.close()


def test_crane_batched_equals_single_envs_bit_for_bit_through_autoreset():
    """Batched crane with friction and sensor bias equals SyncVectorEnv bit for bit, past resets."""
    n_done = _run_identical(3, 33, effects=("joint_friction", "sensor_bias"),
                            max_episode_steps=15)
    assert n_done == 6  # every env hit the limit twice and was reset


def test_crane_batched_without_tip_sensor_equals_single_envs():
    """The 12-entry observation without the tip sensor matches the single envs bit for bit."""
    _run_identical(2, 12, config={"tip_sensor": False})


def test_crane_batched_beam_plant_equals_single_envs():
    """The flexible beam plant (link_elasticity, more substeps) runs batched and matches."""
    env = CraneAssemblyVectorEnv(num_envs=1, effects=("link_elasticity",))
    substeps = env.single.plant.substeps
    assert substeps > 1 and env.frame_skip == 10 * substeps
    env.close()
    _run_identical(2, 8, effects=("link_elasticity",))


def test_crane_contact_force_on_the_wall_matches_single_envs():
    """PD control presses the element on the wall: contact force and success match bit for bit."""
    batched, sync = _pair(2)
    policies = [PDGravity(e, t_move=5.0, t_push=1.5) for e in sync.envs]  # contact at ~7 s
    obs_b, _ = batched.reset(seed=0)
    obs_s, _ = sync.reset(seed=0)
    touched, force = 0, 0.0
    for t in range(430):
        a = np.stack([p.act(o) for p, o in zip(policies, obs_s, strict=True)])
        out_b, out_s = batched.step(a), sync.step(a)
        _assert_identical(out_b, out_s, t)
        obs_s = out_s[0]
        touched += int(out_s[4]["contact"].sum())
        force = max(force, float(out_b[4]["contact_force"].max()))
    assert touched > 10 and force > 100.0  # N
    batched.close()
    sync.close()


def test_crane_seed_reproducible_and_seed_list():
    """reset(seed=s) is reproducible, equals seed=[s, s+1, ...], and envs draw different starts."""
    env = CraneAssemblyVectorEnv(num_envs=3)
    o1, _ = env.reset(seed=7)
    r1 = env.step(np.full((3, 3), 0.3))[1]
    o2, _ = env.reset(seed=[7, 8, 9])
    r2 = env.step(np.full((3, 3), 0.3))[1]
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert not np.array_equal(o1[0], o1[1])
    env.close()


def test_crane_reset_mask_resets_only_those_envs_as_a_single_env():
    """options['reset_mask'] resets the masked env like a single env; the others keep their state."""
    env = CraneAssemblyVectorEnv(num_envs=3)
    env.reset(seed=0)
    obs, *_ = env.step(np.full((3, 3), 0.5))
    mask = np.array([False, True, False])
    new, info = env.reset(seed=[None, 100, None], options={"reset_mask": mask})
    assert np.array_equal(new[[0, 2]], obs[[0, 2]])
    ref, ref_info = gym.make(CRANE).reset(seed=100)
    assert np.array_equal(new[1], ref) and info["dist"][1] == ref_info["dist"]
    assert info["_dist"].tolist() == mask.tolist()
    env.close()


def test_crane_diverged_env_truncates_like_single_env():
    """A diverging env truncates with sim_unstable and its last finite obs, then autoresets."""
    batched, sync = _pair(2)
    batched.reset(seed=1)
    sync.reset(seed=1)
    a = np.zeros((2, 3))
    _assert_identical(batched.step(a), sync.step(a), 0)
    batched.unwrapped.batch.bind("qvel")[1] = 1e12
    sync.envs[1].unwrapped.data.qvel[:] = 1e12
    out_b, out_s = batched.step(a), sync.step(a)
    _assert_identical(out_b, out_s, 1)
    assert out_b[3].tolist() == [False, True] and out_b[4]["sim_unstable"].tolist() == [False, True]
    assert np.isfinite(out_b[0]).all()
    _assert_identical(batched.step(a), sync.step(a), 2)  # env 1 autoresets


@pytest.mark.parametrize("kwargs", [{"wind": True}, {"wind": 5.0}, {"contact": True},
                                    {"effects": ("actuator_delay",)}])
def test_crane_per_substep_effects_point_to_sync(kwargs):
    """Wind, pushes and delay act per substep: the batched crane raises naming the sync mode."""
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gym.make_vec(CRANE, num_envs=2, **kwargs)
