"""Backlash and joint elasticity fitted from recorded arm6 runs (the link side unmeasured)."""

import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.effects import Backlash, JointElasticity
from simgap.sim2real import motor_side
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.recorder import record
from simgap.sim2real.rollout import HORIZON, Hypothesis, gap, rollout_errors, window_starts
from simgap.sim2real.signals import prepare

SECONDS = 8.0


@pytest.fixture(scope="module")
def arm6():
    return load_robot("arm6")


def _signals(robot, effect, seed):
    ds = record(robot, [effect], seconds=SECONDS, seed=seed, noise_q=1e-4, noise_qd=1e-3)
    return prepare(ds, NominalModel(robot))


def _shrink(sig, fit) -> float:
    horizon = int(round(HORIZON / sig.dt))
    starts = window_starts(sig, sig.test, horizon)
    before = gap(rollout_errors(sig, Hypothesis(), starts, horizon))
    return 1.0 - motor_side.replay_gap(sig, fit) / before


@pytest.mark.parametrize("joint, width", [("q2", 0.012), ("q6", 0.008)])
def test_backlash_width_is_recovered_and_the_gap_shrinks(arm6, joint, width):
    """A loaded (q2) and a light wrist (q6) joint: width within 15 %, held-out gap shrinks."""
    effect = Backlash(location=joint, width=width)
    sig = _signals(arm6, effect, seed=11)
    fit = motor_side.fit_backlash(sig, joint)
    assert fit.candidate.effect == "backlash" and fit.candidate.location == joint
    assert fit.parameters["width"] == pytest.approx(width, rel=0.15)
    assert fit.identifiable["width"]
    assert _shrink(sig, fit) > 0.3
    # the estimated link side matters: the true model started with the play centred is worse
    horizon = int(round(HORIZON / sig.dt))
    starts = window_starts(sig, sig.test, horizon)
    centred = gap(rollout_errors(sig, Hypothesis((effect,)), starts, horizon))
    assert motor_side.replay_gap(sig, fit) < 0.5 * centred


def test_joint_elasticity_stiffness_is_recovered_and_the_gap_shrinks(arm6):
    """Elastic q4: stiffness within 15 %, the held-out gap shrinks, damping is flagged."""
    truth = JointElasticity(location="q4", stiffness=1e4, damping=20.0, rotor=0.2)
    sig = _signals(arm6, truth, seed=3)
    fit = motor_side.fit_joint_elasticity(sig, "q4")
    assert set(fit.parameters) == {"stiffness", "damping", "rotor"}
    assert fit.parameters["stiffness"] == pytest.approx(truth.stiffness, rel=0.15)
    assert fit.identifiable["stiffness"]
    assert _shrink(sig, fit) > 0.5
    for name, ok in fit.identifiable.items():
        if not ok:
            assert any(name in note for note in fit.notes)


def test_unknown_joint_is_one_clear_error(arm6):
    """A joint the robot lacks is a ValueError naming it."""
    sig = _signals(arm6, Backlash(location="q2", width=0.0), seed=1)
    with pytest.raises(ValueError, match="unknown joint 'q9'"):
        motor_side.fit_backlash(sig, "q9")
    with pytest.raises(ValueError, match="mode must be one of"):
        motor_side.link_states(sig, None, "q2", np.array([100]), "magic", [])
