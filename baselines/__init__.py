"""RL and scripted baselines. Torch-free here: the SB3 code is in :mod:`simgap.baselines.sb3`."""

from simgap.baselines.evaluate import run_episodes as run_episodes
from simgap.baselines.policy import Policy as Policy
from simgap.baselines.policy import RandomPolicy as RandomPolicy

__all__ = ["Policy", "RandomPolicy", "run_episodes"]
