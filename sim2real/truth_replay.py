"""How far the *true* effect shrinks a run's held-out gap: the benchmarks' detectability yardstick.

A diagnosis that answers ``none`` on a run whose hidden effect moves the held-out replay no
more than the encoder noise does is right to: the run holds no evidence of it. The
benchmarks therefore replay each case's true effect, with its true parameters, through
simgap's own implementation of it, in the diagnosis' test windows and gap metric
(:func:`simgap.sim2real.rollout.metric_gap`), and report its shrink next to the diagnosis'. The
diagnosis never sees it.

Mapping to a replay: a sensor bias becomes the replay's encoder offset, an actuator delay its
command shift (rounded to whole samples, the diagnosis' resolution), friction and payload
are compiled into the plant, and a motor-side effect (backlash, joint elasticity) starts its
unmeasured link side from the estimate :mod:`simgap.sim2real.motor_side` uses, the best of
its modes. A link elasticity (the crane's PCD model) has no such replay: ``None``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from simgap.models.effects import ActuatorDelay, Backlash, JointElasticity, SensorBias
from simgap.models.effects.base import Effect
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.rollout import Hypothesis, metric_gap, window_starts
from simgap.sim2real.signals import Signals, prepare

MOTOR_SIDE = (Backlash, JointElasticity)


def _joint_array(sig: Signals, eff: Effect, value: float) -> np.ndarray:
    names = sig.nominal.robot.joint_names
    out = np.zeros(sig.n)
    if eff.location == "all":
        out[:] = value
    else:
        out[names.index(eff.location)] = value
    return out


def _hypotheses(sig: Signals, effects: Sequence[Effect]) -> list[Hypothesis] | None:
    """Every replay of ``effects`` worth trying (one per motor-side start mode), or None."""
    from simgap.sim2real import motor_side

    base = Hypothesis()
    motor: list[Effect] = []
    for eff in effects:
        if isinstance(eff, SensorBias):
            base = base.combine(Hypothesis(bias=_joint_array(sig, eff, eff.bias)))
        elif isinstance(eff, ActuatorDelay):
            shift = np.round(_joint_array(sig, eff, eff.delay) / sig.dt).astype(int)
            base = base.combine(Hypothesis(shift=shift))
        elif isinstance(eff, MOTOR_SIDE):
            motor.append(eff)
        elif eff.name == "link_elasticity":
            return None
        else:
            base = base.combine(Hypothesis((eff,)))
    if not motor:
        return [base]
    if len(motor) > 1:
        return None
    problem = motor_side.true_problem(sig, motor[0], base)
    return [problem.true_hypothesis(mode) for mode in motor_side.MODES]


def truth_shrink(ds: Dataset, effects: Sequence[Effect]) -> float | None:
    """``1 - gap(true effects) / gap(nominal)`` on the diagnosis' test windows, or None.

    Args:
        ds: the run.
        effects: its hidden effects as simgap effects with the true parameters (empty: a
            clean run, 0).

    Returns:
        The shrink (negative when the true model replays worse than the nominal one), or
        ``None`` where no replay of the truth exists (a link elasticity, two motor-side
        effects).

    """
    from simgap.sim2real.diagnose import nominal_robot
    from simgap.sim2real.dynamics import NominalModel

    sig = prepare(ds, NominalModel(nominal_robot(ds)))
    horizon = sig.horizon
    starts = window_starts(sig, sig.test, horizon)
    before = metric_gap(sig, Hypothesis(), starts, horizon)
    if not effects:
        return 0.0
    hyps = _hypotheses(sig, effects)
    if hyps is None or not before > 0:
        return None
    after = min(metric_gap(sig, h, starts, horizon) for h in hyps)
    return float(1.0 - after / before)
