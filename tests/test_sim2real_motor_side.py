"""Backlash and joint elasticity fitted from recorded arm6 runs (the link side unmeasured)."""

import dataclasses

import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.effects import Backlash, JointElasticity
from simgap.sim2real import motor_side
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.independent import draw_case, generate, nominal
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


def test_wrist_play_keeps_the_mode_that_replays_it(arm6):
    """q5 play: its observer-started replay has a minimum sharper than the width grid; the mode
    is chosen after each mode's own line search, so the fit replays the run."""
    effect = Backlash(location="q5", width=0.01)
    # sim2real-check case 67's recording, cut to 8 s
    sig = _signals(arm6, effect, seed=1025566145)
    fit = motor_side.fit_backlash(sig, "q5")
    assert fit.parameters["width"] == pytest.approx(0.01, rel=0.15)
    assert _shrink(sig, fit) > 0.5



def test_heavy_rotor_play_is_fitted_from_a_heavy_start():
    """Play behind a 5.6 kg m^2 rotor on q3 (an independently generated closed-loop run,
    sim2real-independent case 54 cut to 8 s at 500 Hz): from the 0.01 guess alone the fit
    stays there (width 24 % off); the heavy start it then tries finds width and rotor."""
    case = dataclasses.replace(draw_case(54, 0, 20.0), seconds=8.0, rate=500.0)
    sig = prepare(generate(case), NominalModel(nominal(case.robot)))
    fit = motor_side.fit_backlash(sig, "q3")
    assert fit.parameters["width"] == pytest.approx(case.params["width"], rel=0.15)
    assert fit.parameters["rotor"] == pytest.approx(case.hidden["rotor"], rel=0.15)
    assert fit.identifiable == {"width": True, "rotor": True}
