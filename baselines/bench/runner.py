"""Run the leaderboard's jobs, resumably, on a backend (here, local processes, or Ray).

:func:`run_bench` skips every cell with a final record, runs the remaining jobs (each
trains or builds its policy once, then evaluates it on its missing plants) and writes
each record as it arrives, so an interrupted run loses at most the cells in flight. A
cell that raises is recorded as ``error`` (the exception and where it was raised) and the
rest go on; the next run retries it. ``backend="ray"`` sends each job to a Ray cluster
(``ray.init(address=...)``; ``None`` starts a local one): the workers return their records
and this process writes them, so the cluster needs no shared results folder (the RL runs
are written under ``work`` on whichever machine trains them); ``backend="process"`` runs
the jobs in local processes.
"""

from __future__ import annotations

import time
import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from simgap.backends import imap_unordered
from simgap.baselines.bench.metrics import EpisodeMeter
from simgap.baselines.bench.plants import applies, plant_kwargs
from simgap.baselines.bench.spec import TRAINED, BenchSpec, Job
from simgap.baselines.bench.store import Store

#: Per-episode keys kept in a cell's record (and averaged in its summary).
EPISODE_KEYS = ("seed", "return", "success", "final_error", "energy", "violation", "unstable",
                "act_ms", "steps")


def _summary(rows: list[dict[str, Any]]) -> dict[str, float]:
    return {k: float(np.mean([float(r[k]) for r in rows])) for k in EPISODE_KEYS
            if k != "seed" and all(k in r for r in rows)}


def _identity(job: Job, plant: str) -> dict[str, Any]:
    """The fields that name a cell in its record."""
    return {"env": job.env, "method": job.method, "seed": job.seed, "plant": plant,
            "key": job.key(plant), "settings": job.settings()}


def _failed(job: Job, plant: str, error: str) -> dict[str, Any]:
    """The record of a crashed cell."""
    return {**_identity(job, plant), "status": "error", "error": error}


def evaluate_cell(job: Job, plant: str, work: Path, trained: dict[str, Any] | None
                  ) -> dict[str, Any]:
    """The record of one cell: the job's policy on ``plant``, ``spec.episodes`` episodes."""
    from simgap.baselines.bench.methods import Unsupported, policy_maker
    from simgap.baselines.evaluate import run_episodes

    base = _identity(job, plant)
    t0 = time.perf_counter()
    try:
        kwargs = plant_kwargs(job.env, plant)
        if job.spec.max_episode_steps is not None:
            kwargs["max_episode_steps"] = job.spec.max_episode_steps
        make, built = policy_maker(job, plant, work, trained)
        rows = run_episodes(job.env, make, job.spec.episodes, job.spec.eval_seed,
                            env_kwargs=kwargs, progress=False, meter=EpisodeMeter)
    except Unsupported as err:
        return {**base, "status": "unsupported", "error": str(err)}
    except Exception as err:  # noqa: BLE001  (a crashed cell is recorded; the rest go on)
        where = traceback.extract_tb(err.__traceback__)[-1]
        return {**_failed(job, plant, f"{type(err).__name__}: {err}"),
                "at": f"{where.filename}:{where.lineno}"}
    episodes = [{k: r[k] for k in EPISODE_KEYS if k in r} for r in rows]
    return {**base, "status": "ok", **built, "summary": _summary(episodes),
            "episodes": episodes, "wall_s": time.perf_counter() - t0}


def run_job(job: Job, plants: list[str], work: Path,
            sink: Callable[[str, dict[str, Any]], None] | None = None
            ) -> list[tuple[str, dict[str, Any]]]:
    """Build ``job``'s policy (train it) and evaluate it on ``plants``.

    Args:
        job: the policy.
        plants: the plants still missing.
        work: the folder of the RL runs.
        sink: called with each cell's record as soon as it exists (the serial backend
            writes it there); the records are also returned.

    """
    out: list[tuple[str, dict[str, Any]]] = []
    trained = None
    if job.method in TRAINED:
        from simgap.baselines.bench.methods import train

        try:
            trained = train(job, work)
        except Exception as err:  # noqa: BLE001  (recorded on every plant of the job)
            for plant in plants:
                rec = _failed(job, plant, f"training failed: {type(err).__name__}: {err}")
                out.append((plant, rec))
                if sink is not None:
                    sink(plant, rec)
            return out
    for plant in plants:
        rec = evaluate_cell(job, plant, work, trained)
        out.append((plant, rec))
        if sink is not None:
            sink(plant, rec)
    return out


def pending(spec: BenchSpec, store: Store) -> list[tuple[Job, list[str]]]:
    """Every job with the plants it still lacks (those its robot can have).

    A plant that no env of the run can have (``wheel_slip`` without the omni robot, or a
    misspelt location) is skipped with a warning naming it.
    """
    for plant in dict.fromkeys(p for e in spec.envs for p in spec.plants_of(e)):
        if not any(applies(e, plant) for e in spec.envs if plant in spec.plants_of(e)):
            warnings.warn(f"plant {plant!r} fits none of the envs {list(spec.envs)}; skipped",
                          stacklevel=2)
    todo = []
    for job in spec.jobs():
        plants = [p for p in spec.plants_of(job.env)
                  if applies(job.env, p) and not store.done(job, p)]
        if plants:
            todo.append((job, plants))
    return todo


def _run_job_args(args: tuple[Job, list[str], Path]) -> list[tuple[str, dict[str, Any]]]:
    return run_job(*args)


def run_bench(spec: BenchSpec, out: Path, work: Path, backend: str = "serial",
              address: str | None = None, progress: bool = True, workers: int = 2
              ) -> dict[str, int]:
    """Run every missing cell of ``spec``; records go to ``out/leaderboard/cells``.

    Returns:
        Counts of the cells run now by status, plus ``skipped`` (already final).

    Args:
        spec: what to run.
        out: results folder.
        work: folder of the RL runs.
        backend: ``serial``, ``process`` or ``ray`` (:mod:`simgap.backends`).
        address: the Ray cluster (``ray`` only; ``None`` starts a local one).
        progress: show a progress bar.
        workers: processes of the ``process`` backend.

    Raises:
        ValueError: for an unknown backend, or ray missing.

    """
    store = Store(Path(out) / "leaderboard")
    todo = pending(spec, store)
    total = sum(len(p) for _, p in todo)
    every = sum(1 for job in spec.jobs() for p in spec.plants_of(job.env)
                if applies(job.env, p))
    counts = {"skipped": every - total, "ok": 0, "error": 0, "unsupported": 0}
    bar = tqdm(total=total, desc="simgap bench", unit="cell", disable=not progress)

    def sink(job: Job, plant: str, rec: dict[str, Any]) -> None:
        store.write(job, plant, rec)
        counts[rec["status"]] = counts.get(rec["status"], 0) + 1
        bar.set_postfix_str(f"{job.slug} {plant}: {rec['status']}", refresh=False)
        bar.update(1)

    try:
        if backend == "serial":  # each cell written as soon as it exists
            for job, plants in todo:
                run_job(job, plants, work, lambda p, r, job=job: sink(job, p, r))
        else:  # the workers return their records; this process writes them
            jobs = [(job, plants, work) for job, plants in todo]
            for (job, plants, _), records, failure in imap_unordered(
                    _run_job_args, jobs, backend, workers, address):
                if records is None:
                    records = [(p, _failed(job, p, f"worker failed: {failure}")) for p in plants]
                for plant, rec in records:
                    sink(job, plant, rec)
    finally:
        bar.close()
    return counts
