"""``simgap bench``: the leaderboard of MPC against RL on every env, nominal and plants.

Modules: :mod:`.spec` (what a run covers), :mod:`.plants` (plant names), :mod:`.methods`
(how each method gets its policy), :mod:`.metrics` (per-episode measures), :mod:`.runner`
(resumable execution, serial or Ray), :mod:`.store` (cell records), :mod:`.stats` (IQM and
bootstrap intervals), :mod:`.report` (tables and plots).
"""

from simgap.baselines.bench.runner import run_bench
from simgap.baselines.bench.spec import BenchSpec, smoke_spec

__all__ = ["BenchSpec", "run_bench", "smoke_spec"]
