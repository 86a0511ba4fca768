"""How each leaderboard method gets its policy for a cell.

- ``mpc``: :func:`simgap.mpc.factory.make_mpc` on the nominal model.
- ``mpc_identified``: for each plant, a run of the plant is recorded (the recorder's
  exciting controller, ``record_seconds`` long, seed 0, the noise of ``simgap sim2real
  check``) and diagnosed as a user's file would be; the MPC's model then carries what the
  diagnosis names (:mod:`simgap.mpc.identified`). Where the diagnosis names nothing, this
  is the nominal MPC. Robots whose OCP takes no effects (crane, omni) report the cell as
  ``unsupported``, with the reason.
- ``ppo``, ``sac``, ``rslrl_ppo``: trained on the nominal env with ``simgap train``'s code
  and config files (``baselines/configs/``), ``steps[method]`` env steps, then loaded as a
  deterministic policy. A run interrupted mid-training resumes from its last checkpoint.
- ``rl_identified``: the diagnosis closes the loop for learning: for each plant,
  ``identified_algo`` (default rsl-rl PPO) is trained again, with the same budget and seed,
  on the nominal env plus the effect the diagnosis of that plant names, its parameters
  drawn within their 95 % intervals (``simgap/RandomizedPlant-v0``), and evaluated on the
  plant, beside ``identified_algo`` trained on the nominal env. Where the diagnosis names
  nothing it is that nominal policy.
- ``random``: uniform random actions (the floor).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym

from simgap.baselines.bench.plants import plant_kwargs
from simgap.baselines.bench.spec import TRAINED, Job
from simgap.baselines.bench.store import safe_name as _safe
from simgap.baselines.policy import Policy, RandomPolicy
from simgap.baselines.runs import atomic_write_text
from simgap.sim2real.check import NOISE_Q, NOISE_QD  # the recorded runs' encoder noise


class Unsupported(ValueError):
    """The method cannot run on this env or plant (recorded as such, never retried)."""


def run_dir(job: Job, root: Path) -> Path:
    """The folder of a trained job's run (checkpoints, config.json, the final model)."""
    return root / "runs" / f"{job.slug}-{job.key('train')}"


def _train_run(out: Path, env_id: str, algo: str, steps: int, seed: int,
               env_kwargs: dict[str, Any], progress: bool, **extra: Any) -> dict[str, Any]:
    """Train ``algo`` into ``out`` (resuming a checkpoint there); the run's ``trained.json``.

    A finished run is read back from ``trained.json`` and not trained again.
    """
    marker = out / "trained.json"
    if marker.is_file():
        return json.loads(marker.read_text())
    from simgap.baselines.cli import rl_module
    from simgap.baselines.runs import TrainArgs

    module = rl_module("rslrl" if algo == "rslrl_ppo" else "sb3")
    resume = module.latest_checkpoint(out) is not None
    args = TrainArgs(env_id=env_id, algo=algo, steps=steps, seed=seed, out=out, resume=resume,
                     env_kwargs=env_kwargs, progress_bar=progress)
    t0 = time.perf_counter()
    model = module.train(args)
    info = {"model": str(model), "train_s": time.perf_counter() - t0, "resumed": resume,
            "steps": steps, **extra}
    atomic_write_text(marker, json.dumps(info, indent=2) + "\n")
    return info


def _limit(job: Job) -> dict[str, Any]:
    """The smoke run's shorter episodes as ``gym.make`` arguments (else none)."""
    if job.spec.max_episode_steps is None:
        return {}
    return {"max_episode_steps": job.spec.max_episode_steps}


def train(job: Job, root: Path, progress: bool = False) -> dict[str, Any]:
    """Train (or finish training) ``job``'s policy; returns ``model`` path and ``train_s``."""
    return _train_run(run_dir(job, root), job.env, job.method, job.steps,
                      job.seed, _limit(job), progress)


def _robot_of(env_id: str) -> tuple[str, str]:
    """``(OCP family, robot name)`` of ``env_id``."""
    from simgap.mpc.factory import env_kind

    env = gym.make(env_id)
    try:
        return env_kind(env), env.unwrapped.robot.name
    finally:
        env.close()


def diagnosis_of(job: Job, plant: str, work: Path | None = None) -> dict[str, Any]:
    """``simgap diagnose``'s result on a recorded run of ``plant`` (cached under ``work``).

    The run is the recorder's exciting controller on the plant, ``record_seconds`` long,
    seed 0, with the noise of ``simgap sim2real check``; the diagnosis is told nothing else.

    Raises:
        Unsupported: for a robot the recorder and diagnosis do not cover (omni).

    """
    from simgap.models.effects.registry import resolve
    from simgap.sim2real.diagnose import diagnose, nominal_robot
    from simgap.sim2real.recorder import record

    kind, name = _robot_of(job.env)
    if kind == "omni":
        raise Unsupported("the diagnosis does not cover the omni robot yet")
    cache = None
    if work is not None:
        key = json.dumps([job.env, plant, job.spec.record_seconds, NOISE_Q, NOISE_QD])
        digest = hashlib.sha1(key.encode()).hexdigest()[:12]
        cache = work / "diagnoses" / f"{job.env.split('/')[-1]}-{_safe(plant)}-{digest}.json"
        if cache.is_file():
            return json.loads(cache.read_text())
    robot = nominal_robot(name)
    kwargs = plant_kwargs(job.env, plant)
    effects = resolve(robot, tuple(kwargs.get("effects", ())), wind=kwargs.get("wind"),
                      contact=kwargs.get("contact"))
    ds = record(robot, effects, seconds=job.spec.record_seconds, seed=0,
                noise_q=NOISE_Q, noise_qd=NOISE_QD)
    result = diagnose(ds)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(cache, json.dumps(result, indent=1, default=float) + "\n")
    return result


def identified_effects(job: Job, plant: str, work: Path | None = None) -> tuple[Any, ...]:
    """What ``simgap diagnose`` names on a recorded run of ``plant`` (effect objects).

    Raises:
        Unsupported: for a robot whose MPC takes no effects, or one the diagnosis lacks.

    """
    from simgap.mpc.identified import effects_from_diagnosis
    from simgap.sim2real.diagnose import nominal_robot

    kind, name = _robot_of(job.env)
    if kind != "arm6":
        raise Unsupported(f"the {kind} MPC's model takes no identified effects yet")
    return effects_from_diagnosis(diagnosis_of(job, plant, work), nominal_robot(name))


def train_identified(job: Job, plant: str, work: Path, progress: bool = False
                     ) -> dict[str, Any]:
    """``rl_identified``'s training run for ``plant`` (see the module doc).

    The diagnosis's effects, each parameter drawn within its 95 % interval
    (``simgap/RandomizedPlant-v0``); where it names nothing, the nominal run.
    """
    from simgap.models.effects.ranges import ranges_from_diagnosis
    from simgap.sim2real.diagnose import nominal_robot

    algo = job.spec.identified_algo
    nominal = Job(job.env, algo, job.seed, job.spec)
    diag = diagnosis_of(job, plant, work)
    ranges = ranges_from_diagnosis(diag, nominal_robot(_robot_of(job.env)[1]))
    if not ranges:
        return {**train(nominal, work, progress), "ranges": []}
    kwargs = {"env_id": job.env, "ranges": [r.to_json() for r in ranges], **_limit(job)}
    return _train_run(run_dir(nominal, work) / f"identified-{_safe(plant)}",
                      "simgap/RandomizedPlant-v0", algo, job.steps, job.seed,
                      kwargs, progress, ranges=kwargs["ranges"])


def policy_maker(job: Job, plant: str, root: Path, trained: dict[str, Any] | None
                 ) -> tuple[Callable[[gym.Env], Policy], dict[str, Any]]:
    """``make_policy(env)`` for the cell (``job``, ``plant``) and what built it.

    Args:
        job: the policy's job.
        plant: the plant it is evaluated on (``mpc_identified`` identifies it).
        root: the run's output folder.
        trained: :func:`train`'s result for a trained method.

    """
    from simgap.mpc.factory import make_mpc

    if job.method == "random":
        return RandomPolicy.from_env, {}
    if job.method == "mpc":
        return make_mpc, {}
    if job.method == "mpc_identified":
        from simgap.models.effects.spec import to_spec
        from simgap.mpc.identified import correction
        from simgap.sim2real.diagnose import nominal_robot

        effects = identified_effects(job, plant, root)
        try:
            correction(nominal_robot(_robot_of(job.env)[1]), effects)
        except ValueError as err:  # an identified effect the MPC's model cannot carry
            raise Unsupported(str(err)) from None
        return (lambda env: make_mpc(env, effects=effects),
                {"identified": " + ".join(to_spec(e) for e in effects) or "none"})
    if job.method == "rl_identified":
        trained = train_identified(job, plant, root)
    if job.method in TRAINED or job.method == "rl_identified":
        assert trained is not None
        import torch

        from simgap.baselines.cli import load_policy

        torch.set_num_threads(1)
        policy = load_policy(trained["model"])
        built: dict[str, Any] = {"train_s": trained["train_s"]}
        if "ranges" in trained:
            built["identified"] = " + ".join(
                r["spec"] + "".join(f" {k} in [{lo:.4g}, {hi:.4g}]"
                                    for k, (lo, hi) in r["ranges"].items())
                for r in trained["ranges"]) or "none"
        return policy.check, built
    raise ValueError(f"unknown method {job.method!r}")
