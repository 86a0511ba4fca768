"""``sensor_bias``: a constant offset on the position encoders."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from simgap.models.effects.base import Effect, EffectRuntime, joint_index, joint_locations

if TYPE_CHECKING:
    from simgap.models.robot import Robot


@dataclass(frozen=True)
class SensorBias(Effect):
    """The encoder of a joint (or of ``all`` joints) reads ``q + bias``; velocities are exact.

    Args:
        location: a controlled joint, or ``"all"``.
        bias: offset, rad (m for a slide).

    """

    name: ClassVar[str] = "sensor_bias"
    location: str = "all"
    bias: float = 0.005

    def validate(self, robot: Robot) -> None:
        """Check the joint exists and the bias is finite."""
        super().validate(robot)
        joint_locations(self, robot)

    def runtime(self, model: mujoco.MjModel, robot: Robot) -> EffectRuntime | None:
        """An offset vector over the controlled joints (actuator order)."""
        offset = np.zeros(len(robot.joint_names))
        offset[joint_index(robot, joint_locations(self, robot))] = self.bias
        return BiasRuntime(offset)


class BiasRuntime(EffectRuntime):
    """Adds a fixed offset (actuator order) to the measured positions.

    Args:
        offset: per-joint offset, rad or m.

    """

    def __init__(self, offset: np.ndarray) -> None:
        self.offset = offset

    def measure(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(q + offset, qd)``."""
        return q + self.offset, qd
