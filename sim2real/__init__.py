"""Sim-to-real gap diagnosis: record runs, find where the model is wrong, which effect, how far.

``diagnose`` (the pipeline, :mod:`simgap.sim2real.diagnose`; the omni robot's wheels,
:mod:`simgap.sim2real.wheels`), ``record`` (a plant run under an exciting controller),
``Dataset``/``load``/``save`` (CONTRACTS section 4 files) and the ``RecordTrajectory``
wrapper. Imported on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "Dataset": "simgap.sim2real.dataset", "load": "simgap.sim2real.dataset",
    "save": "simgap.sim2real.dataset", "diagnose": "simgap.sim2real.diagnose",
    "DiagnosisConfig": "simgap.sim2real.config",
    "ExcitingController": "simgap.sim2real.recorder", "record": "simgap.sim2real.recorder",
    "RecordTrajectory": "simgap.sim2real.wrappers",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'simgap.sim2real' has no attribute {name!r}")
