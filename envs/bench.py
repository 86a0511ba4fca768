"""Env speed benchmarks: ``simgap perf --out results/perf``.

Four measurements, each against a reference in the same run (the machines are noisy, so
every measurement is interleaved with its reference, repeated, and reduced by medians):

1. **Per-call ``env.step`` overhead**: the wall time of ``env.step`` minus the time of
   its physics alone, i.e. ``mj_step(model, data, nstep=frame_skip)`` on the same
   model replayed along the same trajectory with the same controls. Our envs are
   measured the same way as Gymnasium's ``Pusher-v5`` and the ratio is printed.
2. **Vector throughput**: env steps per second of the batched env
   (``gym.make_vec(..., vectorization_mode="vector_entry_point")``) against a
   ``SyncVectorEnv`` of the same single env, at the same ``num_envs``.
3. **Physics fraction**: the batched env's steps/s over bare ``mujoco.rollout`` of the same
   model, envs, threads, start states, torques and substeps, as the median of back-to-back
   ratios (:func:`bench_physics`).
4. **MPC solve time** (:mod:`simgap.mpc.bench`): the fast NMPC against default ipopt on
   the same closed-loop states.

Results land in ``<out>/env_step.csv``, ``<out>/vector.csv``, ``<out>/physics.csv`` and
``<out>/perf.json`` / ``<out>/perf.md`` (command, versions, machine, date).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from tqdm import tqdm

from simgap.files import write_csv, write_json, write_text

#: The reference env of the overhead benchmark.
REFERENCE_ENV = "Pusher-v5"


def _actions(space: gym.spaces.Box, shape: tuple[int, ...], seed: int) -> np.ndarray:
    """Uniform random actions within ``space`` (float32), drawn once outside the timing."""
    rng = np.random.default_rng(seed)
    low = np.broadcast_to(space.low, shape)
    high = np.broadcast_to(space.high, shape)
    return rng.uniform(low, high).astype(space.dtype)


class _StepProbe:
    """One env made with ``gym.make`` and a raw ``MjData`` replaying its physics.

    Args:
        env_id: a registered id.
        steps: steps per timed block; shorter than an episode, so no reset is timed.
        seed: seed of the reset and of the actions.
        env_kwargs: keyword arguments for ``gym.make``.

    """

    def __init__(self, env_id: str, steps: int, seed: int, env_kwargs: dict[str, Any]) -> None:
        self.env_id = env_id
        self.env = gym.make(env_id, **env_kwargs)
        limit = self.env.spec.max_episode_steps if self.env.spec else None
        if limit is not None and steps >= limit:
            raise ValueError(f"steps per block ({steps}) must be below {env_id}'s limit {limit}")
        self.unwrapped = self.env.unwrapped
        self.model: mujoco.MjModel = self.unwrapped.model
        self.frame_skip = int(self.unwrapped.frame_skip)
        self.seed = seed
        self.actions = _actions(self.env.action_space, (steps, *self.env.action_space.shape), seed)
        # One untimed pass records the start state and the ctrl of every step.
        self.env.reset(seed=seed)
        data = self.unwrapped.data
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.start = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, data, self.start, spec)
        self.ctrl = np.empty((steps, self.model.nu))
        for k, a in enumerate(self.actions):
            self.env.step(a)
            self.ctrl[k] = data.ctrl
        self.raw = mujoco.MjData(self.model)

    def time_env(self) -> float:
        """Seconds per ``env.step`` over one block."""
        self.env.reset(seed=self.seed)
        step = self.env.step
        t0 = time.perf_counter()
        for a in self.actions:
            step(a)
        return (time.perf_counter() - t0) / len(self.actions)

    def time_physics(self) -> float:
        """Seconds per ``mj_step(nstep=frame_skip)`` along the same trajectory."""
        m, d, n = self.model, self.raw, self.frame_skip
        mujoco.mj_setState(m, d, self.start, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(m, d)
        ctrl = d.ctrl
        t0 = time.perf_counter()
        for u in self.ctrl:
            ctrl[:] = u
            mujoco.mj_step(m, d, nstep=n)
        return (time.perf_counter() - t0) / len(self.ctrl)

    def close(self) -> None:
        """Close the env."""
        self.env.close()


def bench_step_overhead(
    env_ids: list[str], reps: int = 30, steps: int = 50, seed: int = 0, progress: bool = True
) -> list[dict[str, Any]]:
    """Median ``env.step`` time, physics time and their difference for each env.

    The envs and their physics replays are timed in an interleaved, per-repetition
    shuffled order, so machine noise hits all of them alike.

    Args:
        env_ids: ids to measure; :data:`REFERENCE_ENV` is added if missing.
        reps: repetitions (blocks) per env.
        steps: steps per block.
        seed: seed of resets, actions and the shuffling.
        progress: show a progress bar.

    Returns:
        One row per env: ``env_id, frame_skip, step_us, physics_us, overhead_us,
        overhead_vs_reference, ..._min, overhead_us_of_mins, reps, steps``; microseconds,
        medians over repetitions (``overhead_us`` is the median of the per-repetition
        differences); the ``min`` columns are the fastest repetition, a second estimate
        that machine load disturbs less.

    """
    if reps < 1 or steps < 1:
        raise ValueError(f"reps and steps must be >= 1, got {reps}, {steps}")
    ids = list(dict.fromkeys([*env_ids, REFERENCE_ENV]))
    probes = [_StepProbe(i, steps, seed, {}) for i in ids]
    rng = np.random.default_rng(seed)
    env_t = np.empty((len(ids), reps))
    phys_t = np.empty((len(ids), reps))
    jobs = [(k, kind) for k in range(len(ids)) for kind in (0, 1)]
    try:
        for probe in probes:  # warm-up: caches, lazy imports, first-step checker
            probe.time_env()
            probe.time_physics()
        for r in tqdm(range(reps), desc="env.step overhead", disable=not progress, leave=False):
            for j in rng.permutation(len(jobs)):
                k, kind = jobs[j]
                if kind == 0:
                    env_t[k, r] = probes[k].time_env()
                else:
                    phys_t[k, r] = probes[k].time_physics()
    finally:
        for probe in probes:
            probe.close()
    overhead = np.median(env_t - phys_t, axis=1) * 1e6
    ref = overhead[ids.index(REFERENCE_ENV)]
    return [
        {
            "env_id": env_id,
            "frame_skip": probes[k].frame_skip,
            "step_us": float(np.median(env_t[k]) * 1e6),
            "physics_us": float(np.median(phys_t[k]) * 1e6),
            "overhead_us": float(overhead[k]),
            "overhead_vs_reference": float(overhead[k] / ref),
            "step_us_min": float(env_t[k].min() * 1e6),
            "physics_us_min": float(phys_t[k].min() * 1e6),
            "overhead_us_of_mins": float((env_t[k].min() - phys_t[k].min()) * 1e6),
            "reps": reps,
            "steps": steps,
        }
        for k, env_id in enumerate(ids)
    ]


def _time_vector(env: gym.vector.VectorEnv, actions: np.ndarray) -> float:
    """Env steps per second over ``actions`` (steps, num_envs, nu); autoresets included."""
    step = env.step
    t0 = time.perf_counter()
    for a in actions:
        step(a)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - t0)


def bench_vector(
    env_ids: list[str],
    num_envs: int = 64,
    reps: int = 7,
    steps: int = 40,
    seed: int = 0,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Steps per second of the batched env and of a ``SyncVectorEnv``, interleaved.

    Args:
        env_ids: ids with a vector entry point.
        num_envs: envs per vector env.
        reps: repetitions per (env, mode).
        steps: vector steps per repetition.
        seed: seed of resets and actions.
        progress: show a progress bar.

    Returns:
        One row per (env, mode): ``env_id, mode`` (``batched``, ``batched_1thread``,
        ``sync``), ``num_envs, nthread, steps_per_s`` (median), ``speedup`` (over sync),
        ``reps, steps``.

    """
    if num_envs < 1 or reps < 1 or steps < 1:
        raise ValueError(f"num_envs, reps and steps must be >= 1, got {num_envs}, {reps}, {steps}")
    rows: list[dict[str, Any]] = []
    # mode -> (make_vec's vectorization_mode, extra kwargs); "batched_1thread" shows how
    # much of the speedup is threads and how much is the leaner step.
    modes = {"batched": ("vector_entry_point", {}),
             "batched_1thread": ("vector_entry_point", {"nthread": 1}),
             "sync": ("sync", {})}
    for env_id in env_ids:
        envs = {m: gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=v, **kw)
                for m, (v, kw) in modes.items()}
        rates: dict[str, list[float]] = {m: [] for m in modes}
        order = list(modes)
        try:
            space = envs["sync"].action_space
            actions = _actions(space, (steps, *space.shape), seed)
            for env in envs.values():
                env.reset(seed=seed)
                _time_vector(env, actions[:2])  # warm-up
            for _ in tqdm(range(reps), desc=f"vector {env_id}", disable=not progress, leave=False):
                for m in order:
                    rates[m].append(_time_vector(envs[m], actions))
                order = order[1:] + order[:1]  # rotate who goes first
            threads = {m: int(getattr(e.unwrapped, "nthread", 1)) for m, e in envs.items()}
        finally:
            for env in envs.values():
                env.close()
        med = {m: float(np.median(v)) for m, v in rates.items()}
        for m in modes:
            rows.append({
                "env_id": env_id,
                "mode": m,
                "num_envs": num_envs,
                "nthread": threads[m],
                "steps_per_s": med[m],
                "speedup": med[m] / med["sync"],
                "reps": reps,
                "steps": steps,
            })
    return rows


def bench_physics(
    env_ids: list[str],
    num_envs: int = 64,
    reps: int = 5,
    steps: int = 40,
    seed: int = 0,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """The batched env's steps/s as a fraction of bare ``mujoco.rollout`` on its model.

    The rollout runs the same number of envs, threads and physics substeps from the envs'
    reset states, under the same torques (``action * effort`` held over each step's
    substeps), and does nothing else: no observation, reward, reset or Python per step.
    The env is reset with ``seed`` (untimed) before each of its timed runs, so both run
    the same trajectories up to the env's first autoreset (which the env's time includes).
    Timings interleave, each a median over ``reps``.

    Returns:
        One row per env: ``env_id, num_envs, nthread, env_steps_per_s,
        rollout_steps_per_s`` (medians), ``fraction`` (the median of the reps' env over
        rollout ratios), ``fraction_iqr`` (their interquartile range), ``reps, steps``.

    """
    from mujoco import rollout

    rows = []
    for env_id in env_ids:
        venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
        env = venv.unwrapped
        try:
            space = venv.action_space
            actions = _actions(space, (steps, *space.shape), seed)
            venv.reset(seed=seed)
            m, spec = env.model, mujoco.mjtState.mjSTATE_FULLPHYSICS
            start = np.zeros((num_envs, mujoco.mj_stateSize(m, spec)))
            for i in range(num_envs):
                mujoco.mj_getState(m, env.batch.get_data(i), start[i], spec)
            torque = np.clip(actions, -1, 1) * env._effort  # (steps, n, nu)
            control = np.repeat(torque.transpose(1, 0, 2), env.frame_skip, axis=1)
            datas = [mujoco.MjData(m) for _ in range(env.nthread)]
            rollout.rollout(m, datas, start, control[:, :2], persistent_pool=True)  # warm-up
            _time_vector(venv, actions[:2])
            t_env, t_roll = [], []
            for _ in tqdm(range(reps), desc=f"physics {env_id}", disable=not progress,
                          leave=False):
                venv.reset(seed=seed)
                t_env.append(_time_vector(venv, actions))
                t0 = time.perf_counter()
                rollout.rollout(m, datas, start, control, persistent_pool=True)
                t_roll.append(num_envs * steps / (time.perf_counter() - t0))
        finally:
            venv.close()
        env_rate, roll_rate = float(np.median(t_env)), float(np.median(t_roll))
        # each rep's env and rollout run back to back: the median of their ratios cancels
        # the machine's slower drifts, which the ratio of the two medians would not
        ratios = np.asarray(t_env) / np.asarray(t_roll)
        rows.append({"env_id": env_id, "num_envs": num_envs, "nthread": env.nthread,
                     "env_steps_per_s": env_rate, "rollout_steps_per_s": roll_rate,
                     "fraction": float(np.median(ratios)),
                     "fraction_iqr": float(np.subtract(*np.percentile(ratios, [75, 25]))),
                     "reps": reps, "steps": steps})
    rollout.shutdown_persistent_pool()
    return rows


def machine_info() -> dict[str, Any]:
    """Versions, CPU, date and git commit of this run, for the result files."""
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    import simgap

    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": " ".join(["simgap", *sys.argv[1:]]) if sys.argv else "",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
        "gymnasium": gym.__version__,
        "simgap": simgap.__version__,
        "git_commit": commit,
        "platform": platform.platform(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` (dicts with the same keys) as CSV, floats to 6 digits."""
    if rows:
        write_csv(path, [{k: f"{v:.6g}" if isinstance(v, float) else v for k, v in row.items()}
                         for row in rows])


def _markdown(info: dict[str, Any], step: list[dict], vec: list[dict], mpc: Any,
              physics: list[dict] | None = None) -> str:
    """A short human-readable report of one run."""
    lines = ["# simgap perf", "", f"`{info['command']}` on {info['date']}", ""]
    lines += [f"- {k}: {info[k]}" for k in ("cpu", "cpu_count", "load_avg_1min", "python",
                                             "numpy", "mujoco", "gymnasium", "git_commit")]
    if step:
        lines += ["", "## env.step overhead (us, medians)", "",
                  "| env | frame_skip | step | physics | overhead | vs Pusher-v5 |",
                  "| --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {r['env_id']} | {r['frame_skip']} | {r['step_us']:.1f}"
                  f" | {r['physics_us']:.1f} | {r['overhead_us']:.1f}"
                  f" | {r['overhead_vs_reference']:.2f} |" for r in step]
    if vec:
        lines += ["", "## vector throughput (env steps/s, medians)", "",
                  "| env | mode | num_envs | nthread | steps/s | speedup |",
                  "| --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {r['env_id']} | {r['mode']} | {r['num_envs']} | {r['nthread']}"
                  f" | {r['steps_per_s']:.0f} | {r['speedup']:.2f} |" for r in vec]
    if physics:
        lines += ["", "## batched env vs bare mujoco.rollout (env steps/s, medians; fraction: "
                  "the median of the back-to-back ratios, with their interquartile range)", "",
                  "| env | num_envs | nthread | env | rollout | fraction | IQR |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {r['env_id']} | {r['num_envs']} | {r['nthread']}"
                  f" | {r['env_steps_per_s']:.0f} | {r['rollout_steps_per_s']:.0f}"
                  f" | {r['fraction']:.2f} | {r['fraction_iqr']:.2f} |" for r in physics]
    if mpc is not None:
        lines += ["", "## MPC (simgap.mpc.bench)", "", "```", json.dumps(mpc, indent=1,
                                                                     default=str), "```"]
    return "\n".join(lines) + "\n"


def _our_env_ids() -> list[str]:
    """The registered simgap arm6 ids (those this benchmark knows how to drive)."""
    import simgap  # noqa: F401  (registers the envs)

    return [i for i in ("simgap/Arm6Reach-v0", "simgap/Arm6Track-v0") if i in gym.registry]


def run(args: argparse.Namespace) -> int:
    """Run the benchmarks selected by ``args`` and write the result files."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ids = args.env or _our_env_ids()
    if not ids:
        raise ValueError("no simgap envs are registered; nothing to benchmark")
    quick = args.quick
    info = machine_info()
    if args.soak:
        return _run_soak(args, out, info)
    step_rows: list[dict[str, Any]] = []
    vec_rows: list[dict[str, Any]] = []
    mpc_result: Any = None
    phys_rows: list[dict[str, Any]] = []
    if "step" in args.only:
        step_rows = bench_step_overhead(ids, reps=5 if quick else args.reps,
                                        steps=20 if quick else 50, seed=args.seed)
        _write_csv(out / "env_step.csv", step_rows)
        for r in step_rows:
            print(f"{r['env_id']:>22}: step {r['step_us']:7.1f} us, physics {r['physics_us']:7.1f}"
                  f" us, overhead {r['overhead_us']:6.1f} us"
                  f" ({r['overhead_vs_reference']:.2f}x {REFERENCE_ENV}'s)")
    if "vector" in args.only:
        vec_ids = [i for i in ids if gym.spec(i).vector_entry_point is not None]
        vec_rows = bench_vector(vec_ids, num_envs=args.num_envs, reps=3 if quick else 7,
                                steps=10 if quick else 40, seed=args.seed)
        _write_csv(out / "vector.csv", vec_rows)
        for r in vec_rows:
            print(f"{r['env_id']:>22} {r['mode']:>7} x{r['num_envs']}: {r['steps_per_s']:9.0f}"
                  f" steps/s ({r['speedup']:.2f}x sync)")
    if "physics" in args.only:
        phys_ids = [i for i in ids if gym.spec(i).vector_entry_point is not None]
        phys_rows = bench_physics(phys_ids, num_envs=args.num_envs,
                                  reps=3 if quick else args.reps,
                                  steps=10 if quick else 40, seed=args.seed)
        _write_csv(out / "physics.csv", phys_rows)
        for r in phys_rows:
            print(f"{r['env_id']:>22} x{r['num_envs']}: env {r['env_steps_per_s']:9.0f} steps/s,"
                  f" bare rollout {r['rollout_steps_per_s']:9.0f}: {r['fraction']:.2f}")
    if "mpc" in args.only:
        from simgap.mpc.bench import print_result, run_benchmark

        mpc_result = run_benchmark(episodes=1 if quick else 2, out=out,
                                   command="simgap perf " + " ".join(sys.argv[2:]))
        print_result(mpc_result)
    info.update({"env_step": step_rows, "vector": vec_rows, "physics": phys_rows,
                 "mpc": mpc_result})
    write_json(out / "perf.json", info)
    write_text(out / "perf.md", _markdown(info, step_rows, vec_rows, mpc_result, phys_rows))
    print(f"wrote {out}/perf.json, perf.md")
    return 0


def _run_soak(args: argparse.Namespace, out: Path, info: dict[str, Any]) -> int:
    """``simgap perf --soak``: see :mod:`simgap.envs.soak`."""
    from simgap.envs.soak import soak

    rows = soak(args.soak_steps, args.env, num_envs=args.num_envs,
                max_seconds=args.soak_seconds)
    write_csv(out / "soak.csv", rows)
    info.update({"command": "simgap perf " + " ".join(sys.argv[2:]), "soak": rows})
    write_json(out / "soak.json", info)
    for r in rows:
        print(f"{r['env']:>28} {r['mode']:>12}: {r['steps']} steps, {r['steps_per_s']:.0f}/s, "
              f"RSS {r['rss_warm_mb']:.0f} -> {r['rss_max_mb']:.0f} MB "
              f"({100 * r['rss_growth']:+.1f} %), nonfinite {r['nonfinite']}, unstable "
              f"{r['unstable']} (truncated {r['unstable_truncated']}): "
              f"{'pass' if r['passed'] else 'FAIL'}")
    print(f"wrote {out}/soak.csv, soak.json")
    return 0 if all(r["passed"] for r in rows) else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``perf`` subcommand."""
    p = subparsers.add_parser(
        "perf", help="env speed benchmarks (step overhead, vector throughput)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--out", default="results/perf", help="output folder")
    p.add_argument("--env", action="append", help="env id (repeatable; default: the arm6 envs)")
    p.add_argument("--only", nargs="+", choices=("step", "vector", "physics", "mpc"),
                   default=["step", "vector", "physics", "mpc"], help="which benchmarks to run")
    p.add_argument("--num-envs", type=int, default=64, help="envs per vector env")
    p.add_argument("--reps", type=int, default=30,
                   help="repetitions of the overhead and physics benchmarks")
    p.add_argument("--seed", type=int, default=0, help="seed of resets and actions")
    p.add_argument("--quick", action="store_true", help="a few repetitions only (smoke test)")
    p.add_argument("--soak", action="store_true",
                   help="the soak run instead: --soak-steps steps per env, single and batched")
    p.add_argument("--soak-steps", type=int, default=1_000_000, help="env steps per soak run")
    p.add_argument("--soak-seconds", type=float, default=None,
                   help="cap on each soak run's wall time, s (the rows say the steps made)")
    p.set_defaults(func=run)
