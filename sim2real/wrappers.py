"""``RecordTrajectory``: a Gymnasium wrapper that writes any simgap env run as a dataset."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np

from simgap.sim2real.dataset import Dataset, save


class RecordTrajectory(gym.Wrapper):
    """Record measured ``q, qd`` and commanded torques of a simgap env, one file per episode.

    Each row is taken before a step (the encoders' reading, through the plant's sensor
    effects) with the torque ``action * effort`` applied during that step, at the env's
    rate ``1 / env.dt``. On reset and on close the finished episode is written to
    ``{folder}/{prefix}-{k:04d}.npz`` (CONTRACTS section 4).

    Args:
        env: a simgap env (it must expose ``unwrapped.plant`` and ``unwrapped.robot``).
        folder: output folder, created if needed.
        prefix: file name prefix.

    """

    def __init__(self, env: gym.Env, folder: str | os.PathLike[str], prefix: str = "run") -> None:
        super().__init__(env)
        base = env.unwrapped
        if not hasattr(base, "plant") or not hasattr(base, "robot"):
            raise ValueError("RecordTrajectory needs a simgap env (with .plant and .robot)")
        self.folder = os.fspath(folder)
        self.prefix = prefix
        self.episode = 0
        self.paths: list[str] = []
        self._rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def _flush(self) -> None:
        if len(self._rows) >= 3:
            base = self.env.unwrapped
            q, qd, u, ee = (np.array(x) for x in zip(*self._rows, strict=True))
            t = np.arange(len(q)) * float(base.dt)
            meta = {"source": "simgap.sim2real.RecordTrajectory",
                    "robot_params": base.robot.overrides(), "env": str(self.env.spec.id)
                    if self.env.spec else type(base).__name__,
                    "effects": [e.name for e in base.plant.effects], "episode": self.episode}
            ds = Dataset(base.robot.name, t, q, qd, u, ee, meta)
            path = os.path.join(self.folder, f"{self.prefix}-{self.episode:04d}.npz")
            save(ds, path)
            self.paths.append(path)
            self.episode += 1
        self._rows = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Write the previous episode (if any) and start a new one."""
        self._flush()
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Record the reading and the torque, then step."""
        base = self.env.unwrapped
        q, qd = base.plant.measure()
        ee = base.data.xpos[base.model.body("ee").id].copy()
        a = np.clip(np.asarray(action, float), -1.0, 1.0)
        self._rows.append((q, qd, a * base.robot.effort, ee))
        return self.env.step(action)

    def close(self) -> None:
        """Write the last episode and close the env."""
        self._flush()
        super().close()
