"""The effect interface shared by envs (plants), the recorder and the diagnosis.

An :class:`Effect` is a frozen dataclass (SI parameters, a ``location``) that turns the
nominal model into a plant in up to two ways:

* :meth:`Effect.edit_spec` edits the ``MjSpec`` before compiling (payload mass, joint
  friction, an extra backlash or elastic joint): zero cost per step.
* :meth:`Effect.runtime` returns an :class:`EffectRuntime` for what must happen every
  control step (actuator delay, sensor bias, wind and push forces). Runtimes are
  vectorised over joints with numpy; there are no per-joint Python loops.

Effect names and parameters follow CONTRACTS section 5.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

if TYPE_CHECKING:
    from simgap.models.robot import Robot


class EffectRuntime:
    """Per-episode state of an effect; every hook is optional (identity by default).

    Hooks run in this order each control step: :meth:`ctrl` on the commanded input,
    :meth:`before_substep` before each ``mj_step``, :meth:`measure` on the readings.
    """

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode, drawing any randomness from ``rng``."""

    def ctrl(self, u: np.ndarray) -> np.ndarray:
        """Map the commanded actuator input (N m / N) to what reaches the joints."""
        return u

    def before_substep(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Apply forces (``data.xfrc_applied``/``qfrc_applied``) before one ``mj_step``."""

    def measure(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map true positions/velocities (actuator order) to what the sensors report."""
        return q, qd


@dataclass(frozen=True)
class Effect:
    """Base class of an unmodelled effect: a name, a location, SI parameters."""

    name: ClassVar[str] = "none"
    location: str = "-"

    def validate(self, robot: Robot) -> None:
        """Raise ``ValueError`` naming the problem if the effect does not fit ``robot``."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float | int) and not np.isfinite(v):
                raise ValueError(f"{self.name}: parameter {f.name} must be finite, got {v}")

    def edit_spec(self, spec: mujoco.MjSpec, robot: Robot) -> None:
        """Edit the model before it is compiled (default: nothing)."""

    def runtime(self, model: mujoco.MjModel, robot: Robot) -> EffectRuntime | None:
        """Per-step behaviour on the compiled ``model`` (default: none)."""
        return None

    def parameters(self) -> dict[str, float]:
        """The effect's parameters (everything but ``location``) as a dict."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "location"}
