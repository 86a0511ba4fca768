"""The plants of the leaderboard: what the policies are evaluated on, by name.

A plant name is one of:

- ``nominal``: the env as registered (its nominal model);
- a section 5 effect, by name or SPEC string (``joint_friction``,
  ``payload:ee:mass=5``, ``wheel_slip``, ...): ``effects=(name,)`` with its parameters;
- ``wind=<speed>``: the env's wind at a mean speed of ``speed`` m/s (0: none);
- ``push=<scale>``: the env's default pushes (``contact=True``) with their force times
  ``scale`` (0: none). Forces are relative because the robots differ by two orders of
  magnitude in mass; each env documents its default.

Wind and push plants make the robustness curves (:func:`robustness_axis`).
"""

from __future__ import annotations

import dataclasses
from functools import cache
from typing import Any

import gymnasium as gym

from simgap.models.effects.base import NotApplicable
from simgap.models.effects.contact import Contact
from simgap.models.effects.registry import make_effect

#: Plants of a full leaderboard: the nominal env and one plant per unmodelled effect.
EFFECT_PLANTS = ("nominal", "joint_friction", "payload", "actuator_delay", "backlash",
                 "link_elasticity", "wheel_slip")
#: Robustness curves: mean wind speeds (m/s) and push-force scales.
WIND_SPEEDS = (0.0, 5.0, 10.0, 20.0)
PUSH_SCALES = (0.0, 1.0, 2.0, 4.0)


def robustness_axis(plant: str) -> tuple[str, float] | None:
    """``("wind", speed)`` or ``("push", scale)`` for a robustness plant, else ``None``."""
    for axis in ("wind", "push"):
        if plant.startswith(axis + "="):
            return axis, float(plant.split("=", 1)[1])
    return None


@cache
def default_pushes(env_id: str) -> Contact:
    """The pushes ``contact=True`` gives on ``env_id``."""
    env = gym.make(env_id, contact=True)
    try:
        return next(e for e in env.unwrapped.plant.effects if isinstance(e, Contact))
    finally:
        env.close()


def plant_kwargs(env_id: str, plant: str) -> dict[str, Any]:
    """``gym.make`` keyword arguments of ``plant`` on ``env_id``.

    Raises:
        ValueError: for a malformed name; ``NotApplicable`` (a ``ValueError``) for an
            effect that does not fit the env's robot (``wheel_slip`` on an arm), which
            :func:`applies` answers without raising.

    """
    if plant == "nominal":
        return {}
    axis = robustness_axis(plant) if "=" in plant.split(":")[0] else None
    if axis is not None:
        name, level = axis
        if not level >= 0.0:
            raise ValueError(f"plant {plant!r}: the level must be a number >= 0")
        if level == 0.0:
            return {}
        if name == "wind":
            return {"wind": level}
        push = default_pushes(env_id)
        return {"contact": dataclasses.replace(push, force=push.force * level)}
    env = gym.make(env_id)
    try:
        make_effect(plant, env.unwrapped.robot)  # raises for an effect the robot lacks
    finally:
        env.close()
    return {"effects": (plant,)}


@cache
def applies(env_id: str, plant: str) -> bool:
    """Whether ``plant`` can be built on ``env_id`` (a malformed name still raises)."""
    try:
        plant_kwargs(env_id, plant)
    except NotApplicable:
        return False
    return True
