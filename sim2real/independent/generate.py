""":func:`generate`: simulate a :class:`~.cases.Case` and return its CONTRACTS section 4 run."""

from __future__ import annotations

import numpy as np

from simgap.sim2real.dataset import Dataset
from simgap.sim2real.independent.cases import PHYSICS_RATE, Case, nominal, nominal_params
from simgap.sim2real.independent.control import Reference, make_controller
from simgap.sim2real.independent.plant import Machine
from simgap.sim2real.independent.sensing import Sensors


def generate(case: Case) -> Dataset:
    """Simulate ``case`` in closed loop and record what its sensors report.

    The file's ``meta`` holds the source and the nominal model's ``robot_params`` only:
    nothing of the hidden effects.

    Raises:
        ValueError: for a rate that does not divide :data:`PHYSICS_RATE`, or a run that
            diverges.

    """
    substeps = int(round(PHYSICS_RATE / case.rate))
    if substeps < 1 or abs(substeps * case.rate - PHYSICS_RATE) > 1e-6:
        raise ValueError(f"rate {case.rate} Hz must divide {PHYSICS_RATE:g} Hz")
    robot = nominal(case.robot)
    ref = Reference(robot, case.reference, case.seconds, np.random.default_rng([case.seed, 3]))
    ctrl = make_controller(robot, case, ref)
    plant = Machine(case, ref.center, ref.motion)
    plant.set_rest(ref.start)
    dt = 1.0 / case.rate
    sensors = Sensors(robot, case, dt)
    n, n_t = len(robot.joint_names), int(round(case.seconds * case.rate))
    qs, qds, us, links = (np.zeros((n_t, n)) for _ in range(4))
    ees = np.zeros((n_t, 3))
    for k in range(n_t):
        q, qd, q_link, ee = plant.truth()
        qm, qdm, link, eem = sensors.read(q, qd, q_link, ee)
        u = ctrl(k * dt, qm, qdm, dt)
        qs[k], qds[k], us[k], links[k], ees[k] = qm, qdm, u, link, eem
        plant.step(u, substeps)
        if not np.isfinite(plant.data.qpos).all():
            raise ValueError(f"run diverged at t = {k * dt:.3f} s ({case.truth})")
    meta = {"source": "simgap.sim2real.independent", "robot_params": nominal_params(case.robot)}
    return Dataset(case.robot, np.arange(n_t) * dt, qs, qds, us,
                   ees if case.ee_noise is not None else None, meta,
                   links if case.link_encoders else None)
