"""What a leaderboard run covers: :class:`BenchSpec` (envs x methods x seeds x plants).

The unit of work is a :class:`Job`, one policy: an env, a method and a training seed. A
job trains (RL) or builds (MPC) its policy once, on the nominal env, then evaluates it
on every plant; each (job, plant) is a *cell*, one row of ``leaderboard.csv``. Every
method is evaluated on the same episodes: episode ``k`` of every cell has seed
``eval_seed + k``, which fixes the start, the goal and the disturbances (pushes, gusts).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from simgap.baselines.bench.plants import EFFECT_PLANTS, PUSH_SCALES, WIND_SPEEDS

#: The leaderboard's envs.
ENVS = ("simgap/Arm6Reach-v0", "simgap/Arm6Track-v0", "simgap/CraneAssembly-v0",
        "simgap/OmniDualArmCarry-v0")
#: Methods: ``mpc`` (nominal model), ``mpc_identified`` (the model ``simgap diagnose``
#: identifies from a recorded run of each plant), the RL baselines, ``rl_identified`` (an RL
#: baseline trained again on what the diagnosis of each plant names), ``random`` (a floor).
METHODS = ("mpc", "mpc_identified", "ppo", "sac", "rslrl_ppo", "rl_identified", "random")
#: Methods that train a policy (per training seed); the others are built per plant.
TRAINED = ("ppo", "sac", "rslrl_ppo")


@dataclass(frozen=True)
class BenchSpec:
    """A leaderboard run. Defaults are the full board; :func:`smoke_spec` a 3-minute one."""

    envs: tuple[str, ...] = ENVS
    """Gymnasium ids."""
    methods: tuple[str, ...] = METHODS
    """Names in :data:`METHODS`."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Training seeds of the RL methods (the others are deterministic or seed-free: they
    run once, as seed 0)."""
    plants: tuple[str, ...] = (*EFFECT_PLANTS, *(f"wind={v:g}" for v in WIND_SPEEDS[1:]),
                               *(f"push={s:g}" for s in PUSH_SCALES[1:]))
    """Plant names (:mod:`~simgap.baselines.bench.plants`); those a robot cannot have are
    skipped for its envs."""
    episodes: int = 20
    """Evaluation episodes per cell."""
    eval_seed: int = 10_000
    """Seed of evaluation episode 0 (never used in training or tuning)."""
    steps: dict[str, int] = field(default_factory=lambda: {
        "ppo": 1_000_000, "sac": 100_000, "rslrl_ppo": 1_000_000})
    """Training budget of each RL method, env steps."""
    max_episode_steps: int | None = None
    """Shorter episodes than the registered ones (the smoke run); ``None`` keeps them."""
    record_seconds: float = 20.0
    """``mpc_identified``, ``rl_identified``: length of the recorded run of the plant that
    is diagnosed, s."""
    identified_algo: str = "rslrl_ppo"
    """``rl_identified``: the RL method trained again on the identified plant."""
    per_env: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Per-env overrides of ``plants``, ``seeds`` and ``steps``: ``{env_id: {"plants": [...],
    "seeds": [...], "steps": {"rslrl_ppo": 20000000}}}`` (a smaller board for the costly
    envs; a budget tuned for one env, merged over ``steps``)."""

    def __post_init__(self) -> None:
        bad = sorted(set(self.methods) - set(METHODS))
        if bad:
            raise ValueError(f"unknown method(s) {bad}; choose from {list(METHODS)}")
        if not self.envs or not self.methods or not self.plants or not self.seeds:
            raise ValueError("envs, methods, plants and seeds must each name at least one")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.identified_algo not in TRAINED:
            raise ValueError(f"identified_algo must be one of {list(TRAINED)}, "
                             f"got {self.identified_algo!r}")
        needs = {m for m in self.methods if m in TRAINED}
        if "rl_identified" in self.methods:
            needs.add(self.identified_algo)
        missing = sorted(m for m in needs if m not in self.steps)
        if missing:
            raise ValueError(f"no training budget (steps) for {missing}")
        if any(int(v) < 1 for v in self.steps.values()):
            raise ValueError(f"training budgets must be >= 1 step, got {self.steps}")
        for env, over in self.per_env.items():
            if env not in self.envs:
                raise ValueError(f"per_env names {env!r}, which is not among envs")
            bad = sorted(set(over) - {"plants", "seeds", "steps"})
            if bad or not all(over.values()):
                raise ValueError(f"per_env[{env!r}] may set non-empty 'plants', 'seeds' and "
                                 f"'steps' only, got {over}")
            steps = over.get("steps", {})
            if not isinstance(steps, dict) or any(int(v) < 1 for v in steps.values()):
                raise ValueError(f"per_env[{env!r}]['steps'] must map methods to budgets >= 1 "
                                 f"step, got {steps!r}")
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {self.max_episode_steps}")

    def to_json(self) -> dict[str, Any]:
        """A JSON object of every field."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> BenchSpec:
        """The inverse of :meth:`to_json` (unknown keys are an error)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(obj) - known)
        if unknown:
            raise ValueError(f"unknown bench spec field(s) {unknown}; known: {sorted(known)}")
        fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in obj.items()}
        if "per_env" in fixed:
            fixed["per_env"] = {e: {k: dict(v) if k == "steps" else tuple(v)
                                    for k, v in o.items()}
                                for e, o in fixed["per_env"].items()}
        return cls(**fixed)

    def plants_of(self, env: str) -> tuple[str, ...]:
        """The plant names of ``env`` (its ``per_env`` override, else ``plants``)."""
        return tuple(self.per_env.get(env, {}).get("plants", self.plants))

    def seeds_of(self, env: str) -> tuple[int, ...]:
        """The training seeds of ``env`` (its ``per_env`` override, else ``seeds``)."""
        return tuple(int(s) for s in self.per_env.get(env, {}).get("seeds", self.seeds))

    def steps_of(self, env: str) -> dict[str, int]:
        """The training budgets of ``env``: ``steps`` with its ``per_env`` override merged."""
        return {**self.steps, **{m: int(v) for m, v in
                                 self.per_env.get(env, {}).get("steps", {}).items()}}

    def jobs(self) -> list[Job]:
        """Every policy of the run, trained methods once per seed, others once."""
        return [Job(env, method, seed, self)
                for env in self.envs for method in self.methods
                for seed in (self.seeds_of(env) if method in (*TRAINED, "rl_identified")
                             else (0,))]


def smoke_spec() -> BenchSpec:
    """A run of every env and method at toy sizes: under 3 minutes on 2 cores (CI)."""
    return BenchSpec(
        methods=("mpc", "ppo", "rslrl_ppo", "random"), seeds=(0,),
        plants=("nominal", "push=2"), episodes=1, max_episode_steps=8,
        steps={"ppo": 256, "sac": 64, "rslrl_ppo": 256})


@dataclass(frozen=True)
class Job:
    """One policy of a run: its env, method and training seed."""

    env: str
    method: str
    seed: int
    spec: BenchSpec = field(repr=False, compare=False)

    @property
    def slug(self) -> str:
        """A file-name form: ``arm6reach-v0/ppo/seed0``."""
        name = self.env.split("/")[-1].lower()
        return f"{name}/{self.method}/seed{self.seed}"

    @property
    def steps(self) -> int:
        """The training budget of this job's RL method on its env (0 for untrained ones)."""
        algo = self.spec.identified_algo if self.method == "rl_identified" else self.method
        return int(self.spec.steps_of(self.env).get(algo, 0))

    def settings(self) -> dict[str, Any]:
        """What the job's results depend on beside env, method and seed (for its key)."""
        s = self.spec
        out: dict[str, Any] = {"episodes": s.episodes, "eval_seed": s.eval_seed,
                               "max_episode_steps": s.max_episode_steps}
        if self.method in TRAINED:
            out["steps"] = self.steps
        if self.method in ("mpc_identified", "rl_identified"):
            out["record_seconds"] = s.record_seconds
        if self.method == "rl_identified":
            out["algo"] = s.identified_algo
            out["steps"] = self.steps
        return out

    def key(self, plant: str) -> str:
        """The cell's identity: changed settings make a new cell (the old one is kept)."""
        text = json.dumps([self.env, self.method, self.seed, plant, self.settings()],
                          sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:12]
