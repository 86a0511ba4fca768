"""Physics cost of the ``wheel_slip`` plant (:mod:`.rollers`) against the nominal model.

One run times ``mj_step`` (single thread, the arms held at a valid pose by a constant
gravity-compensation torque, the wheels unpowered) on both models at the same timestep
and writes steps per second and the ratio of the rollered plant's cost per step to the
nominal's as JSON (``--out``, default ``results/omni/physics_cost.json``)::

    python -m simgap.models.omni_dual_arm.bench_rollers
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from simgap.files import write_json
from simgap.models.omni_dual_arm.kinematics import geometry
from simgap.models.omni_dual_arm.mjcf import build_spec
from simgap.models.omni_dual_arm.params import OmniDualArmParams
from simgap.models.omni_dual_arm.rollers import rollered_spec

DEFAULT_OUT = Path("results/omni/physics_cost.json")


def _holding(model: mujoco.MjModel) -> mujoco.MjData:
    """Data with the arms inside their limits and held there against gravity."""
    data = mujoco.MjData(model)
    arm_jnt = model.actuator_trnid[3:, 0]
    lo, hi = model.jnt_range[arm_jnt].T
    data.qpos[model.jnt_qposadr[arm_jnt]] = np.clip(0.0, lo + 0.05, hi - 0.05)
    mujoco.mj_forward(model, data)
    data.ctrl[3:] = data.qfrc_bias[model.jnt_dofadr[arm_jnt]]
    return data


def steps_per_second(model: mujoco.MjModel, steps: int = 2000, warmup: int = 200,
                     repeats: int = 3) -> float:
    """The best of ``repeats`` timings of ``steps`` ``mj_step`` calls after ``warmup``."""
    data = _holding(model)
    for _ in range(warmup):
        mujoco.mj_step(model, data)
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        best = min(best, time.perf_counter() - start)
    return steps / best


def measure(steps: int = 2000, rollers: int = 8) -> dict[str, object]:
    """Both models' steps per second and ``cost_ratio`` (rollered / nominal time per step)."""
    p = OmniDualArmParams()
    geo = geometry(p)
    nominal = build_spec(p, geo).compile()
    rollered = rollered_spec(p, geo, rollers=rollers).compile()
    nom, rol = steps_per_second(nominal, steps), steps_per_second(rollered, steps)
    return {"nominal_steps_per_s": nom, "rollered_steps_per_s": rol, "cost_ratio": nom / rol,
            "steps": steps, "rollers": rollers, "timestep": p.timestep,
            "nominal_nv": int(nominal.nv), "rollered_nv": int(rollered.nv),
            "mujoco": mujoco.__version__, "machine": platform.processor() or platform.machine()}


def main(argv: list[str] | None = None) -> float:
    """Measure, print and write the physics cost; return the ratio rollered / nominal."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--rollers", type=int, default=8)
    args = parser.parse_args(argv)
    result = measure(args.steps, args.rollers)
    write_json(args.out, result)
    print(f"nominal {result['nominal_steps_per_s']:.0f} steps/s, rollered "
          f"{result['rollered_steps_per_s']:.0f} steps/s, cost ratio "
          f"{result['cost_ratio']:.2f} -> {args.out}")
    return float(result["cost_ratio"])


if __name__ == "__main__":
    main()
