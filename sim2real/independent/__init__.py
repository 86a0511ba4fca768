"""Runs made independently of simgap's recorder and effects library: the main benchmark.

``cases`` (what a run is), ``plant`` (the "real" machine, raw ``mujoco``), ``control``
(references, controllers), ``sensing`` (encoders, velocities, ``ee``), ``generate`` (one
run), ``yardstick`` (whether its effects are detectable, from the plant itself) and
``benchmark`` (``simgap sim2real independent``: diagnose, score, summarise).
"""

from simgap.sim2real.independent.cases import Case, Injected, draw_case, nominal
from simgap.sim2real.independent.generate import generate

__all__ = ["Case", "Injected", "draw_case", "generate", "nominal"]
