"""How the diagnosis writes numbers: to the digits their interval supports, JSON-ready."""

from __future__ import annotations

from typing import Any

import numpy as np


def round_to_interval(value: float, interval: tuple[float, float] | None) -> float:
    """``value`` rounded to the digits its 95 % interval supports (two of the half-width)."""
    if interval is None or not np.isfinite(value):
        return float(value)
    half = 0.5 * abs(interval[1] - interval[0])
    if not np.isfinite(half) or half <= 0:
        return float(f"{value:.6g}")
    digits = int(np.floor(np.log10(half))) - 1
    return float(round(value, -digits))


def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays turned into Python ones (JSON-ready)."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
