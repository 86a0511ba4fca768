"""Speed of the motor-side fits: ``simgap sim2real bench --out results/perf``.

Two benchmarks, each against a baseline measured in the same run:

* ``sim2real_replay``: the open-loop window replays every fit evaluation makes, in MuJoCo's
  batched C loop (:func:`~simgap.sim2real.rollout.batched_rollout`) against the per-step
  Python loop, on the same windows (the errors must agree to 1e-12).
* ``sim2real_fit``: a joint-elasticity fit with its off-grid observers warm-started
(``DiagnosisConfig.observer_lead_s``) against the same fit with every
observer run over the whole recording, on the same recordings, interleaved and repeated (the
machines are noisy: the ratio of medians is what to read). CPU time of one process, BLAS on
one thread, as the diagnosis counts it. Writes ``<out>/sim2real_fit.csv`` (one row per fit)
and ``<out>/sim2real_fit.md`` (command and ratios), and prints the ratios.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from simgap.models import load_robot
from simgap.models.effects import Backlash, JointElasticity, Plant
from simgap.sim2real import motor_side, rollout
from simgap.sim2real.dataset import write_text_atomic
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.recorder import record
from simgap.sim2real.rollout import quiet_mujoco
from simgap.sim2real.signals import prepare
from simgap.sim2real.tables import write_rows

#: (joint, stiffness, damping, rotor) of the recorded springs: a wrist and a heavy joint.
SPRINGS = (("q4", 1e4, 20.0, 0.2), ("q2", 2e5, 300.0, 6.0))


def run_bench(out: Path, reps: int = 3, seconds: float = 20.0) -> str:
    """Fit each of :data:`SPRINGS` ``reps`` times both ways; write the CSV, return a summary."""
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    robot = load_robot("arm6")
    rows = []
    with threadpool_limits(1, "blas"), quiet_mujoco(), tqdm(
            total=2 * reps * len(SPRINGS), desc="sim2real bench") as bar:
        for joint, k, b, rotor in SPRINGS:
            truth = JointElasticity(location=joint, stiffness=k, damping=b, rotor=rotor)
            ds = record(robot, [truth], seconds=seconds, seed=7, noise_q=1e-4, noise_qd=1e-3)
            sig = prepare(ds, NominalModel(robot))
            for rep in range(reps):
                for warm in (False, True):
                    t0 = time.process_time()
                    fit = motor_side.fit_joint_elasticity(sig, joint, warm_start=warm)
                    cpu = time.process_time() - t0
                    rows.append({"joint": joint, "rep": rep, "warm_start": warm,
                                 "cpu_s": cpu, "gap": motor_side.replay_gap(sig, fit),
                                 **{f"fit_{n}": v for n, v in fit.parameters.items()}})
                    bar.update()
    out.mkdir(parents=True, exist_ok=True)
    write_rows(out / "sim2real_fit.csv", rows)
    lines = []
    for joint, *_ in SPRINGS:
        cpu = {w: np.median([r["cpu_s"] for r in rows if r["joint"] == joint
                             and r["warm_start"] == w]) for w in (False, True)}
        gaps = {w: next(r["gap"] for r in rows if r["joint"] == joint and r["warm_start"] == w)
                for w in (False, True)}
        lines.append(f"{joint} spring fit ({seconds:g} s at 500 Hz): whole-run observers "
                     f"{cpu[False]:.1f} s, warm-started {cpu[True]:.1f} s CPU (median of "
                     f"{reps}): ratio {cpu[True] / cpu[False]:.2f}; held-out gap "
                     f"{gaps[False]:.3g} vs {gaps[True]:.3g} rad")
    summary = "\n".join(lines)
    cmd = f"simgap sim2real bench --out {out} --reps {reps} --seconds {seconds:g}"
    write_text_atomic(out / "sim2real_fit.md", f"Command: `{cmd}`\n\n" + "".join(
        f"- {line}\n" for line in lines))
    return summary


def run_replay_bench(out: Path, reps: int = 5, seconds: float = 20.0) -> str:
    """Replay a backlash run's fit windows ``reps`` times both ways; write CSV and Markdown."""
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    robot = load_robot("arm6")
    effect = Backlash(location="q3", width=0.01, rotor=0.01)
    ds = record(robot, [effect], seconds=seconds, seed=7, noise_q=1e-4, noise_qd=1e-3)
    sig = prepare(ds, NominalModel(robot))
    horizon = sig.horizon
    starts = motor_side._fit_starts(sig, horizon)
    plant = Plant(robot, (effect,))
    n_sub = rollout.substeps(plant.model, sig.dt)
    bias = np.zeros(sig.n)
    rows: list[dict[str, object]] = []
    errors = {}
    with threadpool_limits(1, "blas"), quiet_mujoco():
        for rep in range(reps):
            for way in ("python", "batched"):
                err = np.zeros((len(starts), horizon, sig.n))
                t0 = time.process_time()
                if way == "python":
                    rollout._replay(plant, starts, horizon, ds.u, bias, sig.qf, sig.qdf,
                                    plant.qpos_idx, n_sub, np.random.default_rng(0), err)
                else:
                    rollout._replay_batched(plant, starts, horizon, ds.u, bias, sig.qf,
                                            sig.qdf, n_sub, err)
                rows.append({"way": way, "rep": rep, "windows": len(starts),
                             "steps": len(starts) * horizon * n_sub,
                             "cpu_s": time.process_time() - t0})
                errors[way] = err
    out.mkdir(parents=True, exist_ok=True)
    write_rows(out / "sim2real_replay.csv", rows)
    cpu = {w: float(np.median([r["cpu_s"] for r in rows if r["way"] == w]))
           for w in ("python", "batched")}
    diff = float(np.max(np.abs(errors["python"] - errors["batched"])))
    line = (f"{len(starts)} windows of {horizon} samples (backlash on q3, {seconds:g} s at "
            f"500 Hz): Python loop {1e3 * cpu['python']:.1f} ms, batched "
            f"{1e3 * cpu['batched']:.1f} ms CPU (median of {reps}): ratio "
            f"{cpu['batched'] / cpu['python']:.2f}; largest difference {diff:.1e} rad")
    cmd = f"simgap sim2real bench --out {out} --reps {reps} --seconds {seconds:g}"
    write_text_atomic(out / "sim2real_replay.md", f"Command: `{cmd}`\n\n- {line}\n")
    return line


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``simgap sim2real bench``."""
    p.add_argument("--out", type=Path, default=Path("results/perf"), help="output folder")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--seconds", type=float, default=20.0)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    print(run_replay_bench(args.out, args.reps, args.seconds))
    print(run_bench(args.out, args.reps, args.seconds))
    return 0
