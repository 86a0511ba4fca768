"""Effect names (CONTRACTS section 5) to classes, and the env's ``effects=/wind=/contact=`` resolver."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from simgap.models.effects.base import Effect
from simgap.models.robot import Robot

#: name -> Effect subclass. Filled in by the effect modules.
EFFECTS: dict[str, type[Effect]] = {}


def resolve(
    robot: Robot,
    effects: Sequence[str | Effect] = (),
    wind: Any = None,
    contact: Any = None,
) -> tuple[Effect, ...]:
    """Turn an env's ``effects``, ``wind`` and ``contact`` arguments into effect objects.

    Raises:
        ValueError: naming an unknown effect or a bad argument.
    """
    out: list[Effect] = []
    for e in effects:
        if isinstance(e, Effect):
            out.append(e)
        elif isinstance(e, str) and e in EFFECTS:
            out.append(EFFECTS[e]())
        else:
            raise ValueError(f"unknown effect {e!r}; known: {sorted(EFFECTS)}")
    if wind is not None or contact is not None:
        raise ValueError("wind and contact are not implemented yet")
    for e in out:
        e.validate(robot)
    return tuple(out)
