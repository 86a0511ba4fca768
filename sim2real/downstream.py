"""Downstream shrink: how much better the MPC tracks a plant once its model has the effect.

:func:`downstream` records a plant run with a hidden effect, diagnoses it (told nothing
but the file), then runs the MPC on the same plant as an env (``effects=(spec,)``) three
times: on the nominal model, on the identified model (the diagnosed effect put into the
MPC by :mod:`simgap.mpc.identified`) and, for reference, on the true effect. The metric is
the env's ``mean_track_error``: the mean over the episode's steps of the distance between
the gripper and the reference, m, averaged over episodes.

Run ``python -m simgap.sim2real.downstream`` to write ``results/sim2real/downstream.csv``
and ``.md`` (the default effects: friction on q2, an end-effector payload, an input
delay and an encoder bias).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import simgap  # noqa: F401  (registers the envs)
from simgap.baselines.evaluate import run_episodes
from simgap.files import csv_text
from simgap.models.effects.registry import make_effect
from simgap.models.effects.spec import to_spec
from simgap.mpc.identified import CorrectedMPCPolicy, effects_from_diagnosis
from simgap.mpc.policy import MPCPolicy
from simgap.mpc.solvers import SolverSpec
from simgap.sim2real.dataset import write_text_atomic
from simgap.sim2real.diagnose import diagnose, nominal_robot
from simgap.sim2real.recorder import record

#: Encoder noise of the recorded runs (rad or m, rad/s or m/s), as ``simgap sim2real check``.
NOISE_Q, NOISE_QD = 1e-4, 1e-3
#: The effects of the default table (CONTRACTS section 5 SPEC strings).
DEFAULT_SPECS = (
    "joint_friction:q2:coulomb=60.0,viscous=20.0",
    "payload:ee:mass=5.0",
    "actuator_delay:all:delay=0.02",
    "sensor_bias:q2:bias=0.02",
)
#: ``recovered`` is reported only where the true model cuts the nominal error by this much.
MIN_TRUE_GAIN = 0.05
COLUMNS = (
    "effect_spec", "identified_spec", "diag_shrink", "err_nominal_mm", "err_identified_mm",
    "err_true_mm", "change", "recovered", "failures_nominal", "failures_identified",
    "failures_true", "note", "cpu_s",
)


def _tracking(env_id: str, spec: str, effects: Sequence[Any] | None, episodes: int, seed: int,
              solver: str | SolverSpec) -> tuple[float, int]:
    """Mean tracking error (m) over ``episodes`` and the solve failures, on plant ``spec``.

    ``effects=None`` runs the plain nominal MPC; otherwise the MPC's model carries them.
    """
    if effects is None:
        def make(env: gym.Env) -> Any:
            return MPCPolicy.from_env(env, solver)
    else:
        def make(env: gym.Env) -> Any:
            return CorrectedMPCPolicy.from_env(env, tuple(effects), solver)
    rows = run_episodes(env_id, make, episodes, seed, env_kwargs={"effects": (spec,)},
                        progress=False)
    return (float(np.mean([r["mean_track_error"] for r in rows])),
            int(sum(r.get("solve_failures", 0) for r in rows)))


def downstream(effect_spec: str, env_id: str = "simgap/Arm6Track-v0", episodes: int = 3,
               seed: int = 0, solver: str | SolverSpec = "sqp", seconds: float = 20.0,
               ) -> dict[str, Any]:
    """Tracking error of the MPC on a plant with ``effect_spec``: nominal, identified, true.

    Args:
        effect_spec: the hidden effect, a SPEC string (``name:location:k=v,...``).
        env_id: the tracking env (its ``robot`` is the one recorded and diagnosed).
        episodes: MPC episodes per model (seeds ``seed .. seed + episodes - 1``).
        seed: seeds the recording (excitation phases, noise) and the episodes.
        solver: the MPC's solver preset or spec.
        seconds: length of the recorded run, s.

    Returns:
        A row with the keys of :data:`COLUMNS` plus ``diagnosis`` (the diagnose result)
        and the per-model errors in m under ``errors``.

    Raises:
        ValueError: for a bad effect spec, env id or episode count.

    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    t0 = time.process_time()
    env = gym.make(env_id)
    try:
        robot_name = env.unwrapped.robot.name
    finally:
        env.close()
    robot = nominal_robot(robot_name)
    effect = make_effect(effect_spec, robot)
    spec = to_spec(effect)
    ds = record(robot, (effect,), seconds=seconds, seed=seed, noise_q=NOISE_Q, noise_qd=NOISE_QD)
    diag = diagnose(ds)
    ident = effects_from_diagnosis(diag, robot)
    ident_spec = " + ".join(to_spec(e) for e in ident) or "none"
    errors: dict[str, float] = {}
    failures: dict[str, int] = {}
    notes: list[str] = []
    for model, effs in (("nominal", None), ("identified", ident), ("true", (effect,))):
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", UserWarning)
                errors[model], failures[model] = _tracking(env_id, spec, effs, episodes, seed,
                                                           solver)
            for msg in dict.fromkeys(str(w.message) for w in caught
                                     if issubclass(w.category, UserWarning)):
                notes.append(f"{model}: {msg}")
        except ValueError as err:  # an effect the MPC's model cannot carry yet
            errors[model], failures[model] = float("nan"), -1
            notes.append(f"{model}: {err}")
    nom, idf, tru = errors["nominal"], errors["identified"], errors["true"]
    gain = nom - tru
    row: dict[str, Any] = {
        "effect_spec": spec, "identified_spec": ident_spec,
        "diag_shrink": float(diag.get("shrink", 0.0)),
        "err_nominal_mm": 1e3 * nom, "err_identified_mm": 1e3 * idf, "err_true_mm": 1e3 * tru,
        "change": 1.0 - idf / nom if nom > 0 else float("nan"),
        # (undefined where the true model itself tracks no better than the nominal one)
        "recovered": (nom - idf) / gain if gain > MIN_TRUE_GAIN * nom else float("nan"),
        "failures_nominal": failures["nominal"], "failures_identified": failures["identified"],
        "failures_true": failures["true"], "note": "; ".join(notes),
        "cpu_s": time.process_time() - t0,
    }
    row["diagnosis"] = diag
    row["errors"] = errors
    return row


def _csv(rows: Sequence[dict[str, Any]]) -> str:
    return csv_text(({c: f"{r[c]:.6g}" if isinstance(r[c], float) else r[c] for c in COLUMNS}
                     for r in rows), COLUMNS)


def _pct(x: float) -> str:
    return "" if not np.isfinite(x) else f"{x:.1%}"


def _markdown(rows: Sequence[dict[str, Any]], command: str, env_id: str, episodes: int,
              seed: int) -> str:
    lines = [
        "# Downstream shrink: MPC tracking error on the plant, nominal vs identified model",
        "",
        f"Command: `{command}`",
        "",
        f"Env `{env_id}`, {episodes} episodes per model (seeds {seed}..{seed + episodes - 1}), "
        "MPC preset `sqp` (Gauss-Newton SQP, at most 3 iterations per solve). The plant is "
        "the nominal arm6 plus the hidden effect. Each effect's recorded run (20 s at 500 Hz, "
        f"encoder noise {NOISE_Q:g} rad, {NOISE_QD:g} rad/s) is diagnosed blind; the "
        "identified effect is put into the MPC's model (`simgap.mpc.identified`): payload "
        "into its chain, friction as a smooth force, bias and delay on its measurements; a "
        "joint elasticity or backlash by its stiff limit (rigid, the rotor as armature, the "
        "transmission's deflection under the torque it passes removed from the encoder "
        "reading), which leaves the spring's oscillation and the free flight across the play "
        "out of the MPC's model.",
        "",
        "Error: the env's `mean_track_error` (mean gripper-to-reference distance over the "
        "5-s episode), averaged over episodes, mm. `change` = 1 - identified / nominal "
        "(positive: the identified model tracks better); `recovered` = (nominal - identified) "
        "/ (nominal - true): the share of what the true model gains that the identified one "
        "gets (blank where the true model cuts the nominal error by less than "
        f"{MIN_TRUE_GAIN:.0%}). `failures`: MPC solves with no usable solution, summed over "
        "episodes.",
        "",
        "| hidden effect | identified | diag. shrink | nominal mm | identified mm | true mm "
        "| change | recovered | failures n/i/t |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| `{r['effect_spec']}` | `{r['identified_spec']}` | {r['diag_shrink']:.1%} "
            f"| {r['err_nominal_mm']:.3f} | {r['err_identified_mm']:.3f} "
            f"| {r['err_true_mm']:.3f} | {r['change']:+.1%} | {_pct(r['recovered'])} "
            f"| {r['failures_nominal']}/{r['failures_identified']}/{r['failures_true']} |")
    notes = [f"- `{r['effect_spec']}`: {r['note']}" for r in rows if r["note"]]
    if notes:
        lines += ["", "Notes:", *notes]
    lines += ["", f"CPU: {sum(r['cpu_s'] for r in rows):.0f} s in all.", ""]
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``simgap sim2real downstream`` / ``python -m simgap.sim2real.downstream``."""
    p.add_argument("specs", nargs="*", default=list(DEFAULT_SPECS), help="hidden effect SPECs")
    p.add_argument("--env", default="simgap/Arm6Track-v0")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results/sim2real")


def run(args: argparse.Namespace) -> int:
    """Run the downstream table and write ``downstream.csv`` and ``.md`` under ``--out``."""
    warnings.filterwarnings("ignore", category=FutureWarning)
    rows = []
    for spec in args.specs:
        try:
            rows.append(downstream(spec, args.env, args.episodes, args.seed))
        except ValueError as err:
            print(f"error: {spec}: {err}", file=sys.stderr)
            return 2
        r = rows[-1]
        print(f"{r['effect_spec']}: identified {r['identified_spec']}; tracking error mm "
              f"nominal {r['err_nominal_mm']:.3f}, identified {r['err_identified_mm']:.3f}, "
              f"true {r['err_true_mm']:.3f} ({r['cpu_s']:.0f} s CPU)", flush=True)
    out = Path(args.out)
    command = (f"simgap sim2real downstream {' '.join(args.specs)} --env {args.env} "
               f"--episodes {args.episodes} --seed {args.seed} --out {args.out}")
    write_text_atomic(out / "downstream.csv", _csv(rows))
    write_text_atomic(out / "downstream.md",
                      _markdown(rows, command, args.env, args.episodes, args.seed))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m simgap.sim2real.downstream``."""
    p = argparse.ArgumentParser(prog="python -m simgap.sim2real.downstream",
                                description=__doc__.splitlines()[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
