"""``actuator_delay``: commands reach the joints a fixed time late (dead time)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from simgap.models.effects.base import Effect, EffectRuntime, joint_locations

if TYPE_CHECKING:
    from simgap.models.robot import Robot


@dataclass(frozen=True)
class ActuatorDelay(Effect):
    """A pure dead time between the commanded input and the joint torque/force.

    The delay is applied at physics-substep resolution: it is rounded to a whole number
    ``k = round(delay / model.opt.timestep)`` of substeps (arm6: 2 ms), so it does not
    depend on the env's ``frame_skip``. Commands "sent" before the episode are zero.

    Args:
        location: a controlled joint, or ``"all"``.
        delay: dead time, s (>= 0).

    """

    name: ClassVar[str] = "actuator_delay"
    location: str = "all"
    delay: float = 0.01

    def validate(self, robot: Robot) -> None:
        """Check the joint exists and the delay is finite and >= 0."""
        super().validate(robot)
        joint_locations(self, robot)
        if self.delay < 0:
            raise ValueError(f"{self.name}: delay must be >= 0, got {self.delay}")

    def runtime(self, model: mujoco.MjModel, robot: Robot) -> EffectRuntime | None:
        """A ring buffer of ``k`` substeps on the delayed actuators (none when ``k = 0``)."""
        steps = int(round(self.delay / model.opt.timestep))
        if steps == 0:
            return None
        joints = joint_locations(self, robot)
        return DelayRuntime(
            np.array([robot.joint_names.index(j) for j in joints]),
            np.array([model.actuator(j).id for j in joints]),
            steps,
        )


class DelayRuntime(EffectRuntime):
    """Ring buffer of past commands, one row per physics substep.

    Args:
        cmd_idx: positions of the delayed actuators in the command vector.
        act_ids: their ids in ``data.ctrl``.
        steps: the delay in substeps (>= 1).

    """

    def __init__(self, cmd_idx: np.ndarray, act_ids: np.ndarray, steps: int) -> None:
        self.cmd_idx = cmd_idx
        self.act_ids = act_ids
        self.steps = steps
        self._buf = np.zeros((steps, len(act_ids)))
        self._head = 0
        self._cmd = np.zeros(len(act_ids))

    def reset(self, rng: np.random.Generator) -> None:
        """Empty the pipeline: the first ``k`` substeps of an episode get zero input."""
        self._buf[:] = 0.0
        self._head = 0
        self._cmd[:] = 0.0

    def ctrl(self, u: np.ndarray) -> np.ndarray:
        """Remember the new command; it enters the pipeline at the next substeps."""
        self._cmd = np.asarray(u, float)[self.cmd_idx].copy()
        return u

    def before_substep(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Apply the command of ``k`` substeps ago and push the current one."""
        out = self._buf[self._head].copy()
        self._buf[self._head] = self._cmd
        self._head = (self._head + 1) % self.steps
        data.ctrl[self.act_ids] = out
