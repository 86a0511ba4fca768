"""The command-line SPEC string of an effect: ``name[:location][:k=v,k=v]``.

Examples: ``joint_friction:q2:coulomb=4,viscous=0.9``, ``actuator_delay:all:delay=0.01``,
``payload:ee:mass=2``, ``wind:world:speed=8,turbulence=0.3``, ``payload:mass=2`` (default
location), ``backlash`` (all defaults), ``joint_elasticity:q2:stiffness=2e4,damping=20,rotor=0.05``.
:func:`to_spec` writes every parameter, with ``repr`` floats, so ``parse_spec(to_spec(e)) == e``
exactly.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import TYPE_CHECKING, Any

from simgap.models.effects.base import Effect

if TYPE_CHECKING:
    from simgap.models.robot import Robot

_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _convert(effect_name: str, key: str, text: str, hint: Any) -> Any:
    """Parse ``text`` as a value of type ``hint`` (float, int, bool, str, or ``X | None``)."""
    args = typing.get_args(hint)
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        if text.lower() == "none" and type(None) in args:
            return None
        hint = next(a for a in args if a is not type(None))
    try:
        if hint is bool:
            if text.lower() in _TRUE:
                return True
            if text.lower() in _FALSE:
                return False
            raise ValueError
        if hint is int:
            return int(text)
        if hint is float:
            return float(text)
        return text
    except ValueError:
        raise ValueError(
            f"{effect_name}: parameter {key}={text!r} is not a valid {hint.__name__}"
        ) from None


def _format(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def parse_spec(text: str, robot: Robot | None = None) -> Effect:
    """Build the effect a SPEC string describes (validated against ``robot`` if given).

    Raises:
        ValueError: for a malformed string, an unknown effect name, location or parameter,
            or a value of the wrong type.

    """
    from simgap.models.effects.registry import EFFECTS

    parts = [p.strip() for p in text.strip().split(":")]
    if not parts[0] or len(parts) > 3:
        raise ValueError(f"bad effect spec {text!r}; expected name[:location][:k=v,k=v]")
    name = parts[0]
    if name not in EFFECTS:
        raise ValueError(f"unknown effect {name!r} in {text!r}; known: {sorted(EFFECTS)}")
    cls = EFFECTS[name]
    location, params = None, ""
    if len(parts) == 2:
        if "=" in parts[1]:
            params = parts[1]
        else:
            location = parts[1]
    elif len(parts) == 3:
        location, params = parts[1] or None, parts[2]
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name != "location"]
    kwargs: dict[str, Any] = {}
    for item in filter(None, (p.strip() for p in params.split(","))):
        key, sep, value = (s.strip() for s in item.partition("="))
        if not sep or not key:
            raise ValueError(f"{name}: bad parameter {item!r} in {text!r}; expected k=v")
        if key not in names:
            raise ValueError(f"{name}: unknown parameter {key!r}; known: {names}")
        if key in kwargs:
            raise ValueError(f"{name}: parameter {key!r} given twice")
        kwargs[key] = _convert(name, key, value, hints[key])
    if location is not None:
        kwargs["location"] = location
    effect = cls(**kwargs)
    if robot is not None:
        effect.validate(robot)
    return effect


def to_spec(effect: Effect) -> str:
    """The SPEC string of ``effect``: name, location and every parameter (exact floats)."""
    items = [f"{key}={_format(value)}" for key, value in effect.parameters().items()]
    out = f"{effect.name}:{effect.location}"
    return f"{out}:{','.join(items)}" if items else out
