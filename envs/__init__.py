"""simgap's Gymnasium environments: ``simgap/Arm6Reach-v0``, ``Arm6Track-v0``, ``CraneAssembly-v0``.

This package is imported on ``import simgap`` and must stay light: the env classes are
loaded only when used (``gym.make`` or attribute access below).
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "Arm6ReachEnv": "simgap.envs.arm6_reach_v0",
    "Arm6TrackEnv": "simgap.envs.arm6_track_v0",
    "CraneAssemblyEnv": "simgap.envs.crane_assembly_v0",
    "SimgapEnv": "simgap.envs.base",
}

__all__ = ["Arm6ReachEnv", "Arm6TrackEnv", "CraneAssemblyEnv", "SimgapEnv"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
