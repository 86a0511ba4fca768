"""The scripted reference controller (tests/omni_controller.py) on OmniDualArmCarry-v0.

20 episodes per variant, seeds 100-119; writes results/omni/scripted_carry.json.
Run from the repository root: ``.venv/bin/python results/omni/scripted_carry.py``.
"""

import sys

import gymnasium as gym

sys.path.insert(0, "tests")
import simgap  # noqa: E402, F401  (registers the ids)
from omni_controller import ScriptedCarry  # noqa: E402

from simgap.files import write_json  # noqa: E402

VARIANTS = (("nominal", {}), ("wheel_slip", {"effects": ("wheel_slip",)}),
            ("pushes", {"contact": True}))

rows = []
for name, kwargs in VARIANTS:
    success = dropped = 0
    for seed in range(100, 120):
        env = gym.make("simgap/OmniDualArmCarry-v0", **kwargs)
        obs, _ = env.reset(seed=seed)
        controller = ScriptedCarry(env.unwrapped)
        reached = False
        for _ in range(400):
            obs, _, terminated, truncated, info = env.step(controller.act(obs))
            reached = reached or info["is_success"]
            if terminated or truncated:
                break
        success += reached
        dropped += info["dropped"]
    rows.append({"variant": name, "episodes": 20, "success": success, "dropped": dropped})
    print(rows[-1])
write_json("results/omni/scripted_carry.json", rows, indent=1)
