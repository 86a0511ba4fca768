"""The effect interface shared by envs (plants), the recorder and the diagnosis.

An :class:`Effect` is a frozen dataclass (SI parameters, a ``location``) that turns the
nominal model into a plant in up to three ways:

* :meth:`Effect.plant_robot` replaces the robot the plant is built from (``link_elasticity``:
  the crane's last link as a flexible beam); the controlled joints keep their names.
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


class NotApplicable(ValueError):
    """The effect does not fit this robot: a robot without that part, a location it lacks.

    A ``ValueError``, so callers that only check input see one clear error; the leaderboard
    catches it to skip a plant that a robot cannot have (``wheel_slip`` on an arm).
    """


class EffectRuntime:
    """Per-episode state of an effect; every hook is optional (identity by default).

    Hooks run in this order each control step: :meth:`ctrl` on the commanded input,
    :meth:`before_step` once, :meth:`before_substep` before each ``mj_step``,
    :meth:`measure` on the readings.
    """

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode, drawing any randomness from ``rng``."""

    def ctrl(self, u: np.ndarray) -> np.ndarray:
        """Map the commanded actuator input (N m / N) to what reaches the joints."""
        return u

    def before_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Set forces held over the control step's substeps (``data.qfrc_applied``)."""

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

    def plant_robot(self, robot: Robot) -> Robot:
        """The robot the plant is built from (default: ``robot`` itself).

        An effect that changes the model's structure beyond what editing the spec can do
        cleanly (``link_elasticity``: the last link becomes a many-segment beam) returns a
        new robot here. It must keep the controlled joints' names and the ``ee`` body.
        :class:`~simgap.models.effects.Plant` applies it before :meth:`edit_spec`.
        """
        return robot

    def edit_spec(self, spec: mujoco.MjSpec, robot: Robot) -> None:
        """Edit the model before it is compiled (default: nothing)."""

    def runtime(self, model: mujoco.MjModel, robot: Robot) -> EffectRuntime | None:
        """Per-step behaviour on the compiled ``model`` (default: none)."""
        return None

    def parameters(self) -> dict[str, float]:
        """The effect's parameters (everything but ``location``) as a dict."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "location"}


def joint_locations(effect: Effect, robot: Robot, allow_all: bool = True) -> tuple[str, ...]:
    """The controlled joints an effect's ``location`` names (``"all"``: every one).

    Raises:
        ValueError: if the location is not a controlled joint of ``robot`` (or ``"all"``).

    """
    if allow_all and effect.location == "all":
        return robot.joint_names
    if effect.location not in robot.joint_names:
        allowed = ["all", *robot.joint_names] if allow_all else list(robot.joint_names)
        raise NotApplicable(
            f"{effect.name}: unknown joint {effect.location!r} for robot {robot.name!r}; "
            f"choose one of {allowed}"
        )
    return (effect.location,)


#: Mass (kg) and inertia (kg m^2) of a motor's rotor body itself: its real inertia is the
#: joint armature; the body only needs a non-zero mass to be a moving body in MuJoCo.
_ROTOR_BODY_MASS, _ROTOR_BODY_INERTIA = 1e-3, 1e-6


def split_motor_link(spec: mujoco.MjSpec, jname: str, rotor: float,
                     tendon_name: str) -> mujoco.MjsTendon:
    """Give joint ``jname`` a motor side: the encoder reads the motor, the link is coupled.

    The joint is renamed ``<jname>_link``; a rotor body, a sibling of the link's body at
    the same place, gets a new joint ``jname`` (same type, axis, anchor; armature
    ``rotor``), so actuators and encoders that name ``jname`` now act on the motor side.

    Returns:
        A new fixed tendon of length ``q_motor - q_link``, for the caller to make a spring
        or a limited play.

    """
    link_joint = spec.joint(jname)
    body = link_joint.parent
    link_joint.name = f"{jname}_link"
    rotor_body = body.parent.add_body(
        name=f"{body.name}_{jname}_rotor", pos=np.array(body.pos), quat=np.array(body.quat),
    )
    rotor_body.explicitinertial = True
    rotor_body.mass = _ROTOR_BODY_MASS
    rotor_body.ipos = np.zeros(3)
    rotor_body.inertia = np.full(3, _ROTOR_BODY_INERTIA)
    rotor_body.add_joint(
        name=jname, type=link_joint.type, axis=np.array(link_joint.axis),
        pos=np.array(link_joint.pos), armature=float(rotor),
        limited=mujoco.mjtLimited.mjLIMITED_FALSE,
    )
    tendon = spec.add_tendon(name=tendon_name)
    tendon.wrap_joint(jname, 1.0)
    tendon.wrap_joint(f"{jname}_link", -1.0)
    return tendon


def joint_index(robot: Robot, joints: tuple[str, ...]) -> np.ndarray:
    """Positions of ``joints`` in actuator order (``robot.joint_names``)."""
    return np.array([robot.joint_names.index(j) for j in joints], dtype=int)


def check_body(effect: Effect, robot: Robot) -> None:
    """Raise ``ValueError`` unless the effect's ``location`` is a (moving) body of ``robot``."""
    bodies = list(robot.link_names)
    if effect.location not in bodies:
        raise NotApplicable(
            f"{effect.name}: unknown body {effect.location!r} for robot {robot.name!r}; "
            f"choose one of {bodies}"
        )


def check_world(effect: Effect) -> None:
    """Raise ``ValueError`` unless the effect's ``location`` is ``"world"``."""
    if effect.location != "world":
        raise ValueError(f"{effect.name}: location must be 'world', got {effect.location!r}")
