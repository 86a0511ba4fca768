"""Effects with parameter ranges: what a diagnosis found, as plants to randomise over.

:class:`EffectRange` is plain data (JSON: a SPEC string and ``{parameter: [low, high]}``);
:meth:`EffectRange.sample` draws one effect with each ranged parameter uniform in its
interval. :func:`ranges_from_diagnosis` turns a ``simgap diagnose`` result (its effect,
location, parameters and 95 % intervals) into them, so the next RL training can be
domain-randomised over what was identified, and the next MPC given the point estimate.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from simgap.models.effects.base import Effect
from simgap.models.effects.registry import EFFECTS, make_effect
from simgap.models.effects.spec import to_spec


@dataclass(frozen=True)
class EffectRange:
    """An effect (SPEC string) whose parameters ``ranges`` are drawn uniformly.

    Args:
        spec: the effect at its point estimate, ``name:location:k=v,...``.
        ranges: ``{parameter: (low, high)}`` for the parameters to randomise.

    """

    spec: str
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        effect = make_effect(self.spec)
        names = {f.name for f in dataclasses.fields(effect)}
        for key, bounds in self.ranges.items():
            if key not in names:
                raise ValueError(f"{self.spec}: no parameter {key!r} to randomise")
            lo, hi = (float(b) for b in bounds)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f"{self.spec}: range of {key} must be finite low <= high, "
                                 f"got {bounds}")

    def sample(self, rng: np.random.Generator) -> Effect:
        """One effect, each ranged parameter uniform in its range."""
        effect = make_effect(self.spec)
        drawn = {k: float(rng.uniform(float(lo), float(hi))) for k, (lo, hi) in self.ranges.items()}
        return dataclasses.replace(effect, **drawn)

    def to_json(self) -> dict[str, Any]:
        """``{"spec": ..., "ranges": {k: [low, high]}}``."""
        return {"spec": self.spec, "ranges": {k: [float(v[0]), float(v[1])]
                                              for k, v in self.ranges.items()}}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> EffectRange:
        """The inverse of :meth:`to_json`."""
        return cls(str(obj["spec"]), {k: (float(v[0]), float(v[1]))
                                      for k, v in dict(obj.get("ranges", {})).items()})


#: Parameters that must stay >= 0 (a range is clipped there).
NON_NEGATIVE = ("coulomb", "viscous", "mass", "delay", "width", "stiffness", "damping",
                "rotor", "slip")


def ranges_from_diagnosis(result: Mapping[str, Any], robot: Any = None,
                          two_effect: bool = False) -> tuple[EffectRange, ...]:
    """The :class:`EffectRange` of each effect a diagnosis names (none for ``none``).

    Parameters without an interval are kept at their estimate; intervals are clipped to
    ``>= 0`` for the parameters of :data:`NON_NEGATIVE`.

    Raises:
        ValueError: for an effect name the registry does not know, or a bad location.

    """
    entries: Sequence[Mapping[str, Any]] = [result]
    if two_effect and "two_effect" in result:
        entries = list(result["two_effect"]["effects"])
    out = []
    for entry in entries:
        name = entry.get("effect")
        if name in ("none", "unexplained", None):
            continue
        if name not in EFFECTS:
            raise ValueError(f"diagnosis names unknown effect {name!r}; known: {sorted(EFFECTS)}")
        cls = EFFECTS[name]
        known = {f.name for f in dataclasses.fields(cls)} - {"location"}
        params = {k: float(v) for k, v in dict(entry.get("parameters") or {}).items()
                  if k in known and v is not None}
        intervals = {k: v for k, v in dict(entry.get("intervals") or {}).items()
                     if k in params and v is not None and len(v) == 2}
        for k in params:
            if k in NON_NEGATIVE:
                params[k] = max(params[k], 0.0)
        ranges = {}
        for k, (lo, hi) in intervals.items():
            lo, hi = sorted((float(lo), float(hi)))
            if k in NON_NEGATIVE:
                lo, hi = max(lo, 0.0), max(hi, 0.0)
            ranges[k] = (lo, hi)
        effect = make_effect(cls(location=str(entry.get("location")), **params), robot)
        out.append(EffectRange(to_spec(effect), ranges))
    return tuple(out)
