"""The batched OmniDualArmCarry env (``envs/omni_vector.py``) against SyncVectorEnv."""

import gymnasium as gym
import numpy as np
import pytest

import simgap  # noqa: F401  (registers the envs)
from simgap.envs.omni_vector import OmniDualArmCarryVectorEnv

OMNI = "simgap/OmniDualArmCarry-v0"


def _identical(out_b, out_s, t):
    for name, u, v in zip(("obs", "reward", "terminated", "truncated"), out_b[:4], out_s[:4],
                          strict=True):
        assert np.array_equal(u, v), f"{name} at step {t}: max diff {np.abs(u - v).max()}"
    info_b, info_s = out_b[4], out_s[4]
    assert set(info_b) == set(info_s), f"info keys at step {t}: {set(info_b) ^ set(info_s)}"
    for key, v in info_s.items():
        b = np.asarray(info_b[key])
        assert b.dtype == v.dtype and b.shape == v.shape, (key, b.dtype, v.dtype)
        assert np.array_equal(b, v, equal_nan=v.dtype.kind == "f"), f"info {key!r} step {t}"


@pytest.mark.parametrize("kwargs", [{}, {"effects": ("wheel_slip",)}], ids=["nominal", "rollers"])
def test_batched_carry_equals_sync_bit_for_bit_through_drops(kwargs):
    """Random torques drop the box (terminated) and autoreset every env several times:
    observations, rewards, flags and infos equal SyncVectorEnv's bit for bit."""
    n = 3
    batched = gym.make_vec(OMNI, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(OMNI, num_envs=n, vectorization_mode="sync", **kwargs)
    assert isinstance(batched, OmniDualArmCarryVectorEnv)
    obs_b, info_b = batched.reset(seed=5)
    obs_s, info_s = sync.reset(seed=5)
    _identical((obs_b, 0, 0, 0, info_b), (obs_s, 0, 0, 0, info_s), -1)
    rng = np.random.default_rng(0)
    ends = 0
    for t in range(60):
        a = rng.uniform(-0.3, 0.3, (n, 17))
        out_b, out_s = batched.step(a), sync.step(a)
        _identical(out_b, out_s, t)
        ends += int(out_s[2].sum())
    assert ends >= n  # every env dropped its box at least once
    batched.close()
    sync.close()


def test_results_do_not_depend_on_thread_count():
    outs = []
    for nthread in (1, 2):
        env = OmniDualArmCarryVectorEnv(num_envs=2, nthread=nthread)
        env.reset(seed=1)
        outs.append(env.step(np.full((2, 17), 0.1))[0])
        env.close()
    assert np.array_equal(*outs)


@pytest.mark.parametrize("kwargs", [{"wind": 3.0}, {"contact": True},
                                    {"effects": ("actuator_delay",)}])
def test_what_the_batch_cannot_run_points_to_sync(kwargs):
    with pytest.raises(ValueError, match="sync"):
        OmniDualArmCarryVectorEnv(num_envs=2, **kwargs)
