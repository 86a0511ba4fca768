"""Effect ranges from a diagnosis, and the env that redraws its plant within them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import simgap  # noqa: F401
from simgap.models import load_robot
from simgap.models.effects.ranges import EffectRange, ranges_from_diagnosis

RANGES = [{"spec": "payload:ee:mass=3.0", "ranges": {"mass": [2.0, 4.0]}}]


def test_ranges_from_a_diagnosis_result():
    diag = {"effect": "payload", "location": "ee", "parameters": {"mass": 3.02},
            "intervals": {"mass": [2.77, 3.27]}}
    (r,) = ranges_from_diagnosis(diag, load_robot("arm6"))
    assert r.spec.startswith("payload:ee:mass=3.02") and r.ranges == {"mass": (2.77, 3.27)}
    assert EffectRange.from_json(r.to_json()) == r
    fric = {"effect": "joint_friction", "location": "q2",
            "parameters": {"coulomb": 0.5, "viscous": 2.0},
            "intervals": {"coulomb": [-0.3, 1.3], "viscous": [1.5, 2.5]}}
    (f,) = ranges_from_diagnosis(fric, load_robot("arm6"))
    assert f.ranges["coulomb"] == (0.0, 1.3)  # clipped at 0: friction cannot be negative
    assert ranges_from_diagnosis({"effect": "none"}) == ()
    assert ranges_from_diagnosis({"effect": "unexplained", "location": "q2"}) == ()
    with pytest.raises(ValueError, match="unknown effect"):
        ranges_from_diagnosis({"effect": "gremlins", "location": "q1"})


def test_effect_range_samples_within_its_interval_and_rejects_bad_ranges():
    r = EffectRange("payload:ee:mass=3.0", {"mass": (2.0, 4.0)})
    rng = np.random.default_rng(0)
    masses = [r.sample(rng).mass for _ in range(200)]
    assert 2.0 <= min(masses) and max(masses) <= 4.0 and np.std(masses) > 0.4
    with pytest.raises(ValueError, match="no parameter"):
        EffectRange("payload:ee:mass=3.0", {"stiffness": (1.0, 2.0)})
    with pytest.raises(ValueError, match="low <= high"):
        EffectRange("payload:ee:mass=3.0", {"mass": (4.0, 2.0)})


def _masses(env, episodes: int, seed: int) -> list[float]:
    out = []
    env.reset(seed=seed)
    for _ in range(episodes):
        out.append(env.unwrapped.plant.plant.effects[0].mass)
        for _ in range(3):
            env.step(np.zeros(env.action_space.shape))
        env.reset()
    return out


def test_randomized_plant_redraws_every_n_episodes_reproducibly():
    env = gym.make("simgap/RandomizedPlant-v0", env_id="simgap/Arm6Reach-v0", ranges=RANGES,
                   resample_every=2, max_episode_steps=3)
    a = _masses(env, 6, seed=1)
    assert a[0] == a[1] and a[2] == a[3] and len(set(a)) == 3
    assert all(2.0 <= m <= 4.0 for m in a)
    assert _masses(env, 6, seed=1) == a  # the same seed, the same plants
    assert _masses(env, 6, seed=2) != a
    _, _, _, truncated, _ = env.step(np.zeros(6))
    for _ in range(2):
        _, _, _, truncated, _ = env.step(np.zeros(6))
    assert truncated  # the time limit given
    env.close()


def test_randomized_plant_passes_check_env_and_rejects_bad_input():
    check_env(gym.make("simgap/RandomizedPlant-v0", env_id="simgap/Arm6Reach-v0",
                       ranges=RANGES).unwrapped)
    with pytest.raises(ValueError, match="resample_every"):
        gym.make("simgap/RandomizedPlant-v0", env_id="simgap/Arm6Reach-v0", resample_every=0)
    with pytest.raises(ValueError, match="as ranges"):
        gym.make("simgap/RandomizedPlant-v0", env_id="simgap/Arm6Reach-v0",
                 effects=("payload",))
